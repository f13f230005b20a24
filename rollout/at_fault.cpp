#include "rollout/at_fault.h"

#include <algorithm>
#include <array>
#include <set>

namespace awm {

bool corners_share_lane(const MapIndex& map, const OrientedBox& ego) {
  Vec2 c[4];
  ego.corners(c);
  std::array<std::set<int>, 4> here;
  for (int i = 0; i < 4; ++i)
    for (const LaneMatch& m : map.lanes_containing(c[i])) here[i].insert(m.lane);
  const auto& lanes = map.map().lanes;
  auto same_or_linked = [&](int a, int b) {
    if (a == b) return true;
    const auto& s = lanes[a].successors;
    const auto& p = lanes[a].predecessors;
    return std::find(s.begin(), s.end(), b) != s.end() || std::find(p.begin(), p.end(), b) != p.end();
  };
  for (int i = 0; i < 4; ++i)
    for (int l : here[i]) {
      bool holds_all = true;
      for (int k = 0; k < 4 && holds_all; ++k)
        holds_all = std::any_of(here[k].begin(), here[k].end(), [&](int m) { return same_or_linked(l, m); });
      if (holds_all) return true;
    }
  return false;
}

const char* collision_type_name(CollisionType t) {
  switch (t) {
    case CollisionType::kStoppedEgo: return "stopped_ego";
    case CollisionType::kStoppedTrack: return "stopped_track";
    case CollisionType::kActiveFront: return "active_front";
    case CollisionType::kActiveRear: return "active_rear";
    case CollisionType::kActiveLateral: return "active_lateral";
  }
  return "invalid";
}

CollisionType classify_collision(const MapIndex& map, const OrientedBox& ego, double ego_speed,
                                 const OrientedBox& agent, AgentType agent_type, double agent_speed,
                                 double stopped_speed, bool* at_fault) {
  *at_fault = false;
  if (ego_speed <= stopped_speed) return CollisionType::kStoppedEgo;
  if (agent_type == AgentType::kStatic || agent_speed <= stopped_speed) {
    *at_fault = true;
    return CollisionType::kStoppedTrack;
  }
  // nuPlan's order: an agent whose centre lies more than 150 degrees from
  // the heading, seen from the ego's rear axle, ran into the ego.
  if (angle_from_rear_axle(ego, agent.center) > kRearContactAngle) return CollisionType::kActiveRear;
  Vec2 c[4];
  ego.corners(c);
  if (segment_hits_box(c[0], c[3], agent)) {  // front-left to front-right
    *at_fault = true;
    return CollisionType::kActiveFront;
  }
  *at_fault = !corners_share_lane(map, ego);
  return CollisionType::kActiveLateral;
}

}  // namespace awm
