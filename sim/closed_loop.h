// Closed-loop simulation with nuPlan's protocol (DESIGN.md 4.4, paper
// App. B.4): from the end of the history, 15 s at 10 Hz; the ego planner
// outputs a trajectory every replanning interval, the ego follows it through
// a kinematic bicycle model with a tracking controller (or perfectly), and
// the other agents replay their logs (NR) or drive reactively with IDM (R).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "scenario/map_index.h"
#include "scenario/scene.h"
#include "sim/nuplan_metrics.h"
#include "sim/planner.h"

namespace awm {

/// Kinematic bicycle model of the ego (rear-axle reference, wheelbase from
/// the box), with bounded acceleration and steering.
struct BicycleModel {
  double wheelbase = 2.9;
  double max_steer = 0.6;       ///< rad
  double max_steer_rate = 0.8;  ///< rad/s
  double max_accel = 3.0;
  double max_decel = 6.0;
};

/// Non-ego agents: log replay (NR), reactive IDM along logged paths (R), or
/// a token policy host (any world TokenPolicy, acting every 0.5 s on the
/// simulated world: learned sim agents and the AWM plug in here).
enum class AgentMode { kNonReactive, kReactive, kPolicyHost };
AgentMode agent_mode_from_name(const std::string& name);  ///< "nr" / "r" / "host"

class TokenPolicy;
struct TokenVocabulary;

struct ClosedLoopOptions {
  int horizon_steps = 150;    ///< 15 s
  int replan_interval = 1;    ///< steps between plans (nuPlan: every 0.1 s)
  bool perfect_tracking = false;
  AgentMode mode = AgentMode::kNonReactive;
  /// kPolicyHost: the policy for the non-ego agents and its vocabulary. The
  /// host sees only the simulated past (no future log), so a log-replay
  /// token policy has nothing to replay there. A policy shared between
  /// threads must be safe to call concurrently.
  TokenPolicy* world_policy = nullptr;
  const TokenVocabulary* world_vocab = nullptr;
  uint64_t world_seed = 0;
  BicycleModel bicycle;
  MetricOptions metrics;
};

/// One closed-loop run: the ego states [H+1] from the history end, the other
/// agents over the same window, and the scenario metrics.
struct ClosedLoopRun {
  std::vector<AgentState> ego;
  EgoDynamics ego_dynamics;  ///< [H+1] what the motion model applied (comfort)
  std::vector<Agent> others;
  ScenarioMetrics metrics;
};

/// Runs `planner` on `scene`. Throws std::invalid_argument when the scene is
/// too short for the horizon or the ego is not valid at the start.
ClosedLoopRun run_closed_loop(const Scene& scene, Planner& planner, const ClosedLoopOptions& options);

}  // namespace awm
