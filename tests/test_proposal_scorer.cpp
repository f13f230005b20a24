#include <gtest/gtest.h>

#include <cmath>

#include "planner/planner_spec.h"
#include "planner/proposal_scorer.h"
#include "planner/token_planner.h"
#include "scenario/synthetic_scenes.h"
#include "sim/closed_loop.h"
#include "tests/test_support.h"

namespace awm {
namespace {

// A straight one-lane road (+x, drivable |y| <= 3.5) with the ego at
// `speed` (10 m/s: 40 m behind a standing vehicle at the history end, x 40 and 80).
Scene stopped_lead_scene(double speed = 10.0, double lead_x = 80.0) {
  StraightRoad road;
  road.x_end = 600;
  road.num_steps = 200;
  road.on_route = true;
  Scene s = straight_road_scene(road);
  Agent ego = straight_agent(20.0, 0.0, speed, s.num_steps);
  Agent lead = straight_agent(lead_x, 0.0, 0.0, s.num_steps);
  ego.length = lead.length = 5.0f;
  ego.width = lead.width = 2.0f;
  s.agents = {ego, lead};
  return s;
}

// 40 states from x0 at the history end: x(k) = x0 + d(tau), tau = (k + 1) 0.1 s.
template <class Travel>
PlannedTrajectory along_x(double x0, double heading, Travel d) {
  PlannedTrajectory p;
  for (int k = 0; k < 40; ++k) {
    const double tau = (k + 1) * 0.1;
    const double v = (d(tau + 1e-4) - d(tau - 1e-4)) / 2e-4;
    p.states.push_back({float(x0 + d(tau)), 0.f, float(heading), float(v), 0.f});
  }
  return p;
}

TEST(ProposalScorer, HandCasesOfCollisionDirectionAndProgress) {
  const Scene s = stopped_lead_scene();
  const MapIndex map(s.map);
  const PlannerInput in{s, map, s.history_steps};
  const std::vector<PlannedTrajectory> proposals = {
      // 0: on at 10 m/s: its front (x + 2.5) meets the lead's back (77.5) when x = 75, at 3.5 s.
      along_x(40.0, 0.0, [](double t) { return 10.0 * t; }),
      // 1: brakes at 2.5 m/s^2 to a stop 20 m on, 15 m behind the lead.
      along_x(40.0, 0.0, [](double t) { return t < 4.0 ? 10.0 * t - 1.25 * t * t : 20.0; }),
      // 2: creeps at 2 m/s.
      along_x(40.0, 0.0, [](double t) { return 2.0 * t; }),
      // 3: 20 m backwards against the lane, heading back: wrong way from 6 m on.
      along_x(40.0, kPi, [](double t) { return -5.0 * t; }),
      // 4: 3 m backwards against the lane: between 2 and 6 m.
      along_x(40.0, kPi, [](double t) { return -0.75 * t; }),
  };
  const std::vector<double> progress = {40.0, 20.0, 8.0, -20.0, -3.0};
  const std::vector<ProposalScore> sc = score_proposals(in, proposals, progress, 40);
  ASSERT_EQ(sc.size(), proposals.size());
  EXPECT_EQ(sc[0].multiplier, 0.0);
  EXPECT_NEAR(sc[0].first_infraction, 3.5, 0.15);
  EXPECT_EQ(sc[1].multiplier, 1.0);
  EXPECT_EQ(sc[1].ttc, 1.0);
  EXPECT_EQ(sc[1].first_infraction, 1e9);
  EXPECT_EQ(sc[2].multiplier, 1.0);
  EXPECT_EQ(sc[2].ttc, 1.0);
  EXPECT_EQ(sc[3].direction, 0.0);
  EXPECT_EQ(sc[3].multiplier, 0.0);
  // Checked every second state, 1 m apart: 6 m are reached at state 11.
  EXPECT_NEAR(sc[3].first_infraction, 1.2, 1e-6);
  EXPECT_EQ(sc[4].direction, 0.5);
  EXPECT_EQ(sc[4].multiplier, 0.5);
  // Progress is normalised by the best of the proposals without an
  // infraction (20 m, not the colliding 40 m); negative progress counts 0.
  const double best = 20.0;
  for (size_t p = 0; p < sc.size(); ++p) {
    EXPECT_EQ(sc[p].progress, progress[p]);
    const double expected =
        sc[p].multiplier * (5.0 * std::max(0.0, progress[p]) / best + 5.0 * sc[p].ttc + 2.0 * sc[p].comfort) / 12.0;
    EXPECT_NEAR(sc[p].score, expected, 1e-12) << "proposal " << p;
  }
  EXPECT_EQ(best_proposal(sc), 1);
  // Scoring the first 30 states only (3 s), the on-going proposal has no contact yet.
  EXPECT_EQ(score_proposals(in, proposals, progress, 30)[0].multiplier, 1.0);
}

TEST(ProposalScorer, AFollowerThatRunsIntoTheEgoFromBehindIsJudgedAtItsFirstContact) {
  // The ego brakes from 10 m/s at 2.5 m/s^2 (rear at 37.5 + 10 t - 1.25 t^2);
  // a follower forecast on at 15 m/s, 20 m behind (front at 22.5 + 15 t),
  // meets its rear at t = 2 s, the ego still at 5 m/s: the follower's fault.
  // Forecast on through the ego, its box later covers the ego's front, and
  // judged there the contact would be the ego's.
  Scene s = stopped_lead_scene();
  s.agents[1] = straight_agent(20.0 - 15.0 * 0.1 * s.history_steps, 0.0, 15.0, s.num_steps);
  s.agents[1].length = 5.0f;
  s.agents[1].width = 2.0f;
  const MapIndex map(s.map);
  const PlannerInput in{s, map, s.history_steps};
  const PlannedTrajectory brake = along_x(40.0, 0.0, [](double t) { return t < 4.0 ? 10.0 * t - 1.25 * t * t : 20.0; });
  const ProposalScore sc = score_proposals(in, {brake}, {20.0}, 40)[0];
  EXPECT_EQ(sc.multiplier, 1.0);
  EXPECT_EQ(sc.first_infraction, 1e9);
  // The same follower ahead of the ego is the ego's to avoid: it starts
  // 10 m ahead at 2 m/s and the ego, on at 10 m/s, runs into it.
  s.agents[1] = straight_agent(50.0 - 2.0 * 0.1 * s.history_steps, 0.0, 2.0, s.num_steps);
  s.agents[1].length = 5.0f;
  s.agents[1].width = 2.0f;
  const PlannedTrajectory on = along_x(40.0, 0.0, [](double t) { return 10.0 * t; });
  const ProposalScore hit = score_proposals(in, {on}, {40.0}, 40)[0];
  EXPECT_EQ(hit.multiplier, 0.0);
  // Fronts 5 m apart, closing at 8 m/s: 0.625 s.
  EXPECT_NEAR(hit.first_infraction, 0.625, 0.1);
}

TEST(ProposalScorer, BrakingForecastsKeepABrakingLeadBraking) {
  // A lead 15 m ahead (a 10 m gap) at 10 m/s that braked at 6 m/s^2 over the
  // last 0.5 s. Kept at 10 m/s (PDM-Closed's forecast) it stays ahead of an
  // ego on at 10 m/s; braked on, it stops after 8.33 m (1.67 s) and the ego
  // meets its rear at 10 + 8.33 = 10 t: t = 1.83 s.
  Scene s = stopped_lead_scene();
  const int h = s.history_steps;
  Agent& lead = s.agents[1];
  std::vector<double> v(s.num_steps), x(s.num_steps);
  for (int k = 0; k < s.num_steps; ++k) v[k] = std::max(0.0, 10.0 + 0.6 * std::min(5, h - k));
  x[h] = 55.0;
  for (int k = h; k > 0; --k) x[k - 1] = x[k] - 0.05 * (v[k - 1] + v[k]);
  for (int k = h + 1; k < s.num_steps; ++k) x[k] = x[k - 1] + 0.05 * (v[k - 1] + v[k]);
  for (int k = 0; k < s.num_steps; ++k) lead.states[k] = {float(x[k]), 0.f, 0.f, float(v[k]), 0.f};
  const MapIndex map(s.map);
  const PlannerInput in{s, map, h};
  const PlannedTrajectory on = along_x(40.0, 0.0, [](double t) { return 10.0 * t; });
  const ProposalScore kept = score_proposals(in, {on}, {40.0}, 40, 0, false)[0];
  EXPECT_EQ(kept.multiplier, 1.0);
  const ProposalScore braked = score_proposals(in, {on}, {40.0}, 40, 0, true)[0];
  EXPECT_EQ(braked.multiplier, 0.0);
  EXPECT_NEAR(braked.first_infraction, 1.83, 0.1);
  // A lead that keeps its 10 m/s is forecast keeping it either way.
  s.agents[1] = straight_agent(55.0 - 1.0 * h, 0.0, 10.0, s.num_steps);
  s.agents[1].length = 5.0f;
  s.agents[1].width = 2.0f;
  EXPECT_EQ(score_proposals(in, {on}, {40.0}, 40, 0, true)[0].multiplier, 1.0);
}

TEST(ProposalScorer, BestProposalBreaksTiesByOrderAndFallsBackToTheLatestInfraction) {
  auto score = [](double s, double first) {
    ProposalScore p;
    p.score = s;
    p.multiplier = s > 0.0 ? 1.0 : 0.0;
    p.first_infraction = first;
    return p;
  };
  EXPECT_EQ(best_proposal({score(0.5, 1e9), score(0.8, 1e9), score(0.8, 1e9)}), 1);
  EXPECT_EQ(best_proposal({score(0.8, 1e9), score(0.8 + 1e-12, 1e9)}), 0);
  EXPECT_EQ(best_proposal({score(0.0, 1.0), score(0.0, 2.5), score(0.0, 2.5), score(0.0, 0.3)}), 1);
  EXPECT_EQ(best_proposal({score(0.0, 1.0)}), 0);
}

TEST(ProposalScorer, EmergencyBrakeRampsTheDecelerationAlongThePath) {
  const Scene s = stopped_lead_scene();
  const RoutePath path(s, s.ego().states[s.history_steps].pose());
  const double s0 = path.line().project({40.0, 0.0}).s;
  const PlannedTrajectory b = emergency_brake(path, s0, 0.0, 10.0, 60, 0.1);
  ASSERT_EQ(b.states.size(), 60u);
  // a_k = max(-4, -0.8 (k + 1)): after 5 steps 10 - 0.1 (0.8 + 1.6 + 2.4 + 3.2 + 4.0) = 8.8 m/s, then -0.4 per step.
  EXPECT_NEAR(b.states[4].speed(), 8.8, 1e-5);
  EXPECT_NEAR(b.states[9].speed(), 6.8, 1e-5);
  EXPECT_NEAR(b.states[59].speed(), 0.0, 1e-6);
  double x = 40.0, v = 10.0, a = 0.0;
  for (int k = 0; k < 60; ++k) {
    a = std::max(-4.0, a - 0.8);
    const double v_new = std::max(0.0, v + a * 0.1);
    x += 0.5 * (v + v_new) * 0.1;
    v = v_new;
    EXPECT_NEAR(b.states[k].x, x, 1e-3) << k;
    EXPECT_NEAR(b.states[k].y, 0.0, 1e-4) << k;
  }
  // Already braking at 4 m/s^2 there is no ramp: 10 - 0.4 (k + 1); beyond the
  // cap the deceleration is 4 m/s^2 too.
  for (double decel0 : {4.0, 6.0}) {
    const PlannedTrajectory braking = emergency_brake(path, s0, 0.0, 10.0, 30, 0.1, decel0);
    for (int k = 0; k < 30; ++k) EXPECT_NEAR(braking.states[k].speed(), std::max(0.0, 10.0 - 0.4 * (k + 1)), 1e-5) << k;
  }
}

TEST(ProposalScorer, ACandidateKeepsTheTokenPlannerOffTheStoppedLead) {
  // Greedy plans at constant velocity run into the standing vehicle; with a
  // braking candidate (the IDM token policy) beside them, the scored choice
  // stops behind it.
  const Scene s = stopped_lead_scene();
  const TokenVocabulary vocab = testing::fitted_vocabulary(testing::generated_scenes(3, 21), 64);
  ClosedLoopOptions o;
  o.replan_interval = 5;
  o.horizon_steps = 100;
  auto planner = [&](int candidates) {
    PlanCandidates c;
    c.candidates = candidates;
    if (candidates > 1) c.sampler = std::make_shared<IdmTokenPolicy>(vocab);
    return TokenPlanner(std::make_shared<ConstantVelocityTokenPolicy>(vocab), nullptr, vocab, "cv", 8, 1, c);
  };
  TokenPlanner alone = planner(1);
  const ClosedLoopRun hit = run_closed_loop(s, alone, o);
  EXPECT_LT(hit.metrics.no_at_fault_collisions, 1.0);
  TokenPlanner scored = planner(2);
  const ClosedLoopRun kept = run_closed_loop(s, scored, o);
  EXPECT_EQ(kept.metrics.no_at_fault_collisions, 1.0);
  EXPECT_LT(kept.ego.back().x, 77.5 - 2.5);
  EXPECT_GT(kept.ego.back().x, 45.0);
  PlanCandidates no_sampler;
  no_sampler.candidates = 3;
  EXPECT_THROW(TokenPlanner(std::make_shared<ConstantVelocityTokenPolicy>(vocab), nullptr, vocab, "cv", 8, 1, no_sampler),
               std::invalid_argument);
}

// The ego at 20 m/s, 200 m behind a standing vehicle, replanning every
// token for 15 s, its plans (and candidates) at constant velocity.
struct FastApproach {
  Scene s = stopped_lead_scene(20.0, 220.0);
  TokenVocabulary vocab = testing::fitted_vocabulary(testing::generated_scenes(3, 21), 64);
  ClosedLoopOptions o = [] {
    ClosedLoopOptions loop;
    loop.replan_interval = 5;
    loop.horizon_steps = 150;
    return loop;
  }();
  TokenPlanner planner(int candidates, bool stopping_check) const {
    PlanCandidates c;
    c.candidates = candidates;
    c.stopping_check = stopping_check;
    if (candidates > 1) c.sampler = std::make_shared<ConstantVelocityTokenPolicy>(vocab);
    return TokenPlanner(std::make_shared<ConstantVelocityTokenPolicy>(vocab), nullptr, vocab, "cv", 8, 1, c);
  }
};

TEST(ProposalScorer, TheStoppingCheckBrakesInTimeWhereTheEmergencyRuleIsTooLate) {
  // At 20 m/s the brake needs about 55 m; the emergency rule fires once the
  // constant-velocity plan meets the standing vehicle within 2 s (40 m), too
  // late. The stopping check brakes once the plan followed for 1 s more and
  // braked from there would meet it.
  const FastApproach f;
  const Scene& s = f.s;
  const TokenVocabulary& vocab = f.vocab;
  const ClosedLoopOptions& o = f.o;
  TokenPlanner emergency_only = f.planner(2, false);
  const ClosedLoopRun late = run_closed_loop(s, emergency_only, o);
  EXPECT_LT(late.metrics.no_at_fault_collisions, 1.0);
  TokenPlanner with_brake = f.planner(1, true);
  const ClosedLoopRun kept = run_closed_loop(s, with_brake, o);
  EXPECT_EQ(kept.metrics.no_at_fault_collisions, 1.0);
  EXPECT_LT(kept.ego.back().x, 217.5 - 2.5);
  EXPECT_LT(kept.ego.back().speed(), 2.0) << "x " << kept.ego.back().x;
  // `eval.stopping_check` reaches the planner `awm eval` builds.
  PlannerResources res;
  res.vocab = &vocab;
  res.max_agents = 8;
  res.planning.stopping_check = true;
  const std::unique_ptr<Planner> from_spec = make_planner("tokens:constant-velocity", res);
  EXPECT_EQ(run_closed_loop(s, *from_spec, o).metrics.no_at_fault_collisions, 1.0);
  res.planning.stopping_check = false;
  EXPECT_LT(run_closed_loop(s, *make_planner("tokens:constant-velocity", res), o).metrics.no_at_fault_collisions, 1.0);
}

TEST(ProposalScorer, RecordedPlansSayWhetherTheStoppingCheckReplacedThem) {
  // Recorded at every token boundary (finetune.rollouts = closed_loop): the
  // constant-velocity plans are followed while the standing vehicle is far,
  // and marked not followed from the boundary on where the stopping check
  // brakes instead; there the ego slows, where it was followed it holds 20 m/s.
  const FastApproach f;
  const Scene& s = f.s;
  const ClosedLoopOptions& o = f.o;
  TokenPlanner planner = f.planner(1, true);
  PlanRecording rec;
  for (int t = s.history_steps; t < s.history_steps + o.horizon_steps; t += 5) rec.token_boundaries.push_back(t);
  planner.record_plans(&rec);
  const ClosedLoopRun run = run_closed_loop(s, planner, o);
  ASSERT_EQ(rec.plans.size(), rec.token_boundaries.size());
  int followed = 0, braked = 0, first_braked = -1;
  for (const RecordedPlan& p : rec.plans) {
    const int k = p.t0 - s.history_steps;  // run.ego[k]: the ego at scene step p.t0
    ASSERT_LT(k + 5, static_cast<int>(run.ego.size()));
    const double slowed = run.ego[k].speed() - run.ego[k + 5].speed();
    if (p.followed) {
      ++followed;
      if (first_braked < 0) {
        EXPECT_LT(std::abs(slowed), 0.2) << "t0 " << p.t0;
      }
    } else {
      ++braked;
      if (first_braked < 0) first_braked = p.t0;
      if (run.ego[k].speed() > 1.0) {
        EXPECT_GT(slowed, 0.5) << "t0 " << p.t0;
      }
    }
  }
  EXPECT_GE(followed, 5);
  EXPECT_GE(braked, 3);
  // The check braked in time: the run before its first brake went on at 20 m/s.
  ASSERT_GT(first_braked, s.history_steps);
  EXPECT_EQ(run.metrics.no_at_fault_collisions, 1.0);
}

}  // namespace
}  // namespace awm
