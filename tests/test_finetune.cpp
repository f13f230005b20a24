#include <cmath>
// GRPO fine-tuning: the update recomputes exactly the log-probabilities the
// rollout sampled, iterations are deterministic, masks follow the reward,
// and resuming reaches the parameters of an uninterrupted run.
#include <gtest/gtest.h>

#include <filesystem>
#include <map>

#include "models/checkpoint.h"
#include "models/learned_policy.h"
#include "models/model_inputs.h"
#include "models/token_log_probs.h"
#include "planner/planner_spec.h"
#include "planner/token_planner.h"
#include "sim/evaluation.h"
#include "train/closed_loop_validation.h"
#include "train/finetune.h"
#include "train/grpo_trainer.h"
#include "train/pretrain.h"
#include "core/random.h"
#include "core/run_directory.h"
#include "rollout/utility.h"
#include "tests/planner_test_support.h"

namespace awm {
namespace {

struct Data : testing::TrainingData {
  std::vector<Scene> trimmed;  ///< the training scenes cut to 6 agents
};

const Data& data() {
  static const Data d = [] {
    Data x;
    static_cast<testing::TrainingData&>(x) = testing::training_data(3, 0, 21, 32);
    for (const Scene& s : x.train) x.trimmed.push_back(with_nearest_agents(s, 6));
    return x;
  }();
  return d;
}

ModelConfig tiny_model() {
  ModelConfig m = testing::tiny_model_config();
  m.blocks = 2;
  m.temporal_window = 3;  // temporal reach 4 token steps: the history is cut
  return m;
}

TokenModel random_model(uint64_t seed) {
  torch::manual_seed(seed);
  return TokenModel(token_model_options(tiny_model(), 32));
}

InputOptions inputs() {
  InputOptions io;
  io.max_agents = tiny_model().max_agents;
  io.max_polygons = tiny_model().max_polygons;
  return io;
}

FinetuneConfig short_run(int iterations) {
  FinetuneConfig c;
  c.iterations = iterations;
  c.scenes_per_iteration = 2;
  c.group_size = 2;
  c.horizon_tokens = 4;
  c.epochs = 2;
  c.lr = 1e-3;
  c.val_every = 100;
  c.checkpoint_every = 1;
  c.threads = 1;
  return c;
}

// `root` emptied, `planner` and a random world model (seed 2) saved there,
// and short_run(iterations) reading them.
FinetuneConfig run_from_saved_models(const std::filesystem::path& root, int iterations, TokenModel planner) {
  std::filesystem::remove_all(root);
  std::filesystem::create_directories(root);
  FinetuneConfig c = short_run(iterations);
  c.planner = (root / "planner.pt").string();
  c.world_model = (root / "world.pt").string();
  save_checkpoint(c.planner, planner, nullptr, 0);
  TokenModel world = random_model(2);
  save_checkpoint(c.world_model, world, nullptr, 0);
  return c;
}

TEST(RolloutInputs, FirstStepCarriesTheLoggedTokenThatEndedThere) {
  const Data& d = data();
  const RolloutBatch batch = RolloutBatch::make({&d.trimmed[0]}, 1);
  const RolloutInputs feed(batch, d.vocab, inputs());
  RolloutState s;
  s.batch = &batch;
  s.scene_step = d.trimmed[0].history_steps;
  for (const Agent& a : d.trimmed[0].agents) {
    s.pose.push_back(a.states[s.scene_step].pose());
    s.velocity.push_back({a.states[s.scene_step].vx, a.states[s.scene_step].vy});
    s.alive.push_back(a.valid[s.scene_step]);
    s.type.push_back(a.type);
    s.last_token.push_back(-1);
  }
  const ModelInputs in = feed.state(s);
  const TokenizedAgent log = tokenize_agent(d.vocab, d.trimmed[0].ego(), 0);
  const int now = s.scene_step / kStepsPerToken;
  ASSERT_GE(log.tokens[now - 1], 0);
  EXPECT_EQ(in.agent_token[0][0][0].item<int64_t>(), log.tokens[now - 1]);
  // The logged history ends with the same token one step earlier.
  const ModelInputs h = feed.history(0, now);
  EXPECT_EQ(h.agent_token[0][0][now - 1].item<int64_t>(), log.tokens[now - 2]);
}

// One iteration of `c` on `scenes`, twice from the same models (planner and
// reference random_model(1), world random_model(2), seed 9).
struct TwoRuns {
  GrpoStats stats[2];
  std::vector<torch::Tensor> after[2];  ///< the planner's parameters after each
};
TwoRuns two_iterations(const FinetuneConfig& c, const std::vector<const Scene*>& scenes, const ValidationOptions& loop) {
  const Data& d = data();
  TwoRuns out;
  for (int run = 0; run < 2; ++run) {
    GrpoTrainer trainer(random_model(1), random_model(1), random_model(2), d.vocab, c, inputs(), loop);
    out.stats[run] = trainer.iterate(scenes, 9);
    for (const auto& p : trainer.planner()->parameters()) out.after[run].push_back(p.detach().clone());
  }
  return out;
}

// Two runs' parameters (after[0], after[1]) are equal, and differ from `start`'s.
void expect_reproduced_and_moved(const std::vector<torch::Tensor> (&after)[2], const TokenModel& start) {
  bool moved = false;
  const auto p0 = start->parameters();
  ASSERT_EQ(after[0].size(), p0.size());
  for (size_t i = 0; i < p0.size(); ++i) {
    EXPECT_TRUE(torch::equal(after[0][i], after[1][i]));
    moved |= !torch::equal(after[0][i], p0[i]);
  }
  EXPECT_TRUE(moved);
}

TEST(GrpoTrainer, UpdateRecomputesTheLogProbsTheRolloutSampled) {
  // Every slot's recorded log-probability, the ego's (top-k 7 at
  // temperature 0.7) and the world's (top-k 3, or greedy: the full softmax),
  // equals token_log_probs on the teacher-forced record.
  const Data& d = data();
  TokenModel planner = random_model(1), world = random_model(2);
  for (const bool world_greedy : {false, true}) {
    SamplingOptions ps, ws;
    ps.temperature = 0.7;
    ps.top_k = 7;
    ws.top_k = 3;
    ws.greedy = world_greedy;
    const RolloutBatch batch = RolloutBatch::make({&d.trimmed[0], &d.trimmed[1]}, 2);
    LearnedTokenPolicy planner_policy(planner, d.vocab, inputs(), ps), world_policy(world, d.vocab, inputs(), ws);
    const int T = 6;
    const RolloutRecord rec = rollout(batch, d.vocab, planner_policy, world_policy, T, 5);
    const RolloutInputs feed(batch, d.vocab, inputs());
    int H = -1;
    const ModelInputs in = feed.record(rec, temporal_reach(planner->options()), &H);
    EXPECT_EQ(H, 4);  // the 4 logged token steps of the 2 s history, all within reach
    const torch::Tensor tokens = torch::tensor(std::vector<int64_t>(rec.tokens.begin(), rec.tokens.end()))
                                     .reshape({batch.B, batch.N, T});
    torch::NoGradGuard no_grad;
    const torch::Tensor ego = ego_token_log_probs(planner->forward(in), H, tokens.select(1, 0),
                                                  sampled_distribution(d.vocab, ps));
    const torch::Tensor all = token_log_probs(world->forward(in), H, tokens, in.agent_type, sampled_distribution(d.vocab, ws));
    int checked = 0;
    for (int b = 0; b < batch.B; ++b)
      for (int n = 0; n < batch.N; ++n)
        for (int t = 0; t < T; ++t) {
          const size_t i = (size_t(b) * batch.N + n) * T + t;
          if (rec.tokens[i] < 0) continue;
          const float got = n == 0 ? ego[b][t].item<float>() : all[b][n][t].item<float>();
          EXPECT_NEAR(got, rec.log_probs[i], 1e-4) << b << " " << n << " " << t;
          ++checked;
        }
    EXPECT_GT(checked, batch.B * T * 2);
    // With a shorter reach the record keeps only the history within it.
    EXPECT_EQ((feed.record(rec, 2, &H), H), 2);
  }
}

TEST(GrpoTrainer, TopKSamplesKeepAFiniteRatioAndKl) {
  // A reference unlike the planner and top-2 sampling: the planner's tokens
  // mostly lie outside the reference's top 2. Scored under top-k their KL
  // would be infinite; the update uses the full tempered softmax.
  const Data& d = data();
  FinetuneConfig c = short_run(1);
  c.top_k = 2;
  GrpoTrainer trainer(random_model(1), random_model(3), random_model(2), d.vocab, c, inputs());
  const GrpoStats st = trainer.iterate({&d.trimmed[0], &d.trimmed[2]}, 9);
  EXPECT_TRUE(std::isfinite(st.kl));
  EXPECT_GT(st.kl, 0.0);
  EXPECT_TRUE(std::isfinite(st.loss));
  for (const auto& p : trainer.planner()->parameters()) ASSERT_TRUE(torch::isfinite(p).all().item<bool>());
}

TEST(GrpoTrainer, IterationsAreDeterministicAndMoveThePlanner) {
  const Data& d = data();
  const std::vector<const Scene*> scenes{&d.trimmed[0], &d.trimmed[2]};
  FinetuneConfig c = short_run(1);
  const TwoRuns two = two_iterations(c, scenes, {});
  const GrpoStats& first = two.stats[0];
  EXPECT_EQ(first.reward, two.stats[1].reward);
  EXPECT_EQ(first.loss, two.stats[1].loss);
  EXPECT_EQ(first.rollouts, 4);
  EXPECT_GE(first.kl, 0.0);
  EXPECT_GT(first.entropy, 0.0);
  EXPECT_GT(first.reward, 0.0);
  EXPECT_LE(first.reward, 1.0);
  EXPECT_GT(first.grad_norm, 0.0);
  expect_reproduced_and_moved(two.after, random_model(1));
  EXPECT_THROW(GrpoTrainer(random_model(1), random_model(1), random_model(2), d.vocab,
                           [] { FinetuneConfig g = short_run(1); g.group_size = 1; return g; }(), inputs()),
               std::invalid_argument);
}

TEST(GrpoTrainer, RewardOptionsChangeTheRewardNotTheRollouts) {
  const Data& d = data();
  const std::vector<const Scene*> scenes{&d.trimmed[0], &d.trimmed[2]};
  FinetuneConfig c = short_run(1);
  GrpoTrainer plain(random_model(1), random_model(1), random_model(2), d.vocab, c, inputs());
  const GrpoStats a = plain.iterate(scenes, 9);
  c.reward.comfort_weight = c.reward.ttc_weight = c.reward.speed_limit_weight = 0.0;  // progress alone
  GrpoTrainer progress_only(random_model(1), random_model(1), random_model(2), d.vocab, c, inputs());
  const GrpoStats b = progress_only.iterate(scenes, 9);
  EXPECT_EQ(a.progress, b.progress);  // the same rollouts...
  EXPECT_EQ(a.counted_steps, b.counted_steps);
  EXPECT_EQ(a.no_progress_rate, b.no_progress_rate);
  EXPECT_NE(a.reward, b.reward);  // ...paid for their progress alone (nothing on a step that ends them)
  EXPECT_LE(b.reward, b.progress + 1e-9);
  EXPECT_GT(b.reward, 0.5 * b.progress);
  EXPECT_GE(a.no_progress_rate, 0.0);
  EXPECT_LE(a.no_progress_rate, 1.0);
}

TEST(GrpoTrainer, GreedySamplesLeaveASampledRolloutInEveryGroup) {
  FinetuneConfig c = short_run(1);  // groups of 2
  c.greedy_samples = 1;
  EXPECT_NO_THROW(validate(c));
  c.greedy_samples = 2;
  try {
    validate(c);
    ADD_FAILURE() << "a group of greedy rollouts only was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("finetune.greedy_samples"), std::string::npos) << e.what();
  }
  // A greedy member changes the rollouts and so the reward.
  const Data& d = data();
  const std::vector<const Scene*> scenes{&d.trimmed[0], &d.trimmed[2]};
  c.greedy_samples = 0;
  GrpoTrainer sampled(random_model(1), random_model(1), random_model(2), d.vocab, c, inputs());
  c.greedy_samples = 1;
  GrpoTrainer with_greedy(random_model(1), random_model(1), random_model(2), d.vocab, c, inputs());
  EXPECT_NE(sampled.iterate(scenes, 9).progress, with_greedy.iterate(scenes, 9).progress);
}

TEST(GrpoTrainer, StepsAfterACollisionCarryNoAdvantage) {
  // Two rollouts of one scene; the first collides at step 1.
  StepTerms terms;
  terms.B = 2;
  terms.T = 4;
  terms.progress.assign(8, 1.f);
  for (auto& c : terms.cost) c.assign(8, 0.f);
  terms.cost[kCostCollision][1] = 1.f;
  terms.at_fault.assign(8, 0.f);
  terms.at_fault[1] = 1.f;
  std::vector<float> reward, mask;
  planr1_reward(terms, &reward, &mask);
  const torch::Tensor r = torch::tensor(reward).reshape({1, 2, 4}), m = torch::tensor(mask).reshape({1, 2, 4});
  const torch::Tensor a = group_advantages(r, m);
  EXPECT_EQ(a[0][0][2].item<float>(), 0.f);
  EXPECT_EQ(a[0][0][3].item<float>(), 0.f);
  // The collision step itself earns 0 against the other's 1: negative.
  EXPECT_LT(a[0][0][1].item<float>(), 0.f);
  EXPECT_GT(a[0][1][1].item<float>(), 0.f);
  // Plan-R1's per-scene mean: surviving steps 2 and 3 earn more than the
  // mean, which the collision step pulled down.
  EXPECT_GT(a[0][1][2].item<float>(), 0.f);
  EXPECT_GT(a[0][1][3].item<float>(), 0.f);
  // Per step, only the second rollout counts there: it is its own mean.
  GroupAdvantageOptions per_step;
  per_step.centre = AdvantageCentre::kStep;
  EXPECT_EQ(group_advantages(r, m, per_step)[0][1][2].item<float>(), 0.f);
}

// Eight copies of a training scene told apart by their seeds; every third
// is a straight start.
std::vector<Scene> typed_scenes() {
  std::vector<Scene> out;
  for (int i = 0; i < 8; ++i) {
    Scene s = data().train[0];
    s.seed = 100 + i;
    s.type = i % 3 == 0 ? ScenarioType::kStartingStraightTrafficLightIntersectionTraversal
                        : ScenarioType::kFollowingLaneWithLead;
    out.push_back(s);
  }
  return out;
}

TEST(IterationScenes, FocusShareDrawsThatManyScenesFromTheFocusTypes) {
  const std::vector<Scene> train = typed_scenes();
  const std::vector<int> focus =
      scenes_of_types(train, {"starting_straight_traffic_light_intersection_traversal"}, "finetune.focus_types");
  EXPECT_EQ(focus, (std::vector<int>{0, 3, 6}));
  for (int it = 0; it < 5; ++it) {
    // One draw per scene from the generator of (seed, it): round(0.6 * 5) = 3
    // from the focus scenes, then 2 from the whole split.
    Rng rng(derive_seed(7, static_cast<uint64_t>(it)));
    std::vector<uint64_t> expected;
    for (int i = 0; i < 5; ++i)
      expected.push_back(i < 3 ? train[focus[rng.uniform_int(0, 2)]].seed : train[rng.uniform_int(0, 7)].seed);
    const std::vector<Scene> got = iteration_scenes(train, 7, it, 5, 6, focus, 0.6);
    ASSERT_EQ(got.size(), 5u);
    for (int i = 0; i < 5; ++i) EXPECT_EQ(got[i].seed, expected[i]) << "iteration " << it << ", scene " << i;
    for (int i = 0; i < 3; ++i) EXPECT_EQ(got[i].type, ScenarioType::kStartingStraightTrafficLightIntersectionTraversal);
  }
  // No focus: the draws of a run without the option, whatever the share.
  const std::vector<Scene> plain = iteration_scenes(train, 7, 2, 5, 6);
  const std::vector<Scene> no_focus = iteration_scenes(train, 7, 2, 5, 6, {}, 0.6);
  Rng uniform(derive_seed(7, 2));
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(plain[i].seed, train[uniform.uniform_int(0, 7)].seed);
    EXPECT_EQ(plain[i].seed, no_focus[i].seed);
  }
}

TEST(IterationScenes, FocusTypesNameTheKeyAndTheTypeOnBadInput) {
  const std::vector<Scene> train = typed_scenes();
  try {
    scenes_of_types(train, {"starting_sideways"}, "finetune.focus_types");
    FAIL() << "an unknown type was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("finetune.focus_types"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("starting_sideways"), std::string::npos) << e.what();
  }
  try {
    scenes_of_types(train, {"high_magnitude_speed"}, "finetune.focus_types");
    FAIL() << "a type without training scenes was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("high_magnitude_speed"), std::string::npos) << e.what();
  }
  FinetuneConfig c;
  c.focus_share = 1.5;
  EXPECT_THROW(validate(c), std::invalid_argument);
}

TEST(Finetune, ResumingGivesTheParametersOfAnUninterruptedRun) {
  const Data& d = data();
  const auto root = std::filesystem::temp_directory_path() / "awm_test_finetune_resume";
  TokenModel planner = random_model(1);
  FinetuneConfig c = run_from_saved_models(root, 3, planner);
  FinetuneResult straight, resumed;
  {
    RunDirectory run(root.string(), "straight", "");
    straight = run_finetuning(c, tiny_model(), d.vocab, d.train, {}, {}, run, false);
  }
  {
    RunDirectory run(root.string(), "killed", "");
    FinetuneConfig one = c;
    one.iterations = 1;
    run_finetuning(one, tiny_model(), d.vocab, d.train, {}, {}, run, false);
    resumed = run_finetuning(c, tiny_model(), d.vocab, d.train, {}, {}, run, true);
  }
  EXPECT_EQ(straight.iterations_done, 3);
  EXPECT_EQ(resumed.iterations_done, 3);
  TokenModel a = random_model(7), b = random_model(8);
  EXPECT_EQ(load_checkpoint(straight.checkpoint, a), 3);
  EXPECT_EQ(load_checkpoint(resumed.checkpoint, b), 3);
  const auto pb = b->named_parameters();
  bool moved = false;
  for (const auto& p : a->named_parameters()) {
    EXPECT_TRUE(torch::equal(p.value(), pb[p.key()])) << p.key();
    moved |= !torch::equal(p.value(), planner->named_parameters()[p.key()]);
  }
  EXPECT_TRUE(moved);
  std::filesystem::remove_all(root);
}

TEST(Finetune, KeepValidatedWritesEverySnapshotBestPtIsOneOfThem) {
  const Data& d = data();
  const auto root = std::filesystem::temp_directory_path() / "awm_test_finetune_keep_validated";
  FinetuneConfig c = run_from_saved_models(root, 2, random_model(1));
  c.val_every = 1;
  c.val_scenes = 1;
  c.keep_validated = true;
  ValidationOptions vo;
  vo.loop.replan_interval = 5;
  vo.loop.horizon_steps = 20;
  RunDirectory run(root.string(), "kept", "");
  const FinetuneResult r = run_finetuning(c, tiny_model(), d.vocab, d.train, {d.train[0]}, vo, run, false);
  ASSERT_GE(r.best_iteration, 0);
  for (int it = 0; it <= 2; ++it) {
    const std::string file = validated_checkpoint(run, it);
    EXPECT_EQ(file, run.file("iteration_000" + std::to_string(it) + ".pt"));
    ASSERT_TRUE(std::filesystem::exists(file)) << file;
    TokenModel m = random_model(9);
    EXPECT_EQ(load_checkpoint(file, m), it);
  }
  TokenModel best = random_model(7), kept = random_model(8);
  load_checkpoint(r.best_checkpoint, best);
  load_checkpoint(validated_checkpoint(run, r.best_iteration), kept);
  const auto pk = kept->named_parameters();
  for (const auto& p : best->named_parameters()) EXPECT_TRUE(torch::equal(p.value(), pk[p.key()])) << p.key();
  // Off (the default): only checkpoint.pt and best.pt.
  c.keep_validated = false;
  RunDirectory plain(root.string(), "plain", "");
  run_finetuning(c, tiny_model(), d.vocab, d.train, {d.train[0]}, vo, plain, false);
  EXPECT_FALSE(std::filesystem::exists(validated_checkpoint(plain, 0)));
  std::filesystem::remove_all(root);
}

// best.pt is chosen on what `awm eval` reports: the validation plans as the
// eval section says (stopping check, best of K), not greedy and unchecked.
ValidationOptions short_loop() {
  ValidationOptions v;
  v.loop.replan_interval = 5;
  v.loop.horizon_steps = 40;
  v.planning.batch_scenes = 2;
  v.planning.stopping_check = true;
  v.planning.planned_history = true;
  v.planning.plan_smoothing = 0.1;
  return v;
}

TEST(ClosedLoopGrpo, RecordedPlansRebuildToTheLogProbsTheyWereSampledWith) {
  // The closed loop with the evaluation's planning (stopping check, planned
  // history, smoothing) and sampled plans: every recorded plan, rebuilt from
  // its view as the update rebuilds it, gives the log-probabilities the
  // plan's ego tokens were drawn with (full softmax at temperature 0.7).
  const Data& d = data();
  TokenModel planner = random_model(1), world = random_model(2);
  const ValidationOptions v = short_loop();
  SamplingOptions ps;
  ps.temperature = 0.7;
  const InputOptions ego_inputs = planner_view(inputs());
  auto run = [&](const std::vector<const Scene*>& scenes, PlanRecording* recording) {
    TokenPlanner p(std::make_shared<LearnedTokenPolicy>(planner, d.vocab, ego_inputs, ps),
                   std::make_shared<LearnedTokenPolicy>(world, d.vocab, inputs(), world_plan_sampling(v.planning)),
                   d.vocab, "sampled", inputs().max_agents, 2, plan_candidates(v.planning, nullptr));
    p.record_plans(recording);
    return run_closed_loop_batch(scenes, p, v.loop);
  };
  const int start = d.train[0].history_steps;
  PlanRecording rec;
  rec.seed = 3;
  rec.token_boundaries = {start, start + 10, start + 25};
  const std::vector<ClosedLoopRun> runs = run({&d.train[0], &d.train[1]}, &rec);
  ASSERT_EQ(rec.plans.size(), 6u);  // 3 boundaries x 2 scenes
  std::map<int, std::vector<const RecordedPlan*>> by_boundary;
  for (const RecordedPlan& p : rec.plans) by_boundary[p.t0].push_back(&p);
  ASSERT_EQ(by_boundary.size(), 3u);
  int checked = 0;
  for (const auto& [t0, plans] : by_boundary) {
    std::vector<const Scene*> views;
    std::vector<RolloutPick> picks;
    for (const RecordedPlan* p : plans) {
      EXPECT_EQ(p->view.history_steps, t0);
      views.push_back(&p->view);
      picks.push_back({&p->record, 0});
    }
    const RolloutBatch batch = RolloutBatch::make(views, 1);
    const RolloutRecord r = gather_rollouts(picks, batch.N);
    int H = 0;
    const ModelInputs in = RolloutInputs(batch, d.vocab, ego_inputs).record(r, temporal_reach(planner->options()), &H);
    const std::vector<int64_t> tokens = r.ego_tokens();
    torch::NoGradGuard no_grad;
    const torch::Tensor logp = ego_token_log_probs(planner->forward(in), H, torch::tensor(tokens).reshape({r.B, r.T}),
                                                   sampled_distribution(d.vocab, ps));
    for (int b = 0; b < r.B; ++b)
      for (int t = 0; t < r.T; ++t) {
        if (tokens[size_t(b) * r.T + t] < 0) continue;
        EXPECT_NEAR(logp[b][t].item<float>(), r.log_probs[size_t(b) * r.N * r.T + t], 1e-4) << t0 << " " << b << " " << t;
        ++checked;
      }
  }
  EXPECT_GE(checked, 6 * 8);
  // The same seed draws the same plans; another seed, or another world seed, others.
  PlanRecording again = rec, reseeded = rec;
  again.plans.clear();
  reseeded.plans.clear();
  reseeded.seed = 4;
  run({&d.train[0], &d.train[1]}, &again);
  run({&d.train[0], &d.train[1]}, &reseeded);
  Scene renamed = d.train[0];
  renamed.seed += 1000;
  PlanRecording other_world = rec;
  other_world.plans.clear();
  run({&renamed, &d.train[1]}, &other_world);
  int same = 0, differs_seed = 0, differs_world = 0;
  for (size_t i = 0; i < rec.plans.size(); ++i) {
    same += again.plans[i].record.tokens == rec.plans[i].record.tokens;
    differs_seed += reseeded.plans[i].record.tokens != rec.plans[i].record.tokens;
    if (rec.plans[i].scene_seed == d.train[0].seed)
      differs_world += other_world.plans[i].record.tokens != rec.plans[i].record.tokens;
  }
  EXPECT_EQ(same, 6);
  EXPECT_GT(differs_seed, 0);
  EXPECT_GT(differs_world, 0);
  // A greedy member (sample_of_world below greedy_samples) plans as the
  // greedy decoding does; the other member still samples.
  ps.greedy_samples = 1;
  PlanRecording members = rec;
  members.plans.clear();
  members.sample_of_world = {{d.train[0].seed, 0}, {d.train[1].seed, 1}};
  run({&d.train[0], &d.train[1]}, &members);
  ps = SamplingOptions{};
  ps.greedy = true;
  PlanRecording greedy = rec;
  greedy.plans.clear();
  run({&d.train[0], &d.train[1]}, &greedy);
  int greedy_member = 0, sampled_member = 0;
  for (size_t i = 0; i < rec.plans.size(); ++i) {
    const bool same_plan = members.plans[i].record.tokens == greedy.plans[i].record.tokens;
    (members.plans[i].scene_seed == d.train[0].seed ? greedy_member : sampled_member) += same_plan;
  }
  EXPECT_EQ(greedy_member, 3);
  EXPECT_LT(sampled_member, 3);
}

TEST(GrpoTrainer, ClosedLoopIterationsAreDeterministicAndMoveThePlanner) {
  const Data& d = data();
  const std::vector<const Scene*> scenes{&d.train[0], &d.train[2]};
  FinetuneConfig c = short_run(1);
  c.rollouts = "closed_loop";
  c.decisions = 3;
  const TwoRuns two = two_iterations(c, scenes, short_loop());
  const GrpoStats& first = two.stats[0];
  EXPECT_EQ(first.reward, two.stats[1].reward);
  EXPECT_EQ(first.loss, two.stats[1].loss);
  EXPECT_EQ(first.rollouts, 4);
  EXPECT_GE(first.reward, 0.0);
  EXPECT_LE(first.reward, 1.0);
  EXPECT_GT(first.counted_steps, 0.0);  // the share of recorded plans followed
  EXPECT_LE(first.counted_steps, 1.0);
  EXPECT_GT(first.entropy, 0.0);
  EXPECT_GT(first.grad_norm, 0.0);
  expect_reproduced_and_moved(two.after, random_model(1));
  // Plans are recorded at token boundaries only.
  ValidationOptions off_boundary = short_loop();
  off_boundary.loop.replan_interval = 3;
  try {
    GrpoTrainer(random_model(1), random_model(1), random_model(2), d.vocab, c, inputs(), off_boundary);
    ADD_FAILURE() << "a replanning interval of 3 was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("eval.replan_interval"), std::string::npos) << e.what();
  }
  FinetuneConfig none = c;
  none.decisions = 0;
  EXPECT_THROW(validate(none), std::invalid_argument);
}

TEST(ClosedLoopValidation, ScoresThePlannerAsAwmEvalRunsIt) {
  const Data& d = data();
  const auto root = std::filesystem::temp_directory_path() / "awm_test_validation_as_eval";
  std::filesystem::remove_all(root);
  std::filesystem::create_directories(root);
  TokenModel planner = random_model(3), world = random_model(4);
  const std::string planner_file = (root / "planner.pt").string(), world_file = (root / "world.pt").string();
  save_checkpoint(planner_file, planner, nullptr, 0);
  save_checkpoint(world_file, world, nullptr, 0);
  std::vector<const Scene*> scenes;
  for (const Scene& s : d.train) scenes.push_back(&s);
  ValidationOptions unchecked;
  unchecked.loop.replan_interval = 5;
  unchecked.loop.horizon_steps = 40;
  unchecked.planning.batch_scenes = 2;
  ValidationOptions checked = unchecked, best_of_two = unchecked;
  checked.planning.stopping_check = true;
  best_of_two.planning.candidates = 2;
  best_of_two.planning.candidate_top_k = 3;
  auto eval_score = [&](const ValidationOptions& v) {
    PlannerResources r;
    r.vocab = &d.vocab;
    r.world_model = world_file;
    r.max_agents = tiny_model().max_agents;
    r.max_polygons = tiny_model().max_polygons;
    r.planning = v.planning;
    return summarize_split(evaluate_planner(scenes, planner_factory("ckpt:" + planner_file, r), v.loop, 1));
  };
  std::vector<double> scores;
  for (const ValidationOptions* v : {&unchecked, &checked, &best_of_two}) {
    const SplitSummary want = eval_score(*v);
    const SplitSummary got = closed_loop_validation(planner, world, d.vocab, inputs(), scenes, *v, 1, "validated");
    EXPECT_EQ(got.scenarios, want.scenarios);
    EXPECT_NEAR(got.score, want.score, 1e-9);
    EXPECT_NEAR(got.progress, want.progress, 1e-9);
    EXPECT_NEAR(got.no_at_fault_collisions, want.no_at_fault_collisions, 1e-9);
    scores.push_back(got.score);
  }
  // The planning options reach the closed loop: each gives another score here.
  EXPECT_NE(scores[0], scores[1]);
  EXPECT_NE(scores[0], scores[2]);
  std::filesystem::remove_all(root);
}

}  // namespace
}  // namespace awm
