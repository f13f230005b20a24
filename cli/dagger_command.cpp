#include <filesystem>

#include "cli/commands.h"
#include "cli/experiment.h"
#include "core/config.h"
#include "core/progress.h"
#include "core/run_directory.h"
#include "core/stopwatch.h"
#include "models/threads.h"
#include "planner/planner_spec.h"
#include "scenario/dataset.h"
#include "train/dagger.h"

namespace awm {

namespace {

void log_summary(const std::string& name, const std::vector<ScenarioResult>& results) {
  const SplitSummary s = summarize_split(results);
  Log::info("{:<44} {:>6} {:>7} | {:>7} {:>7} {:>7} {:>8}", name, results.size(), fmt::format("{:.2f}", s.score),
            fmt::format("{:.2f}", s.no_at_fault_collisions), fmt::format("{:.2f}", s.drivable_area_compliance),
            fmt::format("{:.2f}", s.making_progress), fmt::format("{:.2f}", s.progress));
}

}  // namespace

int run_dagger(const AwmConfig& given, bool resume) {
  AwmConfig cfg = given;
  DaggerConfig& dc = cfg.dagger;
  dc.planner = stage_input(cfg.run, "dagger.planner", dc.planner, "planner", "checkpoint.pt",
                           "awm pretrain --set pretrain.target=planner");
  dc.world_model = stage_input(cfg.run, "dagger.world_model", dc.world_model, "world", "checkpoint.pt", "awm pretrain");
  check_config([&] { validate(dc); });
  if (is_token_planner_spec(dc.expert))
    throw config::ConfigError("dagger.expert: '" + dc.expert + "' is a learned planner; the expert is a rule planner (idm, pdm-closed)");
  try {
    make_planner(dc.expert);
  } catch (const std::invalid_argument& e) {
    throw config::ConfigError(std::string("dagger.expert: ") + e.what());
  }
  // The training half: the planner's schedule of `pretrain`, from its weights.
  PretrainConfig pc = cfg.pretrain;
  pc.target = "planner";
  pc.init = dc.planner;
  pc.steps = dc.steps;
  pc.lr = dc.lr;
  pc.warmup_steps = dc.warmup_steps;
  check_config([&] { validate(pc, cfg.model); });
  RunDirectory run = open_stage(cfg, "dagger");
  const std::string checkpoint = run.file("checkpoint.pt");
  if (std::filesystem::exists(dc.planner) && std::filesystem::exists(checkpoint) &&
      std::filesystem::equivalent(dc.planner, checkpoint))
    throw config::ConfigError("dagger.planner: " + dc.planner + " is where this run writes its checkpoints");

  const std::string train_file = suite_file(cfg, "train");
  const TokenVocabulary vocab = load_vocabulary(data_file(cfg, "tokens", cfg.tokens.output));
  const DatasetReader train_reader(train_file), val_reader(suite_file(cfg, "val14"));
  const std::vector<Scene> train = train_reader.read_range(0, train_reader.size());
  const std::vector<Scene> val = val_reader.read_range(0, val_reader.size());
  const std::string relabelled_file = run.file("relabelled.h5");
  Log::info("awm dagger: planner {} drives {} training scenes, {} drives on every {} steps; then {} steps with {:.0f}% "
            "relabelled scenes per batch",
            dc.planner, std::min<size_t>(dc.scenes, train.size()), dc.expert, dc.branch_every, dc.steps, 100 * dc.share);

  std::vector<Scene> relabelled;
  if (resume && std::filesystem::exists(relabelled_file)) {
    const DatasetReader reader(relabelled_file);
    relabelled = reader.read_range(0, reader.size());
    Log::info("resumed with the {} relabelled branches of {}", relabelled.size(), relabelled_file);
  } else {
    // Rollout: the planner as `awm eval` runs it (NR), on training scenes.
    const PlannerResources resources = learned_planner_resources(cfg, vocab, dc.world_model);
    const std::string spec = "ckpt:" + dc.planner;
    try {
      make_planner(spec, resources);
    } catch (const std::exception& e) {
      throw config::ConfigError(std::string("dagger.planner: ") + e.what());
    }
    configure_torch_threads(1);  // the scenes run in parallel instead
    ClosedLoopOptions options = closed_loop_options(cfg.eval);
    options.mode = AgentMode::kNonReactive;
    const std::vector<size_t> indices = scene_indices(train_reader, static_cast<size_t>(dc.scenes));
    std::vector<Scene> runs;
    const Stopwatch watch;
    ProgressBar drive("dagger: planner drives", static_cast<long>(indices.size()));
    const std::vector<ScenarioResult> planner_results = evaluate_planner(
        train_reader, indices, planner_factory(spec, resources), options, cfg.eval.threads,
        [&](long d) { drive.update(d); }, &runs);
    drive.finish();
    const double drive_s = watch.seconds();
    // Relabel: the expert from every branch point of every run.
    std::vector<Scene> branches;
    for (size_t k = 0; k < indices.size(); ++k)
      for (Scene& b : branch_scenes(train[indices[k]], runs[k], dc.branch_every, dc.min_label_steps))
        branches.push_back(std::move(b));
    std::vector<ScenarioResult> expert_results;
    ProgressBar label("dagger: " + dc.expert + " relabels", static_cast<long>(branches.size()));
    relabelled = relabel_branches(branches, planner_factory(dc.expert), options, cfg.eval.threads, &expert_results,
                                  [&](long d) { label.update(d); });
    label.finish();
    const size_t all = relabelled.size();
    if (dc.safe_labels) relabelled = safe_branches(std::move(relabelled), expert_results);
    if (all > 0 && relabelled.empty())
      throw config::ConfigError("dagger: " + dc.expert + " drove every one of the " + std::to_string(all) +
                                " branches into an at-fault collision or off the road, and dagger.safe_labels drops "
                                "them: no targets (set dagger.safe_labels=false to keep them)");
    write_dataset(relabelled_file, relabelled);
    Log::info("");
    Log::info("{:<44} {:>6} {:>7} | {:>7} {:>7} {:>7} {:>8}", "closed loop, NR (training scenes)", "n", "score",
              "no_col", "drive", "making", "progress");
    log_summary("planner, from the history end", planner_results);
    log_summary(dc.expert + ", from the branch points", expert_results);
    if (dc.safe_labels)
      Log::info("{} of {} branches kept: the expert drove them without an at-fault collision, on the drivable area",
                relabelled.size(), all);
    Log::info("{} branches in {} ({:.1f}s driving, {:.1f}s relabelling)", relabelled.size(), relabelled_file, drive_s,
              watch.seconds() - drive_s);
    run.log_metrics("relabel", {{"scenes", double(indices.size())}, {"branches", double(all)}, {"kept", double(relabelled.size())},
                                {"planner_score", summarize_split(planner_results).score},
                                {"expert_score", summarize_split(expert_results).score},
                                {"drive_s", drive_s}, {"relabel_s", watch.seconds() - drive_s}});
  }
  if (relabelled.empty())
    throw config::ConfigError("dagger: no branch point in " + std::to_string(dc.scenes) +
                              " scenes: lower dagger.branch_every or dagger.min_label_steps");

  // Update: logs and branches together, from the planner's weights.
  // --resume continues what the stage has: its branches, then its training.
  const bool trained = resume && std::filesystem::exists(checkpoint);
  const PretrainResult r = run_pretraining(pc, cfg.model, vocab, train, val, run, trained, {&relabelled, dc.share});
  Log::info("");
  Log::info("val loss {:.3f} (vehicle top-1 {:.3f}), {} steps in {:.1f}s", r.validation.loss, r.validation.top1[0],
            r.steps_done, r.seconds);
  Log::info("checkpoint: {} (the planner for awm eval --set eval.planner=ckpt:...)", r.checkpoint);
  return 0;
}

}  // namespace awm
