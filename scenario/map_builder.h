// Procedural road networks for the synthetic scenario suite: multi-lane roads
// split into lane groups, lane connectors through intersections (quintic
// Hermite curves, zero curvature at both ends), crosswalks and drivable area.
// Builds a MapData plus the simulation-side facts the map itself does not
// store: per-lane right-of-way priority and the conflict points between lanes.
#pragma once

#include <vector>

#include "core/geometry.h"
#include "scenario/scene.h"

namespace awm {

/// A road built by MapBuilder::add_road. Lane chains run in the direction of
/// travel: fwd[i][k] is piece k of forward lane i (i = 0 next to the median).
struct Road {
  std::vector<std::vector<int>> fwd;
  std::vector<std::vector<int>> bwd;
  Polyline reference;
  double lane_width = 3.5;
  double median = 0.0;  ///< half-width of the median, metres
};

/// Two lanes whose paths cross or merge: lane `a` reaches the conflict point at
/// arc length `s_a`, lane `b` at `s_b`. `a_yields` says which gives way.
struct LaneConflict {
  int a = -1;
  int b = -1;
  double s_a = 0.0;
  double s_b = 0.0;
  bool a_yields = true;
};

/// A traffic signal cycle for one intersection. Each phase lists the
/// connectors it lets through and lasts green + yellow + all-red seconds; a
/// connector that is also in the next phase stays green through the change
/// (e.g. a protected left arrow followed by a permissive green).
struct SignalPlan {
  std::vector<std::vector<int>> phase_lanes;
  std::vector<double> green;
  double yellow = 3.0;
  double all_red = 1.5;
  double offset = 0.0;  ///< seconds into the cycle at t = 0

  double cycle() const;
  /// Start of phase k's green within the cycle.
  double phase_start(int k) const;
  /// Status at time t of a connector served by the phases in bit mask `phases`.
  TrafficLightStatus status(uint32_t phases, double t) const;
};

class MapBuilder {
 public:
  explicit MapBuilder(double point_spacing = 2.0) : spacing_(point_spacing) {}

  /// Lanes along `ref`: `n_fwd` in its direction (to its right), `n_bwd` in the
  /// opposite direction (to its left), split into pieces of about
  /// `piece_length` metres chained by successor links.
  Road add_road(const Polyline& ref, int n_fwd, int n_bwd, double lane_width, double speed_limit,
                double piece_length, double median = 0.0);
  /// A connector from the end of `from` to the start of `to`; links both.
  int add_connector(int from, int to, double speed_limit, int priority);
  /// Links `from` -> `to` directly (their end/start points must coincide).
  void link(int from, int to);
  void set_priority(int lane, int priority) { priority_[lane] = priority; }
  /// A crosswalk strip of `width` metres centred on segment [a, b].
  void add_crosswalk(const Vec2& a, const Vec2& b, double width);
  void add_drivable_polygon(std::vector<Vec2> polygon);
  /// Convex hull of the given points, added as a drivable polygon (intersections).
  void add_drivable_hull(const std::vector<Vec2>& points);

  int num_lanes() const { return static_cast<int>(lanes_.size()); }
  const Polyline& centerline(int lane) const { return center_[lane]; }
  const Lane& lane(int i) const { return lanes_[i]; }
  int priority(int lane) const { return priority_[lane]; }

  /// Crossings between connectors and merges into a common successor; the
  /// lane with the lower priority yields (ties: the later lane index yields).
  std::vector<LaneConflict> compute_conflicts() const;

  MapData build() const;
  /// Double-precision centerlines of every lane, [num_lanes].
  const std::vector<Polyline>& centerlines() const { return center_; }

 private:
  int add_lane(const Polyline& center, double width, double speed_limit, int group, bool connector);

  double spacing_;
  int next_group_ = 0;
  std::vector<Lane> lanes_;
  std::vector<Polyline> center_;
  std::vector<int> priority_;
  std::vector<Crosswalk> crosswalks_;
  std::vector<std::vector<Vec2f>> drivable_;
};

/// Reference line that starts at `start` with heading `h0` and follows a
/// curvature profile: straight for `s1`, then a clothoid ramp of `ramp`
/// metres to curvature `kappa`, an arc of `arc` metres, a ramp back to 0 and a
/// straight tail of `s2`. Sampled every `step` metres.
Polyline clothoid_road(const Vec2& start, double h0, double s1, double ramp, double kappa,
                       double arc, double s2, double step = 1.0);

/// Convex hull (counter-clockwise) by Andrew's monotone chain.
std::vector<Vec2> convex_hull(std::vector<Vec2> pts);

}  // namespace awm
