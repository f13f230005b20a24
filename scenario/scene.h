// The scene model: everything one driving scenario holds (DESIGN.md 3, 4.1).
// A nuPlan-like map (lanes with centerline and boundaries, lane connectors,
// crosswalks, drivable area), agents with 10 Hz states and validity (index 0
// is the ego with its expert log), the ego route and goal, per-connector
// traffic-light states, the scenario type and split.
//
// Storage is float32 so a scene round-trips through HDF5 bit-exactly; use
// `to_vec2` / `pose_at` to compute in double.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "core/geometry.h"

namespace awm {

struct Vec2f {
  float x = 0.f;
  float y = 0.f;
  bool operator==(const Vec2f& o) const { return x == o.x && y == o.y; }
};

inline Vec2 to_vec2(const Vec2f& p) { return {p.x, p.y}; }
inline Vec2f to_vec2f(const Vec2& p) { return {static_cast<float>(p.x), static_cast<float>(p.y)}; }
std::vector<Vec2> to_vec2(const std::vector<Vec2f>& pts);
std::vector<Vec2f> to_vec2f(const std::vector<Vec2>& pts);

enum class AgentType : uint8_t { kVehicle = 0, kPedestrian = 1, kCyclist = 2, kStatic = 3 };
constexpr int kNumAgentTypes = 4;
const char* agent_type_name(AgentType t);

/// One agent state in the scene's global frame: metres, radians, m/s.
struct AgentState {
  float x = 0.f;
  float y = 0.f;
  float heading = 0.f;
  float vx = 0.f;
  float vy = 0.f;
  bool operator==(const AgentState& o) const {
    return x == o.x && y == o.y && heading == o.heading && vx == o.vx && vy == o.vy;
  }
  Pose2 pose() const { return {x, y, heading}; }
  double speed() const { return std::sqrt(double(vx) * vx + double(vy) * vy); }
};

/// A lane or (is_connector) a lane connector through an intersection. Links
/// are indices into MapData::lanes, -1 for none.
struct Lane {
  std::vector<Vec2f> centerline;      ///< resampled, in the direction of travel
  std::vector<Vec2f> left_boundary;   ///< same direction as the centerline
  std::vector<Vec2f> right_boundary;
  float width = 3.5f;
  float speed_limit = 13.9f;          ///< m/s
  int32_t left = -1;                  ///< adjacent lane, same direction, to the left
  int32_t right = -1;
  int32_t lane_group = -1;            ///< lanes side by side on one road segment
  bool is_connector = false;
  std::vector<int32_t> successors;
  std::vector<int32_t> predecessors;
  bool operator==(const Lane& o) const;
};

struct Crosswalk {
  std::vector<Vec2f> polygon;  ///< counter-clockwise
  bool operator==(const Crosswalk& o) const { return polygon == o.polygon; }
};

struct MapData {
  std::vector<Lane> lanes;
  std::vector<Crosswalk> crosswalks;
  /// Union of these polygons is the drivable area (road segments and
  /// intersections), each counter-clockwise.
  std::vector<std::vector<Vec2f>> drivable_area;
  bool operator==(const MapData& o) const {
    return lanes == o.lanes && crosswalks == o.crosswalks && drivable_area == o.drivable_area;
  }
};

struct Agent {
  AgentType type = AgentType::kVehicle;
  float length = 4.5f;
  float width = 1.9f;
  std::vector<AgentState> states;  ///< [num_steps]
  std::vector<uint8_t> valid;      ///< [num_steps], 1 where the state is observed
  bool operator==(const Agent& o) const {
    return type == o.type && length == o.length && width == o.width && states == o.states &&
           valid == o.valid;
  }
  OrientedBox box_at(int t) const {
    const AgentState& s = states[t];
    return {{s.x, s.y}, s.heading, length, width};
  }
};

/// The ego's rear axle lies this far behind its box centre: nuplan-devkit's
/// vehicle (get_pacifica_parameters, rear_axle_to_center), metres. nuPlan's
/// comfort, TTC and at-fault rules measure from it.
constexpr double kRearAxleToCenter = 1.461;

/// The ego's rear axle: `kRearAxleToCenter` behind the centre of `box`.
inline Vec2 rear_axle(const OrientedBox& box) {
  return box.center - unit_from_angle(box.heading) * kRearAxleToCenter;
}

/// Angle in [0, pi] between the heading of `box` and the direction from its
/// rear axle to `p` (nuplan-devkit's arccos of the normalised dot product;
/// 0 when p is the rear axle itself).
inline double angle_from_rear_axle(const OrientedBox& box, const Vec2& p) {
  const Vec2 d = p - rear_axle(box);
  const double n = d.norm();
  if (n <= 0.0) return 0.0;
  return std::acos(std::clamp(d.dot(unit_from_angle(box.heading)) / n, -1.0, 1.0));
}

enum class TrafficLightStatus : uint8_t { kGreen = 0, kYellow = 1, kRed = 2, kUnknown = 3 };

/// The signal that governs one lane connector, per step.
struct TrafficLight {
  int32_t lane = -1;
  std::vector<uint8_t> status;  ///< [num_steps] TrafficLightStatus
  bool operator==(const TrafficLight& o) const { return lane == o.lane && status == o.status; }
};

/// Scenario types: nuPlan's 14 Val14/Test14 types, then the InterPlan-style
/// long-tail templates (DESIGN.md 4.1).
enum class ScenarioType : uint8_t {
  kFollowingLaneWithLead = 0,
  kChangingLane,
  kStartingLeftTurn,
  kStartingRightTurn,
  kStoppingWithLead,
  kStationaryInTraffic,
  kNearMultipleVehicles,
  kBehindLongVehicle,
  kWaitingForPedestrianToCross,
  kHighMagnitudeSpeed,
  kLowMagnitudeSpeed,
  kHighLateralAcceleration,
  kTraversingPickupDropoff,
  kStartingStraightTrafficLightIntersectionTraversal,
  // InterPlan-style long tail.
  kCloseStraightAssertive,
  kCloseStraightCautious,
  kCloseStraightMixed,
  kDualPedestrianChain,
  kLeftTurnYield,
  kMediumLeftYield,
  kMediumStraightYield,
  kRightTurnYield,
  kDenseLaneChanges,
  kJaywalker,
  kConstructionZone,
  kNudgeAroundParkedVehicle,
  kOvertake,
};
constexpr int kNumScenarioTypes = 27;
constexpr int kNumNuplanScenarioTypes = 14;
const char* scenario_type_name(ScenarioType t);
/// Throws std::invalid_argument naming `name` and listing the valid ones.
ScenarioType scenario_type_from_name(const std::string& name);
inline bool is_long_tail(ScenarioType t) { return static_cast<int>(t) >= kNumNuplanScenarioTypes; }

enum class Split : uint8_t {
  kTrain = 0,
  kVal14,
  kTest14Random,
  kTest14HardPool,
  kTest14Hard,
  kInterplan,
};
constexpr int kNumSplits = 6;
const char* split_name(Split s);
/// Throws std::invalid_argument naming `name` and listing the valid ones.
Split split_from_name(const std::string& name);

/// One driving scenario.
struct Scene {
  uint64_t seed = 0;             ///< generator seed; identifies the scene
  ScenarioType type = ScenarioType::kFollowingLaneWithLead;
  Split split = Split::kTrain;
  float dt = 0.1f;
  int32_t num_steps = 0;         ///< log length (200 = 20 s)
  int32_t history_steps = 20;    ///< closed-loop simulation starts at this step
  MapData map;
  std::vector<Agent> agents;     ///< agents[0] is the ego, its states the expert log
  std::vector<int32_t> route;    ///< ego lane sequence (indices into map.lanes)
  Vec2f goal;
  std::vector<TrafficLight> traffic_lights;

  bool operator==(const Scene& o) const;
  const Agent& ego() const { return agents.front(); }
};

/// The ego (0) and up to max_agents - 1 other moving agents (not static
/// objects), nearest to the ego at the history end (agents that appear
/// later: where they first appear), nearest first.
std::vector<int> agents_nearest_ego(const Scene& scene, int max_agents);

/// `scene` holding only agents_nearest_ego (in that order) and every static
/// object after them: what a token-model rollout of bounded width needs
/// (collisions with static objects still count). Pass an rvalue to avoid
/// copying the agents that are dropped.
Scene with_nearest_agents(Scene scene, int max_agents);

}  // namespace awm
