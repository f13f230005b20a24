#include "planner/route_path.h"

#include <algorithm>
#include <cmath>
#include <cstddef>

namespace awm {

RoutePath::RoutePath(const Scene& scene, const Pose2& start, double blend) {
  std::vector<Vec2> pts;
  std::vector<std::pair<size_t, int>> lane_of_point;  // first point index of each route lane
  const auto& lanes = scene.map.lanes;
  const auto& route = scene.route;
  double skip_until = -1.0;  // after a lane change, skip this much of the new lane
  for (size_t k = 0; k < route.size(); ++k) {
    const Lane& lane = lanes[route[k]];
    const Polyline c(to_vec2(lane.centerline));
    const bool lateral_next = k + 1 < route.size() && (lane.left == route[k + 1] || lane.right == route[k + 1]);
    double s_begin = 0.0;
    if (k == 0) {
      // Start 5 m behind the ego so it always projects inside the path.
      s_begin = std::max(0.0, c.project(start.position()).s - 5.0);
    }
    if (skip_until > 0.0) s_begin = std::max(s_begin, skip_until);
    double s_end = c.length();
    if (lateral_next) {
      // Leave this lane where the ego is (or at its start) and join the
      // neighbour `blend` metres further on.
      const double here = pts.empty() ? s_begin : c.project(pts.back()).s;
      s_end = std::max(s_begin, here);
      skip_until = here + blend;
    } else {
      skip_until = -1.0;
    }
    lane_of_point.push_back({pts.size(), route[k]});
    if (k == 0) pts.push_back(c.point_at(s_begin));
    for (size_t i = 0; i < lane.centerline.size(); ++i) {
      const double s = c.arc_lengths()[i];
      if (s < s_begin - 1e-6 || s > s_end + 1e-6) continue;
      const Vec2 p = to_vec2(lane.centerline[i]);
      if (pts.empty() || (p - pts.back()).norm() > 0.2) pts.push_back(p);
    }
  }
  if (pts.size() >= 2 && Polyline(pts).project(start.position()).s < 2.0) {
    // The first route lane begins at (or ahead of) the ego: extend it back.
    const Vec2 back = pts[0] - (pts[1] - pts[0]) * (5.0 / std::max(1e-6, (pts[1] - pts[0]).norm()));
    pts.insert(pts.begin(), back);
    for (auto& lp : lane_of_point) lp.first += lp.first > 0 ? 1 : 0;
  }
  if (pts.size() < 2) {
    pts = {start.position(), start.transform({50.0, 0.0})};
    lane_of_point = {{0, route.empty() ? -1 : route[0]}};
  }
  line_ = Polyline(pts);
  const auto& arc = line_.arc_lengths();
  // Speed each vertex allows: lateral acceleration 2 m/s^2, yaw rate
  // 0.8 rad/s, yaw acceleration v^2 dkappa/ds <= 1 rad/s^2.
  std::vector<double> kappa(pts.size(), 0.0);
  for (size_t i = 1; i + 1 < pts.size(); ++i) {
    const Vec2 a = pts[i] - pts[i - 1], b = pts[i + 1] - pts[i];
    const double len = 0.5 * (a.norm() + b.norm());
    if (len > 1e-6) kappa[i] = std::abs(wrap_angle(b.angle() - a.angle())) / len;
  }
  curve_v_.assign(pts.size(), 1e9);
  for (size_t i = 1; i + 1 < pts.size(); ++i) {
    double v = 1e9;
    if (kappa[i] > 1e-4) v = std::min(std::sqrt(2.0 / kappa[i]), 0.8 / kappa[i]);
    const double ds = arc[i + 1] - arc[i - 1];
    const double dk = ds > 1e-6 ? std::abs(kappa[i + 1] - kappa[i - 1]) / ds : 0.0;
    if (dk > 1e-6) v = std::min(v, std::sqrt(1.0 / dk));
    curve_v_[i] = v;
  }
  next_curved_.assign(pts.size() + 1, pts.size());
  for (size_t i = pts.size(); i-- > 0;) next_curved_[i] = curve_v_[i] < 1e8 ? i : next_curved_[i + 1];
  for (const auto& [first, lane] : lane_of_point) {
    const double s = arc[std::min(first, arc.size() - 1)];
    limit_s_.push_back(s);
    limit_.push_back(lane >= 0 ? lanes[lane].speed_limit : 13.9);
    for (size_t k = 0; k < scene.traffic_lights.size(); ++k)
      if (scene.traffic_lights[k].lane == lane) lights_.push_back({s, static_cast<int>(k)});
  }
}

double RoutePath::curve_speed(double s, double decel, double lookahead) const {
  const auto& arc = line_.arc_lengths();
  double v = 1e9;
  const size_t first = std::lower_bound(arc.begin(), arc.end(), s) - arc.begin();
  for (size_t i = first < arc.size() ? next_curved_[first] : arc.size(); i < arc.size() && arc[i] < s + lookahead;
       i = next_curved_[i + 1])
    v = std::min(v, std::sqrt(curve_v_[i] * curve_v_[i] + 2.0 * decel * std::max(0.0, arc[i] - s)));
  return v;
}

double RoutePath::speed_limit(double s) const {
  if (limit_.empty()) return 13.9;
  const auto it = std::upper_bound(limit_s_.begin(), limit_s_.end(), s);
  return limit_[std::max<std::ptrdiff_t>(0, (it - limit_s_.begin()) - 1)];
}

RoutePath::Leader RoutePath::leader(const Scene& world, int now, double s, double lateral, double ego_length,
                                    double half_width, double horizon) const {
  Leader best;
  const Pose2 here = line_.pose_at(s, lateral);
  // Only the stretch of path ahead can hold a leader. An agent farther from
  // the stretch's bounding box than |lateral| + the half widths is farther
  // than that from the stretch, so its lateral offset cannot pass the test
  // below: it needs no projection.
  const int first = line_.segment_at(s), last = line_.segment_at(s + horizon + 10.0);
  const Box2 stretch = line_.section_box(first, last);
  for (size_t j = 1; j < world.agents.size(); ++j) {
    const Agent& a = world.agents[j];
    if (!a.valid[now]) continue;
    const AgentState& st = a.states[now];
    const Vec2 p(st.x, st.y);
    const Vec2 rel = here.inverse_transform(p);
    if (rel.x <= 0.0 || rel.x > horizon + 10.0) continue;
    const double reach = std::abs(lateral) + half_width + 0.5 * a.width;
    if (stretch.farther_than(p, reach)) continue;
    const PolylineProjection pr = line_.project(p, first, last);
    if (pr.s <= s || pr.s > s + horizon) continue;
    if (std::abs(pr.lateral - lateral) > half_width + 0.5 * a.width) continue;
    const double gap = pr.s - s - 0.5 * (ego_length + a.length);
    if (gap < best.gap) {
      best.gap = gap;
      best.v = std::max(0.0, (double(st.vx) * std::cos(line_.heading_at(pr.s)) + double(st.vy) * std::sin(line_.heading_at(pr.s))));
    }
  }
  return best;
}

double RoutePath::next_stop_line(const Scene& world, int now, double s, double speed) const {
  for (const auto& [entry, k] : lights_) {
    if (entry <= s) continue;
    const auto status = static_cast<TrafficLightStatus>(world.traffic_lights[k].status[now]);
    const bool can_stop = entry - s > speed * speed / (2.0 * 3.0);
    if (status == TrafficLightStatus::kRed || (status == TrafficLightStatus::kYellow && can_stop)) return entry;
    return -1.0;  // the next signal is green
  }
  return -1.0;
}

}  // namespace awm
