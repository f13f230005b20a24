#include <gtest/gtest.h>

#include <cmath>

#include "sim/evaluation.h"
#include "planner/rule_planners.h"
#include "sim/closed_loop.h"
#include "scenario/comfort.h"
#include "scenario/scenario_generator.h"
#include "scenario/synthetic_scenes.h"
#include "tests/test_support.h"

namespace awm {
namespace {

std::vector<Scene> scenes(int n, uint64_t seed) { return testing::generated_scenes(n, seed); }

// A straight road with the ego behind a vehicle that is stopped 40 m ahead.
Scene stopped_lead_scene() {
  StraightRoad road;
  road.x_end = 600;
  road.drivable_half_width = 1.75f;
  road.speed_limit = 15.f;
  road.num_steps = 200;
  road.on_route = true;
  Scene s = straight_road_scene(road);
  // The expert log drives on at 10 m/s (it is only the route reference here).
  Agent ego = straight_agent(20.0, 0.0, 10.0, s.num_steps);
  ego.length = 4.9f;
  ego.width = 2.0f;
  s.agents = {ego, straight_agent(80.0, 0.0, 0.0, s.num_steps)};
  return s;
}

// The ego driving a circle of radius 50 m at 10 m/s (yaw rate 0.2 rad/s)
// from the first point of its lane.
Scene circle_scene() {
  Scene s;
  s.num_steps = 200;
  s.history_steps = 20;
  const double r = 50.0, w = 0.2;
  Lane lane;
  for (int k = 0; k <= 180; ++k) {
    const double a = k * 2.0 / r - M_PI / 2;  // a point every 2 m
    lane.centerline.push_back({float(r * std::cos(a)), float(r + r * std::sin(a))});
  }
  lane.left_boundary = lane.right_boundary = lane.centerline;
  lane.width = 3.5f;
  lane.speed_limit = 15.f;
  s.map.lanes = {lane};
  s.map.drivable_area = {{{-60.f, -60.f}, {60.f, -60.f}, {60.f, 160.f}, {-60.f, 160.f}}};
  s.route = {0};
  Agent ego;
  ego.length = 4.9f;
  ego.width = 2.0f;
  for (int t = 0; t < 200; ++t) {
    const double h = w * (t - 20) * 0.1;  // at the lane start when the closed loop begins
    ego.states.push_back({float(r * std::sin(h)), float(r - r * std::cos(h)), float(h),
                          float(10.0 * std::cos(h)), float(10.0 * std::sin(h))});
  }
  ego.valid.assign(200, 1);
  s.agents = {ego};
  return s;
}

TEST(ClosedLoop, TrackingStartsWithTheExpertsWheelAngle) {
  // With a slow steering rack (0.1 rad/s) a straight wheel at the start
  // would need about 0.6 s to reach the circle's 0.058 rad: the first step
  // would turn by 0.004 rad instead of the expert's 0.02.
  const Scene s = circle_scene();
  LogReplayPlanner replay;
  ClosedLoopOptions o;
  o.bicycle.max_steer_rate = 0.1;
  const ClosedLoopRun r = run_closed_loop(s, replay, o);
  EXPECT_NEAR(wrap_angle(r.ego[1].heading - r.ego[0].heading), 0.02, 0.004);
  EXPECT_TRUE(check_comfort(r.ego, 0.1).yaw_accel);
  EXPECT_DOUBLE_EQ(r.metrics.comfort, 1.0);
}

TEST(RoutePathTest, StartsBehindAnEgoAtTheStartOfItsLane) {
  // The ego stands on the first point of its first route lane: the path
  // reaches back behind it, so it projects inside the path, on the centre.
  const Scene s = circle_scene();
  const RoutePath path(s, s.ego().states[s.history_steps].pose());
  const PolylineProjection p = path.line().project({s.ego().states[20].x, s.ego().states[20].y});
  EXPECT_GT(p.s, 4.0);
  EXPECT_NEAR(p.lateral, 0.0, 1e-3);
  IdmPlanner idm;
  const ClosedLoopRun r = run_closed_loop(s, idm, {});
  EXPECT_DOUBLE_EQ(r.metrics.comfort, 1.0);
  EXPECT_DOUBLE_EQ(r.metrics.drivable_area_compliance, 1.0);
}

TEST(ClosedLoop, PerfectlyTrackedLogReplayReproducesTheExpert) {
  ClosedLoopOptions o;
  o.perfect_tracking = true;
  LogReplayPlanner planner;
  for (const Scene& s : scenes(6, 4)) {
    const ClosedLoopRun r = run_closed_loop(s, planner, o);
    ASSERT_EQ(r.ego.size(), 151u);
    for (int k = 0; k <= 150; ++k) EXPECT_EQ(r.ego[k], s.ego().states[s.history_steps + k]) << k;
    EXPECT_TRUE(r.metrics.collisions.empty() || !r.metrics.collisions[0].at_fault);
    // nuPlan scores all but the last state against the expert's whole run.
    EXPECT_LT(r.metrics.progress, 1.0);
    EXPECT_GT(r.metrics.progress, 0.97);
    // The recorded dynamics: sample 0 the log's, then the applied speed
    // change per step.
    ASSERT_EQ(r.ego_dynamics.accel.size(), 151u);
    const auto& log = s.ego().states;
    const int t0 = s.history_steps;
    EXPECT_NEAR(r.ego_dynamics.accel[0], (log[t0].speed() - log[t0 - 1].speed()) / s.dt, 1e-3);
    for (int k = 1; k <= 150; ++k)
      EXPECT_NEAR(r.ego_dynamics.accel[k], (log[t0 + k].speed() - log[t0 + k - 1].speed()) / s.dt, 1e-3) << k;
  }
  ClosedLoopOptions all = o;
  all.metrics.score_final_state = true;
  for (const Scene& s : scenes(6, 4)) EXPECT_DOUBLE_EQ(run_closed_loop(s, planner, all).metrics.progress, 1.0);
}

TEST(ClosedLoop, TrackedLogReplayStaysCloseToTheExpert) {
  ClosedLoopOptions o;
  LogReplayPlanner planner;
  for (const Scene& s : scenes(6, 5)) {
    const ClosedLoopRun r = run_closed_loop(s, planner, o);
    double worst = 0.0;
    for (int k = 0; k <= 150; ++k) {
      const AgentState& a = r.ego[k];
      const AgentState& b = s.ego().states[s.history_steps + k];
      worst = std::max(worst, std::hypot(double(a.x) - b.x, double(a.y) - b.y));
    }
    EXPECT_LT(worst, 1.0) << "seed " << s.seed << " " << scenario_type_name(s.type);
  }
}

TEST(ClosedLoop, IdmStopsBehindAStoppedVehicleWithoutCollision) {
  const Scene s = stopped_lead_scene();
  IdmPlanner planner;
  const ClosedLoopRun r = run_closed_loop(s, planner, {});
  EXPECT_TRUE(r.metrics.collisions.empty());
  const AgentState& last = r.ego.back();
  EXPECT_LT(last.speed(), 0.1);
  const double gap = 80.0 - 0.5 * 4.9 - 0.5 * 4.5 - last.x;  // lead box is 4.5 m (default Agent)
  EXPECT_GT(gap, 1.0);
  EXPECT_LT(gap, 6.0);
  PdmClosedPlanner pdm;
  const ClosedLoopRun p = run_closed_loop(s, pdm, {});
  EXPECT_TRUE(p.metrics.collisions.empty());
  EXPECT_LT(p.ego.back().speed(), 0.1);
}

TEST(ClosedLoop, TheAppliedAccelerationFollowsTheCommandThroughNuPlansLag) {
  // IDM brakes for the stopped lead. The first step starts from the same
  // state at every time constant, so the lag-free model applies the
  // tracker's command a* there and the lagged one a0 + dt / (dt + T) (a* - a0),
  // a0 the log's acceleration (0: it drives on at 10 m/s).
  const Scene s = stopped_lead_scene();
  IdmPlanner idm;
  auto run = [&](double time_constant) {
    ClosedLoopOptions o;
    o.bicycle.accel_time_constant = time_constant;
    return run_closed_loop(s, idm, o);
  };
  const ClosedLoopRun direct = run(0.0), lagged = run(0.2), slow = run(0.5);
  const double command = direct.ego_dynamics.accel[1];
  ASSERT_LT(command, -0.5);
  EXPECT_NEAR(direct.ego_dynamics.accel[0], 0.0, 1e-4);
  EXPECT_NEAR(lagged.ego_dynamics.accel[1], 0.1 / 0.3 * command, 1e-7);
  EXPECT_NEAR(slow.ego_dynamics.accel[1], 0.1 / 0.6 * command, 1e-7);
  // Lagged or not, the ego stops short of the lead.
  for (const ClosedLoopRun* r : {&direct, &lagged}) {
    EXPECT_TRUE(r->metrics.collisions.empty());
    EXPECT_LT(r->ego.back().speed(), 0.1);
  }
  // A log that brakes at 1 m/s^2 into the history end (10 m/s there): the
  // lag starts from a0 = -1, not from 0.
  Scene braking = s;
  double x = 20.0;
  for (int t = 0; t < braking.num_steps; ++t) {
    const double v = std::max(0.0, 12.0 - 0.1 * t);
    braking.agents[0].states[t] = {float(x), 0.f, 0.f, float(v), 0.f};
    x += 0.1 * std::max(0.0, v - 0.1);
  }
  ClosedLoopOptions o;
  o.bicycle.accel_time_constant = 0.0;
  const ClosedLoopRun braking_direct = run_closed_loop(braking, idm, o);
  o.bicycle.accel_time_constant = 0.2;
  const ClosedLoopRun braking_lagged = run_closed_loop(braking, idm, o);
  const double a0 = braking_direct.ego_dynamics.accel[0];
  EXPECT_NEAR(a0, -1.0, 1e-4);
  EXPECT_NEAR(braking_lagged.ego_dynamics.accel[0], a0, 1e-12);
  EXPECT_NEAR(braking_lagged.ego_dynamics.accel[1], a0 + 0.1 / 0.3 * (braking_direct.ego_dynamics.accel[1] - a0), 1e-7);
}

TEST(ClosedLoop, DeterministicAndReactiveAgentsDiffer) {
  const std::vector<Scene> ss = scenes(4, 6);
  PdmClosedPlanner planner;
  ClosedLoopOptions nr, r;
  r.mode = AgentMode::kReactive;
  int differ = 0;
  for (const Scene& s : ss) {
    const ClosedLoopRun a = run_closed_loop(s, planner, nr);
    const ClosedLoopRun b = run_closed_loop(s, planner, nr);
    EXPECT_EQ(a.ego, b.ego);
    EXPECT_DOUBLE_EQ(a.metrics.score, b.metrics.score);
    const ClosedLoopRun c = run_closed_loop(s, planner, r);
    for (size_t i = 0; i < c.others.size(); ++i) differ += c.others[i].states != a.others[i].states;
  }
  EXPECT_GT(differ, 0);
}

TEST(ClosedLoop, BadScenesAndNamesAreReported) {
  Scene s = stopped_lead_scene();
  s.num_steps = 100;
  for (Agent& a : s.agents) {
    a.states.resize(100);
    a.valid.resize(100);
  }
  IdmPlanner planner;
  EXPECT_THROW(run_closed_loop(s, planner, {}), std::invalid_argument);
  EXPECT_THROW(make_rule_planner("pdm"), std::invalid_argument);
  EXPECT_THROW(agent_mode_from_name("reactive"), std::invalid_argument);
}

}  // namespace
}  // namespace awm

