// The lanes a trajectory drives through and its progress along a route, as
// nuplan-devkit's metrics derive them (metrics/utils/route_extractor.py and
// ego_progress_along_expert_route.py). The driving-direction, speed-limit and
// progress metrics of sim/nuplan_metrics.h stand on these.
#pragma once

#include <vector>

#include "scenario/map_index.h"

namespace awm {

/// Per sample, the route objects holding the point: one lane, or every lane
/// connector there (empty when off every lane).
using DrivenRoute = std::vector<std::vector<int>>;

/// nuPlan's get_route: per point, the previous sample's objects that still
/// hold it (with a single one, also its successors), else a fresh search (a
/// lane, else every connector; a connector within 5 m of the previous
/// sample's connectors is kept when the point lies among connectors or off
/// the lanes inside the drivable area), then remove_extra_lane_connectors
/// narrows runs of several connectors to the one the route continues from.
DrivenRoute driven_route(const MapIndex& map, const std::vector<Vec2>& points);

/// The roadblock a lane belongs to: its lane group (each connector is its
/// own).
int roadblock_of(const MapData& map, int lane);

/// nuPlan's route as a chain of roadblocks, each with the baseline (the
/// centreline of the first route object seen in it), from a driven route
/// with consecutive repeats removed (get_route_simplified,
/// get_route_baseline_roadblock_linkedlist).
struct RouteRoadblocks {
  std::vector<int> roadblock;  ///< roadblock ids, in route order
  std::vector<int> baseline;   ///< lane whose centreline is each roadblock's baseline
  bool empty() const { return roadblock.empty(); }
};
RouteRoadblocks route_roadblocks(const MapData& map, const DrivenRoute& route);

/// nuPlan's PerFrameProgressAlongRouteComputer: per point, the progress
/// along the route's baselines since the previous point (the first is 0).
/// In the current roadblock it is the change of the projection on its
/// baseline; on entering a later roadblock, the rest of the current baseline
/// plus the progress into the new one from the current baseline's end (and
/// across skipped roadblocks); a point in no later roadblock adds 0.
std::vector<double> progress_along_route(const MapIndex& map, const RouteRoadblocks& route,
                                         const std::vector<Vec2>& points);

}  // namespace awm
