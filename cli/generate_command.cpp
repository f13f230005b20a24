#include <algorithm>
#include <chrono>
#include <map>

#include "cli/commands.h"
#include "rollout/comfort.h"
#include "rollout/config.h"
#include "rollout/dataset.h"
#include "rollout/progress.h"
#include "rollout/run_directory.h"

namespace awm {

namespace {

struct SplitReport {
  std::string name;
  std::string file;
  int scenes = 0;
  double seconds = 0.0;
  GenerationStats stats;
  double comfortable = 0.0;  // share of expert logs within nuPlan's comfort bounds
  double agents_mean = 0.0;
  int agents_max = 0;
  std::array<int, kNumScenarioTypes> per_type{};
};

SplitReport describe_split(const std::string& name, const std::vector<Scene>& scenes, double radius) {
  SplitReport r;
  r.name = name;
  r.scenes = static_cast<int>(scenes.size());
  int comfortable = 0;
  long agents = 0;
  for (const Scene& s : scenes) {
    comfortable += check_comfort_in_context(s.ego().states, s.dt, s.history_steps).comfortable();
    const int n = agents_near_ego(s, s.history_steps, radius);
    agents += n;
    r.agents_max = std::max(r.agents_max, n);
    ++r.per_type[static_cast<int>(s.type)];
  }
  if (!scenes.empty()) {
    r.comfortable = double(comfortable) / scenes.size();
    r.agents_mean = double(agents) / scenes.size();
  }
  return r;
}

}  // namespace

int run_generate(const AwmConfig& cfg) {
  const GeneratorConfig& g = cfg.generate;
  validate(g);
  RunDirectory run(cfg.run.root, cfg.run.name, config::to_yaml(cfg));
  Log::info("awm generate: {} splits -> {}/ (run directory {})", g.splits.size(), g.output_dir, run.path());

  std::vector<SplitReport> reports;
  for (const std::string& name : g.splits) {
    const Split split = split_from_name(name);
    const int total = split_size(g, split);
    if (total == 0) {
      Log::info("split {}: 0 scenes configured, skipped", name);
      continue;
    }
    GenerationStats stats;
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<Scene> scenes;
    {
      ProgressBar bar("generate " + name, total);
      scenes = generate_split(g, split, [&](int done, int) { bar.update(done); }, &stats);
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const std::string file = data_file(cfg, name);
    write_dataset(file, scenes);
    SplitReport r = describe_split(name, scenes, g.agent_radius);
    r.file = file;
    r.seconds = seconds;
    r.stats = stats;
    run.log_metrics("generate_split",
                    {{"scenes", double(r.scenes)},
                     {"seconds", seconds},
                     {"scenes_per_second", r.scenes / std::max(seconds, 1e-9)},
                     {"attempts", double(stats.attempts)},
                     {"rejected_collision", double(stats.rejected_collision)},
                     {"rejected_agent_count", double(stats.rejected_agent_count)},
                     {"rejected_offroad", double(stats.rejected_offroad)},
                     {"rejected_type", double(stats.rejected_type)},
                     {"expert_comfortable_share", r.comfortable},
                     {"agents_near_ego_mean", r.agents_mean},
                     {"agents_near_ego_max", double(r.agents_max)}},
                    {{"split", name}, {"file", file}});
    reports.push_back(r);
  }

  Log::info("");
  Log::info("{:<17} {:>7} {:>8} {:>9} {:>9} {:>11} {:>13}  {}", "split", "scenes", "seconds", "scenes/s",
            "attempts", "comfortable", "agents (mean/max)", "file");
  int all_scenes = 0;
  double all_seconds = 0.0;
  for (const SplitReport& r : reports) {
    Log::info("{:<17} {:>7} {:>8.1f} {:>9.0f} {:>9.2f} {:>10.1f}% {:>9.1f}/{:<3}     {}", r.name, r.scenes,
              r.seconds, r.scenes / std::max(r.seconds, 1e-9), double(r.stats.attempts) / r.scenes,
              100.0 * r.comfortable, r.agents_mean, r.agents_max, r.file);
    all_scenes += r.scenes;
    all_seconds += r.seconds;
  }
  Log::info("total: {} scenes in {} ({:.0f} scenes/s)", all_scenes, format_duration(all_seconds),
            all_scenes / std::max(all_seconds, 1e-9));

  // Scenes per scenario type and split.
  Log::info("");
  std::string header = fmt::format("{:<55}", "scenario type");
  for (const SplitReport& r : reports) header += fmt::format(" {:>16}", r.name);
  Log::info("{}", header);
  for (int t = 0; t < kNumScenarioTypes; ++t) {
    std::string row = fmt::format("{:<55}", scenario_type_name(static_cast<ScenarioType>(t)));
    for (const SplitReport& r : reports) row += fmt::format(" {:>16}", r.per_type[t]);
    Log::info("{}", row);
  }
  run.log_metrics("generate", {{"scenes", double(all_scenes)}, {"seconds", all_seconds}});
  return 0;
}

}  // namespace awm
