// nuPlan's classification of a contact between the ego and another agent
// (nuplan-devkit's no_ego_at_fault_collisions), shared by the token
// rollout's per-step reward and the closed-loop metric.
#pragma once

#include <cmath>
#include <cstdint>

#include "core/geometry.h"
#include "scenario/map_index.h"
#include "scenario/scene.h"

namespace awm {

/// Speeds at or below which a party of a contact counts as standing still, m/s.
constexpr double kCollisionStoppedSpeed = 0.05;

/// An agent whose centre lies more than this far from the ego's heading,
/// seen from its rear axle, is behind it (nuplan-devkit's 150 degrees), rad.
constexpr double kRearContactAngle = 150.0 * M_PI / 180.0;

/// How a collision between the ego and an agent is classified (nuPlan).
enum class CollisionType : uint8_t {
  kStoppedEgo,     ///< ego (nearly) stopped: not at fault
  kStoppedTrack,   ///< the agent stood still or is an object: at fault
  kActiveFront,    ///< the agent touches the ego's front edge: at fault
  kActiveRear,     ///< the agent's centre is behind the ego (kRearContactAngle): not at fault
  kActiveLateral,  ///< side contact: at fault when the ego straddles lanes or is off its lane
};
const char* collision_type_name(CollisionType t);

/// Whether one lane holds all four corners of `box`, a lane's successors and
/// predecessors counting as the same lane (at a seam the front and rear
/// corners sit on consecutive lanes): nuPlan's "in common or connected route
/// objects". False while straddling lanes or off every lane.
bool corners_share_lane(const MapIndex& map, const OrientedBox& box);

/// nuPlan's classification of a contact between the ego and an agent, in
/// nuPlan's order (stopped ego, stopped track, rear, front, lateral);
/// `at_fault` receives whether the ego is to blame. Speeds at or below
/// `stopped_speed` count as standing still.
CollisionType classify_collision(const MapIndex& map, const OrientedBox& ego, double ego_speed,
                                 const OrientedBox& agent, AgentType agent_type, double agent_speed,
                                 double stopped_speed, bool* at_fault);

}  // namespace awm