namespace awm {
namespace {

TEST(HardSelection, KeepsTheLowestScoresPerTypeInIndexOrder) {
  // Scores per index; types alternate A, B.
  const std::vector<double> scores = {0.9, 0.2, 0.1, 0.8, 0.5, 0.2, 0.1, 0.95};
  std::vector<ScenarioResult> results(scores.size());
  for (size_t i = 0; i < scores.size(); ++i) {
    results[i].type = i % 2 == 0 ? ScenarioType::kChangingLane : ScenarioType::kJaywalker;
    results[i].metrics.score = scores[i];
  }
  // A: indices 0 (0.9), 2 (0.1), 4 (0.5), 6 (0.1) -> 2 and 6 (tie: lower index first)
  // B: indices 1 (0.2), 3 (0.8), 5 (0.2), 7 (0.95) -> 1 and 5
  EXPECT_EQ(select_hardest(results, 2), (std::vector<size_t>{1, 2, 5, 6}));
  EXPECT_EQ(select_hardest(results, 1), (std::vector<size_t>{1, 2}));
  EXPECT_EQ(select_hardest(results, 10).size(), 8u);
}

}  // namespace
}  // namespace awm

#include "rollout/token_rollout.h"

namespace awm {
namespace {

TEST(ClosedLoop, PolicyHostDrivesTheOtherAgentsWithTokens) {
  const std::vector<Scene> ss = scenes(3, 8);
  const TokenVocabulary vocab = testing::fitted_vocabulary(ss, 256);
  IdmTokenPolicy hosted(vocab);
  ClosedLoopOptions host;
  host.mode = AgentMode::kPolicyHost;
  host.world_policy = &hosted;
  host.world_vocab = &vocab;
  IdmPlanner planner;
  int moved_off_log = 0;
  for (const Scene& s : ss) {
    const ClosedLoopRun a = run_closed_loop(s, planner, host);
    const ClosedLoopRun b = run_closed_loop(s, planner, host);
    EXPECT_EQ(a.ego, b.ego);
    for (size_t i = 0; i < a.others.size(); ++i) {
      EXPECT_EQ(a.others[i].states, b.others[i].states);
      const Agent& logged = s.agents[i + 1];
      if (!a.others[i].valid[150] || !logged.valid[s.history_steps + 150]) continue;
      const AgentState& x = a.others[i].states[150];
      const AgentState& y = logged.states[s.history_steps + 150];
      moved_off_log += std::hypot(double(x.x) - y.x, double(x.y) - y.y) > 1.0;
    }
  }
  EXPECT_GT(moved_off_log, 0);
  ClosedLoopOptions missing;
  missing.mode = AgentMode::kPolicyHost;
  EXPECT_THROW(run_closed_loop(ss[0], planner, missing), std::invalid_argument);
}

}  // namespace
}  // namespace awm

