#include <gtest/gtest.h>

#include <cmath>

#include "rollout/token_feasibility.h"
#include "rollout/token_rollout.h"
#include "tests/test_support.h"
#include "scenario/scenario_generator.h"
#include "scenario/synthetic_scenes.h"

namespace awm {
namespace {

// A quarter of a second of a left arc of radius R per sub-step angle `dtheta`.
MotionToken arc(double R, double dtheta) {
  MotionToken t;
  for (int j = 0; j < kStepsPerToken; ++j) {
    const double th = dtheta * (j + 1);
    t.poses[j] = Pose2(R * std::sin(th), R * (1.0 - std::cos(th)), th);
  }
  return t;
}

TokenVocabulary small_vocab() {
  TokenVocabulary v;
  v.tokens[0] = {straight_token(0.0), straight_token(5.0), arc(10.0, 0.05), straight_token(2.5)};
  v.tokens[1] = {straight_token(0.0), straight_token(0.7)};
  v.tokens[2] = {straight_token(0.0), straight_token(2.5)};
  v.finalize();
  return v;
}

// A straight 400 m road with `n` vehicles 30 m apart in its lane.
Scene road(int n, double speed = 10.0) {
  Scene s = straight_road_scene({});
  for (int i = 0; i < n; ++i) s.agents.push_back(straight_agent(10 + 30 * i, 0.0, speed, s.num_steps));
  return s;
}

TEST(Gamma, StraightTokenIsExact) {
  const TokenVocabulary v = small_vocab();
  const Scene s = road(1);
  const RolloutBatch batch = RolloutBatch::make({&s}, 1);
  RolloutState st;
  st.batch = &batch;
  st.pose = {Pose2(3.0, -1.0, 0.0)};
  st.velocity = {Vec2(10.0, 0.0)};
  st.alive = {1};
  st.type = {AgentType::kVehicle};
  st.last_token = {-1};
  std::vector<AgentState> sub;
  transition(v, {1}, &st, &sub);
  ASSERT_EQ(sub.size(), 5u);
  for (int j = 0; j < 5; ++j) {
    EXPECT_NEAR(sub[j].x, 3.0 + (j + 1), 1e-6);
    EXPECT_NEAR(sub[j].vx, 10.0, 1e-4);
  }
  EXPECT_NEAR(st.pose[0].x, 8.0, 1e-12);
  EXPECT_EQ(st.last_token[0], 1);
  EXPECT_EQ(st.token_step, 1);
  EXPECT_EQ(st.scene_step, 5);
}

TEST(Gamma, TurningTokenComposesInTheAgentFrame) {
  const TokenVocabulary v = small_vocab();
  const Scene s = road(1);
  const RolloutBatch batch = RolloutBatch::make({&s}, 1);
  RolloutState st;
  st.batch = &batch;
  st.pose = {Pose2(10.0, 5.0, kPi / 2)};  // facing +y
  st.velocity = {Vec2()};
  st.alive = {1};
  st.type = {AgentType::kVehicle};
  st.last_token = {-1};
  std::vector<AgentState> sub;
  transition(v, {2}, &st, &sub);
  // In the agent frame the arc goes forward (x) and left (y); facing +y,
  // forward is +y and left is -x.
  const double R = 10.0, th = 0.25;
  EXPECT_NEAR(st.pose[0].x, 10.0 - R * (1.0 - std::cos(th)), 1e-9);
  EXPECT_NEAR(st.pose[0].y, 5.0 + R * std::sin(th), 1e-9);
  EXPECT_NEAR(st.pose[0].heading, kPi / 2 + th, 1e-9);
  EXPECT_NEAR(sub[4].heading, kPi / 2 + th, 1e-6);
}

TEST(Sampling, GreedyTopKTemperatureAndLogProb) {
  const float logits[2] = {0.f, float(std::log(3.0))};  // p = 0.25, 0.75
  double lp = 0.0;
  EXPECT_EQ(sample_token(logits, 2, 1.0, 0, true, 0.0, &lp), 1);
  EXPECT_NEAR(lp, std::log(0.75), 1e-6);
  EXPECT_EQ(sample_token(logits, 2, 1.0, 0, false, 0.2, &lp), 1);  // sorted: 0.75 first
  EXPECT_NEAR(lp, std::log(0.75), 1e-6);
  EXPECT_EQ(sample_token(logits, 2, 1.0, 0, false, 0.8, &lp), 0);
  EXPECT_NEAR(lp, std::log(0.25), 1e-6);
  EXPECT_EQ(sample_token(logits, 2, 1.0, 1, false, 0.99, &lp), 1);  // top-1 is greedy
  EXPECT_NEAR(lp, 0.0, 1e-12);
  // Temperature 2: p proportional to 1 and sqrt(3).
  sample_token(logits, 2, 2.0, 0, false, 0.99, &lp);
  EXPECT_NEAR(lp, std::log(1.0 / (1.0 + std::sqrt(3.0))), 1e-6);
}

TEST(Sampling, FeasibleTokensAreRedrawnFromTheRestOfTheDistribution) {
  const float logits[3] = {float(std::log(0.5)), float(std::log(0.3)), float(std::log(0.2))};
  const auto not_zero = [](int k) { return k != 0; };
  const auto never = [](int) { return false; };
  const auto always = [](int) { return true; };
  double lp = 0.0;
  // Inverse CDF over (0.5, 0.3, 0.2): u = 0.6 is token 1, which passes.
  EXPECT_EQ(sample_feasible_token(logits, 3, 1.0, 0, false, 0.6, 0.99, not_zero, &lp), 1);
  EXPECT_NEAR(lp, std::log(0.3), 1e-6);
  // u = 0.1 is token 0, which fails: the redraw is over (0.3, 0.2) / 0.5,
  // u_redraw = 0.5 -> token 1, 0.7 -> token 2.
  EXPECT_EQ(sample_feasible_token(logits, 3, 1.0, 0, false, 0.1, 0.5, not_zero, &lp), 1);
  EXPECT_NEAR(lp, std::log(0.3), 1e-6);  // under the unfiltered distribution
  EXPECT_EQ(sample_feasible_token(logits, 3, 1.0, 0, false, 0.1, 0.7, not_zero, &lp), 2);
  EXPECT_NEAR(lp, std::log(0.2), 1e-6);
  // Nothing passes: the plain pick.
  EXPECT_EQ(sample_feasible_token(logits, 3, 1.0, 0, false, 0.7, 0.1, never, &lp), 1);
  EXPECT_NEAR(lp, std::log(0.3), 1e-6);
  // Top-1 holds only token 0: the whole vocabulary's most likely token that
  // passes, whatever u_redraw.
  for (double u_redraw : {0.1, 0.7, 0.99}) {
    EXPECT_EQ(sample_feasible_token(logits, 3, 1.0, 1, false, 0.3, u_redraw, not_zero, &lp), 1);
    EXPECT_NEAR(lp, std::log(0.3), 1e-6);
  }
  EXPECT_EQ(sample_feasible_token(logits, 3, 1.0, 1, false, 0.3, 0.1, [](int k) { return k == 2; }, &lp), 2);
  EXPECT_NEAR(lp, std::log(0.2), 1e-6);
  // Top-2 renormalises to (0.625, 0.375): the redraw stays in it.
  EXPECT_EQ(sample_feasible_token(logits, 3, 1.0, 2, false, 0.3, 0.99, not_zero, &lp), 1);
  EXPECT_NEAR(lp, std::log(0.375), 1e-6);
  // Greedy: the most likely token that passes, its full-softmax log-probability.
  EXPECT_EQ(sample_feasible_token(logits, 3, 1.0, 0, true, 0.0, 0.99, not_zero, &lp), 1);
  EXPECT_NEAR(lp, std::log(0.3), 1e-6);
  EXPECT_EQ(sample_feasible_token(logits, 3, 1.0, 0, true, 0.0, 0.0, [](int k) { return k == 2; }, &lp), 2);
  EXPECT_EQ(sample_feasible_token(logits, 3, 1.0, 0, true, 0.0, 0.0, never, &lp), 0);
  EXPECT_NEAR(lp, std::log(0.5), 1e-6);
  // With every token feasible it is sample_token.
  for (double u : {0.05, 0.45, 0.55, 0.95}) {
    double a = 0.0, b = 0.0;
    EXPECT_EQ(sample_feasible_token(logits, 3, 0.7, 0, false, u, 0.5, always, &a), sample_token(logits, 3, 0.7, 0, false, u, &b));
    EXPECT_DOUBLE_EQ(a, b);
  }
}

// By a naive loop over many draws: the filtered sampler samples
// p(k) / P(feasible) on the feasible tokens, 0 elsewhere.
TEST(Sampling, TheFilteredSamplerSamplesTheRestrictedDistribution) {
  const float logits[4] = {float(std::log(0.4)), float(std::log(0.3)), float(std::log(0.2)), float(std::log(0.1))};
  const auto feasible = [](int k) { return k == 1 || k == 3; };
  std::vector<double> count(4, 0.0);
  const int n = 20000;
  for (int i = 0; i < n; ++i)
    ++count[sample_feasible_token(logits, 4, 1.0, 0, false, crn_uniform(7, 11, i, 0, 0), crn_uniform(7, 11, i, 1, 0),
                                  feasible, nullptr)];
  EXPECT_EQ(count[0] + count[2], 0.0);
  EXPECT_NEAR(count[1] / n, 0.3 / 0.4, 0.015);
  EXPECT_NEAR(count[3] / n, 0.1 / 0.4, 0.015);
}

// Vehicle tokens: standing, 5 m ahead, and 5 m ahead drifting 4 m left.
TokenVocabulary drift_vocab() {
  TokenVocabulary v = small_vocab();
  MotionToken drift;
  for (int j = 0; j < kStepsPerToken; ++j) drift.poses[j] = Pose2(1.0 * (j + 1), 0.8 * (j + 1), 0.0);
  v.tokens[0] = {straight_token(0.0), straight_token(5.0), drift};
  v.finalize();
  return v;
}

RolloutState state_of(const RolloutBatch& batch, const Scene& s) {
  RolloutState st;
  st.batch = &batch;
  const size_t n = s.agents.size();
  st.pose.resize(n);
  st.velocity.resize(n);
  st.alive.assign(n, 0);
  st.type.resize(n);
  st.last_token.assign(n, -1);
  for (size_t i = 0; i < n; ++i) st.place(i, s.agents[i], s.history_steps);
  return st;
}

TEST(Feasibility, KeepOnRoadRejectsLeavingTheRoadNotStayingOut) {
  const TokenVocabulary v = drift_vocab();
  Scene s = straight_road_scene({});  // drivable for |y| <= 3.5
  s.agents.push_back(straight_agent(10.0, 0.0, 10.0, s.num_steps));
  s.agents.push_back(straight_agent(100.0, 5.0, 0.0, s.num_steps));  // already 2.45 m out with its left corners
  const RolloutBatch batch = RolloutBatch::make({&s}, 1);
  const RolloutState st = state_of(batch, s);
  TokenFeasibility f(v);
  f.begin_step(st);
  FeasibilityOptions road;
  road.keep_on_road = true;
  EXPECT_TRUE(f.feasible(0, 1, road));
  EXPECT_FALSE(f.feasible(0, 2, road));  // ends at y = 4: corners at 4.95 m
  EXPECT_TRUE(f.feasible(0, 2, FeasibilityOptions{}));
  EXPECT_TRUE(f.feasible(1, 0, road));   // standing out there goes no further out
  EXPECT_TRUE(f.feasible(1, 1, road));
  EXPECT_FALSE(f.feasible(1, 2, road));
  road.offroad_margin = 2.0;
  EXPECT_TRUE(f.feasible(0, 2, road));  // 1.45 m out is within a 2 m margin

  // The map index a rollout hands over (RolloutState::maps) is the one read:
  // on a 12 m wide road the drift stays on it.
  StraightRoad wide_road;
  wide_road.drivable_half_width = 6.f;
  const Scene wide = straight_road_scene(wide_road);
  const MapIndex wide_index(wide.map);
  RolloutState handed = st;
  handed.maps = {&wide_index};
  road.offroad_margin = 0.3;
  f.begin_step(handed);
  EXPECT_TRUE(f.feasible(0, 2, road));
  f.begin_step(st);  // without it, the filter indexes the scene's own map again
  EXPECT_FALSE(f.feasible(0, 2, road));
}

TEST(Feasibility, AvoidContactSeesCommittedTokensAndSkipsAgentsInContact) {
  const TokenVocabulary v = drift_vocab();
  Scene s = straight_road_scene({});
  s.agents.push_back(straight_agent(10.0, 0.0, 10.0, s.num_steps));  // at x = 30 at the history end
  s.agents.push_back(straight_agent(36.0, 0.0, 0.0, s.num_steps));   // stands 1.5 m ahead of agent 0's front
  s.agents.push_back(straight_agent(10.0, -30.0, 0.0, s.num_steps));  // far off: never in the way
  const RolloutBatch batch = RolloutBatch::make({&s}, 1);
  const RolloutState st = state_of(batch, s);
  TokenFeasibility f(v);
  f.begin_step(st);
  FeasibilityOptions contact;
  contact.avoid_contact = true;
  EXPECT_FALSE(f.feasible(0, 1, contact));  // 5 m ahead ends inside agent 1
  EXPECT_TRUE(f.feasible(0, 0, contact));
  EXPECT_TRUE(f.feasible(0, 1, FeasibilityOptions{}));
  f.commit(1, 1);  // agent 1 drives 5 m ahead too: the gap stays
  EXPECT_TRUE(f.feasible(0, 1, contact));
  f.begin_step(st);  // a new step forgets the commits
  EXPECT_FALSE(f.feasible(0, 1, contact));

  // Agents already in contact are not checked against each other.
  s.agents[1] = straight_agent(33.0, 0.0, 0.0, s.num_steps);
  const RolloutState touching = state_of(batch, s);
  f.begin_step(touching);
  EXPECT_TRUE(f.feasible(0, 1, contact));
}

TEST(Sampling, AStandingAgentDepartsWhenStandingThroughTheHorizonIsTheLessLikely) {
  // p = (0.5, 0.1, 0.3, 0.1), tokens 0 and 1 standing: p_stand = 0.6.
  const float logits[4] = {float(std::log(0.5)), float(std::log(0.1)), float(std::log(0.3)), float(std::log(0.1))};
  const uint8_t stands[4] = {1, 1, 0, 0};
  double lp = 0.0;
  EXPECT_EQ(departing_greedy_token(logits, 4, stands, 1, &lp), 0);  // 0.6 >= 1/2: stand, as plain greedy
  EXPECT_NEAR(lp, std::log(0.5), 1e-6);
  EXPECT_EQ(departing_greedy_token(logits, 4, stands, 2, &lp), 2);  // 0.36 < 1/2: the likeliest moving token
  EXPECT_NEAR(lp, std::log(0.3), 1e-6);
  // A moving argmax is kept; with no moving token there is nothing to take.
  const uint8_t moving_first[4] = {0, 1, 1, 1}, all_stand[4] = {1, 1, 1, 1};
  EXPECT_EQ(departing_greedy_token(logits, 4, moving_first, 8, &lp), 0);
  EXPECT_EQ(departing_greedy_token(logits, 4, all_stand, 8, &lp), 0);
  // Exactly even odds stay: p_stand = 1/2 at horizon 1, 1/4 at horizon 2.
  const float even[2] = {0.f, 0.f};
  const uint8_t first_stands[2] = {1, 0};
  EXPECT_EQ(departing_greedy_token(even, 2, first_stands, 1, &lp), 0);
  EXPECT_EQ(departing_greedy_token(even, 2, first_stands, 2, &lp), 1);
  EXPECT_NEAR(lp, std::log(0.5), 1e-12);
}

TEST(Sampling, StandingTokensMoveLessThanATenthOfAMetre) {
  std::vector<MotionToken> tokens{straight_token(0.0), straight_token(0.099), straight_token(0.1), straight_token(3.0)};
  tokens[0].poses.back().y = 0.05;  // sideways 5 cm: still standing
  EXPECT_EQ(standing_tokens(tokens), (std::vector<uint8_t>{1, 1, 0, 0}));
}

// Samples uniformly over the vocabulary with common random numbers; an
// attacker always brakes (token 0).
class RandomWalk : public TokenPolicy {
 public:
  void act(const RolloutState& state, const std::vector<uint8_t>& control, uint64_t seed,
           std::vector<int32_t>* tokens, std::vector<float>* log_probs) override {
    const RolloutBatch& b = *state.batch;
    for (int r = 0; r < b.B; ++r)
      for (int i = 0; i < b.N; ++i) {
        const size_t s = size_t(r) * b.N + i;
        if (!control[s]) continue;
        if (b.roles[s] == Role::kAttacker) {
          (*tokens)[s] = 0;
          (*log_probs)[s] = 0.f;
          continue;
        }
        const float logits[4] = {0.f, 0.f, 0.f, 0.f};
        double lp;
        const double u = crn_uniform(seed, b.scenes[r]->seed, i, state.token_step, b.sample[r]);
        (*tokens)[s] = sample_token(logits, 4, 1.0, 0, false, u, &lp);
        (*log_probs)[s] = float(lp);
      }
  }
};

TEST(Rollout, CommonRandomNumbersAcrossBranches) {
  const TokenVocabulary v = small_vocab();
  Scene s = road(4);
  s.seed = 42;
  std::vector<Role> normal(4, Role::kBackground), attack(4, Role::kBackground);
  normal[0] = attack[0] = Role::kEgo;
  attack[2] = Role::kAttacker;
  const RolloutBatch batch = RolloutBatch::make({&s}, 2, {normal, attack});
  ASSERT_EQ(batch.B, 4);  // (sample 0: normal, attack), (sample 1: normal, attack)
  RandomWalk policy;
  const RolloutRecord r = rollout(batch, v, policy, policy, 16, 7);
  auto tok = [&](int b, int i, int t) { return r.tokens[(size_t(b) * r.N + i) * r.T + t]; };
  int differs_attacker = 0, differs_samples = 0;
  for (int t = 0; t < 16; ++t) {
    for (int i : {0, 1, 3}) {
      EXPECT_EQ(tok(0, i, t), tok(1, i, t)) << "agent " << i << " token " << t;
      EXPECT_EQ(tok(2, i, t), tok(3, i, t));
    }
    differs_attacker += tok(0, 2, t) != tok(1, 2, t);
    differs_samples += tok(0, 1, t) != tok(2, 1, t);
    EXPECT_EQ(tok(1, 2, t), 0);
    EXPECT_NEAR(r.log_probs[(size_t(0) * r.N + 1) * r.T + t], std::log(0.25), 1e-6);
  }
  EXPECT_GT(differs_attacker, 0);
  EXPECT_GT(differs_samples, 0);
  // The same seed gives the same record.
  const RolloutRecord again = rollout(batch, v, policy, policy, 16, 7);
  EXPECT_EQ(again.tokens, r.tokens);
}

TEST(Rollout, GatherRolloutsCopiesThePicksAndPadsTheirSlots) {
  const TokenVocabulary v = small_vocab();
  Scene two = road(2), three = road(3);
  two.seed = 1;
  three.seed = 2;
  const RolloutBatch batch = RolloutBatch::make({&two, &three}, 2);  // N = 3
  RandomWalk policy;
  const RolloutRecord r = rollout(batch, v, policy, policy, 4, 7);
  const RolloutRecord g = gather_rollouts({{&r, 3}, {&r, 0}}, 5);
  ASSERT_EQ(g.B, 2);
  ASSERT_EQ(g.N, 5);
  ASSERT_EQ(g.T, 4);
  const int K = 5 * 4 + 1;
  const int from[2] = {3, 0};
  for (int o = 0; o < 2; ++o) {
    const int b = from[o];
    for (int i = 0; i < 5; ++i) {
      const bool copied = i < r.N;
      EXPECT_EQ(g.alive[o * 5 + i], copied ? r.alive[b * r.N + i] : 0) << o << " " << i;
      for (int t = 0; t < 4; ++t) {
        EXPECT_EQ(g.tokens[(o * 5 + i) * 4 + t], copied ? r.tokens[(b * r.N + i) * 4 + t] : -1);
        EXPECT_EQ(g.log_probs[(o * 5 + i) * 4 + t], copied ? r.log_probs[(b * r.N + i) * 4 + t] : 0.f);
        EXPECT_EQ(g.present[(o * 5 + i) * 4 + t], copied ? r.present[(b * r.N + i) * 4 + t] : 0);
      }
      for (int k = 0; k < K; ++k)
        EXPECT_EQ(g.states[(o * 5 + i) * K + k].x, copied ? r.states[(b * r.N + i) * K + k].x : 0.f);
    }
    for (int t = 0; t < 4; ++t) {
      EXPECT_EQ(g.ego_progress[o * 4 + t], r.ego_progress[b * 4 + t]);
      EXPECT_EQ(g.ego_collision[o * 4 + t], r.ego_collision[b * 4 + t]);
    }
  }
  EXPECT_EQ(g.ego_tokens()[4], r.ego_tokens()[0]);  // pick 1 is rollout 0
  // Rollout 0 plays `two`: its third slot is padding and may be dropped;
  // rollout 2 plays `three`, whose third agent may not.
  EXPECT_EQ(gather_rollouts({{&r, 0}}, 2).N, 2);
  EXPECT_THROW(gather_rollouts({{&r, 2}}, 2), std::invalid_argument);
  const RolloutRecord shorter = rollout(batch, v, policy, policy, 3, 7);
  EXPECT_THROW(gather_rollouts({{&r, 0}, {&shorter, 0}}, 3), std::invalid_argument);
  EXPECT_THROW(gather_rollouts({}, 3), std::invalid_argument);
}

TEST(Rollout, RecordSceneHoldsTheLogThenTheRolledOutStates) {
  const TokenVocabulary v = small_vocab();
  Scene s = road(4);
  s.traffic_lights.push_back({0, std::vector<uint8_t>(s.num_steps, 1)});
  const RolloutBatch batch = RolloutBatch::make({&s}, 1);
  RandomWalk policy;
  const RolloutRecord r = rollout(batch, v, policy, policy, 6, 3);
  const Scene out = record_scene(batch, r, 0);
  const int h = s.history_steps;
  ASSERT_EQ(out.num_steps, h + 31);
  ASSERT_EQ(out.traffic_lights[0].status.size(), size_t(out.num_steps));
  for (size_t i = 0; i < s.agents.size(); ++i) {
    ASSERT_EQ(out.agents[i].states.size(), size_t(out.num_steps));
    for (int t = 0; t < h; ++t) {
      EXPECT_EQ(out.agents[i].states[t], s.agents[i].states[t]) << i << " " << t;
      EXPECT_EQ(out.agents[i].valid[t], s.agents[i].valid[t]);
    }
    for (int k = 0; k <= 30; ++k) {
      EXPECT_TRUE(out.agents[i].valid[h + k]);
      EXPECT_EQ(out.agents[i].states[h + k], r.state(0, static_cast<int>(i), k)) << i << " " << k;
    }
  }
  EXPECT_FALSE(out.agents[1].states[h + 30] == s.agents[1].states[h + 30]) << "the rollout, not the log";
}

TEST(Rollout, LogReplayFollowsTheLogAndPaddingStaysEmpty) {
  const std::vector<Scene> scenes = testing::generated_scenes(6, 21);
  const TokenVocabulary vocab = testing::fitted_vocabulary(scenes, 512);
  std::vector<const Scene*> ptrs;
  for (const Scene& s : scenes) ptrs.push_back(&s);
  const RolloutBatch batch = RolloutBatch::make(ptrs, 1);
  LogReplayTokenPolicy replay(vocab);
  const RolloutRecord r = rollout(batch, vocab, replay, replay, 16, 0);
  double worst = 0.0, sum = 0.0;
  int count = 0;
  for (int b = 0; b < r.B; ++b) {
    const Scene& s = scenes[b];
    for (int i = 0; i < r.N; ++i) {
      const size_t slot = size_t(b) * r.N + i;
      if (i >= static_cast<int>(s.agents.size())) {
        EXPECT_FALSE(r.alive[slot]);
        for (int t = 0; t < r.T; ++t) EXPECT_EQ(r.tokens[slot * r.T + t], -1);
        continue;
      }
      const Agent& a = s.agents[i];
      if (a.type != AgentType::kVehicle || !r.alive[slot]) continue;
      for (int k = 0; k <= 80; ++k) {
        const int step = s.history_steps + k;
        if (!a.valid[step] || !a.valid[s.history_steps + 80]) break;
        const AgentState& x = r.state(b, i, k);
        const double err = std::hypot(double(x.x) - a.states[step].x, double(x.y) - a.states[step].y);
        worst = std::max(worst, err);
        sum += err;
        ++count;
      }
    }
    EXPECT_FLOAT_EQ(r.ego_collision[size_t(b) * r.T], 0.f);
  }
  // Tokens are applied from the reconstructed pose, so the error stays at
  // the size of one token's fit instead of drifting over 8 s: small on
  // average, and bounded by a rare hard manoeuvre the 512 clusters fit worst.
  ASSERT_GT(count, 1000);
  EXPECT_LT(sum / count, 0.15);
  EXPECT_LT(worst, 2.0);
}

TEST(Rollout, EgoCostsFlagCollisionsAndOffroad) {
  const TokenVocabulary v = small_vocab();
  Scene s = road(2, 0.0);  // ego at x = 10, a stopped car at x = 40
  s.agents[0].states[s.history_steps].vx = 10.f;
  const RolloutBatch batch = RolloutBatch::make({&s}, 1);
  ConstantVelocityTokenPolicy cv(v);
  const RolloutRecord r = rollout(batch, v, cv, cv, 8, 0);
  // 5 m per token: the boxes (4.5 m) touch once the gap of 25.5 m is closed.
  int first = -1;
  for (int t = 0; t < 8 && first < 0; ++t)
    if (r.ego_collision[t] > 0.f) first = t;
  EXPECT_EQ(first, 5);
  EXPECT_FLOAT_EQ(r.ego_at_fault[5], 1.f);  // the ego drove into a stopped car
  EXPECT_NEAR(r.ego_progress[0], 5.0, 1e-5);
  // The other way round: a car runs into the stopped ego from behind. A
  // contact, but not the ego's fault.
  Scene hit = road(2, 0.0);
  hit.agents[1].states[hit.history_steps] = {-20.f, 0.f, 0.f, 10.f, 0.f};
  const RolloutBatch hb = RolloutBatch::make({&hit}, 1);
  const RolloutRecord rh = rollout(hb, v, cv, cv, 8, 0);
  EXPECT_FLOAT_EQ(rh.ego_collision[5], 1.f);
  for (int t = 0; t < 8; ++t) EXPECT_FLOAT_EQ(rh.ego_at_fault[t], 0.f) << t;
  EXPECT_FLOAT_EQ(r.ego_offroad[0], 0.f);
  Scene off = road(1, 0.0);
  off.agents[0].states[off.history_steps] = {10.f, 0.f, float(kPi / 2), 0.f, 10.f};  // heading off the road
  const RolloutBatch ob = RolloutBatch::make({&off}, 1);
  const RolloutRecord ro = rollout(ob, v, cv, cv, 2, 0);
  EXPECT_FLOAT_EQ(ro.ego_offroad[1], 1.f);
}

}  // namespace
}  // namespace awm

