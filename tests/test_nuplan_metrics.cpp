// Hand-built cases with exact expected values for the nuPlan closed-loop
// score and each of its sub-metrics.
#include <gtest/gtest.h>

#include <cmath>

#include "sim/nuplan_metrics.h"

namespace awm {
namespace {

constexpr double kDt = 0.1;

// One 300 m lane eastbound (y = 0) and one westbound (y = 4), 4 m wide,
// speed limit 10 m/s, drivable area y in [-2, 6].
Scene road_scene(int steps) {
  Scene s;
  s.num_steps = steps;
  s.history_steps = 0;
  Lane east, west;
  for (int x = 0; x <= 300; x += 2) {
    east.centerline.push_back({float(x), 0.f});
    west.centerline.push_back({float(300 - x), 4.f});
  }
  east.left_boundary = east.right_boundary = east.centerline;
  west.left_boundary = west.right_boundary = west.centerline;
  east.width = west.width = 4.f;
  east.speed_limit = west.speed_limit = 10.f;
  s.map.lanes = {east, west};
  s.map.drivable_area = {{{0.f, -2.f}, {300.f, -2.f}, {300.f, 6.f}, {0.f, 6.f}}};
  Agent ego;
  ego.length = 4.f;
  ego.width = 2.f;
  s.agents.push_back(ego);
  return s;
}

// States at constant speed v along +x from x0 (heading h), [n].
std::vector<AgentState> drive(int n, double x0, double y, double v, double heading = 0.0) {
  std::vector<AgentState> out(n);
  for (int t = 0; t < n; ++t)
    out[t] = {float(x0 + std::cos(heading) * v * kDt * t), float(y + std::sin(heading) * v * kDt * t), float(heading),
              float(v * std::cos(heading)), float(v * std::sin(heading))};
  return out;
}

Agent agent_from(const std::vector<AgentState>& states, AgentType type = AgentType::kVehicle, float length = 4.f,
                 float width = 2.f) {
  Agent a;
  a.type = type;
  a.length = length;
  a.width = width;
  a.states = states;
  a.valid.assign(states.size(), 1);
  return a;
}

ScenarioMetrics run(Scene& s, const std::vector<AgentState>& expert, const std::vector<AgentState>& ego,
                    const std::vector<Agent>& others = {}) {
  s.agents[0].states = expert;
  s.agents[0].valid.assign(expert.size(), 1);
  s.num_steps = static_cast<int>(expert.size());
  const MapIndex index(s.map);
  return evaluate_scenario(s, index, 0, ego, others);
}

TEST(NuplanMetrics, ExpertReplayOnAnEmptyRoadScoresOne) {
  Scene s = road_scene(151);
  const auto log = drive(151, 10, 0, 8.0);
  const ScenarioMetrics m = run(s, log, log);
  EXPECT_DOUBLE_EQ(m.score, 1.0);
  EXPECT_NEAR(m.expert_progress_m, 120.0, 1e-3);
  EXPECT_NEAR(m.ego_progress_m, 120.0, 1e-3);
  EXPECT_TRUE(m.collisions.empty());
}

TEST(NuplanMetrics, ProgressRatioAndMakingProgress) {
  Scene s = road_scene(151);
  const auto expert = drive(151, 10, 0, 8.0);  // 120 m
  ScenarioMetrics half = run(s, expert, drive(151, 10, 0, 4.0));  // 60 m
  EXPECT_NEAR(half.progress, 0.5, 1e-4);
  EXPECT_DOUBLE_EQ(half.making_progress, 1.0);
  EXPECT_NEAR(half.score, (5 * 0.5 + 5 + 4 + 2) / 16.0, 1e-4);
  ScenarioMetrics slow = run(s, expert, drive(151, 10, 0, 1.2));  // 18 m: ratio 0.15 < 0.2
  EXPECT_NEAR(slow.progress, 0.15, 1e-4);
  EXPECT_DOUBLE_EQ(slow.making_progress, 0.0);
  EXPECT_DOUBLE_EQ(slow.score, 0.0);
  // Both below the 2 m floor: ratio 1.
  ScenarioMetrics parked = run(s, drive(151, 10, 0, 0.0), drive(151, 10, 0, 0.0));
  EXPECT_DOUBLE_EQ(parked.progress, 1.0);
}

TEST(NuplanMetrics, SpeedLimitScore) {
  Scene s = road_scene(151);
  const auto log = drive(151, 10, 0, 12.0);  // 2 m/s over for 15 s
  const ScenarioMetrics m = run(s, log, log);
  EXPECT_NEAR(m.overspeed_integral, 2.0 * 15.0, 1e-3);
  EXPECT_NEAR(m.speed_limit, 1.0 - 30.0 / (2.23 * 15.0), 1e-4);
  EXPECT_DOUBLE_EQ(run(s, drive(151, 10, 0, 10.0), drive(151, 10, 0, 10.0)).speed_limit, 1.0);
}

TEST(NuplanMetrics, ComfortBreaksOnHardBraking) {
  Scene s = road_scene(31);
  std::vector<AgentState> brake(31);
  for (int t = 0; t < 31; ++t) {
    const double tt = t * kDt;
    brake[t] = {float(10 + 20 * tt - 2.5 * tt * tt), 0.f, 0.f, float(20 - 5 * tt), 0.f};  // -5 m/s^2
  }
  const ScenarioMetrics m = run(s, brake, brake);
  EXPECT_DOUBLE_EQ(m.comfort, 0.0);
  EXPECT_NEAR(m.score, (5 + 5 + 4 * m.speed_limit + 0) / 16.0, 1e-9);
}

TEST(NuplanMetrics, TimeToCollisionAgainstAStoppedVehicle) {
  Scene s = road_scene(2);
  const auto ego = drive(2, 10, 0, 10.0);
  // The minimum over both steps counts: the ego moves 1 m between them. With
  // the stopped car's centre at 25 m, the bumper gap is 11 then 10 m at
  // 10 m/s, so the projected boxes first touch at 1.1 then 1.0 s: passes.
  const ScenarioMetrics ok = run(s, ego, ego, {agent_from(drive(2, 25.0, 0, 0.0))});
  EXPECT_NEAR(ok.min_ttc_s, 1.0, 1e-9);
  EXPECT_DOUBLE_EQ(ok.ttc, 1.0);
  // At 23.5 m: gaps 9.5 and 8.5 m, first overlaps at 1.0 and 0.9 s: fails.
  const ScenarioMetrics close = run(s, ego, ego, {agent_from(drive(2, 23.5, 0, 0.0))});
  EXPECT_NEAR(close.min_ttc_s, 0.9, 1e-9);
  EXPECT_DOUBLE_EQ(close.ttc, 0.0);
  // A stopped ego has no TTC; a vehicle behind does not count.
  const ScenarioMetrics stopped = run(s, ego, drive(2, 10, 0, 0.0), {agent_from(drive(2, 16.0, 0, 0.0))});
  EXPECT_DOUBLE_EQ(stopped.ttc, 1.0);
  const ScenarioMetrics behind = run(s, ego, ego, {agent_from(drive(2, 3.0, 0, 14.0))});
  EXPECT_DOUBLE_EQ(behind.ttc, 1.0);
}

TEST(NuplanMetrics, AtFaultCollisionClassification) {
  Scene s = road_scene(21);
  const auto ego = drive(21, 50, 0, 5.0);
  // Rear-ended while driving: active rear, not at fault.
  {
    const ScenarioMetrics m = run(s, ego, ego, {agent_from(drive(21, 40, 0, 10.0))});
    ASSERT_EQ(m.collisions.size(), 1u);
    EXPECT_EQ(m.collisions[0].type, CollisionType::kActiveRear);
    EXPECT_FALSE(m.collisions[0].at_fault);
    EXPECT_DOUBLE_EQ(m.no_at_fault_collisions, 1.0);
  }
  // Driving into a slower vehicle ahead: active front, at fault, score 0.
  {
    const ScenarioMetrics m = run(s, ego, ego, {agent_from(drive(21, 56, 0, 1.0))});
    ASSERT_EQ(m.collisions.size(), 1u);
    EXPECT_EQ(m.collisions[0].type, CollisionType::kActiveFront);
    EXPECT_TRUE(m.collisions[0].at_fault);
    EXPECT_EQ(m.at_fault_collisions[0], 1);
    EXPECT_DOUBLE_EQ(m.no_at_fault_collisions, 0.0);
    EXPECT_DOUBLE_EQ(m.ttc, 0.0);
    EXPECT_DOUBLE_EQ(m.score, 0.0);
  }
  // One static object: threshold 1, multiplier 1 - 1/2.
  {
    const ScenarioMetrics m = run(s, ego, ego, {agent_from(drive(21, 60, 0, 0.0), AgentType::kStatic, 0.5f, 0.5f)});
    ASSERT_EQ(m.collisions.size(), 1u);
    EXPECT_EQ(m.collisions[0].type, CollisionType::kStoppedTrack);
    EXPECT_EQ(m.collisions[0].cls, CollisionClass::kObject);
    EXPECT_DOUBLE_EQ(m.no_at_fault_collisions, 0.5);
  }
  // A stopped ego hit by anything is not at fault.
  {
    const auto still = drive(21, 50, 0, 0.0);
    const ScenarioMetrics m = run(s, still, still, {agent_from(drive(21, 58, 0, -5.0, 0.0))});
    ASSERT_EQ(m.collisions.size(), 1u);
    EXPECT_EQ(m.collisions[0].type, CollisionType::kStoppedEgo);
    EXPECT_FALSE(m.collisions[0].at_fault);
  }
  // Side contact: at fault only when the ego straddles two lanes.
  {
    // A 3 m westbound car beside the ego touches neither its front nor rear edge.
    const Agent side = agent_from(drive(21, 50, 2.9, 5.0, kPi), AgentType::kVehicle, 3.f, 2.f);
    const ScenarioMetrics in_lane = run(s, ego, drive(21, 50, 1.0, 5.0), {side});
    ASSERT_EQ(in_lane.collisions.size(), 1u);
    EXPECT_EQ(in_lane.collisions[0].type, CollisionType::kActiveLateral);
    EXPECT_FALSE(in_lane.collisions[0].at_fault);
    const Agent side2 = agent_from(drive(21, 50, 3.9, 5.0, kPi), AgentType::kVehicle, 3.f, 2.f);
    const ScenarioMetrics straddling = run(s, ego, drive(21, 50, 2.0, 5.0), {side2});
    ASSERT_EQ(straddling.collisions.size(), 1u);
    EXPECT_EQ(straddling.collisions[0].type, CollisionType::kActiveLateral);
    EXPECT_TRUE(straddling.collisions[0].at_fault);
  }
}

TEST(NuplanMetrics, DrivingDirectionThresholds) {
  Scene s = road_scene(31);
  const auto expert = drive(31, 100, 0, 5.0);
  // Reversing along the eastbound lane at 2.5 m/s: 2.5 m per 1 s window.
  const ScenarioMetrics half = run(s, expert, drive(31, 100, 0, -2.5));
  EXPECT_NEAR(half.max_wrong_way_m, 2.5, 1e-3);
  EXPECT_DOUBLE_EQ(half.driving_direction_compliance, 0.5);
  const ScenarioMetrics zero = run(s, expert, drive(31, 100, 0, -7.0));
  EXPECT_DOUBLE_EQ(zero.driving_direction_compliance, 0.0);
  const ScenarioMetrics slow = run(s, expert, drive(31, 100, 0, -1.5));
  EXPECT_DOUBLE_EQ(slow.driving_direction_compliance, 1.0);
}

TEST(NuplanMetrics, DrivableAreaTolerance) {
  Scene s = road_scene(11);
  const auto expert = drive(11, 50, 0, 5.0);
  // Right edge of the ego at y = -2.2: 0.2 m out, within the 0.3 m tolerance.
  EXPECT_DOUBLE_EQ(run(s, expert, drive(11, 50, -1.2, 5.0)).drivable_area_compliance, 1.0);
  const ScenarioMetrics out = run(s, expert, drive(11, 50, -1.5, 5.0));
  EXPECT_NEAR(out.max_offroad_m, 0.5, 1e-4);
  EXPECT_DOUBLE_EQ(out.drivable_area_compliance, 0.0);
  EXPECT_DOUBLE_EQ(out.score, 0.0);
}

TEST(NuplanMetrics, SplitScoreIsTheMeanOverScenariosAsNuplanWeightsTypes) {
  std::vector<ScenarioResult> r(3);
  r[0].type = r[1].type = ScenarioType::kChangingLane;
  r[2].type = ScenarioType::kJaywalker;
  r[0].metrics.score = 1.0;
  r[1].metrics.score = 0.0;
  r[2].metrics.score = 1.0;
  r[1].metrics.ttc = 0.0;
  const SplitSummary s = summarize_split(r);
  // nuPlan: sum over types of (type mean x type count) / scenarios.
  EXPECT_DOUBLE_EQ(s.score, 100.0 * (0.5 * 2 + 1.0 * 1) / 3.0);
  EXPECT_DOUBLE_EQ(s.ttc, 100.0 * 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(s.type_mean_score, 100.0 * (0.5 + 1.0) / 2.0);
  EXPECT_DOUBLE_EQ(s.type_score[static_cast<int>(ScenarioType::kChangingLane)], 50.0);
  EXPECT_EQ(s.scenarios, 3);
}

}  // namespace
}  // namespace awm

namespace awm {
namespace {

TEST(NuplanMetrics, RearEndersFromTheSideAndLaneSeams) {
  // An agent whose centre is behind the ego's rear axle that clips its side:
  // rear collision, not at fault (nuPlan checks this before the front edge).
  Scene s = road_scene(21);
  const auto ego = drive(21, 50, 0, 5.0);
  const Agent clipper = agent_from(drive(21, 47.0, 1.9, 8.0), AgentType::kVehicle, 4.f, 2.f);
  const ScenarioMetrics m = run(s, ego, drive(21, 50, 0.0, 5.0), {clipper});
  ASSERT_EQ(m.collisions.size(), 1u);
  EXPECT_EQ(m.collisions[0].type, CollisionType::kActiveRear);
  EXPECT_FALSE(m.collisions[0].at_fault);

  // A side contact while the ego spans two consecutive pieces of one lane
  // is not a lane change: not at fault.
  Scene seam = road_scene(21);
  Lane first = seam.map.lanes[0], second = seam.map.lanes[0];
  first.centerline.clear();
  second.centerline.clear();
  for (const Vec2f& p : seam.map.lanes[0].centerline) (p.x <= 50.f ? first : second).centerline.push_back(p);
  second.centerline.insert(second.centerline.begin(), first.centerline.back());
  first.left_boundary = first.right_boundary = first.centerline;
  second.left_boundary = second.right_boundary = second.centerline;
  first.successors = {2};
  second.predecessors = {0};
  seam.map.lanes = {first, seam.map.lanes[1], second};
  const Agent side = agent_from(drive(21, 50, 2.9, 5.0, kPi), AgentType::kVehicle, 3.f, 2.f);
  const ScenarioMetrics at_seam = run(seam, ego, drive(21, 50, 1.0, 5.0), {side});
  ASSERT_EQ(at_seam.collisions.size(), 1u);
  EXPECT_EQ(at_seam.collisions[0].type, CollisionType::kActiveLateral);
  EXPECT_FALSE(at_seam.collisions[0].at_fault);
}

}  // namespace
}  // namespace awm

namespace awm {
namespace {

TEST(NuplanMetrics, DrivingDirectionUsesNetProgress) {
  // Back 1.5 m then forward again within a second: the net backward progress
  // over any 1 s window stays small, so no violation even though 3 m were
  // driven backwards over the run.
  Scene s = road_scene(41);
  std::vector<AgentState> wobble(41);
  for (int t = 0; t < 41; ++t) {
    const double phase = std::fmod(t * kDt, 1.0);
    const double v = phase < 0.5 ? -3.0 : 3.0;
    const double x = 100.0 - 3.0 * (phase < 0.5 ? phase : 1.0 - phase);
    wobble[t] = {float(x), 0.f, 0.f, float(v), 0.f};
  }
  const ScenarioMetrics m = run(s, drive(41, 100, 0, 5.0), wobble);
  EXPECT_LT(m.max_wrong_way_m, 2.0);
  EXPECT_DOUBLE_EQ(m.driving_direction_compliance, 1.0);
}

}  // namespace
}  // namespace awm
