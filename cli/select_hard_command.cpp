#include <chrono>

#include "cli/commands.h"
#include "scenario/suite_manifest.h"
#include "core/config.h"
#include "core/progress.h"
#include "cli/experiment.h"
#include "core/run_directory.h"
#include "planner/planner_spec.h"
#include "sim/evaluation.h"

namespace awm {

int run_select_hard(const AwmConfig& cfg) {
  const SelectHardConfig& sc = cfg.select_hard;
  const std::string pool_file = suite_file(cfg, "test14-hard-pool");
  const std::string out_file = data_file(cfg, "test14-hard");
  const DatasetReader pool(pool_file);
  RunDirectory run = open_stage(cfg, "select-hard");
  Log::info("awm select-hard: {} (mode {}) on {} ({} scenes), keeping the {} worst per type", sc.planner, sc.mode,
            pool_file, pool.size(), sc.per_type);
  ClosedLoopOptions options = closed_loop_options(cfg.eval);
  options.mode = agent_mode_from_name(sc.mode);
  std::vector<ScenarioResult> results;
  {
    ProgressBar bar("select-hard " + sc.planner, static_cast<long>(pool.size()));
    results = evaluate_planner(pool, scene_indices(pool, pool.size()), planner_factory(sc.planner), options, cfg.eval.threads,
                               [&](long done) { bar.update(done); });
  }
  const std::vector<size_t> picked = select_hardest(results, sc.per_type);
  std::vector<Scene> scenes;
  std::vector<ScenarioResult> picked_results;
  for (size_t i : picked) {
    Scene s = pool.read(i);
    s.split = Split::kTest14Hard;
    scenes.push_back(std::move(s));
    picked_results.push_back(results[i]);
  }
  write_dataset(out_file, scenes);
  add_to_manifest(cfg.generate.output_dir, "test14-hard.h5", static_cast<int64_t>(scenes.size()));
  const SplitSummary all = summarize_split(results), hard = summarize_split(picked_results);
  Log::info("");
  Log::info("{:<55} {:>10} {:>10}", "scenario type", "pool", "selected");
  for (int t = 0; t < kNumScenarioTypes; ++t)
    if (hard.type_count[t] > 0)
      Log::info("{:<55} {:>10.2f} {:>10.2f}", scenario_type_name(static_cast<ScenarioType>(t)), all.type_metrics[t].score,
                hard.type_metrics[t].score);
  Log::info("{:<55} {:>10.2f} {:>10.2f}", "overall (mean over scenarios)", all.score, hard.score);
  Log::info("{:<55} {:>10.2f} {:>10.2f}", "mean over types", all.type_mean_score, hard.type_mean_score);
  Log::info("{} scenes written to {}", scenes.size(), out_file);
  run.log_metrics("select_hard", {{"pool_score", all.score}, {"hard_score", hard.score}, {"scenes", double(scenes.size())}},
                  {{"planner", sc.planner}, {"file", out_file}});
  return 0;
}

}  // namespace awm