#include <random>
#include <set>

#include "sim/agent_grid.h"

namespace awm {
namespace {

TEST(AgentGrid, QueriesHoldEveryAgentInsideTheBoxAndOnlyNearbyOnes) {
  std::mt19937 gen(7);
  std::uniform_real_distribution<double> pos(-300.0, 300.0), half(1.0, 60.0);
  Scene s;
  s.num_steps = 2;
  for (int i = 0; i < 200; ++i) {
    Agent a;
    a.states.assign(2, {float(pos(gen)), float(pos(gen)), 0.f, 0.f, 0.f});
    a.valid = {uint8_t(i % 7 != 0), 1};  // every 7th agent absent at step 0
    s.agents.push_back(a);
  }
  AgentGrid grid(20.0);
  grid.build(s, 0);
  for (int q = 0; q < 200; ++q) {
    const Vec2 c(pos(gen), pos(gen)), h(half(gen), half(gen));
    const Vec2 lo = c - h, hi = c + h;
    std::vector<int> found;
    grid.query(lo, hi, &found);
    const std::set<int> got(found.begin(), found.end());
    EXPECT_EQ(got.size(), found.size()) << "an agent listed twice";
    for (size_t j = 0; j < s.agents.size(); ++j) {
      const AgentState& a = s.agents[j].states[0];
      const bool inside = a.x >= lo.x && a.x <= hi.x && a.y >= lo.y && a.y <= hi.y;
      if (inside && s.agents[j].valid[0]) {
        EXPECT_TRUE(got.count(int(j))) << "agent " << j << " missed by query " << q;
      }
      if (!s.agents[j].valid[0]) {
        EXPECT_FALSE(got.count(int(j))) << "absent agent " << j << " listed";
      }
      // Only agents of the cells under the box: within one cell of it.
      if (got.count(int(j))) {
        EXPECT_GE(a.x, lo.x - 20.0);
        EXPECT_LE(a.x, hi.x + 20.0);
        EXPECT_GE(a.y, lo.y - 20.0);
        EXPECT_LE(a.y, hi.y + 20.0);
      }
    }
  }
  // Agents kilometres apart widen the cells instead of allocating millions.
  s.agents[1].states[0] = {1e6f, -1e6f, 0.f, 0.f, 0.f};
  grid.build(s, 0);
  std::vector<int> far;
  grid.query({1e6 - 1, -1e6 - 1}, {1e6 + 1, -1e6 + 1}, &far);
  EXPECT_NE(std::find(far.begin(), far.end(), 1), far.end());
}

}  // namespace
}  // namespace awm

