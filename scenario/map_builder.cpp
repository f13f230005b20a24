#include "scenario/map_builder.h"

#include <algorithm>
#include <cmath>

namespace awm {

double SignalPlan::cycle() const {
  double c = 0.0;
  for (double g : green) c += g + yellow + all_red;
  return c;
}

double SignalPlan::phase_start(int k) const {
  double start = 0.0;
  for (int j = 0; j < k; ++j) start += green[j] + yellow + all_red;
  return start;
}

TrafficLightStatus SignalPlan::status(uint32_t phases, double t) const {
  const double c = cycle();
  double tau = std::fmod(t + offset, c);
  if (tau < 0) tau += c;
  const int n = static_cast<int>(green.size());
  int k = n - 1;
  while (k > 0 && tau < phase_start(k)) --k;
  const double rel = tau - phase_start(k);
  const bool in_k = (phases >> k) & 1u, in_next = (phases >> ((k + 1) % n)) & 1u;
  if (!in_k) return TrafficLightStatus::kRed;
  if (rel < green[k] || in_next) return TrafficLightStatus::kGreen;
  return rel < green[k] + yellow ? TrafficLightStatus::kYellow : TrafficLightStatus::kRed;
}

namespace {

// Samples `ref` between arc lengths [s0, s1] at `lateral` offset, about every
// `spacing` metres (both ends included).
std::vector<Vec2> offset_piece(const Polyline& ref, double s0, double s1, double lateral,
                               double spacing) {
  const int n = std::max(1, static_cast<int>(std::ceil((s1 - s0) / spacing - 1e-9)));
  std::vector<Vec2> pts;
  pts.reserve(n + 1);
  for (int i = 0; i <= n; ++i) pts.push_back(ref.pose_at(s0 + (s1 - s0) * i / n, lateral).position());
  return pts;
}

std::vector<Vec2> quintic_hermite(const Vec2& p0, double h0, const Vec2& p1, double h1, int samples) {
  const double scale = (p1 - p0).norm() * 1.2;
  const Vec2 v0 = unit_from_angle(h0) * scale, v1 = unit_from_angle(h1) * scale;
  std::vector<Vec2> pts;
  pts.reserve(samples + 1);
  for (int i = 0; i <= samples; ++i) {
    const double u = double(i) / samples, u3 = u * u * u, u4 = u3 * u, u5 = u4 * u;
    const double b0 = 1 - 10 * u3 + 15 * u4 - 6 * u5;
    const double b1 = u - 6 * u3 + 8 * u4 - 3 * u5;
    const double b4 = -4 * u3 + 7 * u4 - 3 * u5;
    const double b5 = 10 * u3 - 15 * u4 + 6 * u5;
    pts.push_back(p0 * b0 + v0 * b1 + v1 * b4 + p1 * b5);
  }
  return pts;
}

std::vector<Vec2f> reversed_f(const std::vector<Vec2>& pts) {
  std::vector<Vec2f> out = to_vec2f(pts);
  std::reverse(out.begin(), out.end());
  return out;
}

}  // namespace

int MapBuilder::add_lane(const Polyline& center, double width, double speed_limit, int group,
                         bool connector) {
  Lane lane;
  lane.centerline = to_vec2f(center.points());
  lane.left_boundary = to_vec2f(center.offset(0.5 * width).points());
  lane.right_boundary = to_vec2f(center.offset(-0.5 * width).points());
  lane.width = static_cast<float>(width);
  lane.speed_limit = static_cast<float>(speed_limit);
  lane.lane_group = group;
  lane.is_connector = connector;
  lanes_.push_back(std::move(lane));
  // The simulator works on exactly what is stored.
  center_.emplace_back(to_vec2(lanes_.back().centerline));
  priority_.push_back(2);
  return static_cast<int>(lanes_.size()) - 1;
}

Road MapBuilder::add_road(const Polyline& ref, int n_fwd, int n_bwd, double w, double speed_limit,
                          double piece_length, double median) {
  Road road;
  road.reference = ref;
  road.lane_width = w;
  road.median = median;
  road.fwd.resize(n_fwd);
  road.bwd.resize(n_bwd);
  const double len = ref.length();
  const int pieces = std::max(1, static_cast<int>(std::lround(len / piece_length)));
  for (int k = 0; k < pieces; ++k) {
    const double s0 = len * k / pieces, s1 = len * (k + 1) / pieces;
    const int gf = next_group_++, gb = next_group_++;
    for (int i = 0; i < n_fwd; ++i) {
      const Polyline c(offset_piece(ref, s0, s1, -(median + (i + 0.5) * w), spacing_));
      road.fwd[i].push_back(add_lane(c, w, speed_limit, gf, false));
    }
    for (int i = 0; i < n_bwd; ++i) {
      // Travels against the reference: sample backwards along the reference.
      std::vector<Vec2> pts = offset_piece(ref, s0, s1, median + (i + 0.5) * w, spacing_);
      std::reverse(pts.begin(), pts.end());
      road.bwd[i].push_back(add_lane(Polyline(std::move(pts)), w, speed_limit, gb, false));
    }
    const double right = -(median + n_fwd * w);
    const double left = n_bwd > 0 ? median + n_bwd * w : -median;
    std::vector<Vec2> poly = offset_piece(ref, s0, s1, right, spacing_ * 4);
    std::vector<Vec2> top = offset_piece(ref, s0, s1, left, spacing_ * 4);
    poly.insert(poly.end(), top.rbegin(), top.rend());
    add_drivable_polygon(std::move(poly));
  }
  // Backward lanes travel against the reference: their chains run from the
  // last piece to the first.
  for (auto& chain : road.bwd) std::reverse(chain.begin(), chain.end());
  auto set_neighbours = [&](const std::vector<std::vector<int>>& side) {
    for (size_t i = 0; i < side.size(); ++i)
      for (size_t k = 0; k < side[i].size(); ++k) {
        if (i > 0) lanes_[side[i][k]].left = side[i - 1][k];
        if (i + 1 < side.size()) lanes_[side[i][k]].right = side[i + 1][k];
        if (k + 1 < side[i].size()) link(side[i][k], side[i][k + 1]);
      }
  };
  set_neighbours(road.fwd);
  set_neighbours(road.bwd);
  return road;
}

void MapBuilder::link(int from, int to) {
  auto& succ = lanes_[from].successors;
  if (std::find(succ.begin(), succ.end(), to) == succ.end()) succ.push_back(to);
  auto& pred = lanes_[to].predecessors;
  if (std::find(pred.begin(), pred.end(), from) == pred.end()) pred.push_back(from);
}

int MapBuilder::add_connector(int from, int to, double speed_limit, int priority) {
  const Polyline& a = center_[from];
  const Polyline& b = center_[to];
  const Vec2 p0 = a.points().back(), p1 = b.points().front();
  const double h0 = a.heading_at(a.length()), h1 = b.heading_at(0.0);
  const Polyline dense(quintic_hermite(p0, h0, p1, h1, 64));
  Polyline c = dense.resampled(std::min(spacing_, std::max(0.5, dense.length() / 4.0)));
  const int id = add_lane(c, lanes_[from].width, speed_limit, next_group_++, true);
  priority_[id] = priority;
  link(from, id);
  link(id, to);
  std::vector<Vec2> poly = to_vec2(lanes_[id].right_boundary);
  const std::vector<Vec2f> left = reversed_f(to_vec2(lanes_[id].left_boundary));
  for (const Vec2f& p : left) poly.push_back(to_vec2(p));
  add_drivable_polygon(std::move(poly));
  return id;
}

void MapBuilder::add_crosswalk(const Vec2& a, const Vec2& b, double width) {
  const Vec2 n = (b - a).normalized().perp() * (0.5 * width);
  Crosswalk cw;
  cw.polygon = to_vec2f(std::vector<Vec2>{a - n, b - n, b + n, a + n});
  if (polygon_signed_area(to_vec2(cw.polygon)) < 0) std::reverse(cw.polygon.begin(), cw.polygon.end());
  crosswalks_.push_back(std::move(cw));
}

void MapBuilder::add_drivable_polygon(std::vector<Vec2> polygon) {
  if (polygon_signed_area(polygon) < 0) std::reverse(polygon.begin(), polygon.end());
  drivable_.push_back(to_vec2f(polygon));
}

void MapBuilder::add_drivable_hull(const std::vector<Vec2>& points) {
  add_drivable_polygon(convex_hull(points));
}

std::vector<LaneConflict> MapBuilder::compute_conflicts() const {
  std::vector<LaneConflict> out;
  const int n = num_lanes();
  auto shares = [](const std::vector<int32_t>& x, const std::vector<int32_t>& y) {
    for (int32_t v : x)
      if (std::find(y.begin(), y.end(), v) != y.end()) return true;
    return false;
  };
  for (int a = 0; a < n; ++a) {
    for (int b = a + 1; b < n; ++b) {
      const Lane& la = lanes_[a];
      const Lane& lb = lanes_[b];
      LaneConflict c{a, b, 0.0, 0.0, false};
      bool found = false;
      if (shares(la.successors, lb.successors)) {
        // Merging lanes conflict from where they first come within a vehicle
        // width of each other.
        c.s_a = center_[a].length();
        c.s_b = center_[b].length();
        const auto& pa = center_[a].points();
        const auto& sa = center_[a].arc_lengths();
        for (size_t i = 0; i < pa.size(); ++i) {
          const PolylineProjection pr = center_[b].project(pa[i]);
          if (pr.distance < 2.8) {
            c.s_a = sa[i];
            c.s_b = pr.s;
            break;
          }
        }
        found = true;
      } else if (la.is_connector && lb.is_connector && !shares(la.predecessors, lb.predecessors)) {
        const auto& pa = center_[a].points();
        const auto& pb = center_[b].points();
        const auto& sa = center_[a].arc_lengths();
        const auto& sb = center_[b].arc_lengths();
        for (size_t i = 0; i + 1 < pa.size() && !found; ++i)
          for (size_t j = 0; j + 1 < pb.size() && !found; ++j) {
            double t, u;
            if (segment_intersection(pa[i], pa[i + 1], pb[j], pb[j + 1], &t, &u)) {
              c.s_a = sa[i] + t * (sa[i + 1] - sa[i]);
              c.s_b = sb[j] + u * (sb[j + 1] - sb[j]);
              found = true;
            }
          }
      }
      if (!found) continue;
      c.a_yields = priority_[a] < priority_[b];  // a tie makes the later lane (b) yield
      out.push_back(c);
    }
  }
  return out;
}

MapData MapBuilder::build() const {
  MapData map;
  map.lanes = lanes_;
  map.crosswalks = crosswalks_;
  map.drivable_area = drivable_;
  return map;
}

Polyline clothoid_road(const Vec2& start, double h0, double s1, double ramp, double kappa,
                       double arc, double s2, double step) {
  const double total = s1 + 2 * ramp + arc + s2;
  auto curvature = [&](double s) {
    if (s < s1) return 0.0;
    s -= s1;
    if (s < ramp) return kappa * s / ramp;
    s -= ramp;
    if (s < arc) return kappa;
    s -= arc;
    if (s < ramp) return kappa * (1.0 - s / ramp);
    return 0.0;
  };
  std::vector<Vec2> pts{start};
  Vec2 p = start;
  double h = h0;
  const int sub = 8;
  const double ds = step / sub;
  for (double s = 0.0; s < total - 1e-9;) {
    for (int k = 0; k < sub && s < total - 1e-9; ++k, s += ds) {
      const double hm = h + 0.5 * ds * curvature(s + 0.5 * ds);
      p += unit_from_angle(hm) * ds;
      h += ds * curvature(s + 0.5 * ds);
    }
    pts.push_back(p);
  }
  return Polyline(std::move(pts));
}

std::vector<Vec2> convex_hull(std::vector<Vec2> pts) {
  std::sort(pts.begin(), pts.end(), [](const Vec2& a, const Vec2& b) {
    return a.x < b.x || (a.x == b.x && a.y < b.y);
  });
  pts.erase(std::unique(pts.begin(), pts.end()), pts.end());
  if (pts.size() < 3) return pts;
  std::vector<Vec2> hull(2 * pts.size());
  size_t k = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    while (k >= 2 && (hull[k - 1] - hull[k - 2]).cross(pts[i] - hull[k - 2]) <= 0) --k;
    hull[k++] = pts[i];
  }
  for (size_t i = pts.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && (hull[k - 1] - hull[k - 2]).cross(pts[i - 1] - hull[k - 2]) <= 0) --k;
    hull[k++] = pts[i - 1];
  }
  hull.resize(k - 1);
  return hull;
}

}  // namespace awm
