#include "cli/commands.h"
#include "cli/experiment.h"
#include "core/progress.h"
#include "core/run_directory.h"
#include "core/stopwatch.h"
#include "models/checkpoint.h"
#include "planner/planner_spec.h"
#include "scenario/dataset.h"
#include "sim/open_loop.h"

namespace awm {

int run_eval_world(const AwmConfig& cfg) {
  const EvalWorldConfig& wc = cfg.eval_world;
  const std::string spec_path =
      stage_input(cfg.run, "eval_world.world_model", wc.world_model, "world", "checkpoint.pt", "awm pretrain");
  const std::string spec = is_model_spec(spec_path) ? spec_path : "ckpt:" + spec_path;
  const std::string split_file = suite_file(cfg, wc.split);
  const TokenVocabulary vocab = load_vocabulary(data_file(cfg, "tokens", cfg.tokens.output));
  const DatasetReader reader(split_file);
  const size_t n = wc.scenes > 0 ? std::min<size_t>(reader.size(), wc.scenes) : reader.size();
  const std::vector<Scene> scenes = reader.read_range(0, n);
  std::vector<const Scene*> pointers;
  for (const Scene& s : scenes) pointers.push_back(&s);

  SamplingOptions plain;
  plain.top_k = wc.top_k;
  plain.temperature = wc.temperature;
  SamplingOptions filtered = plain;
  filtered.feasibility = wc.filter;
  const InputOptions io = input_options(cfg.model);
  std::unique_ptr<TokenPolicy> world, world_filtered;
  try {
    world = load_token_policy(spec, vocab, io, &plain);
    if (wc.filter.any()) world_filtered = load_token_policy(spec, vocab, io, &filtered);
  } catch (const std::exception& e) {
    throw config::ConfigError(std::string("eval_world.world_model: ") + e.what());
  }
  RunDirectory run = open_stage(cfg, "eval-world");
  const std::string sampling =
      wc.top_k > 0 ? fmt::format("top-{} x {}", wc.top_k, wc.samples) : fmt::format("{} samples", wc.samples);
  Log::info("awm eval-world: {} on {} ({} scenes), {}, temperature {}", spec, split_file, n, sampling, wc.temperature);
  std::vector<OpenLoopPolicy> policies = {{"world model, " + sampling, "world_model", world.get(), wc.samples}};
  if (world_filtered)
    policies.push_back({"  filtered (" + filter_name(wc.filter) + ")", "world_model_filtered", world_filtered.get(), wc.samples});
  Stopwatch watch;
  const OpenLoopTable table = open_loop_table(policies, vocab, pointers, wc.seed);
  Log::info("");
  for (const std::string& line : open_loop_table_lines(table)) Log::info("{}", line);
  Log::info("{} scenes in {:.1f}s; metrics: {}", n, watch.seconds(), run.path() + "/metrics.jsonl");
  for (const auto& [event, fields] : open_loop_table_metrics(table))
    run.log_metrics(event, fields, {{"world_model", spec}, {"split", wc.split}});
  return 0;
}

}  // namespace awm
