// Spatial queries on a scene's map: which lane a pose is on, whether a point
// is in the drivable area, speed limits. A uniform grid over lane segments
// and polygon boxes keeps every query O(1) in the map size.
#pragma once

#include <unordered_map>
#include <vector>

#include "core/geometry.h"
#include "scenario/scene.h"

namespace awm {

/// A point's place on one lane.
struct LaneMatch {
  int lane = -1;
  double s = 0.0;        ///< arc length along the lane
  double lateral = 0.0;  ///< left positive
  double heading_error = 0.0;  ///< pose heading minus lane direction, wrapped
};

class MapIndex {
 public:
  explicit MapIndex(const MapData& map, double cell = 10.0);

  /// The lane best matching the pose: within half its width (plus `slack`),
  /// preferring a heading within 90 degrees of the lane's direction, then the
  /// smallest lateral offset. lane = -1 when no lane is near.
  LaneMatch locate(const Pose2& pose, double slack = 0.5) const;
  /// Every lane whose centerline is within half its width (plus `slack`).
  std::vector<LaneMatch> lanes_at(const Vec2& p, double slack = 0.0) const;
  /// The lanes whose polygon holds p: lanes_at without the round caps
  /// beyond either end of the centreline (nuPlan's contains_point).
  std::vector<LaneMatch> lanes_containing(const Vec2& p) const;
  /// The road ahead of `from` on lane m.lane: `from`, the lane's points past
  /// m.s, then its first successor's points (how agents are forecast).
  Polyline path_ahead(const Vec2& from, const LaneMatch& m) const;
  /// Distance from p to the drivable area: 0 inside, else to the nearest
  /// polygon boundary (capped at `max_distance`).
  double distance_outside_drivable(const Vec2& p, double max_distance = 10.0) const;

  const std::vector<Polyline>& centerlines() const { return centerlines_; }
  const MapData& map() const { return *map_; }

 private:
  struct Key {
    int64_t x, y;
    bool operator==(const Key& o) const { return x == o.x && y == o.y; }
  };
  struct KeyHash {
    size_t operator()(const Key& k) const { return std::hash<int64_t>()(k.x * 73856093 ^ k.y * 19349663); }
  };
  Key key(double x, double y) const;
  template <class F>
  void for_cells_near(const Vec2& p, double radius, F&& f) const;

  const MapData* map_;
  double cell_;
  double max_half_width_ = 0.0;  ///< of every lane
  std::vector<Polyline> centerlines_;
  std::vector<std::vector<Vec2>> polygons_;
  std::unordered_map<Key, std::vector<std::pair<int, int>>, KeyHash> lane_cells_;  ///< (lane, segment)
  std::unordered_map<Key, std::vector<int>, KeyHash> polygon_cells_;
};

}  // namespace awm