#include "rollout/utility.h"

namespace awm {
namespace {

StepTerms hand_terms() {
  StepTerms t;
  t.B = 1;
  t.T = 4;
  t.progress = {1.f, 0.5f, 1.f, 1.f};
  for (auto& c : t.cost) c.assign(4, 0.f);
  t.cost[kCostTtc][1] = 1.f;
  t.cost[kCostCollision][2] = 1.f;
  t.cost[kCostSpeed][3] = 0.5f;
  t.at_fault = {0.f, 0.f, 1.f, 0.f};
  return t;
}

TEST(Utility, PlanR1RewardAndMask) {
  std::vector<float> reward, mask;
  planr1_reward(hand_terms(), &reward, &mask);
  EXPECT_FLOAT_EQ(reward[0], 1.f);
  EXPECT_FLOAT_EQ(reward[1], (2.f + 0.f + 4.f + 1.f) / 13.f);
  EXPECT_FLOAT_EQ(reward[2], 0.f);  // the collision step earns nothing...
  EXPECT_FLOAT_EQ(mask[2], 1.f);
  EXPECT_FLOAT_EQ(mask[3], 0.f);    // ...and what follows is masked
  // Rear-ended (a contact, not at fault): the step still earns its reward,
  // and the rollout ends there all the same.
  StepTerms rear = hand_terms();
  rear.at_fault[2] = 0.f;
  planr1_reward(rear, &reward, &mask);
  EXPECT_FLOAT_EQ(reward[2], 1.f);
  EXPECT_FLOAT_EQ(mask[2], 1.f);
  EXPECT_FLOAT_EQ(mask[3], 0.f);
  // Counting every contact, it earns nothing.
  planr1_reward(rear, &reward, &mask, /*at_fault_only=*/false);
  EXPECT_FLOAT_EQ(reward[2], 0.f);
  EXPECT_FLOAT_EQ(mask[3], 0.f);
}

// Two rollouts of four steps, no costs: rollout 0 covers 5 m where the log
// covers 20 m (ratio max(5, 2) / 20 = 0.25), rollout 1 stands where the log
// covers 1 m (both under the 2 m floor: ratio 1).
StepTerms progress_terms() {
  StepTerms t;
  t.B = 2;
  t.T = 4;
  t.progress = {0.1f, 0.1f, 0.1f, 0.1f, 1.f, 1.f, 1.f, 1.f};
  t.ego_metres = {1.25f, 1.25f, 1.25f, 1.25f, 0.f, 0.f, 0.f, 0.f};
  t.expert_metres = {5.f, 5.f, 5.f, 5.f, 0.f, 0.f, 0.f, 1.f};
  for (auto& c : t.cost) c.assign(8, 0.f);
  t.at_fault.assign(8, 0.f);
  return t;
}

TEST(Utility, PlanR1RewardOptionsWeightsOutcomeProgressAndMakingProgress) {
  const StepTerms terms = progress_terms();
  const std::vector<float> ratio = rollout_progress_ratio(terms);
  EXPECT_FLOAT_EQ(ratio[0], 0.25f);
  EXPECT_FLOAT_EQ(ratio[1], 1.f);
  std::vector<float> reward, mask;
  Planr1RewardOptions o;
  o.progress = "outcome";  // every step carries the rollout's ratio
  planr1_reward(terms, &reward, &mask, true, o);
  for (int t = 0; t < 4; ++t) {
    EXPECT_FLOAT_EQ(reward[t], (2.f + 5.f + 4.f + 2.f * 0.25f) / 13.f) << t;
    EXPECT_FLOAT_EQ(reward[4 + t], 1.f) << t;
  }
  o.making_progress = 0.3;  // rollout 0 is under the threshold: nothing at any step, still counted
  planr1_reward(terms, &reward, &mask, true, o);
  for (int t = 0; t < 4; ++t) {
    EXPECT_FLOAT_EQ(reward[t], 0.f) << t;
    EXPECT_FLOAT_EQ(mask[t], 1.f) << t;
    EXPECT_FLOAT_EQ(reward[4 + t], 1.f) << t;
  }
  o.making_progress = 0.25;  // at the threshold it makes progress
  planr1_reward(terms, &reward, &mask, true, o);
  EXPECT_FLOAT_EQ(reward[0], (2.f + 5.f + 4.f + 2.f * 0.25f) / 13.f);
  Planr1RewardOptions progress_only;  // the step form, progress alone
  progress_only.comfort_weight = progress_only.ttc_weight = progress_only.speed_limit_weight = 0.0;
  progress_only.progress_weight = 3.0;
  planr1_reward(terms, &reward, &mask, true, progress_only);
  for (int i = 0; i < 8; ++i) EXPECT_FLOAT_EQ(reward[i], terms.progress[i]) << i;
  // Terms without per-step metres cannot give an outcome.
  EXPECT_THROW(rollout_progress_ratio(hand_terms()), std::invalid_argument);
}

TEST(Utility, PlanR1RewardOptionsNameTheBadKey) {
  auto message = [](const Planr1RewardOptions& o) {
    try {
      validate(o, "finetune.reward");
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  Planr1RewardOptions o;
  EXPECT_EQ(message(o), "");
  o.ttc_weight = -1.0;
  EXPECT_NE(message(o).find("finetune.reward.ttc_weight"), std::string::npos) << message(o);
  o = {};
  o.comfort_weight = o.ttc_weight = o.speed_limit_weight = o.progress_weight = 0.0;
  EXPECT_NE(message(o).find("finetune.reward"), std::string::npos);
  o = {};
  o.making_progress = 1.5;
  EXPECT_NE(message(o).find("finetune.reward.making_progress"), std::string::npos) << message(o);
  o = {};
  o.progress = "total";
  EXPECT_NE(message(o).find("finetune.reward.progress"), std::string::npos) << message(o);
}

TEST(Utility, StepAndSceneUtility) {
  UtilityConfig cfg;
  cfg.progress_weight = 2.0;
  cfg.collision_weight = 10.0;
  cfg.ttc_weight = 1.0;
  cfg.speed_weight = 0.5;
  cfg.discount = 0.5;
  const std::vector<float> u = step_utility(hand_terms(), cfg);
  EXPECT_FLOAT_EQ(u[0], 2.f);
  EXPECT_FLOAT_EQ(u[1], 1.f - 1.f);
  EXPECT_FLOAT_EQ(u[2], 2.f - 10.f);
  EXPECT_FLOAT_EQ(u[3], 2.f - 0.25f);
  const std::vector<float> U = scene_utility(hand_terms(), cfg);
  EXPECT_FLOAT_EQ(U[0], 2.f + 0.5f * 0.f + 0.25f * -8.f + 0.125f * 1.75f);
}

TEST(Utility, TermsFromARollout) {
  TokenVocabulary v = small_vocab();
  Scene s = road(2, 0.0);  // stopped car at x = 40
  s.map.lanes[0].width = 7.f;
  s.map.lanes[0].speed_limit = 8.f;
  for (int t = 0; t < s.num_steps; ++t) s.agents[0].states[t] = {float(10 + 1.0 * (t - 20)), 0.f, 0.f, 10.f, 0.f};
  const RolloutBatch batch = RolloutBatch::make({&s}, 1);
  ConstantVelocityTokenPolicy cv(v);
  const RolloutRecord r = rollout(batch, v, cv, cv, 8, 0);
  const StepTerms terms = step_terms(batch, r);
  EXPECT_FLOAT_EQ(terms.progress[0], 1.f);                                 // 5 m like the expert
  EXPECT_FLOAT_EQ(terms.ego_metres[0], 5.f);
  EXPECT_FLOAT_EQ(terms.expert_metres[0], 5.f);
  EXPECT_FLOAT_EQ(rollout_progress_ratio(terms)[0], 1.f);
  EXPECT_NEAR(terms.cost[kCostSpeed][0], 2.0 / 2.23, 1e-5);                 // 10 m/s on an 8 m/s lane
  EXPECT_FLOAT_EQ(terms.cost[kCostCollision][5], 1.f);
  EXPECT_FLOAT_EQ(terms.cost[kCostCollision][4], 0.f);
  EXPECT_FLOAT_EQ(terms.cost[kCostTtc][3], 1.f);                            // 5.3 m gap at 10 m/s: 0.53 s
  EXPECT_FLOAT_EQ(terms.cost[kCostTtc][0], 0.f);
  EXPECT_FLOAT_EQ(terms.cost[kCostDirection][0], 0.f);
  std::vector<float> reward, mask;
  planr1_reward(terms, &reward, &mask);
  EXPECT_FLOAT_EQ(reward[5], 0.f);
  EXPECT_FLOAT_EQ(mask[6], 0.f);
}

}  // namespace
}  // namespace awm

namespace awm {
namespace {

TEST(Rollout, IdmPolicyStopsBehindAStoppedVehicle) {
  TokenVocabulary v;
  for (int j = 0; j <= 30; ++j) v.tokens[0].push_back(straight_token(0.25 * j));  // 0 .. 7.5 m per token
  v.finalize();
  Scene s = road(2, 0.0);  // ego at x = 10 (given 10 m/s), a stopped car at x = 40
  s.map.lanes[0].width = 7.f;
  s.agents[0].states[s.history_steps].vx = 10.f;
  const RolloutBatch batch = RolloutBatch::make({&s}, 1);
  IdmTokenPolicy idm(v);
  LogReplayTokenPolicy replay(v);  // the car stays where the log has it
  const RolloutRecord r = rollout(batch, v, idm, replay, 20, 0);
  for (int t = 0; t < 20; ++t) EXPECT_FLOAT_EQ(r.ego_collision[t], 0.f) << t;
  const AgentState& last = r.state(0, 0, 100);
  EXPECT_LT(last.speed(), 0.6);
  EXPECT_GT(last.x, 25.0);
  EXPECT_LT(last.x, 40.0 - 4.5);
}

}  // namespace
}  // namespace awm
