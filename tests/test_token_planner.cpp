#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>

#include "planner/planner_spec.h"
#include "planner/speed_smoothing.h"
#include "planner/token_planner.h"
#include "sim/closed_loop.h"
#include "sim/evaluation.h"
#include "tests/model_test_support.h"

namespace awm {
namespace {

struct Models {
  std::vector<Scene> scenes = testing::generated_scenes(3, 21);
  TokenVocabulary vocab = testing::fitted_vocabulary(scenes, 64);
  TokenModel planner{nullptr}, world{nullptr};
  InputOptions io;
  Models() {
    torch::manual_seed(4);
    planner = TokenModel(testing::small_options(32, 4, 2, 64));
    world = TokenModel(testing::small_options(32, 4, 2, 64));
    io.max_agents = 12;
    io.max_polygons = 64;
  }
};

const Models& models() {
  static const Models m;
  return m;
}

/// Counts the rollouts a policy takes part in (calls at token step 0).
class CountingPolicy : public TokenPolicy {
 public:
  explicit CountingPolicy(std::shared_ptr<TokenPolicy> inner) : inner_(std::move(inner)) {}
  void act(const RolloutState& s, const std::vector<uint8_t>& control, uint64_t seed, std::vector<int32_t>* tokens,
           std::vector<float>* log_probs) override {
    if (s.token_step == 0) ++rollouts;
    inner_->act(s, control, seed, tokens, log_probs);
  }
  int rollouts = 0;

