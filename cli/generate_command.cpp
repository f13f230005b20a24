#include <algorithm>
#include <filesystem>
#include <map>

#include "cli/commands.h"
#include "core/config.h"
#include "scenario/dataset.h"
#include "scenario/suite_manifest.h"
#include "core/progress.h"
#include "cli/experiment.h"
#include "core/run_directory.h"
#include "core/stopwatch.h"

namespace awm {

int run_generate(const AwmConfig& cfg) {
  const GeneratorConfig& g = cfg.generate;
  validate(g);
  RunDirectory run = open_stage(cfg, "generate");
  Log::info("awm generate: {} splits -> {}/ (run directory {})", g.splits.size(), g.output_dir, run.path());
  // Incomplete from here until the manifest is written last.
  remove_manifest(g.output_dir);
  SuiteManifest manifest;

  struct SplitReport {
    std::string name, file;
    double seconds = 0.0;
    GenerationStats stats;
    SplitStatistics content;
  };
  std::vector<SplitReport> reports;
  for (const std::string& name : g.splits) {
    const Split split = split_from_name(name);
    const int total = split_size(g, split);
    if (total == 0) {
      Log::info("split {}: 0 scenes configured, skipped", name);
      continue;
    }
    GenerationStats stats;
    const Stopwatch watch;
    std::vector<Scene> scenes;
    {
      ProgressBar bar("generate " + name, total);
      scenes = generate_split(g, split, [&](int done, int) { bar.update(done); }, &stats);
    }
    const double seconds = watch.seconds();
    const std::string file = data_file(cfg, name);
    write_dataset(file, scenes);
    manifest.files.push_back({name + ".h5", std::filesystem::file_size(file), static_cast<int64_t>(scenes.size())});
    SplitReport r{name, file, seconds, stats, split_statistics(scenes, g.agent_radius)};
    run.log_metrics("generate_split",
                    {{"scenes", double(r.content.scenes)},
                     {"seconds", seconds},
                     {"scenes_per_second", r.content.scenes / std::max(seconds, 1e-9)},
                     {"attempts", double(stats.attempts)},
                     {"rejected_collision", double(stats.rejected_collision)},
                     {"rejected_agent_count", double(stats.rejected_agent_count)},
                     {"rejected_offroad", double(stats.rejected_offroad)},
                     {"rejected_type", double(stats.rejected_type)},
                     {"expert_comfortable_share", r.content.comfortable},
                     {"agents_near_ego_mean", r.content.agents_mean},
                     {"agents_near_ego_max", double(r.content.agents_max)}},
                    {{"split", name}, {"file", file}});
    reports.push_back(r);
  }

  write_manifest(g.output_dir, manifest);

  Log::info("");
  Log::info("{:<17} {:>7} {:>8} {:>9} {:>9} {:>11} {:>13}  {}", "split", "scenes", "seconds", "scenes/s",
            "attempts", "comfortable", "agents (mean/max)", "file");
  int all_scenes = 0;
  double all_seconds = 0.0;
  for (const SplitReport& r : reports) {
    Log::info("{:<17} {:>7} {:>8.1f} {:>9.0f} {:>9.2f} {:>10.1f}% {:>9.1f}/{:<3}     {}", r.name, r.content.scenes,
              r.seconds, r.content.scenes / std::max(r.seconds, 1e-9), double(r.stats.attempts) / r.content.scenes,
              100.0 * r.content.comfortable, r.content.agents_mean, r.content.agents_max, r.file);
    all_scenes += r.content.scenes;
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
    for (const SplitReport& r : reports) row += fmt::format(" {:>16}", r.content.per_type[t]);
    Log::info("{}", row);
  }
  run.log_metrics("generate", {{"scenes", double(all_scenes)}, {"seconds", all_seconds}});
  return 0;
}

}  // namespace awm
