// The procedural scenario suite (`awm generate`, DESIGN.md 4.1): road
// topologies, heterogeneous IDM + MOBIL traffic, pedestrians, cyclists,
// parked vehicles and static objects, and an expert ego, composed into the
// nuPlan Val14/Test14 scenario types and InterPlan-style long-tail templates.
// Deterministic by seed: a scene is a pure function of (config, seed).
#pragma once

#include <cstdint>
#include <array>
#include <functional>
#include <string>
#include <vector>

#include "scenario/scene.h"

namespace awm {

struct GeneratorConfig {
  std::string output_dir = "data/quickstart";
  uint64_t seed = 20261213;
  int num_train = 3000;
  int val14_per_type = 20;
  int test14_random_per_type = 20;
  int test14_hard_pool_per_type = 100;
  int interplan_per_template = 10;
  std::vector<std::string> splits = {"train", "val14", "test14-random", "test14-hard-pool", "interplan"};
  /// Scenario types of the training mix; empty means every type.
  std::vector<std::string> train_types = {};
  double duration_s = 20.0;
  double history_s = 2.0;
  int min_agents = 10;
  int max_agents = 60;
  double agent_radius = 100.0;
  double map_radius = 150.0;
  double lane_point_spacing = 2.0;
  int max_attempts = 12;
  int threads = 0;

  template <class V>
  void visit(V& v) {
    v("output_dir", output_dir, "directory the split files (<split>.h5) are written to");
    v("seed", seed, "base seed; every split and scene derives its own seed from it");
    v("num_train", num_train, "scenes in the train split");
    v("val14_per_type", val14_per_type, "val14 scenes per nuPlan scenario type");
    v("test14_random_per_type", test14_random_per_type, "test14-random scenes per nuPlan type");
    v("test14_hard_pool_per_type", test14_hard_pool_per_type,
      "test14-hard candidate scenes per nuPlan type (the hard 20 are selected by PDM-Closed)");
    v("interplan_per_template", interplan_per_template, "interplan scenes per long-tail template");
    v("splits", splits, "splits to generate (train, val14, test14-random, test14-hard-pool, interplan)");
    v("train_types", train_types, "scenario types of the training mix; empty = all 27");
    v("duration_s", duration_s, "log length per scene, seconds (10 Hz)");
    v("history_s", history_s, "history before the closed-loop start, seconds");
    v("min_agents", min_agents, "minimum agents within agent_radius of the ego at the current step");
    v("max_agents", max_agents, "maximum agents within agent_radius of the ego at the current step");
    v("agent_radius", agent_radius, "radius (m) for the agent count and for keeping agents");
    v("map_radius", map_radius, "lanes farther than this (m) from every ego pose are cropped");
    v("lane_point_spacing", lane_point_spacing, "centerline and boundary resampling step, metres");
    v("max_attempts", max_attempts, "re-draws of a scene that fails validation before giving up");
    v("threads", threads, "worker threads; 0 = one per core");
  }
};

/// What generating one scene went through.
struct GenerationStats {
  int attempts = 0;
  int rejected_collision = 0;
  int rejected_agent_count = 0;
  int rejected_offroad = 0;
  int rejected_type = 0;       ///< the log did not show its scenario type
  std::string last_rejection;  ///< why the last rejected attempt failed

  /// Adds the counts (not the message) of `o`.
  GenerationStats& operator+=(const GenerationStats& o) {
    attempts += o.attempts;
    rejected_collision += o.rejected_collision;
    rejected_agent_count += o.rejected_agent_count;
    rejected_offroad += o.rejected_offroad;
    rejected_type += o.rejected_type;
    return *this;
  }
};

/// Seed of scene `index` of `split` (splits draw from disjoint streams).
uint64_t scene_seed(const GeneratorConfig& cfg, Split split, int index);
/// Scenario type of scene `index` of `split`.
ScenarioType scene_type(const GeneratorConfig& cfg, Split split, int index);
/// Number of scenes in `split`.
int split_size(const GeneratorConfig& cfg, Split split);

/// One attempt, unvalidated: composed, simulated and cropped. `generate_scene`
/// validates these and re-draws rejected ones.
Scene compose_scene(const GeneratorConfig& cfg, Split split, ScenarioType type, uint64_t seed);

/// One scene; throws std::runtime_error naming the seed and type when no
/// attempt passes validation.
Scene generate_scene(const GeneratorConfig& cfg, Split split, ScenarioType type, uint64_t seed,
                     GenerationStats* stats = nullptr);

/// Every scene of a split, in order, on cfg.threads workers. `progress` is
/// called with the number of finished scenes (from the calling thread).
std::vector<Scene> generate_split(const GeneratorConfig& cfg, Split split,
                                  const std::function<void(int done, int total)>& progress = {},
                                  GenerationStats* total_stats = nullptr);

/// Validates a config; throws std::invalid_argument naming the key.
void validate(const GeneratorConfig& cfg);

/// First pair of agents whose boxes overlap (pedestrian-pedestrian and
/// pedestrian-static contacts excepted); false when the log is collision-free.
bool first_collision(const Scene& scene, int* agent_a, int* agent_b, int* step);

/// Agents other than the ego, valid at `step` and within `radius` of the ego.
int agents_near_ego(const Scene& scene, int step, double radius);
/// True when every corner of the ego box stays in the drivable area, with
/// `tolerance` metres of slack, over the whole log.
bool ego_in_drivable_area(const Scene& scene, double tolerance = 0.3);

/// What `awm generate` reports of a generated split.
struct SplitStatistics {
  int scenes = 0;
  double comfortable = 0.0;  ///< share of expert logs within nuPlan's comfort bounds over the closed-loop window
  double agents_mean = 0.0;  ///< agents within `radius` of the ego at the history end
  int agents_max = 0;
  std::array<int, kNumScenarioTypes> per_type{};
};
SplitStatistics split_statistics(const std::vector<Scene>& scenes, double radius);

}  // namespace awm
