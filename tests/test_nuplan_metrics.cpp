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

// Splits road_scene's eastbound lane at x into two consecutive pieces:
// lane 0 up to x, lane 2 from x on (sharing the point at x), linked.
void split_eastbound_lane(Scene* s, float x) {
  Lane first = s->map.lanes[0], second = s->map.lanes[0];
  first.centerline.clear();
  second.centerline.clear();
  for (const Vec2f& p : s->map.lanes[0].centerline) (p.x <= x ? first : second).centerline.push_back(p);
  second.centerline.insert(second.centerline.begin(), first.centerline.back());
  first.left_boundary = first.right_boundary = first.centerline;
  second.left_boundary = second.right_boundary = second.centerline;
  first.successors = {2};
  second.predecessors = {0};
  s->map.lanes = {first, s->map.lanes[1], second};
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
                    const std::vector<Agent>& others = {}, const MetricOptions& options = {}) {
  s.agents[0].states = expert;
  s.agents[0].valid.assign(expert.size(), 1);
  s.num_steps = static_cast<int>(expert.size());
  const MapIndex index(s.map);
  return evaluate_scenario(s, index, 0, ego, others, options);
}

MetricOptions scoring_the_final_state() {
  MetricOptions o;
  o.score_final_state = true;
  return o;
}

TEST(NuplanMetrics, ExpertReplayMissesOnlyTheLastStepOfProgress) {
  // nuPlan scores 150 of the 151 states (its history leaves the last
  // iteration out) against the expert's whole 151-state trajectory: 149
  // steps of 0.8 m against 150.
  Scene s = road_scene(151);
  const auto log = drive(151, 10, 0, 8.0);
  const ScenarioMetrics m = run(s, log, log);
  EXPECT_NEAR(m.expert_progress_m, 120.0, 1e-3);
  EXPECT_NEAR(m.ego_progress_m, 119.2, 1e-3);
  EXPECT_NEAR(m.progress, 119.2 / 120.0, 1e-5);
  EXPECT_NEAR(m.score, (5.0 * 119.2 / 120.0 + 5 + 4 + 2) / 16.0, 1e-5);
  EXPECT_TRUE(m.collisions.empty());
  // Scoring all 151 states as well: a perfect score.
  const ScenarioMetrics all = run(s, log, log, {}, scoring_the_final_state());
  EXPECT_NEAR(all.ego_progress_m, 120.0, 1e-3);
  EXPECT_DOUBLE_EQ(all.score, 1.0);
}

TEST(NuplanMetrics, FinalStateIsNotScored) {
  // A stopped car the ego reaches only in its last state.
  Scene s = road_scene(21);
  const auto ego = drive(21, 10, 0, 5.0);  // front bumper at 12 + 0.5 t
  const Agent parked = agent_from(drive(21, 23.9, 0, 0.0));  // rear at 21.9: touched at t = 20 only
  EXPECT_TRUE(run(s, ego, ego, {parked}).collisions.empty());
  const ScenarioMetrics all = run(s, ego, ego, {parked}, scoring_the_final_state());
  ASSERT_EQ(all.collisions.size(), 1u);
  EXPECT_EQ(all.collisions[0].step, 20);
  EXPECT_DOUBLE_EQ(all.score, 0.0);
}

TEST(NuplanMetrics, ProgressRatioAndMakingProgress) {
  Scene s = road_scene(151);
  const auto expert = drive(151, 10, 0, 8.0);  // 120 m
  ScenarioMetrics half = run(s, expert, drive(151, 10, 0, 4.0));  // 149 x 0.4 m
  EXPECT_NEAR(half.progress, 59.6 / 120.0, 1e-5);
  EXPECT_DOUBLE_EQ(half.making_progress, 1.0);
  EXPECT_NEAR(half.score, (5 * 59.6 / 120.0 + 5 + 4 + 2) / 16.0, 1e-5);
  ScenarioMetrics slow = run(s, expert, drive(151, 10, 0, 1.2));  // 17.88 m: ratio 0.149 < 0.2
  EXPECT_NEAR(slow.progress, 17.88 / 120.0, 1e-5);
  EXPECT_DOUBLE_EQ(slow.making_progress, 0.0);
  EXPECT_DOUBLE_EQ(slow.score, 0.0);
  // Both below the 2 m floor: ratio 1.
  ScenarioMetrics parked = run(s, drive(151, 10, 0, 0.0), drive(151, 10, 0, 0.0));
  EXPECT_DOUBLE_EQ(parked.progress, 1.0);
}

