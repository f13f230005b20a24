#include <filesystem>

#include "cli/commands.h"
#include "core/config.h"
#include "scenario/dataset.h"
#include "core/progress.h"
#include "cli/experiment.h"
#include "core/run_directory.h"
#include "core/stopwatch.h"

namespace awm {

namespace {

bool opens_as_scene_file(const std::string& path) {
  try {
    DatasetReader reader(path);
    return true;
  } catch (const DatasetError&) {
    return false;
  }
}

}  // namespace

int run_tokenize(const AwmConfig& cfg) {
  const TokenizerConfig& tc = cfg.tokens;
  check_config([&] { tc.validate(); });
  const std::string train = suite_file(cfg, "train", tc.train_file);
  const std::string eval = suite_file(cfg, "val14", tc.eval_file);
  const std::string output = data_file(cfg, "tokens", tc.output);
  std::error_code ec;
  for (const auto& [key, input] : {std::pair<const char*, std::string>{"train_file", train}, {"eval_file", eval}})
    if (std::filesystem::exists(output, ec) && std::filesystem::equivalent(output, input, ec))
      throw config::ConfigError("tokens.output '" + output + "' is the scene file tokens." + key +
                                " reads: choose another output");
  if (std::filesystem::exists(output, ec) && opens_as_scene_file(output))
    throw config::ConfigError("tokens.output '" + output + "' is a scene file: writing the vocabulary would "
                              "overwrite it; choose another output");
  const DatasetReader train_reader(train);
  const DatasetReader eval_reader(eval);
  RunDirectory run = open_stage(cfg, "tokenize");
  Log::info("awm tokenize: vocabulary of {} per type from {} ({} scenes), evaluated on {} ({} scenes)",
            tc.vocab_size, train, train_reader.size(), eval, eval_reader.size());

  Stopwatch watch;
  SegmentSampler sampler(tc.kdisks());
  {
    ProgressBar bar("sample segments", static_cast<long>(train_reader.size()));
    sample_segments(train_reader, &sampler, [&](long done) { bar.update(done); });
  }
  const TokenVocabulary vocab = build_vocabulary(sampler.segments(), tc.kdisks());
  const double build_seconds = watch.seconds();
  save_vocabulary(output, vocab);

  watch.restart();
  const ReconstructionError err = reconstruction_error(vocab, eval_reader.read_range(0, eval_reader.size()));
  const double eval_seconds = watch.seconds();

  Log::info("");
  Log::info("{:<11} {:>7} {:>11} {:>10} {:>15} {:>9} {:>9} {:>8}", "type", "tokens", "segments", "intervals",
            "corner err [m]", "ADE 8s", "FDE 8s", "agents");
  for (int t = 0; t < kNumTokenTypes; ++t) {
    Log::info("{:<11} {:>7} {:>11} {:>10} {:>15.3f} {:>9.3f} {:>9.3f} {:>8}", token_type_name(t), vocab.size(t),
              sampler.seen()[t], err.tokens[t], err.corner[t], err.ade[t], err.fde[t], err.agents[t]);
    run.log_metrics("tokenize",
                    {{"vocab_size", double(vocab.size(t))},
                     {"segments", double(sampler.seen()[t])},
                     {"corner_error", err.corner[t]},
                     {"ade_8s", err.ade[t]},
                     {"fde_8s", err.fde[t]},
                     {"agents", double(err.agents[t])}},
                    {{"type", token_type_name(t)}, {"eval_file", eval}});
    if (vocab.size(t) < tc.vocab_size)
      Log::info("note: only {} distinct {} tokens in {} (asked for {})", vocab.size(t), token_type_name(t), train,
                tc.vocab_size);
  }
  Log::info("built in {}, evaluated in {}; vocabulary written to {}", format_duration(build_seconds),
            format_duration(eval_seconds), output);
  return 0;
}

}  // namespace awm
