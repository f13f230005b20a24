// nuPlan's ego comfort check (DESIGN.md 4.4): accelerations, jerks and yaw
// derivatives from Savitzky-Golay filtered logs, compared with strict bounds.
#pragma once

#include <vector>

#include "scenario/scene.h"

namespace awm {

/// Savitzky-Golay filter as scipy.signal.savgol_filter(mode="interp") that
/// nuplan-devkit calls: the `deriv`-th derivative (sample spacing `dt`) of the
/// least-squares polynomial of `order`. Interior output i fits the `window`
/// samples centred on it and is evaluated at their centre: for an even
/// window samples i - w/2 + 1 .. i + w/2, so half a sample after i. The first
/// and last w/2 outputs (integer division) come from the fits over the first
/// / last window, at their own positions. A window longer than the input
/// shrinks to it; with no more samples than `order`, all zeros.
std::vector<double> savgol(const std::vector<double>& x, int window, int order, int deriv, double dt);

/// The ego's motion as nuPlan's simulation records it per sample
/// (DynamicCarState): the longitudinal acceleration of the rear axle that the
/// motion model applied over the step into the sample and the yaw rate over
/// that step (sample 0: the log's). nuPlan's kinematic bicycle records no
/// lateral acceleration.
struct EgoDynamics {
  std::vector<double> accel;     ///< [n] m/s^2
  std::vector<double> yaw_rate;  ///< [n] rad/s
};

/// Backward differences of speed and heading, sample 0 from `before` (the
/// state one step earlier) when given, else from the next difference: what
/// a kinematic model applied, for logs and plans that carry no record.
EgoDynamics dynamics_from_states(const std::vector<AgentState>& states, double dt, const AgentState* before = nullptr);

/// Bounds of nuplan-devkit's ego_is_comfortable.
struct ComfortBounds {
  double min_lon_accel = -4.05;
  double max_lon_accel = 2.40;
  double max_abs_lat_accel = 4.89;
  double max_abs_jerk = 8.37;
  double max_abs_lon_jerk = 4.13;
  double max_abs_yaw_accel = 1.93;
  double max_abs_yaw_rate = 0.95;
  /// nuPlan's recorded lateral acceleration is 0 (kinematic bicycle), so its
  /// lateral bound never fails; true checks our kinematic speed x yaw rate.
  bool check_lat_accel = false;
};

/// Per-sample comfort signals of a trajectory, [num_steps] each, as
/// nuplan-devkit's state_extractors derives them: lon_accel is the filtered
/// centre acceleration a + d (w^2 + dw/dt) (d = kRearAxleToCenter, window 8,
/// order 2, rounded to 1e-8), jerk / lon_jerk the derivative (window 15,
/// order 2) of the filtered |a| / lon_accel, yaw rate / acceleration the
/// first / second derivative of the unwrapped heading (window 5, order 2 /
/// 3). lat_accel is speed x yaw rate, filtered like lon_accel (see
/// ComfortBounds::check_lat_accel).
struct ComfortSignals {
  std::vector<double> lon_accel, lat_accel, jerk, lon_jerk, yaw_rate, yaw_accel;
};

ComfortSignals comfort_signals(const std::vector<AgentState>& states, const EgoDynamics& dynamics, double dt);
/// From the states alone (dynamics_from_states).
ComfortSignals comfort_signals(const std::vector<AgentState>& states, double dt);

/// Which bound each signal satisfied over the whole trajectory.
struct ComfortResult {
  bool lon_accel = true, lat_accel = true, jerk = true, lon_jerk = true, yaw_rate = true,
       yaw_accel = true;
  /// At least kMinComfortSamples samples: on fewer, scipy's filter raises in
  /// nuplan-devkit and the trajectory is not comfortable.
  bool enough_samples = true;
  bool comfortable() const {
    return enough_samples && lon_accel && lat_accel && jerk && lon_jerk && yaw_rate && yaw_accel;
  }
};

/// Fewest samples nuPlan's comfort check takes: the yaw acceleration's cubic
/// needs a window of 4.
constexpr int kMinComfortSamples = 4;

/// nuPlan's check of the recorded trajectory (states and dynamics [n]).
ComfortResult check_comfort(const std::vector<AgentState>& states, const EgoDynamics& dynamics, double dt,
                            const ComfortBounds& bounds = {});

/// nuPlan's check of the trajectory states[begin, end) on its own (end = -1
/// means to the last state), filter edges included.
ComfortResult check_comfort(const std::vector<AgentState>& states, double dt, int begin = 0,
                            int end = -1, const ComfortBounds& bounds = {});

/// The same bounds on steps [begin, end) of signals filtered over the whole
/// log, so that the window start is not a filter edge (how the generator
/// judges expert logs over the closed-loop horizon: the history is real
/// driving, not a standstill).
ComfortResult check_comfort_in_context(const std::vector<AgentState>& states, double dt, int begin,
                                       int end = -1, const ComfortBounds& bounds = {});

}  // namespace awm
