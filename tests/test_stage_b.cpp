// Stage B: the utility under the duals' multipliers, the branch layout of an
// iteration under each paradigm and objective switch, that the loss weights
// gate the gradient, the cached coalitions, determinism, and resuming that
// reaches the parameters of an uninterrupted run.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "awm/awm_checkpoint.h"
#include "core/run_directory.h"
#include "models/model_config.h"
#include "train/stage_b_trainer.h"
#include "tests/model_test_support.h"
#include "tests/planner_test_support.h"

namespace awm {
namespace {

const testing::TrainingData& data() {
  static const testing::TrainingData d = testing::training_data(4, 0, 31, 32);
  return d;
}

ModelConfig tiny_model() { return testing::tiny_model_config(); }

TokenModel random_model(uint64_t seed) { return testing::random_role_model(tiny_model(), seed); }

StageBConfig short_run() {
  StageBConfig c;
  c.iterations = 1;
  c.scenes_per_iteration = 3;
  c.group_size = 2;
  c.horizon_tokens = 4;
  c.coalition.horizon_tokens = 4;
  c.coalition.threat.w_kin = c.coalition.threat.w_road = c.coalition.threat.w_obs = 0.0;  // random models move wildly
  c.coalition.proposal.threshold = 0.0;
  c.coalition.selector = "heuristic";
  c.coalition.coalition = "k2";  // every attacked scene gets its pair
  c.lr = 1e-2;
  c.lr_schedule = "constant";
  c.val_every = 100;
  c.val_scenes = 0;
  c.checkpoint_every = 1;
  c.threads = 1;
  return c;
}

struct StageBSetup {
  TokenModel planner{nullptr}, reference{nullptr}, awm{nullptr};
  std::unique_ptr<CoalitionSearch> search;
  std::vector<Scene> cut;
  std::vector<const Scene*> scenes;

