#include <algorithm>
#include <cctype>

#include "cli/commands.h"
#include "core/config.h"
#include "core/progress.h"
#include "cli/experiment.h"
#include "core/run_directory.h"
#include "core/stopwatch.h"
#include "models/threads.h"
#include "planner/planner_spec.h"
#include "scenario/dataset.h"
#include "sim/evaluation.h"

namespace awm {

ClosedLoopOptions closed_loop_options(const EvalConfig& ec) {
  ClosedLoopOptions options;
  options.replan_interval = ec.replan_interval;
  options.perfect_tracking = ec.perfect_tracking;
  options.bicycle.accel_time_constant = ec.accel_time_constant;
  options.metrics.score_final_state = ec.score_final_state;
  options.metrics.comfort.check_lat_accel = ec.comfort_lateral_accel;
  return options;
}

PlanningOptions planning_options(const EvalConfig& ec) {
  PlanningOptions p;
  p.batch_scenes = ec.batch_scenes;
  p.plan_tokens = ec.plan_tokens;
  p.candidates = ec.candidates;
  p.candidate_top_k = ec.candidate_top_k;
  p.candidate_temperature = ec.candidate_temperature;
  p.stopping_check = ec.stopping_check;
  p.departure_horizon = ec.departure_horizon;
  p.braking_forecasts = ec.braking_forecasts;
  p.planned_history = ec.planned_history;
  p.plan_smoothing = ec.plan_smoothing;
  p.plan_filter = ec.plan_filter;
  p.world_filter = ec.world_filter;
  return p;
}

ValidationOptions validation_options(const EvalConfig& ec) {
  ValidationOptions v;
  v.loop = closed_loop_options(ec);
  v.planning = planning_options(ec);
  return v;
}

PlannerResources learned_planner_resources(const AwmConfig& cfg, const TokenVocabulary& vocab,
                                           const std::string& world_model) {
  PlannerResources resources;
  resources.vocab = &vocab;
  resources.world_model = world_model;
  resources.max_agents = cfg.model.max_agents;
  resources.max_polygons = cfg.model.max_polygons;
  resources.planning = planning_options(cfg.eval);
  return resources;
}

int run_eval(const AwmConfig& cfg) {
  const EvalConfig& ec = cfg.eval;
  const std::string file = suite_file(cfg, ec.split, ec.file);
  if (ec.max_scenes < 0) throw config::ConfigError("eval.max_scenes must be >= 0, got " + std::to_string(ec.max_scenes));
  if (ec.replan_interval < 1) throw config::ConfigError("eval.replan_interval must be >= 1");
  const bool learned = is_token_planner_spec(ec.planner);
  TokenVocabulary vocab;
  PlannerResources resources;
  if (learned) {
    vocab = load_vocabulary(data_file(cfg, "tokens", cfg.tokens.output));
    if (ec.batch_scenes < 1)
      throw config::ConfigError("eval.batch_scenes must be >= 1, got " + std::to_string(ec.batch_scenes));
    resources = learned_planner_resources(cfg, vocab, ec.world_model);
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
  if (learned && ec.candidates > 1) label += "_best_of_" + std::to_string(ec.candidates);
  if (learned && ec.stopping_check) label += "_stopping_check";
  if (learned && ec.planned_history) label += "_planned_history";
  if (learned && ec.plan_smoothing > 0.0) label += fmt::format("_smoothed{:g}", ec.plan_smoothing);
  const DatasetReader reader(file);
  if (ec.per_type < 0) throw config::ConfigError("eval.per_type must be >= 0, got " + std::to_string(ec.per_type));
  const std::vector<size_t> indices =
      scene_indices(reader, ec.max_scenes > 0 ? size_t(ec.max_scenes) : reader.size(), ec.per_type);
  const size_t n = indices.size();
  if (n == 0)
    throw config::ConfigError(reader.size() == 0 ? "eval: '" + file + "' holds no scenes: there is nothing to score"
                                                 : "eval: eval.max_scenes / eval.per_type select no scene of '" +
                                                       file + "'");
  RunDirectory run = open_stage(cfg, "eval");
  Log::info("awm eval: {} on {} ({} scenes), mode {}", ec.planner, file, n, ec.mode);
  if (learned && ec.candidates > 1)
    Log::info("best of {} plans per replanning: the greedy one and {} sampled (top-k {}, temperature {}), scored as "
              "PDM-Closed scores its proposals",
              ec.candidates, ec.candidates - 1, ec.candidate_top_k, ec.candidate_temperature);
  if (learned && ec.stopping_check) Log::info("stopping check: the chosen plan, followed 1 s and braked from there, must stay clear of forecast agents, else the ego brakes now");
  if (learned && ec.planned_history)
    Log::info("planned history: the models see the ego's past as the plans it followed, ending at its tracked pose");
  if (learned && ec.plan_smoothing > 0.0)
    Log::info("plan smoothing: the followed plan is re-timed along its path, jerk weight {} s^4, from the tracked speed and acceleration", ec.plan_smoothing);

  ClosedLoopOptions options = closed_loop_options(ec);
  options.mode = agent_mode_from_name(ec.mode);
  WorldPolicyFactory host;
  if (options.mode == AgentMode::kPolicyHost) {
    const std::string tokens = data_file(cfg, "tokens", cfg.tokens.output);
    if (!learned) vocab = load_vocabulary(tokens);
    options.world_vocab = &vocab;
    if (ec.host_model.empty()) {
      host = [&vocab] { return std::make_unique<IdmTokenPolicy>(vocab); };
      Log::info("hosting an IDM token policy on {}", tokens);
    } else {
      const InputOptions io = input_options(cfg.model);
      const std::string spec = is_model_spec(ec.host_model) ? ec.host_model : "ckpt:" + ec.host_model;
      try {
        load_token_policy(spec, vocab, io);  // fails early on a bad checkpoint
      } catch (const std::exception& e) {
        throw config::ConfigError(std::string("eval.host_model: ") + e.what());
      }
      SamplingOptions greedy;
      greedy.greedy = true;
      greedy.feasibility = ec.host_filter;
      host = [spec, &vocab, io, greedy] { return load_token_policy(spec, vocab, io, &greedy); };
      configure_torch_threads(1);  // the scenarios run in parallel instead
      Log::info("hosting the world model {} (greedy{}) on {}", spec,
                ec.host_filter.any() ? fmt::format(", filtered: {}", filter_name(ec.host_filter)) : "", tokens);
    }
  }

  ProgressBar bar("eval " + ec.planner, static_cast<long>(n));
  const Stopwatch watch;
  std::vector<Scene> runs;
  const std::vector<ScenarioResult> results = evaluate_planner(
      reader, indices, planner_factory(ec.planner, resources), options, ec.threads, [&](long done) { bar.update(done); },
      ec.save_runs ? &runs : nullptr, host);
  bar.finish();
  const double seconds = watch.seconds();

  const SplitSummary s = summarize_split(results);
  Log::info("");
  // Per type, every sub-metric: where each type loses its points.
  Log::info("{:<55} {:>4} {:>7} | {:>6} {:>6} {:>6} {:>6} | {:>6} {:>6} {:>6} {:>6}", "scenario type", "n", "score",
            "no_col", "drive", "dir", "making", "prog", "ttc", "speed", "comf");
  for (int t = 0; t < kNumScenarioTypes; ++t)
    if (s.type_count[t] > 0) {
      const MetricMeans& m = s.type_metrics[t];
      Log::info("{:<55} {:>4} {:>7.2f} | {:>6.1f} {:>6.1f} {:>6.1f} {:>6.1f} | {:>6.1f} {:>6.1f} {:>6.1f} {:>6.1f}",
                scenario_type_name(static_cast<ScenarioType>(t)), s.type_count[t], m.score, m.no_at_fault_collisions,
                m.drivable_area_compliance, m.driving_direction_compliance, m.making_progress, m.progress, m.ttc,
                m.speed_limit, m.comfort);
    }
  Log::info("");
  Log::info("{:<12} {:>7} | {:>8} {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} {:>8}", "planner", "score", "no_col",
            "drivable", "dir", "making", "progress", "ttc", "speed", "comfort");
  Log::info("{:<12} {:>7.2f} | {:>8.2f} {:>8.2f} {:>8.2f} {:>8.2f} | {:>8.2f} {:>8.2f} {:>8.2f} {:>8.2f}", ec.planner,
            s.score, s.no_at_fault_collisions, s.drivable_area_compliance, s.driving_direction_compliance,
            s.making_progress, s.progress, s.ttc, s.speed_limit, s.comfort);
  const double sim_seconds = n * options.horizon_steps * 0.1;
  Log::info("score = mean over scenarios (nuplan-devkit's weighted average); mean over types {:.2f}", s.type_mean_score);
  Log::info("{} scenarios in {} ({:.0f}x real time)", n, format_duration(seconds), sim_seconds / std::max(seconds, 1e-9));
  const std::string csv = run.file("eval_" + ec.split + "_" + ec.mode + "_" + label + ".csv");
  write_file_atomic(csv, results_csv(results));
  Log::info("per-scenario results: {}", csv);
  if (ec.save_runs) {
    const std::string file = run.file("runs_" + ec.split + "_" + ec.mode + "_" + label + ".h5");
    write_dataset(file, runs);
    Log::info("closed-loop runs: {} (draw one with scripts/render.py {} --scene N --step K --out run.png)", file, file);
  }
  run.log_metrics("eval",
                  {{"score", s.score},
                   {"type_mean_score", s.type_mean_score},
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
