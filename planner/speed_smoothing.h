// A learned plan re-timed along its own path before the tracker follows it:
// the speed profile of motion tokens jumps at every token boundary and at
// every replanning (the first token's speed is the vocabulary's, not the
// ego's), which nuPlan's comfort check (jerk, longitudinal acceleration)
// reads off the tracked motion. Torch-free.
#pragma once

#include <vector>

#include "scenario/scene.h"

namespace awm {

/// The plan's speed profile re-fitted by jerk-penalised least squares,
///   min  sum_k (v_k - v*_k)^2 + jerk_weight * sum_k j_k^2,
///   j_k = (v_k - 2 v_{k-1} + v_{k-2}) / dt^2,       k = 1..N,
/// from v_0 = `speed_now` and acceleration `accel_now` now (v_{-1} = v_0 -
/// a_0 dt), where v*_k is the plan's own speed along its path (the arc length
/// between consecutive states of the polyline start, plan[0], ..., plan[N-1],
/// over dt). The states are placed back on that polyline at the arc lengths
/// the fitted speeds reach (beyond its end along the last state's heading);
/// headings are interpolated between the plan's, speeds are backward
/// differences, as the token rollout's. The ego never reverses: speeds are
/// clamped at 0. The timing changes, not the path: a plan whose speed jumps
/// away from the ego's is reached gradually, and what the plan's later
/// positions would need to catch up on is left to the next replanning.
/// jerk_weight in s^4; 0 returns the plan unchanged.
///   start: the plan's state now; plan: [N] states at dt, 2 dt, ... after it.
std::vector<AgentState> smooth_speed_along_path(const AgentState& start, const std::vector<AgentState>& plan,
                                                double speed_now, double accel_now, double dt, double jerk_weight);

/// The speeds alone (v_1..v_N) for target speeds `target` [N]: the least
/// squares above, solved through their normal equations (a dense Cholesky).
std::vector<double> smooth_speeds(const std::vector<double>& target, double speed_now, double accel_now, double dt,
                                  double jerk_weight);

}  // namespace awm