TEST(NuplanMetrics, BackwardProgressBelowTwoMetresZeroesTheRatio) {
  // A parked expert (progress below the 2 m floor) and an ego rolling back
  // along its lane: -1.9 m still gives max(-1.9, 2) / max(0, 2) = 1, -2.1 m
  // gives 0 and, through making progress, a score of 0.
  Scene s = road_scene(151);
  const auto expert = drive(151, 100, 0, 0.0);
  const ScenarioMetrics back19 = run(s, expert, drive(151, 100, 0, -1.9 / 14.9));
  EXPECT_NEAR(back19.ego_progress_m, -1.9, 1e-4);
  EXPECT_DOUBLE_EQ(back19.progress, 1.0);
  EXPECT_DOUBLE_EQ(back19.making_progress, 1.0);
  const ScenarioMetrics back21 = run(s, expert, drive(151, 100, 0, -2.1 / 14.9));
  EXPECT_NEAR(back21.ego_progress_m, -2.1, 1e-4);
  EXPECT_DOUBLE_EQ(back21.progress, 0.0);
  EXPECT_DOUBLE_EQ(back21.score, 0.0);
}

TEST(NuplanMetrics, ProgressIsMeasuredAlongTheRouteRoadblocks) {
  // Two eastbound lanes of one lane group: an ego in the neighbouring lane
  // progresses along the expert's roadblock exactly as the expert does;
  // weaving between them adds nothing.
  Scene s = road_scene(151);
  Lane second = s.map.lanes[0];
  for (Vec2f& p : second.centerline) p.y = -4.f;
  second.left_boundary = second.right_boundary = second.centerline;
  s.map.lanes[0].lane_group = second.lane_group = 7;
  s.map.lanes.push_back(second);
  s.map.drivable_area = {{{0.f, -6.f}, {300.f, -6.f}, {300.f, 6.f}, {0.f, 6.f}}};
  const auto expert = drive(151, 10, 0, 8.0);
  const ScenarioMetrics beside = run(s, expert, drive(151, 10, -4.0, 8.0));
  EXPECT_NEAR(beside.ego_progress_m, 119.2, 1e-3);
  std::vector<AgentState> weave = drive(151, 10, 0, 8.0);
  for (int t = 0; t < 151; ++t) weave[t].y = (t / 10) % 2 ? -4.f : 0.f;
  EXPECT_NEAR(run(s, expert, weave).ego_progress_m, 119.2, 1e-3);
  // On the westbound lane, a roadblock off the route, the ego makes none.
  EXPECT_NEAR(run(s, expert, drive(151, 10, 4.0, 8.0)).ego_progress_m, 0.0, 1e-6);
}

TEST(NuplanMetrics, SpeedLimitScore) {
  // 2 m/s over in each of the 150 scored samples, the first included, over
  // the 14.9 s between the first and the last.
  Scene s = road_scene(151);
  const auto log = drive(151, 10, 0, 12.0);
  const ScenarioMetrics m = run(s, log, log);
  EXPECT_NEAR(m.overspeed_integral, 2.0 * 150 * 0.1, 1e-4);
  EXPECT_NEAR(m.speed_limit, 1.0 - 30.0 / (2.23 * 14.9), 1e-5);
  EXPECT_DOUBLE_EQ(run(s, drive(151, 10, 0, 10.0), drive(151, 10, 0, 10.0)).speed_limit, 1.0);
}