#include <torch/types.h>

#include "models/learned_policy.h"

namespace awm {
namespace {

// A model policy that records the token inputs it is given each step and
// picks token (3 k + n) mod 7 for agent n at token step k.
class RecordingModelPolicy : public ModelTokenPolicy {
 public:
  explicit RecordingModelPolicy(const TokenVocabulary& vocab) : ModelTokenPolicy(vocab, {}, greedy()) {}
  static int chosen(int k, int n) { return (3 * k + n) % 7; }
  std::vector<torch::Tensor> seen;  ///< per token step: agent_token [B, N, 1]

 private:
  static SamplingOptions greedy() {
    SamplingOptions s;
    s.greedy = true;
    return s;
  }
  void begin(const ModelInputs&, const ModelInputs&) override {}
  torch::Tensor step(const ModelInputs& now) override {
    seen.push_back(now.agent_token.clone());
    const int64_t B = now.agent_token.size(0), N = now.agent_token.size(1);
    torch::Tensor logits = torch::zeros({B, N, 16});
    for (int64_t n = 0; n < N; ++n) logits.index_put_({0, n, chosen(static_cast<int>(seen.size()) - 1, n)}, 1.0);
    return logits;
  }
};

TEST(ClosedLoop, PolicyHostFeedsALearnedPolicyTheTokensOfTheStepBefore) {
  // The host used to rebuild the rollout state with no last token at every
  // token step, so a learned policy saw "no token" from the second step on.
  const std::vector<Scene> ss = scenes(2, 8);
  const TokenVocabulary vocab = testing::fitted_vocabulary(ss, 64);
  IdmPlanner planner;
  for (const Scene& s : ss) {
    RecordingModelPolicy hosted(vocab);
    ClosedLoopOptions host;
    host.mode = AgentMode::kPolicyHost;
    host.world_policy = &hosted;
    host.world_vocab = &vocab;
    const ClosedLoopRun r = run_closed_loop(s, planner, host);
    ASSERT_EQ(hosted.seen.size(), 30u);  // 15 s of 0.5 s tokens
    int checked = 0;
    for (int k = 1; k < 30; ++k) {
      const auto seen = hosted.seen[k].accessor<int64_t, 3>();
      // The ego: the token nearest to the motion the planner gave it.
      const Pose2 from = r.ego[kStepsPerToken * (k - 1)].pose(), to = r.ego[kStepsPerToken * k].pose();
      EXPECT_EQ(seen[0][0][0], vocab.nearest(0, from, to)) << k;
      // Hosted agents alive over the step before: the token they were given.
      for (size_t n = 1; n < s.agents.size() && n < static_cast<size_t>(seen.size(1)); ++n) {
        const Agent& a = r.others[n - 1];
        if (token_type_index(a.type) < 0 || !a.valid[kStepsPerToken * (k - 1)] || !a.valid[kStepsPerToken * k]) continue;
        // Greedy over the type's vocabulary: all logits 0 past its size.
        const int pick = RecordingModelPolicy::chosen(k - 1, static_cast<int>(n));
        const int size = static_cast<int>(vocab.tokens[token_type_index(a.type)].size());
        EXPECT_EQ(seen[0][n][0], pick < size ? pick : 0) << k << " " << n;
        ++checked;
      }
    }
    EXPECT_GT(checked, 50);
  }
}

}  // namespace
}  // namespace awm

