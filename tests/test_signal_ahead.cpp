#include <gtest/gtest.h>

#include <cmath>

#include "scenario/signal_ahead.h"

namespace awm {
namespace {

std::vector<Vec2f> line(Vec2f a, Vec2f b) {
  std::vector<Vec2f> out;
  const int n = static_cast<int>(std::ceil(std::hypot(b.x - a.x, b.y - a.y) / 2.0));
  for (int i = 0; i <= n; ++i) out.push_back({a.x + (b.x - a.x) * i / n, a.y + (b.y - a.y) * i / n});
  return out;
}

Lane lane(std::vector<Vec2f> centerline, std::vector<int32_t> successors, bool connector = false) {
  Lane l;
  l.centerline = std::move(centerline);
  l.successors = std::move(successors);
  l.is_connector = connector;
  return l;
}

// Lane 5 (-40..0) feeds the approach lane 0 (0..50 m along x), which ends at
// two signalised connectors: 1 straight on to lane 3, 2 a left quarter
// circle. Lane 4 runs parallel, 50 m away, without signals. Connector 1 is
// green for steps 0-9 and red after; connector 2 is red throughout.
Scene junction() {
  Scene s;
  std::vector<Vec2f> arc;
  for (int i = 0; i <= 8; ++i) {
    const double th = 0.5 * M_PI * i / 8;
    arc.push_back({float(50 + 10 * std::sin(th)), float(10 - 10 * std::cos(th))});
  }
  s.map.lanes = {lane(line({0, 0}, {50, 0}), {1, 2}),  lane(line({50, 0}, {70, 0}), {3}, true),
                 lane(arc, {}, true),                  lane(line({70, 0}, {120, 0}), {}),
                 lane(line({0, 50}, {100, 50}), {}),   lane(line({-40, 0}, {0, 0}), {0})};
  TrafficLight straight{1, std::vector<uint8_t>(20, uint8_t(TrafficLightStatus::kGreen))};
  for (int t = 10; t < 20; ++t) straight.status[t] = uint8_t(TrafficLightStatus::kRed);
  s.traffic_lights = {straight, TrafficLight{2, std::vector<uint8_t>(20, uint8_t(TrafficLightStatus::kRed))}};
  s.route = {5, 0, 2};
  return s;
}

constexpr int kGreen = 1 + int(TrafficLightStatus::kGreen), kRed = 1 + int(TrafficLightStatus::kRed);

TEST(SignalLocator, ReportsTheNextConnectorsStateAndDistance) {
  const Scene s = junction();
  const SignalLocator signals(s);
  // Others take the straightest connector: green, then red from step 10.
  SignalAhead a = signals.at(Pose2(20, 0, 0), 5, false);
  EXPECT_EQ(a.status, kGreen);
  EXPECT_NEAR(a.distance, 30.0, 1e-6);
  EXPECT_EQ(signals.at(Pose2(20, 0, 0), 15, false).status, kRed);
  // The ego follows its route into the left turn, red at every step.
  a = signals.at(Pose2(20, 0, 0), 5, true);
  EXPECT_EQ(a.status, kRed);
  EXPECT_NEAR(a.distance, 30.0, 1e-6);
  EXPECT_NEAR(signals.at(Pose2(49.5, 0.1, 0), 5, true).distance, 0.5, 1e-6);
  // Steps past the schedule hold its last state.
  EXPECT_EQ(signals.at(Pose2(20, 0, 0), 500, false).status, kRed);
}

TEST(SignalLocator, NoneInsideTheJunctionOffSignalledLanesAndBeyondReach) {
  const Scene s = junction();
  const SignalLocator signals(s);
  EXPECT_EQ(signals.at(Pose2(60, 0, 0), 5, false), SignalAhead{});       // 10 m into connector 1
  EXPECT_EQ(signals.at(Pose2(50.5, 0, 0), 5, false).status, kGreen);    // at its entry
  EXPECT_EQ(signals.at(Pose2(20, 50, 0), 5, false), SignalAhead{});      // lane 4
  EXPECT_EQ(signals.at(Pose2(100, 0, 0), 5, false), SignalAhead{});      // past the junction
  EXPECT_EQ(signals.at(Pose2(20, 30, 0), 5, false), SignalAhead{});      // on no lane
  // Two lanes back: 30 + 50 m, beyond the default 60 m, within 100 m.
  EXPECT_EQ(signals.at(Pose2(-30, 0, 0), 5, false), SignalAhead{});
  const SignalLocator far(s, 100.0);
  const SignalAhead a = far.at(Pose2(-30, 0, 0), 5, false);
  EXPECT_EQ(a.status, kGreen);
  EXPECT_NEAR(a.distance, 80.0, 1e-6);
  EXPECT_EQ(SignalLocator(s, 25.0).at(Pose2(20, 0, 0), 5, false), SignalAhead{});
  Scene unsignalled = s;
  unsignalled.traffic_lights.clear();
  EXPECT_EQ(SignalLocator(unsignalled).at(Pose2(20, 0, 0), 5, true), SignalAhead{});
}

TEST(SignalLocator, LaneFrameGivesThePlaceOnTheLaneAndItsTurnAhead) {
  const Scene s = junction();
  const SignalLocator lanes(s);
  // 1 m left of lane 0, 0.1 rad off its direction, 5 m before the junction:
  // 10 m ahead lies 5 m into the next lane (the left arc on the route, whose
  // direction there is about 5 / 10 rad; straight on for the others), 30 m
  // ahead the end of the arc (pi / 2) or the straight lane 3.
  const LaneFrame route = lanes.lane_at(Pose2(45, 1, 0.1), true);
  ASSERT_TRUE(route.on_lane);
  EXPECT_NEAR(route.lateral, 1.0, 1e-6);
  EXPECT_NEAR(route.heading_error, 0.1, 1e-6);
  EXPECT_NEAR(route.turn_near, 0.5 - 0.1, 0.05);
  EXPECT_NEAR(route.turn_far, M_PI / 2 - 0.1, 0.1);
  const LaneFrame straight = lanes.lane_at(Pose2(45, 1, 0.1), false);
  EXPECT_NEAR(straight.turn_near, -0.1, 1e-6);
  EXPECT_NEAR(straight.turn_far, -0.1, 1e-6);
  EXPECT_NEAR(straight.lateral, 1.0, 1e-6);
  // Turns are relative to the agent's heading; off every lane there is none.
  EXPECT_NEAR(lanes.lane_at(Pose2(45, 1, -0.2), true).turn_near - route.turn_near, 0.3, 1e-6);
  EXPECT_EQ(lanes.lane_at(Pose2(20, 30, 0), true), LaneFrame{});
  // A map without signals still has lanes.
  Scene unsignalled = s;
  unsignalled.traffic_lights.clear();
  EXPECT_EQ(SignalLocator(unsignalled).lane_at(Pose2(45, 1, 0.1), true), route);
}

TEST(SignalLocator, ReadGivesBothFromOneLookup) {
  // read() is at() and lane_at() of the same pose: on the approach, inside
  // the junction, on the unsignalled lane, off every lane, and on a map
  // without signals.
  const Scene s = junction();
  Scene unsignalled = s;
  unsignalled.traffic_lights.clear();
  const SignalLocator signals(s), none(unsignalled);
  const std::vector<Pose2> poses = {Pose2(10, 0, 0),   Pose2(45, 1, 0.1), Pose2(55, 0, 0),
                                    Pose2(40, 50, 0),  Pose2(20, 30, 0),  Pose2(-20, 0.5, 0)};
  for (const Pose2& p : poses)
    for (int step : {0, 12})
      for (bool route : {true, false})
        for (const SignalLocator* l : {&signals, &none}) {
          const auto [signal, lane] = l->read(p, step, route);
          EXPECT_EQ(signal, l->at(p, step, route)) << p.x << " " << p.y << " step " << step;
          EXPECT_EQ(lane, l->lane_at(p, route)) << p.x << " " << p.y;
        }
  EXPECT_EQ(signals.read(Pose2(45, 1, 0.1), 12, false).first.status, kRed);  // so the loop compares states that differ
  EXPECT_TRUE(signals.read(Pose2(45, 1, 0.1), 12, false).second.on_lane);
}

}  // namespace
}  // namespace awm
