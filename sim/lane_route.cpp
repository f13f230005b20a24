#include "sim/lane_route.h"

#include <algorithm>
#include <limits>

namespace awm {

namespace {

bool holds(const std::vector<LaneMatch>& here, int lane) {
  return std::any_of(here.begin(), here.end(), [&](const LaneMatch& m) { return m.lane == lane; });
}

bool contains(const std::vector<int>& v, int x) { return std::find(v.begin(), v.end(), x) != v.end(); }

// get_current_route_objects: the lane holding the point, else every
// connector holding it.
std::vector<int> route_objects_at(const MapData& m, const std::vector<LaneMatch>& here) {
  int lane = -1;
  double best = std::numeric_limits<double>::infinity();
  for (const LaneMatch& h : here)
    if (!m.lanes[h.lane].is_connector && std::abs(h.lateral) < best) {
      best = std::abs(h.lateral);
      lane = h.lane;
    }
  if (lane >= 0) return {lane};
  std::vector<int> connectors;
  for (const LaneMatch& h : here) connectors.push_back(h.lane);
  std::sort(connectors.begin(), connectors.end());
  return connectors;
}

// remove_extra_lane_connectors, from the last sample back. As nuplan-devkit
// has it, a run of several connectors just before a sample off every lane
// is emptied too (all() of nothing is true).
void remove_extra_lane_connectors(const MapData& m, DrivenRoute* route) {
  DrivenRoute& r = *route;
  const int n = static_cast<int>(r.size());
  for (int k = n - 2; k >= 0; --k) {
    const std::vector<int> original = r[k];
    if (original.size() <= 1) continue;
    const std::vector<int>& later = r[k + 1];
    if (original.size() > later.size() &&
        std::all_of(later.begin(), later.end(), [&](int l) { return contains(original, l); }))
      r[k] = later;
    if (!r[k + 1].empty() && !m.lanes[r[k + 1][0]].is_connector) {
      const std::vector<int32_t>& incoming = m.lanes[r[k + 1][0]].predecessors;
      std::vector<int> keep;
      for (int l : original)
        if (std::find(incoming.begin(), incoming.end(), l) != incoming.end()) keep.push_back(l);
      if (!keep.empty()) r[k] = keep;
    }
  }
}

}  // namespace

DrivenRoute driven_route(const MapIndex& map, const std::vector<Vec2>& points) {
  const MapData& m = map.map();
  DrivenRoute route;
  route.reserve(points.size());
  std::vector<int> cur;
  for (size_t i = 0; i < points.size(); ++i) {
    const Vec2& p = points[i];
    const std::vector<LaneMatch> here = map.lanes_containing(p);
    if (!cur.empty()) {
      std::vector<int> next;
      for (int l : cur)
        if (holds(here, l)) next.push_back(l);
      if (next.empty() && cur.size() == 1)
        for (int l : m.lanes[cur[0]].successors)
          if (holds(here, l)) next.push_back(l);
      cur = std::move(next);
    }
    if (cur.empty()) {
      cur = route_objects_at(m, here);
      const bool after_connector = i > 1 && !route.back().empty() && m.lanes[route.back()[0]].is_connector;
      const bool among_connectors = !cur.empty() && m.lanes[cur[0]].is_connector;
      if (after_connector && (among_connectors || (cur.empty() && map.distance_outside_drivable(p) == 0.0))) {
        std::vector<int> near;
        for (int l : route.back())
          if (map.centerlines()[l].project(p).distance - 0.5 * m.lanes[l].width < 5.0) near.push_back(l);
        if (!near.empty()) cur = near;
      }
    }
    route.push_back(cur);
  }
  remove_extra_lane_connectors(m, &route);
  return route;
}

int roadblock_of(const MapData& map, int lane) {
  const int group = map.lanes[lane].lane_group;
  return group >= 0 ? group : -2 - lane;
}

RouteRoadblocks route_roadblocks(const MapData& map, const DrivenRoute& route) {
  std::vector<const std::vector<int>*> simplified;
  for (const std::vector<int>& objs : route) {
    if (objs.empty()) continue;
    if (!simplified.empty()) {
      const std::vector<int>& last = *simplified.back();
      if (std::any_of(objs.begin(), objs.end(), [&](int l) { return contains(last, l); })) continue;
    }
    simplified.push_back(&objs);
  }
  RouteRoadblocks rb;
  for (const std::vector<int>* objs : simplified) {
    const int block = roadblock_of(map, objs->front());
    if (!rb.roadblock.empty() && rb.roadblock.back() == block) continue;
    rb.roadblock.push_back(block);
    rb.baseline.push_back(objs->front());
  }
  return rb;
}

std::vector<double> progress_along_route(const MapIndex& map, const RouteRoadblocks& route,
                                         const std::vector<Vec2>& points) {
  std::vector<double> progress;
  if (points.empty() || route.empty()) return std::vector<double>(points.size(), 0.0);
  const MapData& m = map.map();
  const int R = static_cast<int>(route.roadblock.size());
  auto baseline = [&](int k) -> const Polyline& { return map.centerlines()[route.baseline[k]]; };
  auto distance_to_start = [&](int k, const Vec2& p) { return baseline(k).project(p).s; };
  auto in_roadblock = [&](int k, const std::vector<LaneMatch>& here) {
    return std::any_of(here.begin(), here.end(),
                       [&](const LaneMatch& h) { return roadblock_of(m, h.lane) == route.roadblock[k]; });
  };
  int cur = 0;
  double prev_distance = distance_to_start(0, points[0]);
  progress.push_back(0.0);
  for (size_t i = 1; i < points.size(); ++i) {
    const Vec2& p = points[i];
    const std::vector<LaneMatch> here = map.lanes_containing(p);
    if (in_roadblock(cur, here)) {
      const double d = distance_to_start(cur, p);
      progress.push_back(d - prev_distance);
      prev_distance = d;
      continue;
    }
    // get_multi_block_progress: the later roadblocks one by one, counting
    // the baselines of those skipped, until one holds the point.
    double multi_block = 0.0, skipped_progress = 0.0;
    int next = cur + 1, skipped = -1;
    while (next < R) {
      if (in_roadblock(next, here)) {
        const Vec2 prev_last = baseline(cur).points().back();
        const double in_previous = baseline(cur).length() - prev_distance;
        cur = next;
        const double d = distance_to_start(cur, p);
        multi_block = in_previous + (d - distance_to_start(cur, prev_last)) + skipped_progress;
        prev_distance = d;
        break;
      }
      if (next + 1 >= R) break;
      const Vec2 prev_last = baseline(skipped >= 0 ? skipped : cur).points().back();
      skipped = next;
      const double skipped_start = distance_to_start(skipped, prev_last);
      ++next;
      skipped_progress += distance_to_start(skipped, baseline(next).points().front()) - skipped_start;
    }
    progress.push_back(multi_block);
  }
  return progress;
}

}  // namespace awm
