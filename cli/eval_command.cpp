#include <algorithm>
#include <cctype>
#include <chrono>

#include "cli/commands.h"
#include "planner/evaluation.h"
#include "models/threads.h"
#include "planner/rule_planners.h"
#include "planner/token_planner.h"
#include "rollout/config.h"
#include "rollout/dataset.h"
#include "rollout/progress.h"
#include "rollout/run_directory.h"

namespace awm {

namespace {

// The comfort bounds a run broke, '|'-separated ("" when comfortable).
std::string failed_comfort_bounds(const ComfortResult& c) {
  std::string out;
  const std::pair<bool, const char*> bounds[] = {{c.lon_accel, "lon_accel"}, {c.lat_accel, "lat_accel"},
                                                 {c.jerk, "jerk"},           {c.lon_jerk, "lon_jerk"},
                                                 {c.yaw_rate, "yaw_rate"},   {c.yaw_accel, "yaw_accel"}};
  for (const auto& [ok, name] : bounds)
    if (!ok) out += (out.empty() ? "" : "|") + std::string(name);
  return out;
}

void write_csv(const std::string& path, const std::vector<ScenarioResult>& results) {
  std::string out =
      "seed,scenario_type,score,no_at_fault_collisions,drivable_area_compliance,driving_direction_compliance,"
      "making_progress,progress,ttc,speed_limit,comfort,ego_progress_m,expert_progress_m,min_ttc_s,"
      "at_fault_vehicle,at_fault_vru,at_fault_object,comfort_failed\n";
  for (const ScenarioResult& r : results) {
    const ScenarioMetrics& m = r.metrics;
    out += fmt::format("{},{},{:.6f},{},{},{},{},{:.6f},{},{:.6f},{},{:.3f},{:.3f},{:.2f},{},{},{},{}\n", r.seed,
                       scenario_type_name(r.type), m.score, m.no_at_fault_collisions, m.drivable_area_compliance,
                       m.driving_direction_compliance, m.making_progress, m.progress, m.ttc, m.speed_limit, m.comfort,
                       m.ego_progress_m, m.expert_progress_m, std::min(m.min_ttc_s, 99.0), m.at_fault_collisions[0],
                       m.at_fault_collisions[1], m.at_fault_collisions[2], failed_comfort_bounds(m.comfort_bounds));
  }
  write_file_atomic(path, out);
}

}  // namespace

int run_eval(const AwmConfig& cfg) {
  const EvalConfig& ec = cfg.eval;
  const std::string file = data_file(cfg, ec.split, ec.file);
  if (ec.max_scenes < 0) throw config::ConfigError("eval.max_scenes must be >= 0, got " + std::to_string(ec.max_scenes));
  if (ec.replan_interval < 1) throw config::ConfigError("eval.replan_interval must be >= 1");
  const bool learned = is_model_spec(ec.planner);
  TokenVocabulary vocab;
  PlannerResources resources;
  if (learned) {
    vocab = load_vocabulary(data_file(cfg, "tokens", cfg.tokens.output));
    resources.vocab = &vocab;
    resources.world_model = ec.world_model;
    resources.max_agents = cfg.model.max_agents;
    resources.max_polygons = cfg.model.max_polygons;
    configure_torch_threads(1);  // the scenarios run in parallel instead
  }
  try {
    make_planner(ec.planner, resources);  // fails early on a bad name or checkpoint
  } catch (const std::invalid_argument& e) {
    throw config::ConfigError(std::string("eval.planner: ") + e.what());
  }
  // File-name form of the planner ("ckpt:runs/a/checkpoint.pt" -> "ckpt_runs_a_checkpoint_pt").
  std::string label = ec.planner;
  for (char& ch : label)
    if (!std::isalnum(static_cast<unsigned char>(ch)) && ch != '-') ch = '_';
  const DatasetReader reader(file);
  if (ec.per_type < 0) throw config::ConfigError("eval.per_type must be >= 0, got " + std::to_string(ec.per_type));
  const std::vector<size_t> indices =
      scene_indices(reader, ec.max_scenes > 0 ? size_t(ec.max_scenes) : reader.size(), ec.per_type);
  const size_t n = indices.size();
  RunDirectory run(cfg.run.root, cfg.run.name, config::to_yaml(cfg));
  Log::info("awm eval: {} on {} ({} scenes), mode {}", ec.planner, file, n, ec.mode);

  ClosedLoopOptions options;
  options.mode = agent_mode_from_name(ec.mode);
  if (options.mode == AgentMode::kPolicyHost) {
    const std::string tokens = data_file(cfg, "tokens", cfg.tokens.output);
    if (!learned) vocab = load_vocabulary(tokens);
    options.world_vocab = &vocab;
    Log::info("hosting an IDM token policy on {}", tokens);
  }
  options.replan_interval = ec.replan_interval;
  options.perfect_tracking = ec.perfect_tracking;

  ProgressBar bar("eval " + ec.planner, static_cast<long>(n));
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<Scene> runs;
  const std::vector<ScenarioResult> results = evaluate_planner(
      reader, indices, ec.planner, options, ec.threads, [&](long done) { bar.update(done); }, ec.save_runs ? &runs : nullptr,
      resources);
  bar.finish();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  const SplitSummary s = summarize_split(results);
  Log::info("");
  Log::info("{:<55} {:>5} {:>7}", "scenario type", "n", "score");
  for (int t = 0; t < kNumScenarioTypes; ++t)
    if (s.type_count[t] > 0)
      Log::info("{:<55} {:>5} {:>7.2f}", scenario_type_name(static_cast<ScenarioType>(t)), s.type_count[t], s.type_score[t]);
  Log::info("");
  Log::info("{:<12} {:>7} | {:>8} {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} {:>8}", "planner", "score", "no_col",
            "drivable", "dir", "making", "progress", "ttc", "speed", "comfort");
  Log::info("{:<12} {:>7.2f} | {:>8.2f} {:>8.2f} {:>8.2f} {:>8.2f} | {:>8.2f} {:>8.2f} {:>8.2f} {:>8.2f}", ec.planner,
            s.score, s.no_at_fault_collisions, s.drivable_area_compliance, s.driving_direction_compliance,
            s.making_progress, s.progress, s.ttc, s.speed_limit, s.comfort);
  const double sim_seconds = n * options.horizon_steps * 0.1;
  Log::info("{} scenarios in {} ({:.0f}x real time)", n, format_duration(seconds), sim_seconds / std::max(seconds, 1e-9));
  const std::string csv = run.file("eval_" + ec.split + "_" + ec.mode + "_" + label + ".csv");
  write_csv(csv, results);
  Log::info("per-scenario results: {}", csv);
  if (ec.save_runs) {
    const std::string file = run.file("runs_" + ec.split + "_" + ec.mode + "_" + label + ".h5");
    write_dataset(file, runs);
    Log::info("closed-loop runs: {} (draw one with scripts/render.py {} --scene N --step K --out run.png)", file, file);
  }
  run.log_metrics("eval",
                  {{"score", s.score},
                   {"no_at_fault_collisions", s.no_at_fault_collisions},
                   {"drivable_area_compliance", s.drivable_area_compliance},
                   {"driving_direction_compliance", s.driving_direction_compliance},
                   {"making_progress", s.making_progress},
                   {"progress", s.progress},
                   {"ttc", s.ttc},
                   {"speed_limit", s.speed_limit},
                   {"comfort", s.comfort},
                   {"scenarios", double(n)},
                   {"realtime_factor", sim_seconds / std::max(seconds, 1e-9)}},
                  {{"planner", ec.planner}, {"split", ec.split}, {"mode", ec.mode}});
  return 0;
}

}  // namespace awm