#include "sim/open_loop.h"

namespace awm {
namespace {

TEST(OpenLoop, LoggedRatesSplitByPartnerAndPlace) {
  // Four moving logged vehicles on a straight road (drivable |y| <= 3.5):
  // one catches up with a slower one (their contact counts for both, a
  // vehicle partner each), one drifts beyond the road edge, one keeps clear.
  StraightRoad road;
  road.num_steps = 121;
  Scene s = straight_road_scene(road);
  s.agents.push_back(straight_agent(10.0, 0.0, 2.0, road.num_steps));   // 0: the ego, clear ahead of nothing
  s.agents.push_back(straight_agent(100.0, 0.0, 10.0, road.num_steps));  // 1: catches 2 after about 4 s
  s.agents.push_back(straight_agent(140.0, 0.0, 2.0, road.num_steps));   // 2
  Agent drift = straight_agent(300.0, 0.0, 5.0, road.num_steps);         // 3: leaves the road sideways
  for (int t = 0; t < road.num_steps; ++t) drift.states[t].y = float(0.05 * std::max(0, t - road.history_steps));
  s.agents.push_back(drift);
  const OpenLoopFigures f = evaluate_logged_open_loop({&s});
  ASSERT_EQ(f.vehicles, 4);
  EXPECT_DOUBLE_EQ(f.collision_rate, 0.5);
  EXPECT_DOUBLE_EQ(f.collision_with[static_cast<int>(AgentType::kVehicle)], 0.5);
  EXPECT_DOUBLE_EQ(f.collision_with[static_cast<int>(AgentType::kPedestrian)], 0.0);
  EXPECT_DOUBLE_EQ(f.offroad_rate, 0.25);
  EXPECT_DOUBLE_EQ(f.offroad_at[static_cast<int>(OffroadPlace::kRoadEdge)], 0.25);
  EXPECT_DOUBLE_EQ(f.min_ade, 0.0);
}

}  // namespace
}  // namespace awm

