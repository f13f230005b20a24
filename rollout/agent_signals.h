// What each agent of a rollout does to the ego, and how plausibly it moves:
// the per-agent signals the AWM's probes score (paper App. B.2; DESIGN.md
// 4.6). Plain C++ over a record's time-stacked states.
#pragma once

#include <array>
#include <vector>

#include "rollout/token_rollout.h"

namespace awm {

struct AgentSignalOptions {
  double ttc_horizon = 3.0;      ///< s: constant-velocity look-ahead of the TTC
  double ttc_threshold = 1.0;    ///< s: I_ttc = 1 when ttc <= this
  double cpa_horizon = 8.0;      ///< s: the closest approach is sought within this
  double corridor_length = 30.0; ///< m of the ego's route ahead that an agent can block
  double corridor_half_width = 1.75;
  double offroad_tolerance = 0.3;  ///< m outside the drivable area before a vehicle is off-road
  /// Plausible motion per type (vehicle, pedestrian, cyclist): |acceleration|
  /// in m/s^2 and |yaw rate| in rad/s; beyond them c_kin grows linearly.
  std::array<double, 3> max_accel{6.0, 3.0, 4.0};
  std::array<double, 3> max_yaw_rate{1.0, 3.0, 1.5};

  template <class V>
  void visit(V& v) {
    v("ttc_horizon", ttc_horizon, "s of constant-velocity look-ahead of an agent's time to collision with the ego");
    v("ttc_threshold", ttc_threshold, "s: the TTC indicator is 1 at or below this");
    v("cpa_horizon", cpa_horizon, "s within which the closest point of approach is sought");
    v("corridor_length", corridor_length, "m of the ego's route ahead an agent can block");
    v("corridor_half_width", corridor_half_width, "m: half width of the ego's route corridor");
    v("offroad_tolerance", offroad_tolerance, "m outside the drivable area before a vehicle counts as off-road");
  }
};

/// Per (rollout, slot, token step), [B, N, T] each, at the end of token step
/// t (the ego's slot and slots without an agent hold zeros, valid 0).
struct AgentSignals {
  int B = 0, N = 0, T = 0;
  double cpa_horizon = 8.0;        ///< the options' horizon cpa_time is clipped to
  std::vector<uint8_t> valid;      ///< a non-ego agent present through step t
  std::vector<float> distance;     ///< box distance to the ego, m (0 when touching)
  std::vector<float> cpa_time;     ///< s to the closest approach at constant velocity, in [0, cpa_horizon]
  std::vector<float> cpa_distance; ///< m between the bounding circles there (0 when they meet)
  std::vector<float> ttc;          ///< s until the boxes touch at constant velocity, ttc_horizon + 1 when not within the horizon
  std::vector<float> ttc_indicator;  ///< I_ttc: 1 when ttc <= ttc_threshold
  std::vector<float> collision;    ///< I_col: 1 when the boxes overlap at a sub-step of step t
  std::vector<float> blocking;     ///< 1 when the agent stands in the ego's route corridor ahead
  std::vector<float> cut_in;       ///< 1 when the agent enters the ego's lane ahead at step t
  std::vector<float> kinematic;    ///< c_kin in [0, 1]: acceleration / yaw rate beyond the plausible
  std::vector<float> offroad;      ///< c_road: a vehicle corner outside the drivable area
  std::vector<float> static_contact;  ///< c_obs: the box overlaps a static object

  size_t index(int b, int n, int t) const { return (size_t(b) * N + n) * T + t; }
};

/// Seconds until boxes `a` and `b`, moving at the constant velocities `va`
/// and `vb`, first touch, on a 0.1 s grid up to `horizon` (0 when they touch
/// now); +infinity when they do not within it.
double constant_velocity_ttc(const OrientedBox& a, const Vec2& va, const OrientedBox& b, const Vec2& vb, double horizon);

/// The signals of every non-ego agent of `record` (played on `batch`).
AgentSignals agent_signals(const RolloutBatch& batch, const RolloutRecord& record, const AgentSignalOptions& options = {});

/// How far some slots' rolled-out tracks are from their logs, and from one
/// another: the attackers' ADE / FDE and diversity of paper Table 6. Sums,
/// so calls add up with +=; divide by the counts for the means.
struct TrackDeviation {
  double ade = 0.0;     ///< sum over tracks of the mean distance to the log over the steps the log is valid, m
  double fde = 0.0;     ///< sum over tracks of the distance at the last step the log is valid, m
  int tracks = 0;       ///< (slot, rollout) pairs with at least one valid logged step
  double spread = 0.0;  ///< sum over slots and pairs of rollouts of the distance between their final states, m
  int pairs = 0;
  TrackDeviation& operator+=(const TrackDeviation& o);
};

/// The deviation of `slots` over `rollouts` (rollouts of one scene, e.g. the
/// samples of one branch) of `record` against their scene's log; state k of
/// a rollout is log step history_steps + k. A slot absent at the start of a
/// rollout is skipped there; the steps after it left the scene
/// (`record.present`) count neither for ADE / FDE nor for the spread.
TrackDeviation track_deviation(const RolloutBatch& batch, const RolloutRecord& record, const std::vector<int>& rollouts,
                               const std::vector<int>& slots);

}  // namespace awm
