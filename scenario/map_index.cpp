#include "scenario/map_index.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_set>

namespace awm {

MapIndex::Key MapIndex::key(double x, double y) const {
  return {static_cast<int64_t>(std::floor(x / cell_)), static_cast<int64_t>(std::floor(y / cell_))};
}

template <class F>
void MapIndex::for_cells_near(const Vec2& p, double radius, F&& f) const {
  const Key lo = key(p.x - radius, p.y - radius), hi = key(p.x + radius, p.y + radius);
  for (int64_t x = lo.x; x <= hi.x; ++x)
    for (int64_t y = lo.y; y <= hi.y; ++y) f(Key{x, y});
}

MapIndex::MapIndex(const MapData& map, double cell) : map_(&map), cell_(cell) {
  centerlines_.reserve(map.lanes.size());
  for (size_t l = 0; l < map.lanes.size(); ++l) {
    centerlines_.emplace_back(to_vec2(map.lanes[l].centerline));
    const auto& pts = centerlines_.back().points();
    for (size_t i = 0; i + 1 < pts.size(); ++i) {
      // Register the segment in every cell its bounding box touches.
      const Key a = key(std::min(pts[i].x, pts[i + 1].x), std::min(pts[i].y, pts[i + 1].y));
      const Key b = key(std::max(pts[i].x, pts[i + 1].x), std::max(pts[i].y, pts[i + 1].y));
      for (int64_t x = a.x; x <= b.x; ++x)
        for (int64_t y = a.y; y <= b.y; ++y) lane_cells_[{x, y}].push_back({static_cast<int>(l), static_cast<int>(i)});
    }
  }
  for (size_t k = 0; k < map.drivable_area.size(); ++k) {
    polygons_.push_back(to_vec2(map.drivable_area[k]));
    Vec2 lo{1e300, 1e300}, hi{-1e300, -1e300};
    for (const Vec2& v : polygons_.back()) {
      lo = {std::min(lo.x, v.x), std::min(lo.y, v.y)};
      hi = {std::max(hi.x, v.x), std::max(hi.y, v.y)};
    }
    const Key a = key(lo.x, lo.y), b = key(hi.x, hi.y);
    for (int64_t x = a.x; x <= b.x; ++x)
      for (int64_t y = a.y; y <= b.y; ++y) polygon_cells_[{x, y}].push_back(static_cast<int>(k));
  }
}

std::vector<LaneMatch> MapIndex::lanes_at(const Vec2& p, double slack) const {
  std::vector<LaneMatch> out;
  double max_half = 0.0;
  for (const Lane& l : map_->lanes) max_half = std::max(max_half, 0.5 * double(l.width));
  std::unordered_set<int> seen;
  for_cells_near(p, max_half + slack, [&](const Key& k) {
    auto it = lane_cells_.find(k);
    if (it == lane_cells_.end()) return;
    for (const auto& [lane, seg] : it->second) {
      if (seen.count(lane)) continue;
      const Polyline& c = centerlines_[lane];
      // Project on the whole lane so that s is continuous across segments.
      const PolylineProjection pr = c.project(p, std::max(0, seg - 1), seg + 1);
      if (pr.distance > 0.5 * map_->lanes[lane].width + slack) continue;
      // Exact lateral offset from a full projection (cheap: lanes are short).
      const PolylineProjection full = c.project(p);
      if (full.distance > 0.5 * map_->lanes[lane].width + slack) continue;
      seen.insert(lane);
      out.push_back({lane, full.s, full.lateral, 0.0});
    }
  });
  return out;
}

std::vector<LaneMatch> MapIndex::lanes_containing(const Vec2& p) const {
  std::vector<LaneMatch> out;
  for (const LaneMatch& m : lanes_at(p)) {
    const std::vector<Vec2>& pts = centerlines_[m.lane].points();
    if (pts.size() < 2) continue;
    if ((p - pts.front()).dot(pts[1] - pts[0]) < 0.0 || (p - pts.back()).dot(pts.back() - pts[pts.size() - 2]) > 0.0)
      continue;
    out.push_back(m);
  }
  return out;
}

LaneMatch MapIndex::locate(const Pose2& pose, double slack) const {
  LaneMatch best;
  double best_cost = std::numeric_limits<double>::infinity();
  for (LaneMatch m : lanes_at(pose.position(), slack)) {
    m.heading_error = wrap_angle(pose.heading - centerlines_[m.lane].heading_at(m.s));
    // Aligned lanes first, then the nearest centre.
    const double cost = std::abs(m.lateral) + (std::abs(m.heading_error) > 0.5 * kPi ? 1000.0 : 0.0) +
                        2.0 * std::abs(m.heading_error);
    if (cost < best_cost) {
      best_cost = cost;
      best = m;
    }
  }
  return best;
}

Polyline MapIndex::path_ahead(const Vec2& from, const LaneMatch& m) const {
  std::vector<Vec2> pts{from};
  const Polyline& c = centerlines_[m.lane];
  for (size_t k = 0; k < c.size(); ++k)
    if (c.arc_lengths()[k] > m.s + 0.5) pts.push_back(c.points()[k]);
  const auto& succ = map_->lanes[m.lane].successors;
  if (!succ.empty())
    for (const Vec2& p : centerlines_[succ.front()].points())
      if ((p - pts.back()).norm() > 0.2) pts.push_back(p);
  return Polyline(std::move(pts));
}

double MapIndex::distance_outside_drivable(const Vec2& p, double max_distance) const {
  double best = max_distance;
  std::unordered_set<int> seen;
  bool inside = false;
  for_cells_near(p, max_distance, [&](const Key& k) {
    if (inside) return;
    auto it = polygon_cells_.find(k);
    if (it == polygon_cells_.end()) return;
    for (int poly : it->second) {
      if (!seen.insert(poly).second) continue;
      if (point_in_polygon(p, polygons_[poly])) {
        inside = true;
        return;
      }
      best = std::min(best, point_polygon_boundary_distance(p, polygons_[poly]));
    }
  });
  return inside ? 0.0 : best;
}

}  // namespace awm
