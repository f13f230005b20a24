#include <fmt/format.h>

#include <algorithm>
#include <limits>

#include "scenario/dataset.h"

namespace awm {

DatasetSummary summarize(const DatasetReader& reader) {
  DatasetSummary s;
  s.path = reader.path();
  s.num_scenes = reader.size();
  s.num_steps = reader.num_steps();
  s.min_duration_s = std::numeric_limits<double>::infinity();
  s.max_duration_s = 0.0;
  for (size_t i = 0; i < reader.size(); ++i) {
    ++s.scenes_per_split[static_cast<size_t>(reader.split(i))];
    ++s.scenes_per_type[static_cast<size_t>(reader.type(i))];
    const int n = reader.num_agents(i);
    s.num_agents += static_cast<uint64_t>(n);
    s.max_agents_per_scene = std::max(s.max_agents_per_scene, n);
    s.num_lanes += static_cast<uint64_t>(reader.num_lanes(i));
    const double duration = s.num_steps * static_cast<double>(reader.dt(i));
    s.min_duration_s = std::min(s.min_duration_s, duration);
    s.max_duration_s = std::max(s.max_duration_s, duration);
  }
  if (s.num_scenes == 0) s.min_duration_s = 0.0;
  if (s.num_scenes > 0) {
    s.mean_agents_per_scene = static_cast<double>(s.num_agents) / static_cast<double>(s.num_scenes);
    s.mean_lanes_per_scene = static_cast<double>(s.num_lanes) / static_cast<double>(s.num_scenes);
  }
  s.agents_per_type = reader.count_agent_types();
  return s;
}

std::string format_summary(const DatasetSummary& s) {
  auto pct = [](uint64_t n, uint64_t total) {
    return total ? 100.0 * static_cast<double>(n) / static_cast<double>(total) : 0.0;
  };
  std::string out;
  out += fmt::format("{:<16}{}\n", "dataset", s.path);
  out += fmt::format("{:<16}{}\n", "scenes", s.num_scenes);
  out += fmt::format("{:<16}{} per scene, duration {:.1f} s .. {:.1f} s\n", "steps", s.num_steps,
                     s.min_duration_s, s.max_duration_s);
  out += fmt::format("{:<16}{} total, {:.1f} per scene (max {})\n", "agents", s.num_agents,
                     s.mean_agents_per_scene, s.max_agents_per_scene);
  out += fmt::format("{:<16}{} total, {:.1f} per scene\n", "lanes", s.num_lanes, s.mean_lanes_per_scene);

  size_t width = 13;
  for (int t = 0; t < kNumScenarioTypes; ++t)
    if (s.scenes_per_type[t])
      width = std::max(width, std::strlen(scenario_type_name(static_cast<ScenarioType>(t))));
  width += 2;

  out += fmt::format("\n{:<{}}{:>10}{:>9}\n", "split", width, "scenes", "share");
  for (int i = 0; i < kNumSplits; ++i)
    out += fmt::format("{:<{}}{:>10}{:>8.1f}%\n", split_name(static_cast<Split>(i)), width,
                       s.scenes_per_split[i], pct(s.scenes_per_split[i], s.num_scenes));
  out += fmt::format("\n{:<{}}{:>10}{:>9}\n", "scenario type", width, "scenes", "share");
  int listed = 0;
  for (int t = 0; t < kNumScenarioTypes; ++t) {
    if (!s.scenes_per_type[t]) continue;
    ++listed;
    out += fmt::format("{:<{}}{:>10}{:>8.1f}%\n", scenario_type_name(static_cast<ScenarioType>(t)), width,
                       s.scenes_per_type[t], pct(s.scenes_per_type[t], s.num_scenes));
  }
  if (listed < kNumScenarioTypes)
    out += fmt::format("({} other types: 0 scenes)\n", kNumScenarioTypes - listed);
  out += fmt::format("\n{:<{}}{:>10}{:>9}\n", "agent type", width, "agents", "share");
  for (int a = 0; a < kNumAgentTypes; ++a)
    out += fmt::format("{:<{}}{:>10}{:>8.1f}%\n", agent_type_name(static_cast<AgentType>(a)), width,
                       s.agents_per_type[a], pct(s.agents_per_type[a], s.num_agents));
  return out;
}

}  // namespace awm