// A 10 m/s lane (x 0 .. 100), a connector with a 5 m/s limit of its own
// (x 100 .. 130), a 15 m/s lane (x 130 .. 300).
Scene connector_scene(float connector_limit = 5.f) {
  Scene s = road_scene(11);
  Lane in, link, out;
  for (int x = 0; x <= 300; x += 2) (x <= 100 ? in : x <= 130 ? link : out).centerline.push_back({float(x), 0.f});
  link.centerline.insert(link.centerline.begin(), in.centerline.back());
  out.centerline.insert(out.centerline.begin(), link.centerline.back());
  for (Lane* l : {&in, &link, &out}) {
    l->left_boundary = l->right_boundary = l->centerline;
    l->width = 4.f;
  }
  in.speed_limit = 10.f;
  link.speed_limit = connector_limit;
  out.speed_limit = 15.f;
  link.is_connector = true;
  in.lane_group = 1;
  out.lane_group = 2;
  in.successors = {1};
  link.predecessors = {0};
  link.successors = {2};
  out.predecessors = {1};
  s.map.lanes = {in, link, out};
  return s;
}

TEST(NuplanMetrics, ConnectorsTakeTheHighestLimitOfTheirLanes) {
  // On the connector the limit is max(10, 15) = 15, not its own 5 m/s.
  Scene s = connector_scene();
  EXPECT_DOUBLE_EQ(run(s, drive(11, 105, 0, 14.0), drive(11, 105, 0, 14.0)).speed_limit, 1.0);
  const ScenarioMetrics over = run(s, drive(11, 105, 0, 16.0), drive(11, 105, 0, 16.0));
  EXPECT_NEAR(over.overspeed_integral, 1.0 * 10 * 0.1, 1e-5);  // 1 m/s over, 10 scored samples
  EXPECT_NEAR(over.speed_limit, 1.0 - 1.0 / (2.23 * 0.9), 1e-5);
  // A missing (0) limit is no violation.
  Scene unknown = connector_scene();
  unknown.map.lanes[2].speed_limit = 0.f;
  EXPECT_DOUBLE_EQ(run(unknown, drive(11, 105, 0, 16.0), drive(11, 105, 0, 16.0)).speed_limit, 1.0);
}

TEST(NuplanMetrics, ComfortBreaksOnHardBraking) {
  Scene s = road_scene(31);
  std::vector<AgentState> brake(31);
  for (int t = 0; t < 31; ++t) {
    const double tt = t * kDt;
    brake[t] = {float(10 + 20 * tt - 2.5 * tt * tt), 0.f, 0.f, float(20 - 5 * tt), 0.f};  // -5 m/s^2
  }
  const ScenarioMetrics m = run(s, brake, brake, {}, scoring_the_final_state());
  EXPECT_DOUBLE_EQ(m.comfort, 0.0);
  EXPECT_NEAR(m.score, (5 + 5 + 4 * m.speed_limit + 0) / 16.0, 1e-9);
}

TEST(NuplanMetrics, TimeToCollisionAgainstAStoppedVehicle) {
  Scene s = road_scene(3);  // two scored states
  const auto ego = drive(3, 10, 0, 10.0);
  // The minimum over both steps counts: the ego moves 1 m between them. With
  // the stopped car's centre at 25 m, the bumper gap is 11 then 10 m at
  // 10 m/s, so the projected boxes first touch at 1.1 then 1.0 s: passes.
  const ScenarioMetrics ok = run(s, ego, ego, {agent_from(drive(3, 25.0, 0, 0.0))});
  EXPECT_NEAR(ok.min_ttc_s, 1.0, 1e-9);
  EXPECT_DOUBLE_EQ(ok.ttc, 1.0);
  // At 23.5 m: gaps 9.5 and 8.5 m, first overlaps at 1.0 and 0.9 s: fails.
  const ScenarioMetrics close = run(s, ego, ego, {agent_from(drive(3, 23.5, 0, 0.0))});
  EXPECT_NEAR(close.min_ttc_s, 0.9, 1e-9);
  EXPECT_DOUBLE_EQ(close.ttc, 0.0);
  // A stopped ego has no TTC; a vehicle behind does not count.
  const ScenarioMetrics stopped = run(s, ego, drive(3, 10, 0, 0.0), {agent_from(drive(3, 16.0, 0, 0.0))});
  EXPECT_DOUBLE_EQ(stopped.ttc, 1.0);
  const ScenarioMetrics behind = run(s, ego, ego, {agent_from(drive(3, 3.0, 0, 14.0))});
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
  // nuPlan's 1 s window sums 11 samples: reversing at v gives 1.1 v.
  Scene s = road_scene(31);
  const auto expert = drive(31, 100, 0, 5.0);
  const ScenarioMetrics half = run(s, expert, drive(31, 100, 0, -2.5));
  EXPECT_NEAR(half.max_wrong_way_m, 2.75, 1e-4);
  EXPECT_DOUBLE_EQ(half.driving_direction_compliance, 0.5);
  const ScenarioMetrics zero = run(s, expert, drive(31, 100, 0, -5.6));  // 6.16 m
  EXPECT_DOUBLE_EQ(zero.driving_direction_compliance, 0.0);
  // 1.8 m/s: 1.98 m passes; 1.85 m/s: 2.035 m does not (10 samples would pass it).
  EXPECT_DOUBLE_EQ(run(s, expert, drive(31, 100, 0, -1.8)).driving_direction_compliance, 1.0);
  EXPECT_NEAR(run(s, expert, drive(31, 100, 0, -1.85)).max_wrong_way_m, 2.035, 1e-4);
  EXPECT_DOUBLE_EQ(run(s, expert, drive(31, 100, 0, -1.85)).driving_direction_compliance, 0.5);
}