 private:
  std::shared_ptr<TokenPolicy> inner_;
};

std::shared_ptr<TokenPolicy> greedy_policy(const TokenModel& model) {
  SamplingOptions greedy;
  greedy.greedy = true;
  return std::make_shared<LearnedTokenPolicy>(model, models().vocab, models().io, greedy);
}

std::unique_ptr<TokenPlanner> make_token_planner(int batch_size, std::shared_ptr<TokenPolicy> planner = nullptr,
                                                 int candidates = 1, int plan_tokens = 8) {
  const Models& m = models();
  PlanCandidates c;
  c.candidates = candidates;
  c.plan_tokens = plan_tokens;
  if (candidates > 1) {
    SamplingOptions top5;
    top5.top_k = 5;
    c.sampler = std::make_shared<LearnedTokenPolicy>(m.planner, m.vocab, m.io, top5);
  }
  return std::make_unique<TokenPlanner>(planner ? planner : greedy_policy(m.planner), greedy_policy(m.world), m.vocab,
                                        "learned", m.io.max_agents, batch_size, c);
}

TEST(TokenPlanner, RuleTokenPoliciesDriveThroughThePipeline) {
  // tokens:idm plans 4 s token rollouts of IdmTokenPolicy: the ego moves
  // along its lane and the scene is scored; an unknown rule is named.
  const Models& m = models();
  PlannerResources res;
  res.vocab = &m.vocab;
  res.max_agents = m.io.max_agents;
  res.max_polygons = m.io.max_polygons;
  EXPECT_TRUE(is_token_planner_spec("tokens:idm"));
  EXPECT_FALSE(is_model_spec("tokens:idm"));
  EXPECT_FALSE(is_token_planner_spec("idm"));
  const std::unique_ptr<Planner> idm = make_planner("tokens:idm", res);
  EXPECT_EQ(idm->name(), "tokens:idm");
  ClosedLoopOptions o;
  o.replan_interval = 5;
  o.horizon_steps = 60;
  const Scene& s = m.scenes[0];
  const ClosedLoopRun r = run_closed_loop(s, *idm, o);
  const double moved = std::hypot(r.ego.back().x - r.ego.front().x, r.ego.back().y - r.ego.front().y);
  EXPECT_GT(moved, 1.0);
  EXPECT_GT(r.metrics.score, 0.0);
  try {
    make_planner("tokens:pdm", res);
    FAIL() << "an unknown token rule must be refused";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("tokens:idm, tokens:constant-velocity"), std::string::npos) << e.what();
  }
  PlannerResources none;
  EXPECT_THROW(make_planner("tokens:idm", none), std::invalid_argument);
}

void expect_lock_step_drives_as_alone(int candidates) {
  torch::NoGradGuard no_grad;
  const Models& m = models();
  ClosedLoopOptions o;
  o.replan_interval = 5;
  o.horizon_steps = 60;
  std::vector<const Scene*> all;
  for (const Scene& s : m.scenes) all.push_back(&s);
  auto batched = make_token_planner(3, nullptr, candidates);
  const std::vector<ClosedLoopRun> together = run_closed_loop_batch(all, *batched, o);
  ASSERT_EQ(together.size(), m.scenes.size());
  for (size_t i = 0; i < m.scenes.size(); ++i) {
    auto alone = make_token_planner(1, nullptr, candidates);
    const ClosedLoopRun r = run_closed_loop(m.scenes[i], *alone, o);
    ASSERT_EQ(r.ego.size(), together[i].ego.size());
    for (size_t k = 0; k < r.ego.size(); ++k) {
      EXPECT_NEAR(r.ego[k].x, together[i].ego[k].x, 1e-3) << "scene " << i << " step " << k;
      EXPECT_NEAR(r.ego[k].y, together[i].ego[k].y, 1e-3) << "scene " << i << " step " << k;
    }
    EXPECT_DOUBLE_EQ(r.metrics.score, together[i].metrics.score);
  }
}

TEST(TokenPlanner, ScenesInLockStepDriveAsEachAlone) { expect_lock_step_drives_as_alone(1); }

// The sampled candidates draw random numbers keyed by scene, agent, step and
// sample, so a scene's choice does not depend on the scenes beside it.
TEST(TokenPlanner, ScenesInLockStepDriveAsEachAloneWithSampledCandidates) { expect_lock_step_drives_as_alone(3); }

TEST(TokenPlanner, PlansBetweenTokenBoundariesAreWindowsOfOneRollout) {
  // At nuPlan's 0.1 s replanning, a plan sees the world up to the last token
  // boundary only: one rollout per 0.5 s serves the five plans after it, and
  // each equals what a fresh planner makes at that step.
  torch::NoGradGuard no_grad;
  const Models& m = models();
  ClosedLoopOptions o;
  o.replan_interval = 1;
  o.horizon_steps = 30;
  auto counting = std::make_shared<CountingPolicy>(greedy_policy(m.planner));
  auto planner = make_token_planner(1, counting);
  const Scene& scene = m.scenes[0];
  ClosedLoopEpisode episode(scene, o);
  planner->reset(scene);
  int checked = 0;
  while (!episode.done()) {
    const PlannerInput in = episode.planner_input();
    const PlannedTrajectory plan = planner->plan(in);
    if (in.now % kStepsPerToken != 0) {
      auto fresh = make_token_planner(1);
      fresh->reset(scene);
      const PlannedTrajectory expected = fresh->plan(in);
      ASSERT_EQ(plan.states.size(), expected.states.size());
      for (size_t k = 0; k < plan.states.size(); ++k) {
        EXPECT_EQ(plan.states[k].x, expected.states[k].x) << in.now << " " << k;
        EXPECT_EQ(plan.states[k].y, expected.states[k].y) << in.now << " " << k;
      }
      ++checked;
    }
    ASSERT_EQ(plan.states.size(), 40u);  // 8 tokens: 4 s
    episode.set_plan(plan, planner->name());
    episode.step();
  }
  EXPECT_EQ(checked, 24);
  EXPECT_EQ(counting->rollouts, 6);  // 3 s of 0.5 s boundaries
}

TEST(TokenPlanner, ALongerPlanBeginsWithTheShorterOne) {
  // The models are causal: a 16-token plan's first 4 s are the 8-token plan
  // (up to float rounding of longer attention rows), so the closed loop
  // needs only what the tracker and the scoring read.
  torch::NoGradGuard no_grad;
  const Models& m = models();
  ClosedLoopOptions o;
  o.replan_interval = 5;
  o.horizon_steps = 20;
  ClosedLoopEpisode episode(m.scenes[1], o);
  auto short_plan = make_token_planner(1, nullptr, 1, 8), long_plan = make_token_planner(1, nullptr, 1, 16);
  short_plan->reset(m.scenes[1]);
  long_plan->reset(m.scenes[1]);
  const PlannerInput in = episode.planner_input();
  const PlannedTrajectory a = short_plan->plan(in), b = long_plan->plan(in);
  ASSERT_EQ(a.states.size(), 40u);
  ASSERT_EQ(b.states.size(), 80u);
  double travelled = 0.0;
  for (size_t k = 0; k < a.states.size(); ++k) {
    EXPECT_NEAR(a.states[k].x, b.states[k].x, 1e-3) << k;
    EXPECT_NEAR(a.states[k].y, b.states[k].y, 1e-3) << k;
    EXPECT_NEAR(a.states[k].heading, b.states[k].heading, 1e-4) << k;
    if (k > 0) travelled += std::hypot(a.states[k].x - a.states[k - 1].x, a.states[k].y - a.states[k - 1].y);
  }
  EXPECT_GT(travelled, 0.5);  // a plan that moves, so that equal positions say something

  PlanCandidates none;
  none.plan_tokens = 0;
  EXPECT_THROW(TokenPlanner(greedy_policy(m.planner), nullptr, m.vocab, "learned", 12, 1, none), std::invalid_argument);
  PlanCandidates checked;
  checked.plan_tokens = 4;  // 2 s: shorter than the 4 s the stopping check scores
  checked.stopping_check = true;
  EXPECT_THROW(TokenPlanner(greedy_policy(m.planner), nullptr, m.vocab, "learned", 12, 1, checked),
               std::invalid_argument);
  // A one-token plan scored over its 5 steps is too short for the check's
  // 1 s of following (it would read past the rollout).
  PlanCandidates one_token;
  one_token.plan_tokens = 1;
  one_token.scored_steps = 5;
  one_token.stopping_check = true;
  EXPECT_THROW(TokenPlanner(greedy_policy(m.planner), nullptr, m.vocab, "learned", 12, 1, one_token),
               std::invalid_argument);
  one_token.stopping_check = false;  // without the check the same plan is fine
  EXPECT_NO_THROW(TokenPlanner(greedy_policy(m.planner), nullptr, m.vocab, "learned", 12, 1, one_token));
}

/// What a planner's rollouts saw: the ego's history in each rollout's scene
/// (its view), and the ego's pose at the rollout start and one token later
/// (the motion planned for the first interval; batch of one, no candidates).
class ViewRecorder : public TokenPolicy {
 public:
  explicit ViewRecorder(std::shared_ptr<TokenPolicy> inner) : inner_(std::move(inner)) {}
  void act(const RolloutState& s, const std::vector<uint8_t>& control, uint64_t seed, std::vector<int32_t>* tokens,
           std::vector<float>* log_probs) override {
    if (s.token_step == 0) {
      const Scene& view = *s.batch->scenes[0];
      history.emplace_back(view.agents[0].states.begin(), view.agents[0].states.begin() + view.history_steps + 1);
      starts.push_back(s.pose[0]);
    } else if (s.token_step == 1) {
      first_token_ends.push_back(s.pose[0]);
      first_token_speeds.push_back(s.velocity[0].norm());
    }
    inner_->act(s, control, seed, tokens, log_probs);
  }
  std::vector<std::vector<AgentState>> history;
  std::vector<Pose2> starts, first_token_ends;
  std::vector<double> first_token_speeds;