  StageBSetup() {
    planner = random_model(12);
    reference = clone_model(planner);
    awm = random_model(11);
    awm->init_attacker_from_background();
    torch::manual_seed(5);
    search = std::make_unique<CoalitionSearch>(tiny_model().hidden, 8);
    for (const Scene& s : data().train) cut.push_back(with_nearest_agents(s, tiny_model().max_agents));
    for (const Scene& s : cut) scenes.push_back(&s);
  }
  /// A fresh directory `name` under the temp directory holding the three
  /// inputs of run_stage_b, named in `c`.
  std::filesystem::path write_inputs(const std::string& name, StageBConfig* c) {
    const auto root = std::filesystem::temp_directory_path() / name;
    std::filesystem::remove_all(root);
    std::filesystem::create_directories(root);
    c->planner = (root / "planner.pt").string();
    c->world_model = (root / "world.pt").string();
    c->awm = (root / "awm.pt").string();
    save_checkpoint(c->planner, planner, nullptr, 0);
    save_checkpoint(c->world_model, awm, nullptr, 0);
    save_awm_bundle(c->awm, awm, *search, 8, "cfg", 0);
    return root;
  }
  StageBTrainer trainer(const StageBConfig& c) {
    return StageBTrainer(planner, reference, awm, search.get(), data().vocab, c, input_options(tiny_model()));
  }
};

bool same_parameters(const TokenModel& a, const TokenModel& b) {
  const auto q = b->named_parameters();
  for (const auto& p : a->named_parameters())
    if (!torch::equal(p.value(), q[p.key()])) return false;
  return true;
}

TEST(StageBUtility, TheMultipliersAreTheWeights) {
  UtilityConfig base;
  base.discount = 0.9;
  const std::vector<double> lambda = {0.3, 0.2, 0.1, 0.1, 0.1, 0.15, 0.05};
  const UtilityConfig u = utility_with_multipliers(base, lambda);
  EXPECT_EQ(u.progress_weight, 0.3);
  for (int m = 0; m < kNumSafetyCosts; ++m) EXPECT_EQ(u.cost_weights()[m], lambda[1 + m]) << safety_cost_name(m);
  EXPECT_EQ(u.discount, 0.9);
  EXPECT_THROW(utility_with_multipliers(base, {0.5, 0.5}), std::invalid_argument);
}

TEST(StageBTrainer, RollsNormalTopOneAndPairBranchesOfPlannerAndReference) {
  StageBSetup s;
  StageBConfig c = short_run();
  c.reference_samples = 1;
  StageBTrainer t = s.trainer(c);
  const TokenModel reference_before = clone_model(s.reference);
  const StageBStats st = t.iterate(s.scenes, 7);
  ASSERT_GT(st.attacked, 0) << "no scene was attacked: the test exercises nothing";
  ASSERT_GT(st.paired, 0);
  const int groups = st.scenes + st.attacked + st.paired;  // normal for every scene, top-1 and pair where attacked
  EXPECT_EQ(st.rollouts, groups * (c.group_size + c.reference_samples));
  EXPECT_TRUE(std::isfinite(st.loss) && std::isfinite(st.robust_loss) && std::isfinite(st.normal_loss));
  EXPECT_FALSE(same_parameters(s.planner, s.reference)) << "the planner did not move";
  EXPECT_TRUE(same_parameters(s.reference, reference_before)) << "the reference is frozen";
  ASSERT_EQ(st.multipliers.size(), size_t(kNumSafetyCosts) + 1);
  double sum = 0.0;
  for (const double l : st.multipliers) sum += l;
  EXPECT_NEAR(sum, 1.0, 1e-5);
  // The phases are disjoint parts of the iteration; the rollouts take time.
  const double phases[] = {st.coalition_seconds, st.rollout_seconds, st.reward_seconds, st.advantage_seconds,
                           st.update_seconds, st.dual_seconds};
  double phase_sum = 0.0;
  for (const double p : phases) EXPECT_GE(p, 0.0), phase_sum += p;
  EXPECT_GT(st.rollout_seconds, 0.0);
  EXPECT_GT(st.update_seconds, 0.0);
  EXPECT_LE(phase_sum, st.seconds);
}

TEST(StageBTrainer, AtTheStartRegretsAndMarginsAreZeroAndAGreedyReferenceShowsTheCostOfSampling) {
  // pi_theta = pi_ref and pi_ref sampled with the same random numbers: its
  // sample g is pi_theta's sample g, so every paired regret and margin is 0.
  StageBSetup s;
  StageBConfig c = short_run();
  c.reference_samples = c.group_size;
  StageBTrainer t = s.trainer(c);
  const StageBStats st = t.iterate(s.scenes, 7);
  ASSERT_GT(st.paired, 0);
  EXPECT_EQ(st.regret_top1, 0.0);
  EXPECT_EQ(st.regret_pair, 0.0);
  EXPECT_EQ(st.margin, 0.0);
  EXPECT_EQ(st.margin_active, 0.0);
  StageBSetup g;
  c.reference_sampling = "greedy";
  StageBTrainer tg = g.trainer(c);
  const StageBStats sg = tg.iterate(g.scenes, 7);
  EXPECT_EQ(sg.rollouts, (sg.scenes + sg.attacked + sg.paired) * (c.group_size + 1));
  EXPECT_TRUE(sg.regret_top1 != 0.0 || sg.margin != 0.0) << "a greedy reference differs from the sampled planner";
}

TEST(StageBTrainer, SwitchesChangeTheBranches) {
  for (const std::string sw : {"no_retention", "planner_only", "k1"}) {
    StageBSetup fresh;
    StageBConfig c = short_run();
    if (sw == "no_retention") c.retention = false;
    if (sw == "planner_only") c.paradigm = "planner_only";
    if (sw == "k1") c.coalition.coalition = "k1";
    StageBTrainer t = fresh.trainer(c);
    const StageBStats st = t.iterate(fresh.scenes, 7);
    const int per = c.group_size + c.reference_samples;
    if (sw == "no_retention") {  // normal only where there is no attack
      EXPECT_EQ(st.rollouts, ((st.scenes - st.attacked) + st.attacked + st.paired) * per) << sw;
    } else if (sw == "planner_only") {
      EXPECT_EQ(st.attacked, 0) << sw;
      EXPECT_EQ(st.rollouts, st.scenes * per) << sw;
    } else {
      EXPECT_EQ(st.paired, 0) << sw;
      EXPECT_EQ(st.rollouts, (st.scenes + st.attacked) * per) << sw;
    }
  }
}

TEST(StageBTrainer, LossWeightsGateTheGradient) {
  // Every weight zero (and no weight decay): the planner must not move; the
  // robust weight alone, or the retention alone, moves it.
  for (const std::string on : {"none", "robust", "retention"}) {
    StageBSetup s;
    StageBConfig c = short_run();
    c.weight_decay = 0.0;
    c.robust_weight = on == "robust" ? 1.0 : 0.0;
    c.lambda_pg = on == "retention" ? 1.0 : 0.0;
    c.lambda_margin = 0.0;
    c.lambda_kl = 0.0;
    StageBTrainer t = s.trainer(c);
    const StageBStats st = t.iterate(s.scenes, 7);
    ASSERT_GT(st.attacked, 0);
    if (on == "none") {
      EXPECT_TRUE(same_parameters(s.planner, s.reference)) << on;
      EXPECT_EQ(st.loss, 0.0);
    } else {
      EXPECT_FALSE(same_parameters(s.planner, s.reference)) << on;
    }
  }
}

TEST(StageBTrainer, CachedAttacksEqualFreshOnesAndIterationsAreDeterministic) {
  StageBSetup s;
  StageBTrainer t = s.trainer(short_run());
  const std::vector<SceneAttack> first = t.attacks(s.scenes, 3), cached = t.attacks(s.scenes, 99);
  t.set_awm_fixed(false);
  const std::vector<SceneAttack> fresh = t.attacks(s.scenes, 3);
  t.set_awm_fixed(true);
  ASSERT_EQ(first.size(), s.scenes.size());
  for (size_t i = 0; i < first.size(); ++i)
    for (const auto* other : {&cached, &fresh}) {
      EXPECT_EQ(first[i].primary, (*other)[i].primary);
      EXPECT_EQ(first[i].partner, (*other)[i].partner);
      EXPECT_EQ(first[i].p_pair, (*other)[i].p_pair);
    }

  StageBSetup a, b;
  StageBTrainer ta = a.trainer(short_run()), tb = b.trainer(short_run());
  ta.iterate(a.scenes, 21);
  tb.iterate(b.scenes, 21);
  EXPECT_TRUE(same_parameters(a.planner, b.planner));
  EXPECT_TRUE(torch::equal(ta.duals()->zeta(), tb.duals()->zeta()));
}

TEST(StageBTrainer, TheDualStepFollowsTheViolationsAndShapesTheUtility) {
  // dL/dzeta_m = lambda_m (g_m - L): zeta_m rises where the excess g_m =
  // E vbar_m - kappa_m is above L_dual and falls where it is below; the next
  // utility's weights are the new multipliers times the weights' sum.
  StageBSetup s;
  StageBConfig c = short_run();
  c.kappa = {0.0, 1.0, 1.0, 1.0, 1.0, 0.0};
  StageBTrainer t = s.trainer(c);
  const UtilityConfig before = t.utility();
  EXPECT_NEAR(before.collision_weight, c.utility.collision_weight / 19.0, 1e-6);  // the default weights sum to 19
  const torch::Tensor zeta_before = t.duals()->zeta().clone();
  const StageBStats st = t.iterate(s.scenes, 7);
  const torch::Tensor dz = t.duals()->zeta() - zeta_before;
  int rose = 0, fell = 0;
  for (int m = 0; m < kNumSafetyCosts; ++m) {
    const double excess = st.violation[m] - c.kappa[m] - st.dual_objective;
    if (std::abs(excess) < 1e-6) continue;
    EXPECT_EQ(dz[m].item<double>() > 0, excess > 0) << safety_cost_name(m) << ": excess over L_dual " << excess;
    (excess > 0 ? rose : fell) += 1;
  }
  EXPECT_GT(rose, 0);
  EXPECT_GT(fell, 0);
  const UtilityConfig after = t.utility();
  EXPECT_NEAR(after.progress_weight, st.multipliers[0], 1e-6);
  for (int m = 0; m < kNumSafetyCosts; ++m)
    EXPECT_NEAR(after.cost_weights()[m], st.multipliers[1 + m], 1e-6) << safety_cost_name(m);
}

TEST(StageBTrainer, ReferenceThresholdsAreMetAtTheStart) {
  // kappa_mode reference with no tolerance: pi_theta = pi_ref with paired
  // samples violates exactly as often as pi_ref, so g_m = 0 for every
  // channel, L_dual = 0 and the step leaves zeta where it was.
  StageBSetup s;
  StageBConfig c = short_run();
  c.reference_samples = c.group_size;
  c.kappa_mode = "reference";
  c.kappa = std::vector<double>(kNumSafetyCosts, 0.0);
  StageBTrainer t = s.trainer(c);
  const torch::Tensor zeta_before = t.duals()->zeta().clone();
  const StageBStats st = t.iterate(s.scenes, 7);
  ASSERT_EQ(st.reference_violation.size(), size_t(kNumSafetyCosts));
  double any = 0.0;
  for (int m = 0; m < kNumSafetyCosts; ++m) {
    EXPECT_FLOAT_EQ(st.violation[m], st.reference_violation[m]) << safety_cost_name(m);
    any += st.violation[m];
  }
  EXPECT_GT(any, 0.0) << "no violation at all: the test compares nothing";
  EXPECT_EQ(st.dual_objective, 0.0);
  EXPECT_TRUE(torch::allclose(t.duals()->zeta(), zeta_before, 0.0, 1e-7));
}

TEST(StageBTrainer, PoolingTheAdversarialBranchesChangesTheUpdate) {
  // adversarial_utility centres top-1 and pair on one baseline; the
  // expected regret, with the same weights, centres each branch on its own.
  std::vector<TokenModel> after;
  for (const char* objective : {"expected_regret", "adversarial_utility"}) {
    StageBSetup s;
    StageBConfig c = short_run();
    c.objective = objective;
    c.lambda_pg = c.lambda_margin = c.lambda_kl = 0.0;  // the robust part alone
    StageBTrainer t = s.trainer(c);
    const StageBStats st = t.iterate(s.scenes, 7);
    ASSERT_GT(st.paired, 0) << objective;
    after.push_back(s.planner);
  }
  EXPECT_FALSE(same_parameters(after[0], after[1]));
}

TEST(StageB, TheAlternatingParadigmMovesTheAwmAndTheDecoupledOneDoesNot) {
  const testing::TrainingData& d = data();
  StageBSetup s;
  StageBConfig c = short_run();
  const auto root = s.write_inputs("awm_test_stage_b_paradigm", &c);
  StageAConfig awm_training;
  awm_training.scenes_per_iteration = 3;
  awm_training.samples = 2;
  awm_training.lr_host = 0.1;
  awm_training.threads = 1;
  awm_training.search_hidden = 8;
  for (const char* paradigm : {"decoupled", "alternating"}) {
    StageBConfig pc = c;
    pc.paradigm = paradigm;
    RunDirectory run(root.string(), paradigm, "");
    run_stage_b(pc, awm_training, tiny_model(), d.vocab, d.train, {}, {}, run, false);
    const std::string ckpt = (root / paradigm / "checkpoint.pt").string();
    if (std::string(paradigm) == "decoupled") {
      TokenModel host = random_model(99);
      CheckpointExtras e;
      e.modules = {{"awm_host", host.get()}};
      EXPECT_THROW(load_checkpoint_extras(ckpt, &e), CheckpointError) << "a decoupled run saves no AWM state";
      continue;
    }
    TokenModel host = random_model(99);
    CheckpointExtras e;
    e.modules = {{"awm_host", host.get()}};
    load_checkpoint_extras(ckpt, &e);
    const AwmBundle before = load_awm_bundle(c.awm);
    const auto old = before.host->named_parameters();
    bool moved = false;
    for (const auto& p : host->named_parameters()) moved |= !torch::equal(p.value(), old[p.key()]);
    EXPECT_TRUE(moved) << "the alternating paradigm did not update the AWM";
  }
  std::filesystem::remove_all(root);
}

TEST(StageB, ResumingGivesTheParametersOfAnUninterruptedRun) {
  const testing::TrainingData& d = data();
  StageBSetup s;
  StageBConfig c = short_run();
  c.iterations = 2;
  const auto root = s.write_inputs("awm_test_stage_b_resume", &c);
  const StageAConfig awm_training;
  StageBResult straight, resumed;
  {
    RunDirectory run(root.string(), "straight", "");
    straight = run_stage_b(c, awm_training, tiny_model(), d.vocab, d.train, {}, {}, run, false);
  }
  {
    RunDirectory run(root.string(), "killed", "");
    StageBConfig part = c;
    part.iterations = 1;
    run_stage_b(part, awm_training, tiny_model(), d.vocab, d.train, {}, {}, run, false);
    resumed = run_stage_b(c, awm_training, tiny_model(), d.vocab, d.train, {}, {}, run, true);
  }
  EXPECT_EQ(straight.iterations_done, 2);
  EXPECT_EQ(resumed.iterations_done, 2);
  TokenModel a = load_token_model((root / "straight" / "checkpoint.pt").string());
  TokenModel b = load_token_model((root / "killed" / "checkpoint.pt").string());
  EXPECT_TRUE(same_parameters(a, b));
  SafetyDuals da(0.0, torch::ones({kNumSafetyCosts + 1})), db(0.0, torch::ones({kNumSafetyCosts + 1}));
  CheckpointExtras ea, eb;
  ea.modules = {{"duals", da.get()}};
  eb.modules = {{"duals", db.get()}};
  load_checkpoint_extras((root / "straight" / "checkpoint.pt").string(), &ea);
  load_checkpoint_extras((root / "killed" / "checkpoint.pt").string(), &eb);
  EXPECT_TRUE(torch::equal(da->zeta(), db->zeta()));
  std::vector<float> w = {static_cast<float>(c.utility.progress_weight)};
  for (const double x : c.utility.cost_weights()) w.push_back(static_cast<float>(x));
  EXPECT_FALSE(torch::allclose(da->zeta(), zeta_for_weights(0.0, torch::tensor(w))))
      << "the duals never moved: the test compares nothing";
  std::filesystem::remove_all(root);
}

}  // namespace
}  // namespace awm