TEST(NuplanMetrics, DrivingDirectionOnNewAndReenteredLanes) {
  // Reversing at 2.5 m/s across the seam between two pieces of one lane:
  // the sample entering the second piece and the one after count 0.
  Scene seam = road_scene(21);
  split_eastbound_lane(&seam, 96.f);
  // x = 98.6 - 0.25 t over the 20 scored samples: on `second` (x >= 96) up
  // to t = 10, on `first` from t = 11. Samples 0, 11 and 12 count 0, the
  // others -0.25: every 11-sample window holds at most ten of them (2.5 m,
  // where a window over one lane would hold 2.75).
  const ScenarioMetrics m = run(seam, drive(21, 98.6, 0, 5.0), drive(21, 98.6, 0, -2.5));
  EXPECT_NEAR(m.max_wrong_way_m, 2.5, 1e-4);
  EXPECT_DOUBLE_EQ(m.driving_direction_compliance, 0.5);
  // Off every lane for 20 samples while backing up 3 m, then back on the
  // same lane: the re-entry step carries all 3 m at once.
  Scene s = road_scene(31);
  std::vector<AgentState> detour = drive(31, 100, 0, 0.0);
  for (int t = 5; t < 31; ++t) detour[t].x = float(100.0 - 0.15 * std::min(t - 4, 20));
  for (int t = 5; t < 25; ++t) detour[t].y = -4.5f;
  const ScenarioMetrics back = run(s, drive(31, 100, 0, 0.0), detour);
  EXPECT_NEAR(back.max_wrong_way_m, 3.0, 1e-4);
  EXPECT_DOUBLE_EQ(back.driving_direction_compliance, 0.5);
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
  // Per type, every sub-metric: changing_lane's TTC is 1 and 0.
  EXPECT_DOUBLE_EQ(s.type_metrics[static_cast<int>(ScenarioType::kChangingLane)].ttc, 50.0);
  EXPECT_DOUBLE_EQ(s.type_metrics[static_cast<int>(ScenarioType::kJaywalker)].ttc, 100.0);
  EXPECT_DOUBLE_EQ(s.type_metrics[static_cast<int>(ScenarioType::kChangingLane)].score, 50.0);
  EXPECT_EQ(s.scenarios, 3);
}

}  // namespace
}  // namespace awm

