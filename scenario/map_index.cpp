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
  for (const Lane& l : map.lanes) max_half_width_ = std::max(max_half_width_, 0.5 * double(l.width));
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
  // The lane entries near p in cell order. A lane counts from its first
  // entry whose neighbouring segments come within half its width; its s and
  // lateral come from its segments near p, which hold every segment as close
  // as its closest one (that one lies within the search radius): the same as
  // projecting on the whole lane.
  std::vector<std::pair<int, int>> entries;
  for_cells_near(p, max_half_width_ + slack, [&](const Key& k) {
    auto it = lane_cells_.find(k);
    if (it != lane_cells_.end()) entries.insert(entries.end(), it->second.begin(), it->second.end());
  });
  std::vector<int> accepted;
  for (const auto& [lane, seg] : entries) {
    if (std::find(accepted.begin(), accepted.end(), lane) != accepted.end()) continue;
    const PolylineProjection pr = centerlines_[lane].project(p, std::max(0, seg - 1), seg + 1);
    if (pr.distance <= 0.5 * map_->lanes[lane].width + slack) accepted.push_back(lane);
  }
  std::vector<LaneMatch> out;
  std::vector<int> segments;
  for (int lane : accepted) {
    segments.clear();
    for (const auto& [l, seg] : entries)
      if (l == lane) segments.push_back(seg);
    std::sort(segments.begin(), segments.end());
    segments.erase(std::unique(segments.begin(), segments.end()), segments.end());
    const PolylineProjection full = centerlines_[lane].project(p, segments);
    out.push_back({lane, full.s, full.lateral, 0.0});
  }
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
  // A polygon holding p is registered in p's own cell (its bounding box
  // holds p): look there first, which settles most queries.
  auto own = polygon_cells_.find(key(p.x, p.y));
  if (own != polygon_cells_.end())
    for (int poly : own->second)
      if (point_in_polygon(p, polygons_[poly])) return 0.0;
  double best = max_distance;
  std::vector<int> seen;
  for_cells_near(p, max_distance, [&](const Key& k) {
    auto it = polygon_cells_.find(k);
    if (it == polygon_cells_.end()) return;
    for (int poly : it->second) {
      if (std::find(seen.begin(), seen.end(), poly) != seen.end()) continue;
      seen.push_back(poly);
      best = std::min(best, point_polygon_boundary_distance(p, polygons_[poly]));
    }
  });
  return best;
}

}  // namespace awm
