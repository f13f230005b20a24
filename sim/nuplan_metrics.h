// The nuPlan closed-loop score (DESIGN.md 4.4), per scenario, with every
// sub-metric, and its aggregation per split (mean over scenarios, as
// nuplan-devkit weights each type by its count).
//
//   score = no_at_fault_collisions * drivable_area_compliance
//         * driving_direction_compliance * making_progress
//         * (5 progress + 5 ttc + 4 speed_limit + 2 comfort) / 16
#pragma once

#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "rollout/at_fault.h"
#include "scenario/comfort.h"
#include "scenario/map_index.h"
#include "scenario/scene.h"

namespace awm {

/// Collision classes with their own thresholds: vehicles, VRUs
/// (pedestrians, cyclists), objects (static).
enum class CollisionClass : uint8_t { kVehicle = 0, kVru = 1, kObject = 2 };

struct CollisionEvent {
  int step = 0;   ///< index into the evaluated window
  int agent = 0;  ///< index into `others`
  CollisionType type = CollisionType::kActiveFront;
  CollisionClass cls = CollisionClass::kVehicle;
  bool at_fault = false;
};

struct ScenarioMetrics {
  // Multipliers.
  double no_at_fault_collisions = 1.0;
  double drivable_area_compliance = 1.0;
  double driving_direction_compliance = 1.0;
  double making_progress = 1.0;
  // Weighted metrics.
  double progress = 1.0;  ///< ego progress along the expert route (ratio)
  double ttc = 1.0;
  double speed_limit = 1.0;
  double comfort = 1.0;
  double score = 1.0;
  // Details.
  double ego_progress_m = 0.0, expert_progress_m = 0.0;
  double min_ttc_s = 1e9;
  double max_wrong_way_m = 0.0;  ///< worst backward progress along the lanes over a 1 s window
  double max_offroad_m = 0.0;
  double overspeed_integral = 0.0;  ///< sum of overspeed * dt, m
  ComfortResult comfort_bounds;     ///< which comfort bound held
  std::array<int, 3> at_fault_collisions = {0, 0, 0};  ///< per CollisionClass
  std::vector<CollisionEvent> collisions;
};

struct MetricOptions {
  double dt = 0.1;
  double drivable_tolerance = 0.3;
  double ttc_horizon = 2.9;  ///< projections at 0.1 .. 2.9 s
  double ttc_step = 0.1;
  double ttc_threshold = 0.95;
  double ttc_cone = 30.0 * M_PI / 180.0;    ///< in its lane the ego minds agents within +-30 degrees
  double ttc_behind = 150.0 * M_PI / 180.0;  ///< off it, all but those beyond 150 degrees
  double stopped_speed = 5e-3;  ///< ego at or below: TTC is infinite
  double collision_stopped_speed = kCollisionStoppedSpeed;
  double max_overspeed = 2.23;  ///< m/s, normaliser of the speed-limit score
  double progress_floor = 2.0;  ///< m
  double min_progress = -2.0;   ///< m: ego progress below it gives a progress ratio of 0
  double making_progress_ratio = 0.2;
  double direction_horizon = 1.0;      ///< s: window of the driving-direction sums (n + 1 samples)
  std::array<int, 3> collision_thresholds = {0, 0, 1};  ///< vehicle, VRU, object
  ComfortBounds comfort;
  /// nuPlan's history holds every iteration but the last, so a run of H
  /// steps is scored on its first H of H + 1 states; true scores all.
  bool score_final_state = false;
};

/// Evaluates one closed-loop run. `ego` [H+1] are the ego states from the
/// closed-loop start (scene step `start`) and `dynamics` [H+1] what its
/// motion model applied (EgoDynamics), `others` the other agents over the
/// same window (states/valid [H+1]: the log in NR mode, the simulated agents
/// otherwise). The expert log over the window gives the route.
ScenarioMetrics evaluate_scenario(const Scene& scene, const MapIndex& map, int start,
                                  const std::vector<AgentState>& ego, const EgoDynamics& dynamics,
                                  const std::vector<Agent>& others, const MetricOptions& options = {});
/// The same with the dynamics taken from the states (dynamics_from_states,
/// sample 0 from the log's state before `start`).
ScenarioMetrics evaluate_scenario(const Scene& scene, const MapIndex& map, int start,
                                  const std::vector<AgentState>& ego, const std::vector<Agent>& others,
                                  const MetricOptions& options = {});

/// Per-scenario results to aggregate.
struct ScenarioResult {
  uint64_t seed = 0;
  ScenarioType type = ScenarioType::kFollowingLaneWithLead;
  ScenarioMetrics metrics;
};

/// Split-level figures (x100). As nuplan-devkit's weighted-average
/// aggregator: each type's mean weighted by its count, i.e. the mean over
/// scenarios, of the score and of every sub-metric. `type_mean_score` is the
/// mean over types instead (every type counts once), printed beside it.
/// Means x100 of the score and every sub-metric over some scenarios.
struct MetricMeans {
  double score = 0.0;
  double no_at_fault_collisions = 0.0, drivable_area_compliance = 0.0, driving_direction_compliance = 0.0,
         making_progress = 0.0, progress = 0.0, ttc = 0.0, speed_limit = 0.0, comfort = 0.0;
};

/// The split's own means (the MetricMeans fields: over all its scenarios)
/// and the same per type.
struct SplitSummary : MetricMeans {
  double type_mean_score = 0.0;
  int scenarios = 0;
  std::array<MetricMeans, kNumScenarioTypes> type_metrics = {};  ///< per type: where its points go
  std::array<int, kNumScenarioTypes> type_count = {};
};
SplitSummary summarize_split(const std::vector<ScenarioResult>& results);

}  // namespace awm