namespace awm {
namespace {

// A 4 x 2 m vehicle at 6 m/s whose centre lies `degrees` from the heading
// of an ego at (50, y) heading east, 2.5 m from its rear axle.
Agent at_angle_from_rear_axle(double degrees, double y, double distance = 2.5, double speed = 6.0, int steps = 11) {
  const double a = degrees * kPi / 180.0;
  return agent_from(drive(steps, 50.0 - kRearAxleToCenter + distance * std::cos(a), y + distance * std::sin(a), speed));
}

TEST(NuplanMetrics, RearContactsLieBeyond150DegreesFromTheRearAxle) {
  // Straddling two lanes (y = 1.5), so a lateral contact is at fault.
  Scene s = road_scene(11);
  const auto ego = drive(11, 50, 1.5, 5.0);
  const ScenarioMetrics rear = run(s, ego, ego, {at_angle_from_rear_axle(151.0, 1.5)});
  ASSERT_EQ(rear.collisions.size(), 1u);
  EXPECT_EQ(rear.collisions[0].type, CollisionType::kActiveRear);
  EXPECT_FALSE(rear.collisions[0].at_fault);
  const ScenarioMetrics side = run(s, ego, ego, {at_angle_from_rear_axle(149.0, 1.5)});
  ASSERT_EQ(side.collisions.size(), 1u);
  EXPECT_EQ(side.collisions[0].type, CollisionType::kActiveLateral);
  EXPECT_TRUE(side.collisions[0].at_fault);
  EXPECT_DOUBLE_EQ(side.score, 0.0);
}

TEST(NuplanMetrics, RearEndersFromTheSideAndLaneSeams) {
  // A car 3 m behind the centre and 1.9 m to the side that clips the ego:
  // 129 degrees from the rear axle, so lateral in nuPlan; not at fault while
  // the ego keeps to its lane.
  Scene s = road_scene(21);
  const auto ego = drive(21, 50, 0, 5.0);
  const Agent clipper = agent_from(drive(21, 47.0, 1.9, 8.0), AgentType::kVehicle, 4.f, 2.f);
  const ScenarioMetrics m = run(s, ego, drive(21, 50, 0.0, 5.0), {clipper});
  ASSERT_EQ(m.collisions.size(), 1u);
  EXPECT_EQ(m.collisions[0].type, CollisionType::kActiveLateral);
  EXPECT_FALSE(m.collisions[0].at_fault);

  // A side contact while the ego spans two consecutive pieces of one lane
  // is not a lane change: not at fault.
  Scene seam = road_scene(21);
  split_eastbound_lane(&seam, 50.f);
  const Agent side = agent_from(drive(21, 50, 2.9, 5.0, kPi), AgentType::kVehicle, 3.f, 2.f);
  const ScenarioMetrics at_seam = run(seam, ego, drive(21, 50, 1.0, 5.0), {side});
  ASSERT_EQ(at_seam.collisions.size(), 1u);
  EXPECT_EQ(at_seam.collisions[0].type, CollisionType::kActiveLateral);
  EXPECT_FALSE(at_seam.collisions[0].at_fault);
}

// A 1 x 1 m agent 12 m from the rear axle at `degrees` left of the heading
// of an ego at (50, y) driving east at 10 m/s, crossing south at 6 m/s: on
// the ego's path, the projected boxes first meet at 0.8 s.
Agent crossing(double degrees, double y) {
  const double a = degrees * kPi / 180.0;
  return agent_from(drive(2, 50.0 - kRearAxleToCenter + 12.0 * std::cos(a), y + 12.0 * std::sin(a), 6.0, -kPi / 2),
                    AgentType::kVehicle, 1.f, 1.f);
}

TEST(NuplanMetrics, TimeToCollisionConeFromTheRearAxle) {
  Scene s = road_scene(2);  // one scored state
  const auto ego = drive(2, 50, 0, 10.0);
  const ScenarioMetrics in_cone = run(s, ego, ego, {crossing(29.0, 0.0)});
  EXPECT_NEAR(in_cone.min_ttc_s, 0.8, 1e-9);
  EXPECT_DOUBLE_EQ(in_cone.ttc, 0.0);
  // In its lane the ego minds only agents within 30 degrees.
  const ScenarioMetrics outside = run(s, ego, ego, {crossing(31.0, 0.0)});
  EXPECT_DOUBLE_EQ(outside.ttc, 1.0);
  // Straddling two lanes it minds everything not behind it.
  const auto straddling = drive(2, 50, 1.5, 10.0);
  const ScenarioMetrics wide = run(s, ego, straddling, {crossing(31.0, 1.5)});
  EXPECT_NEAR(wide.min_ttc_s, 0.8, 1e-9);
  EXPECT_DOUBLE_EQ(wide.ttc, 0.0);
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