namespace awm {
namespace {

TEST(Realism, JensenShannonDivergenceHandCases) {
  FeatureHistogram p = RealismHistograms().features[0], q = p;
  p.add(1.5);
  q.add(1.5);
  EXPECT_DOUBLE_EQ(js_divergence(p, q), 0.0);
  FeatureHistogram r = RealismHistograms().features[0];
  r.add(20.5);
  EXPECT_NEAR(js_divergence(p, r), std::log(2.0), 1e-12);
  // P = (1, 0), Q = (1/2, 1/2): M = (3/4, 1/4).
  r.add(1.5);
  r.counts[20] = 1.0, r.counts[1] = 1.0;
  EXPECT_NEAR(js_divergence(p, r), 0.5 * std::log(4.0 / 3.0) + 0.25 * (std::log(2.0 / 3.0) + std::log(2.0)), 1e-12);
  EXPECT_DOUBLE_EQ(js_divergence(p, RealismHistograms().features[0]), 0.0);  // empty
}

TEST(Realism, FeaturesOfAVehicleClosingOnAStoppedLead) {
  // The ego at 10 m/s behind a stopped vehicle in its lane: speed 10,
  // acceleration and yaw rate 0, and the gap and gap / 10 m/s as nearest
  // distance and time to collision (capped at 5 s) at every step.
  StraightRoad road;
  road.num_steps = 121;
  Scene s = straight_road_scene(road);
  s.agents.push_back(straight_agent(10.0, 0.0, 10.0, road.num_steps));
  s.agents.push_back(straight_agent(130.0, 0.0, 0.0, road.num_steps));
  const MapIndex map(s.map);
  const int h = s.history_steps, steps = 80;
  RealismHistograms got, expected;
  add_realism_features(s, map, 0, steps, [&](int j, int k) { return s.agents[j].states[h + k]; },
                       [&](int j, int k) { return s.agents[j].valid[h + k] != 0; }, 1.0, &got);
  const double half_lengths = 0.5 * (s.agents[0].length + s.agents[1].length);
  for (int k = 1; k <= steps; ++k) {
    const double gap = s.agents[1].states[h + k].x - s.agents[0].states[h + k].x - half_lengths;
    expected.features[int(RealismFeature::kSpeed)].add(10.0);
    if (k >= 5) {
      expected.features[int(RealismFeature::kAcceleration)].add(0.0);
      expected.features[int(RealismFeature::kYawRate)].add(0.0);
    }
    expected.features[int(RealismFeature::kNearestDistance)].add(std::min(gap, 30.0));
    expected.features[int(RealismFeature::kTimeToCollision)].add(std::min(gap / 10.0, 5.0));
  }
  for (int f = 0; f < int(RealismFeature::kLaneOffset); ++f)
    EXPECT_EQ(got.features[f].counts, expected.features[f].counts) << realism_feature_name(RealismFeature(f));
  EXPECT_DOUBLE_EQ(got.features[int(RealismFeature::kLaneOffset)].total(), steps);
  EXPECT_LT(got.features[int(RealismFeature::kTimeToCollision)].counts.back(), steps - 30);  // under 5 s from 4.5 s on
}

}  // namespace
}  // namespace awm
