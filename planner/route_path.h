// The ego's route as one drivable reference path (lane centerlines of the
// route, lane changes blended over `blend` metres), with what rule-based
// planners need along it: the leading agent and the next red light.
#pragma once

#include <vector>

#include "core/geometry.h"
#include "scenario/map_index.h"
#include "scenario/scene.h"

namespace awm {

class RoutePath {
 public:
  RoutePath() = default;
  /// From the scene's route lanes, starting near `start` (the ego pose).
  RoutePath(const Scene& scene, const Pose2& start, double blend = 20.0);

  const Polyline& line() const { return line_; }
  bool empty() const { return line_.size() < 2; }
  /// Speed limit at arc length s.
  double speed_limit(double s) const;
  /// Highest speed at s from which the curves of the next `lookahead` metres
  /// can be taken within lateral-acceleration, yaw-rate and yaw-acceleration
  /// bounds, braking at `decel` before them.
  double curve_speed(double s, double decel = 2.0, double lookahead = 60.0) const;

  /// Nearest agent ahead of arc length `s` whose centre lies within
  /// `half_width` (+ its own half width) of the path offset by `lateral`:
  /// bumper gap and speed along the path. Agent 0 (the ego) is skipped.
  struct Leader {
    double gap = 1e9;
    double v = 0.0;
  };
  Leader leader(const Scene& world, int now, double s, double lateral, double ego_length, double half_width,
                double horizon = 100.0) const;
  /// Arc length of the stop line of the next red (or yellow, when there is
  /// room to stop) light after s, or a negative value.
  double next_stop_line(const Scene& world, int now, double s, double speed) const;

 private:
  Polyline line_;
  std::vector<double> curve_v_;                      ///< per vertex, from the curvature there
  std::vector<size_t> next_curved_;                  ///< [size + 1]: first vertex >= i with a curve speed
  std::vector<double> limit_s_, limit_;              ///< piecewise-constant speed limit
  std::vector<std::pair<double, int>> lights_;       ///< (entry arc length, traffic light index)
};

}  // namespace awm
