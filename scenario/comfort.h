// nuPlan's ego comfort check (DESIGN.md 4.4): accelerations, jerks and yaw
// derivatives from Savitzky-Golay filtered logs, compared with strict bounds.
#pragma once

#include <vector>

#include "scenario/scene.h"

namespace awm {

/// Savitzky-Golay filter of order `order` over `window` samples (odd or
/// even), returning the `deriv`-th derivative with sample spacing `dt`.
/// Edges use a polynomial fit over the first / last window (scipy's "interp").
/// Each output is the derivative at its own sample (no half-sample shift for
/// even windows).
std::vector<double> savgol(const std::vector<double>& x, int window, int order, int deriv, double dt);

/// Bounds of nuplan-devkit's ego_is_comfortable.
struct ComfortBounds {
  double min_lon_accel = -4.05;
  double max_lon_accel = 2.40;
  double max_abs_lat_accel = 4.89;
  double max_abs_jerk = 8.37;
  double max_abs_lon_jerk = 4.13;
  double max_abs_yaw_accel = 1.93;
  double max_abs_yaw_rate = 0.95;
};

/// Per-step kinematic signals of a trajectory, [num_steps] each.
struct ComfortSignals {
  std::vector<double> lon_accel, lat_accel, jerk, lon_jerk, yaw_rate, yaw_accel;
};

ComfortSignals comfort_signals(const std::vector<AgentState>& states, double dt);

/// Which bound each signal satisfied over the whole trajectory.
struct ComfortResult {
  bool lon_accel = true, lat_accel = true, jerk = true, lon_jerk = true, yaw_rate = true,
       yaw_accel = true;
  bool comfortable() const {
    return lon_accel && lat_accel && jerk && lon_jerk && yaw_rate && yaw_accel;
  }
};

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