 private:
  std::shared_ptr<TokenPolicy> inner_;
};

struct RecordedLoop {
  std::vector<std::vector<AgentState>> tracked;  ///< the ego's tracked states up to each boundary
  std::shared_ptr<ViewRecorder> views;
  std::vector<AgentState> ego;
};

RecordedLoop drive_recorded(const Scene& scene, bool planned_history, bool perfect_tracking) {
  torch::NoGradGuard no_grad;
  const Models& m = models();
  ClosedLoopOptions o;
  o.replan_interval = 5;
  o.horizon_steps = 40;
  o.perfect_tracking = perfect_tracking;
  RecordedLoop out;
  out.views = std::make_shared<ViewRecorder>(greedy_policy(m.planner));
  PlanCandidates c;
  c.planned_history = planned_history;
  TokenPlanner planner(out.views, greedy_policy(m.world), m.vocab, "learned", m.io.max_agents, 1, c);
  ClosedLoopEpisode episode(scene, o);
  planner.reset(scene);
  while (!episode.done()) {
    if (episode.plan_due()) {
      const PlannerInput in = episode.planner_input();
      const Agent& ego = in.world.ego();
      out.tracked.emplace_back(ego.states.begin(), ego.states.begin() + in.now + 1);
      episode.set_plan(planner.plan(in), planner.name());
    }
    episode.step();
  }
  out.ego = episode.finish().ego;
  return out;
}

double pose_gap(const Pose2& a, const Pose2& b) {
  return std::max({std::abs(a.x - b.x), std::abs(a.y - b.y), std::abs(std::remainder(a.heading - b.heading, 2 * M_PI))});
}

TEST(TokenPlanner, PlannedHistoryIsThePlannedMotionEndingAtTheTrackedPose) {
  // With planned_history the ego's past in every view is, interval by
  // interval, the motion its plans made from each boundary (pose at the
  // rollout start to one token on), chained, and ending at the tracked pose
  // now; before the closed loop's start the log keeps its shape. Without
  // it, the view holds the tracked motion, which differs from the plans.
  // The speed now is the planned one unless the tracked one is higher.
  const Scene& scene = models().scenes[0];
  const int start = scene.history_steps;
  for (bool planned : {true, false}) {
    const RecordedLoop r = drive_recorded(scene, planned, false);
    const ViewRecorder& v = *r.views;
    ASSERT_EQ(v.history.size(), 8u);  // 4 s of 0.5 s boundaries
    ASSERT_EQ(v.first_token_ends.size(), 8u);
    double largest_tracking_gap = 0.0;
    int planned_faster = 0, tracked_faster = 0;
    for (size_t n = 1; n < v.history.size(); ++n) {
      const std::vector<AgentState>& h = v.history[n];
      const std::vector<AgentState>& tracked = r.tracked[n];
      const int t0 = start + int(n) * kStepsPerToken;
      ASSERT_EQ(int(h.size()), t0 + 1);
      EXPECT_LT(pose_gap(h[t0].pose(), tracked[t0].pose()), 1e-4) << n;
      const double planned_speed = v.first_token_speeds[n - 1];
      const double expected_speed = planned ? std::max(planned_speed, tracked[t0].speed()) : tracked[t0].speed();
      EXPECT_NEAR(h[t0].speed(), expected_speed, 1e-4) << n;
      if (planned && planned_speed > tracked[t0].speed() + 1e-3) ++planned_faster;
      if (planned && planned_speed < tracked[t0].speed() - 1e-3) ++tracked_faster;
      EXPECT_LT(pose_gap(h[0].pose().relative(h[start].pose()), tracked[0].pose().relative(tracked[start].pose())),
                1e-4) << n;
      for (size_t m = 0; m < n; ++m) {
        const int tm = start + int(m) * kStepsPerToken;
        const Pose2 seen = h[tm].pose().relative(h[tm + kStepsPerToken].pose());
        const Pose2 plan = v.starts[m].relative(v.first_token_ends[m]);
        const Pose2 moved = tracked[tm].pose().relative(tracked[tm + kStepsPerToken].pose());
        EXPECT_LT(pose_gap(seen, planned ? plan : moved), 1e-4) << "view " << n << " interval " << m;
        largest_tracking_gap = std::max(largest_tracking_gap, pose_gap(plan, moved));
      }
    }
    EXPECT_GT(largest_tracking_gap, 1e-2) << "the tracker follows the plans exactly: the test shows nothing";
    if (planned) {
      EXPECT_GT(planned_faster, 0) << "no view took the planned speed";
      EXPECT_GT(tracked_faster, 0) << "no view kept the tracked speed";
    }
  }
}

TEST(TokenPlanner, PlannedHistoryChangesNothingUnderPerfectTracking) {
  for (const Scene& scene : {models().scenes[0], models().scenes[1]}) {
    const RecordedLoop planned = drive_recorded(scene, true, true), tracked = drive_recorded(scene, false, true);
    ASSERT_EQ(planned.ego.size(), tracked.ego.size());
    for (size_t k = 0; k < planned.ego.size(); ++k) {
      EXPECT_NEAR(planned.ego[k].x, tracked.ego[k].x, 1e-3) << k;
      EXPECT_NEAR(planned.ego[k].y, tracked.ego[k].y, 1e-3) << k;
    }
  }
}

TEST(TokenPlanner, PlanSmoothingReTimesTheFollowedPlanFromTheTrackedSpeed) {
  // With plan_smoothing the tracker gets the greedy plan re-timed along its
  // own path (smooth_speed_along_path) from the ego's tracked speed and
  // acceleration now; without it, the plan as rolled out.
  torch::NoGradGuard no_grad;
  const Models& m = models();
  const Scene& scene = m.scenes[0];
  ClosedLoopOptions o;
  o.replan_interval = 5;
  o.horizon_steps = 20;
  ClosedLoopEpisode episode(scene, o);
  PlanCandidates plain, smoothed;
  smoothed.plan_smoothing = 1.0;
  TokenPlanner raw(greedy_policy(m.planner), greedy_policy(m.world), m.vocab, "learned", m.io.max_agents, 1, plain);
  TokenPlanner timed(greedy_policy(m.planner), greedy_policy(m.world), m.vocab, "learned", m.io.max_agents, 1, smoothed);
  raw.reset(scene);
  timed.reset(scene);
  double largest_gap = 0.0;
  while (!episode.done()) {
    if (episode.plan_due()) {
      const PlannerInput in = episode.planner_input();
      const PlannedTrajectory a = raw.plan(in), b = timed.plan(in);
      const AgentState& now = in.world.ego().states[in.now];
      const double a0 = (now.speed() - in.world.ego().states[in.now - 1].speed()) / in.world.dt;
      const std::vector<AgentState> expected = smooth_speed_along_path(now, a.states, now.speed(), a0, in.world.dt, 1.0);
      ASSERT_EQ(b.states.size(), expected.size());
      for (size_t k = 0; k < expected.size(); ++k) {
        EXPECT_NEAR(b.states[k].x, expected[k].x, 1e-3) << in.now << " " << k;
        EXPECT_NEAR(b.states[k].y, expected[k].y, 1e-3) << in.now << " " << k;
        EXPECT_NEAR(b.states[k].speed(), expected[k].speed(), 1e-2) << in.now << " " << k;
        largest_gap = std::max(largest_gap, double(std::hypot(a.states[k].x - b.states[k].x, a.states[k].y - b.states[k].y)));
      }
      EXPECT_LE(std::abs(b.states[0].speed() - now.speed()), std::abs(a.states[0].speed() - now.speed()) + 1e-3);
      episode.set_plan(a, raw.name());
    }
    episode.step();
  }
  EXPECT_GT(largest_gap, 1e-2) << "the plans were consistent with the ego already: the test shows nothing";
}

TEST(TokenPlanner, AFailingSceneOfABatchIsNamed) {
  const Models& m = models();
  std::vector<Scene> scenes(m.scenes.begin(), m.scenes.end());
  scenes[1].agents[0].valid[scenes[1].history_steps] = 0;  // no ego at the start
  std::vector<const Scene*> ptrs;
  for (const Scene& s : scenes) ptrs.push_back(&s);
  ClosedLoopOptions o;
  o.replan_interval = 5;
  o.horizon_steps = 20;
  std::string error;
  try {
    evaluate_planner(ptrs, [] { return make_token_planner(3); }, o, 1);
  } catch (const std::runtime_error& e) {
    error = e.what();
  }
  EXPECT_NE(error.find("scene #1"), std::string::npos) << error;
  EXPECT_NE(error.find("ego not valid"), std::string::npos) << error;
}

}  // namespace
}  // namespace awm
