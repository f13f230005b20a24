#include "scenario/scenario_checks.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "scenario/comfort.h"

namespace awm {

namespace {

using T = ScenarioType;

struct EgoFacts {
  double heading_change = 0.0;  // unwrapped, from the current step to the end
  double max_speed = 0.0, mean_speed = 0.0, min_speed = 1e9;
  int stopped_steps = 0;        // steps with speed < 0.3 m/s
  bool lateral_move = false;    // route contains a lane change
  bool signalised = false;      // route passes a signalised connector
  double max_abs_lat_accel = 0.0;
};

EgoFacts ego_facts(const Scene& s, bool with_lateral_accel) {
  EgoFacts f;
  const Agent& ego = s.ego();
  const int t0 = s.history_steps;
  double h = ego.states[t0].heading, total = 0.0;
  int n = 0;
  for (int t = t0; t < s.num_steps; ++t) {
    if (!ego.valid[t]) continue;
    f.heading_change += wrap_angle(ego.states[t].heading - h);
    h = ego.states[t].heading;
    const double v = ego.states[t].speed();
    f.max_speed = std::max(f.max_speed, v);
    f.min_speed = std::min(f.min_speed, v);
    total += v;
    ++n;
    f.stopped_steps += v < 0.3;
  }
  f.mean_speed = n ? total / n : 0.0;
  for (size_t k = 0; k + 1 < s.route.size(); ++k) {
    const Lane& a = s.map.lanes[s.route[k]];
    f.lateral_move = f.lateral_move || a.left == s.route[k + 1] || a.right == s.route[k + 1];
  }
  for (int32_t l : s.route)
    for (const TrafficLight& tl : s.traffic_lights) f.signalised = f.signalised || tl.lane == l;
  if (with_lateral_accel) {
    const ComfortSignals sig = comfort_signals(ego.states, s.dt);
    for (int t = t0; t < s.num_steps; ++t) f.max_abs_lat_accel = std::max(f.max_abs_lat_accel, std::abs(sig.lat_accel[t]));
  }
  return f;
}

// Agents matching `pred` ahead of the ego (x in its frame within [x0, x1],
// |y| < half_width) at step t.
template <class Pred>
int agents_ahead(const Scene& s, int t, double x0, double x1, double half_width, Pred pred) {
  const Agent& ego = s.ego();
  const Pose2 pose = ego.states[t].pose();
  int count = 0;
  for (size_t i = 1; i < s.agents.size(); ++i) {
    const Agent& a = s.agents[i];
    if (!a.valid[t] || !pred(a)) continue;
    const Vec2 p = pose.inverse_transform({a.states[t].x, a.states[t].y});
    count += p.x >= x0 && p.x <= x1 && std::abs(p.y) < half_width;
  }
  return count;
}

bool any_step(const Scene& s, int t0, const std::function<bool(int)>& f) {
  for (int t = t0; t < s.num_steps; ++t)
    if (f(t)) return true;
  return false;
}

}  // namespace

bool matches_scenario_type(const Scene& s, std::string* why) {
  const EgoFacts f = ego_facts(s, s.type == T::kHighLateralAcceleration);
  const int t0 = s.history_steps;
  const double deg = 180.0 / kPi;
  auto vehicles = [](const Agent& a) { return a.type == AgentType::kVehicle; };
  auto pedestrians = [](const Agent& a) { return a.type == AgentType::kPedestrian; };
  auto ego_speed = [&](int t) { return s.ego().states[t].speed(); };
  bool ok = true;
  std::string reason;
  auto require = [&](bool cond, const std::string& r) {
    if (ok && !cond) {
      ok = false;
      reason = r;
    }
  };
  switch (s.type) {
    case T::kFollowingLaneWithLead:
      require(agents_ahead(s, t0, 2.0, 50.0, 2.0, vehicles) > 0, "no lead vehicle within 50 m");
      require(f.mean_speed > 2.0, "ego is not driving");
      break;
    case T::kChangingLane:
      require(f.lateral_move, "ego never changes lanes");
      break;
    case T::kStartingLeftTurn:
      require(f.heading_change * deg > 45.0, "ego turns " + std::to_string(int(f.heading_change * deg)) + " deg, not left");
      break;
    case T::kStartingRightTurn:
      require(f.heading_change * deg < -45.0, "ego turns " + std::to_string(int(f.heading_change * deg)) + " deg, not right");
      break;
    case T::kStoppingWithLead:
      require(any_step(s, t0, [&](int t) { return ego_speed(t) < 0.5 && agents_ahead(s, t, 2.0, 20.0, 2.0, vehicles) > 0; }),
              "ego never stops behind a lead");
      break;
    case T::kStationaryInTraffic:
      require(f.stopped_steps >= 50, "ego stationary for less than 5 s");
      break;
    case T::kNearMultipleVehicles:
      require(agents_ahead(s, t0, -30.0, 30.0, 12.0, vehicles) >= 6, "fewer than 6 vehicles within 30 m");
      break;
    case T::kBehindLongVehicle:
      require(agents_ahead(s, t0, 2.0, 40.0, 2.0, [](const Agent& a) { return a.length > 8.0; }) > 0,
              "no long vehicle ahead");
      break;
    case T::kWaitingForPedestrianToCross:
    case T::kDualPedestrianChain:
      require(any_step(s, t0, [&](int t) { return ego_speed(t) < 2.0 && agents_ahead(s, t, 0.0, 25.0, 16.0, pedestrians) > 0; }),
              "ego never waits for a pedestrian");
      break;
    case T::kHighMagnitudeSpeed:
      require(f.max_speed > 20.0, "ego slower than 20 m/s");
      break;
    case T::kLowMagnitudeSpeed:
      require(f.mean_speed < 3.0 && f.mean_speed > 0.2, "ego mean speed not in (0.2, 3) m/s");
      break;
    case T::kHighLateralAcceleration:
      require(f.max_abs_lat_accel > 1.5, "ego lateral acceleration below 1.5 m/s^2");
      break;
    case T::kTraversingPickupDropoff:
      require(any_step(s, t0, [&](int t) {
                return agents_ahead(s, t, -5.0, 25.0, 6.0, [&](const Agent& a) { return a.type == AgentType::kVehicle && a.states[t].speed() < 0.1; }) > 0;
              }), "no stopped vehicles passed");
      require(f.mean_speed > 1.0, "ego is not driving");
      break;
    case T::kStartingStraightTrafficLightIntersectionTraversal:
      require(f.signalised, "route has no traffic light");
      require(std::abs(f.heading_change) * deg < 25.0, "ego turns");
      require(f.max_speed > 3.0, "ego does not traverse");
      break;
    case T::kLeftTurnYield:
    case T::kMediumLeftYield:
    case T::kRightTurnYield:
    case T::kMediumStraightYield:
      // Yield templates: the ego gives way (it may finish the turn after the log).
      require(f.min_speed < 2.0, "ego never slows below 2 m/s to yield");
      break;
    case T::kJaywalker:
    case T::kCloseStraightAssertive:
    case T::kCloseStraightCautious:
    case T::kCloseStraightMixed:
      require(any_step(s, t0, [&](int t) { return agents_ahead(s, t, 0.0, 40.0, 4.0, pedestrians) > 0; }),
              "no pedestrian crosses ahead of the ego");
      break;
    case T::kConstructionZone:
      require(f.lateral_move, "ego never leaves the closed lane");
      break;
    case T::kOvertake:
      require(f.lateral_move, "ego never pulls out to overtake");
      break;
    case T::kDenseLaneChanges:
    case T::kNudgeAroundParkedVehicle:
      break;
  }
  if (why) *why = reason;
  return ok;
}

}  // namespace awm
