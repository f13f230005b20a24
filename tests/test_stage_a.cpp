// Stage A: the credit of role-switched branches against the paper's formula,
// the KL anchor against a naive sum, the checkpoint bundle, an iteration
// that moves only the atk rows (pi_pred's behaviour intact), and resuming
// that reaches the parameters of an uninterrupted run.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "awm/awm_checkpoint.h"
#include "core/run_directory.h"
#include "models/model_config.h"
#include "models/token_log_probs.h"
#include "train/stage_a_trainer.h"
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

/// The training scenes cut to the tiny model's agent budget (kept for the process).
std::vector<const Scene*> cut_train_scenes() {
  static const std::vector<Scene> cut = [] {
    std::vector<Scene> c;
    for (const Scene& s : data().train) c.push_back(with_nearest_agents(s, tiny_model().max_agents));
    return c;
  }();
  std::vector<const Scene*> scenes;
  for (const Scene& s : cut) scenes.push_back(&s);
  return scenes;
}

StageAConfig short_run(int iterations, int calibrator_iterations) {
  StageAConfig c;
  c.iterations = iterations;
  c.calibrator_iterations = calibrator_iterations;
  c.scenes_per_iteration = 3;
  c.samples = 2;
  c.selector_warmup = 1;
  c.coalition.horizon_tokens = 4;
  c.coalition.threat.w_kin = c.coalition.threat.w_road = c.coalition.threat.w_obs = 0.0;  // random models move wildly
  c.coalition.proposal.threshold = 0.0;
  c.val_every = 100;
  c.checkpoint_every = 1;
  c.threads = 1;
  c.search_hidden = 8;
  return c;
}

TEST(AttackerCredit, FollowsTheHybridFormulaOnAHandCase) {
  // One scene: coalitions {}, {3}, {5}, {3, 5}; one sample.
  BranchRollouts br;
  br.coalitions = {{{}, {3}, {5}, {3, 5}}};
  br.first = {0};
  br.samples = 1;
  br.utility = {10.f, 7.f, 9.f, 4.f};
  CreditWeights w;  // 0.5 / 0.5 hybrid
  const AttackerCredit h = attacker_credit(br, w);
  ASSERT_EQ(h.rollout, (std::vector<int>{1, 2, 3}));
  // {3}: loo = team = U({}) - U({3}) = 3; {5}: 1; {3, 5}: member 3 loo =
  // U({5}) - U({3, 5}) = 5, member 5 loo = U({3}) - U({3, 5}) = 3, team 6.
  const torch::Tensor expected = torch::tensor({3.f, 0.f, 1.f, 0.f, 5.5f, 4.5f}).reshape({3, 2});
  EXPECT_TRUE(torch::allclose(h.credit, expected)) << h.credit;
  EXPECT_TRUE(torch::equal(h.active, torch::tensor({1.f, 0.f, 1.f, 0.f, 1.f, 1.f}).reshape({3, 2})));
  w.mode = CreditMode::kGlobalBroadcast;
  EXPECT_TRUE(torch::allclose(attacker_credit(br, w).credit[2], torch::tensor({6.f, 6.f})));
  w.mode = CreditMode::kAssignmentOnly;
  EXPECT_TRUE(torch::allclose(attacker_credit(br, w).credit[2], torch::tensor({5.f, 3.f})));
}

TEST(AttackerCredit, PairsEachSampleWithItsOwnCounterfactuals) {
  // Two samples with different utilities: sample g's credit uses sample g's
  // counterfactuals only.
  BranchRollouts br;
  br.coalitions = {{{4}, {}}};  // the empty coalition need not come first
  br.first = {0};
  br.samples = 2;
  br.utility = {1.f, 2.f, 5.f, 3.f};  // ({4}, g0), ({4}, g1), ({}, g0), ({}, g1)
  const AttackerCredit a = attacker_credit(br, CreditWeights{});
  ASSERT_EQ(a.rollout, (std::vector<int>{0, 1}));
  EXPECT_FLOAT_EQ(a.credit[0][0].item<float>(), 4.f);
  EXPECT_FLOAT_EQ(a.credit[1][0].item<float>(), 1.f);
  // Centred over the two samples of the branch: +-1.5, inactive slots 0.
  const torch::Tensor c = centre_over_samples(a.credit, a.active, 2);
  EXPECT_TRUE(torch::allclose(c, torch::tensor({1.5f, 0.f, -1.5f, 0.f}).reshape({2, 2}))) << c;
  EXPECT_TRUE(torch::equal(centre_over_samples(a.credit, a.active, 1), a.credit));
}

TEST(TokenKl, MatchesTheNaiveSumOverEachTypesVocabulary) {
  torch::manual_seed(3);
  const int64_t B = 2, N = 3, H = 1, T = 2, V = 6;
  const torch::Tensor p = torch::randn({B, N, H + T, V}, torch::requires_grad());
  const torch::Tensor q = torch::randn({B, N, H + T, V});
  const torch::Tensor type = torch::tensor({0, 1, 2, 2, 0, 1}).reshape({B, N});
  TokenDistribution dist;
  dist.vocab = {6, 4, 2};
  dist.temperature = 2.0;
  dist.top_k = 3;  // ignored: the KL runs over the whole vocabulary
  const torch::Tensor kl = token_kl(p, q, H, T, type, dist);
  ASSERT_EQ(kl.sizes(), (std::vector<int64_t>{B, N, T}));
  for (int64_t b = 0; b < B; ++b)
    for (int64_t n = 0; n < N; ++n)
      for (int64_t t = 0; t < T; ++t) {
        const int64_t K = dist.vocab[type[b][n].item<int64_t>()];
        double zp = 0, zq = 0;
        for (int64_t v = 0; v < K; ++v) {
          zp += std::exp(p[b][n][H + t][v].item<double>() / 2.0);
          zq += std::exp(q[b][n][H + t][v].item<double>() / 2.0);
        }
        double expected = 0;
        for (int64_t v = 0; v < K; ++v) {
          const double pv = std::exp(p[b][n][H + t][v].item<double>() / 2.0) / zp;
          const double qv = std::exp(q[b][n][H + t][v].item<double>() / 2.0) / zq;
          expected += pv * std::log(pv / qv);
        }
        EXPECT_NEAR(kl[b][n][t].item<double>(), expected, 1e-5) << b << n << t;
      }
  // Tokens beyond a type's vocabulary carry -inf inside: the gradient must stay finite.
  kl.sum().backward();
  EXPECT_TRUE(torch::isfinite(p.grad()).all().item<bool>());
  EXPECT_FLOAT_EQ(token_kl(q, q, H, T, type, dist).abs().max().item<float>(), 0.f);
}

TEST(AwmBundle, HoldsTheHostAndTheSearchAndNamesWhatIsMissing) {
  const auto root = std::filesystem::temp_directory_path() / "awm_test_bundle";
  std::filesystem::create_directories(root);
  TokenModel host = random_model(5);
  torch::manual_seed(6);
  CoalitionSearch search(host->options().hidden, 8);
  const std::string path = (root / "awm.pt").string();
  save_awm_bundle(path, host, search, 8, "stage_a:\n  iterations: 3\n", 7);
  ASSERT_TRUE(is_awm_bundle(path));
  const AwmBundle b = load_awm_bundle(path);
  EXPECT_EQ(b.search_hidden, 8);
  EXPECT_EQ(b.config_yaml, "stage_a:\n  iterations: 3\n");
  const torch::Tensor x = torch::randn({4, host->options().hidden + kSelectorStats});
  EXPECT_TRUE(torch::equal(b.search->selector->forward(x), search.selector->forward(x)));
  const auto stored = b.host->named_parameters();
  for (const auto& p : host->named_parameters()) EXPECT_TRUE(torch::equal(p.value(), stored[p.key()])) << p.key();
  // A bare token-model checkpoint is not a bundle, and says so.
  const std::string bare = (root / "bare.pt").string();
  save_checkpoint(bare, host, nullptr, 0);
  EXPECT_FALSE(is_awm_bundle(bare));
  try {
    load_awm_bundle(bare);
    FAIL() << "a bare checkpoint loaded as a bundle";
  } catch (const CheckpointError& e) {
    EXPECT_NE(std::string(e.what()).find("not an AWM bundle"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(root);
}

TEST(StageATrainer, AnIterationMovesOnlyTheAttackerRowsAndKeepsTheNormalBranch) {
  const testing::TrainingData& d = data();
  TokenModel world = random_model(11), planner = random_model(12);
  world->init_attacker_from_background();
  const TokenModel before = clone_model(world);
  StageAConfig c = short_run(1, 0);
  c.lr_host = 0.1;  // a visible step
  InputOptions io = input_options(tiny_model());
  StageATrainer trainer(world, planner, d.vocab, c, io);
  const std::vector<const Scene*> scenes = cut_train_scenes();
  const BranchRollouts normal_before = trainer.roll(scenes, std::vector<std::vector<std::vector<int>>>(scenes.size(), {{}}), 9);
  const StageAStats st = trainer.iterate(scenes, 17, true);
  ASSERT_GT(st.attacked, 0) << "no scene was attacked: the test exercises nothing";
  EXPECT_GT(st.rollouts, 0);
  EXPECT_TRUE(std::isfinite(st.policy_loss) && std::isfinite(st.selector_loss) && std::isfinite(st.kl_background));
  for (const double p : {st.coalition_seconds, st.rollout_seconds, st.credit_seconds, st.update_seconds}) EXPECT_GT(p, 0.0);
  EXPECT_LE(st.coalition_seconds + st.rollout_seconds + st.credit_seconds + st.update_seconds, st.seconds);
  const auto old = before->named_parameters();
  bool atk_moved = false;
  for (const auto& p : world->named_parameters()) {
    const bool role_table = p.key().find("e_agent") != std::string::npos || p.key().find("e_dec") != std::string::npos;
    if (!role_table) {
      EXPECT_TRUE(torch::equal(p.value(), old[p.key()])) << p.key();
      continue;
    }
    const int64_t atk = static_cast<int64_t>(Role::kAttacker);
    for (int64_t r = 0; r < p.value().size(0); ++r) {
      if (r == atk) continue;
      EXPECT_TRUE(torch::equal(p.value()[r], old[p.key()][r])) << p.key() << " row " << r;
    }
    atk_moved |= !torch::equal(p.value()[atk], old[p.key()][atk]);
  }
  EXPECT_TRUE(atk_moved);
  const BranchRollouts normal_after = trainer.roll(scenes, std::vector<std::vector<std::vector<int>>>(scenes.size(), {{}}), 9);
  EXPECT_EQ(normal_before.utility, normal_after.utility) << "an all-bg scene must stay pi_pred's";
  EXPECT_EQ(normal_before.record.tokens, normal_after.record.tokens);
}

TEST(StageATrainer, AnUpdateInChunksEqualsOnePass) {
  const testing::TrainingData& d = data();
  const std::vector<const Scene*> scenes = cut_train_scenes();
  std::vector<TokenModel> after;
  std::vector<StageAStats> stats;
  for (const int chunk : {1000, 5}) {
    TokenModel world = random_model(41), planner = random_model(42);
    world->init_attacker_from_background();
    StageAConfig c = short_run(1, 0);
    c.update_batch = chunk;
    c.lr_host = 0.1;
    StageATrainer trainer(world, planner, d.vocab, c, input_options(tiny_model()));
    stats.push_back(trainer.iterate(scenes, 23, false));
    ASSERT_GT(stats.back().rollouts, 5) << "one chunk only: the test compares nothing";
    after.push_back(world);
  }
  EXPECT_NEAR(stats[0].policy_loss, stats[1].policy_loss, 1e-6);
  EXPECT_NEAR(stats[0].kl_attacker, stats[1].kl_attacker, 1e-7);
  const auto q = after[1]->named_parameters();
  for (const auto& p : after[0]->named_parameters())
    // Adam's normalised step (lr 0.1) turns the float rounding of the chunked
    // gradient sum on near-zero entries into differences of a few 1e-5; a
    // chunk lost or counted twice moves entries by O(lr).
    EXPECT_TRUE(torch::allclose(p.value(), q[p.key()], 1e-5, 1e-4))
        << p.key() << ": max |difference| " << (p.value() - q[p.key()]).abs().max().item<float>() << " of max |value| "
        << p.value().abs().max().item<float>();
}

TEST(StageATrainer, BranchesFollowTheCoalitionMode) {
  // Per attacked scene: the empty coalition, every single of P_s and (not
  // with k1) every pair {i*, j}, j in R_s, each `samples` times.
  const testing::TrainingData& d = data();
  const std::vector<const Scene*> scenes = cut_train_scenes();
  for (const char* mode : {"k1", "k2", "adaptive"}) {
    TokenModel world = random_model(31), planner = random_model(32);
    world->init_attacker_from_background();
    StageAConfig c = short_run(1, 0);
    c.coalition.coalition = mode;
    StageATrainer trainer(world, planner, d.vocab, c, input_options(tiny_model()));
    const StageAStats st = trainer.iterate(scenes, 5, false);
    ASSERT_GT(st.attacked, 0) << mode;
    const double singles = st.pool_size * st.scenes, pairs = st.runner_ups * st.scenes;
    const double expected = c.samples * (st.attacked + singles + (std::string(mode) == "k1" ? 0.0 : pairs));
    EXPECT_NEAR(st.rollouts, expected, 1e-6) << mode;
    if (std::string(mode) == "k1") {
      EXPECT_EQ(st.runner_ups, 0.0);
    } else {
      EXPECT_GT(st.runner_ups, 0.0) << mode << ": the test exercises no pair";
    }
  }
}

TEST(StageATrainer, ValidationAggregatesFollowTheScenesAndTheCoalitionMode) {
  // Every aggregate of a validation recomputed by hand from its per-scene
  // record: p_s is 0 under k1, 1 under k2 and the calibrator's under adaptive.
  const testing::TrainingData& d = data();
  const std::vector<const Scene*> scenes = cut_train_scenes();
  for (const std::string mode : {"k1", "k2", "adaptive"}) {
    TokenModel world = random_model(31), planner = random_model(32);
    world->init_attacker_from_background();
    StageAConfig c = short_run(1, 0);
    c.coalition.coalition = mode;
    StageAValidation v = StageATrainer(world, planner, d.vocab, c, input_options(tiny_model())).validate(scenes, 7, false);
    ASSERT_EQ(v.per_scene.size(), scenes.size()) << mode;
    if (mode == "adaptive") {  // the threshold between the pairs' p_s, so that one is admitted and one is not
      std::vector<double> p;
      for (const auto& e : v.per_scene)
        if (e.partner >= 0) p.push_back(e.p_pair);
      std::sort(p.begin(), p.end());
      ASSERT_GE(p.size(), 2u);
      ASSERT_LT(p.front(), p.back());
      c.coalition.admission = 0.5 * (p.front() + p.back());
      v = StageATrainer(world, planner, d.vocab, c, input_options(tiny_model())).validate(scenes, 7, false);
    }
    const double n = double(scenes.size());
    double u_normal = 0, u_adv = 0, coalition_size = 0, partners = 0, label = 0, oracle = 0, p_mean = 0;
    std::vector<double> drops, adversarial;
    for (const auto& e : v.per_scene) {
      const double p = e.primary < 0 || mode == "k1" ? 0.0 : mode == "k2" ? 1.0 : e.p_pair;
      const double adv = (1 - p) * e.u_top1 + p * e.u_pair;
      EXPECT_NEAR(e.u_adversarial, adv, 1e-9) << mode;
      u_normal += e.u_normal / n, u_adv += adv / n;
      drops.push_back(e.u_normal - adv), adversarial.push_back(adv);
      const bool pair_played = e.partner >= 0 && (mode == "k2" || (mode == "adaptive" && e.p_pair >= c.coalition.admission));
      coalition_size += (e.primary >= 0 ? 1.0 + pair_played : 0.0) / n;
      if (e.partner >= 0) partners += 1, label += e.u_top1 > e.u_pair, oracle += e.u_top1 - e.u_pair, p_mean += e.p_pair;
    }
    if (mode == "k1") {
      EXPECT_EQ(partners, 0) << "k1 rolls no pair";
    } else {
      ASSERT_GT(partners, 0) << mode << ": the test exercises no pair";
    }
    EXPECT_NEAR(v.u_normal, u_normal, 1e-9) << mode;
    EXPECT_NEAR(v.u_adversarial, u_adv, 1e-9) << mode;
    EXPECT_NEAR(v.drop, u_normal - u_adv, 1e-9) << mode;
    EXPECT_NEAR(v.attackers_per_scene, coalition_size, 1e-12) << mode;
    std::sort(drops.begin(), drops.end());
    std::sort(adversarial.begin(), adversarial.end());
    const int tail = int(std::ceil(0.2 * n));
    double tail_drop = 0, tail_adv = 0;
    for (int k = 0; k < tail; ++k) tail_drop += drops[drops.size() - 1 - k] / tail, tail_adv += adversarial[k] / tail;
    EXPECT_NEAR(v.worst_drop, drops.back(), 1e-9) << mode;
    EXPECT_NEAR(v.tail_drop, tail_drop, 1e-9) << mode;
    EXPECT_NEAR(v.worst_adversarial, adversarial.front(), 1e-9) << mode;
    EXPECT_NEAR(v.tail_cvar, tail_adv, 1e-9) << mode;
    std::istringstream csv(per_scene_csv(v));
    std::string line;
    std::getline(csv, line);
    EXPECT_EQ(line, "seed,scenario_type,primary,partner,p_pair,u_normal,u_top1,u_pair,u_adversarial");
    for (const auto& e : v.per_scene) {
      ASSERT_TRUE(std::getline(csv, line)) << mode;
      const double written = std::stod(line.substr(line.rfind(',') + 1));
      EXPECT_NEAR(written, e.u_adversarial, 1e-4 * (1.0 + std::abs(e.u_adversarial))) << mode << ": " << line;
    }
    if (partners > 0) {
      EXPECT_NEAR(v.gain_oracle, oracle / partners, 1e-9) << mode;
      EXPECT_NEAR(v.pair_label, label / partners, 1e-12) << mode;
      EXPECT_NEAR(v.calibration_gap, std::abs(p_mean / partners - label / partners), 1e-9) << mode;
    }
  }
}

TEST(StageA, TheRealismGateComparesWithTheUntrainedAttackersOrPiPred) {
  StageAValidation v;
  v.tail_drop = 1.0, v.kinematic_pred = 0.0001, v.kinematic_attacker = 0.002;
  StageAConfig c;  // untrained reference, ratio 1.5
  EXPECT_TRUE(passes_realism_gate(v, 0.0015, c)) << "0.002 <= 1.5 x 0.0015";
  EXPECT_FALSE(passes_realism_gate(v, 0.001, c)) << "0.002 > 1.5 x 0.001";
  EXPECT_FALSE(passes_realism_gate(v, -1.0, c)) << "unknown untrained rate: pi_pred's 0.0001 alone";
  v.kinematic_attacker = 0.00015;
  EXPECT_TRUE(passes_realism_gate(v, 0.0, c)) << "an untrained rate of 0 leaves pi_pred's";
  v.kinematic_attacker = 0.002;
  c.realism_ratio = 2.0;
  EXPECT_TRUE(passes_realism_gate(v, 0.001, c)) << "at the bound";
  c.realism_reference = "pi_pred";
  EXPECT_FALSE(passes_realism_gate(v, 0.0015, c)) << "pi_pred's greedy agents: 0.002 > 2 x 0.0001";
  v.tail_drop = std::nan("");
  c.realism_reference = "untrained";
  EXPECT_FALSE(passes_realism_gate(v, 0.0015, c)) << "a non-finite validation never qualifies";
}

TEST(StageA, TheRealismGateLetsThroughExcessesWithinPoissonNoise) {
  // P(X >= k), X ~ Poisson(lambda), from the formula 1 - sum_{i<k} e^-lambda lambda^i / i!.
  auto tail = [](int k, double lambda) {
    double below = 0.0, factorial = 1.0;
    for (int i = 0; i < k; ++i) {
      if (i > 0) factorial *= i;
      below += std::exp(-lambda) * std::pow(lambda, i) / factorial;
    }
    return 1.0 - below;
  };
  EXPECT_DOUBLE_EQ(poisson_upper_tail(0, 2.0), 1.0);
  EXPECT_NEAR(poisson_upper_tail(1, 2.0), 1.0 - std::exp(-2.0), 1e-12);
  EXPECT_NEAR(poisson_upper_tail(3, 1.5), 1.0 - std::exp(-1.5) * 3.625, 1e-12);
  for (int k : {2, 5, 12})
    for (double lambda : {0.3, 1.5, 7.0}) EXPECT_NEAR(poisson_upper_tail(k, lambda), tail(k, lambda), 1e-10) << k << " " << lambda;
  EXPECT_DOUBLE_EQ(poisson_upper_tail(1, 0.0), 0.0);
  // Large counts (lambda^i / i! overflows a plain product); values from the
  // same formula summed in log space in Python.
  EXPECT_NEAR(poisson_upper_tail(400, 300.0), 2.2066569682621662e-08, 1e-9);
  EXPECT_NEAR(poisson_upper_tail(290, 300.0), 0.7257879194478529, 1e-9);

  // Stage A seed 1 at the standard config: 1 violation in 960 attacker
  // steps untrained, 2 in 960 after training: twice the rate, but
  // P(X >= 2 | 1.5) = 0.44.
  StageAValidation v;
  v.tail_drop = 1.0, v.kinematic_pred = 0.0001, v.kinematic_attacker = 2.0 / 960, v.attacker_steps = 960;
  StageAConfig c;  // untrained reference, ratio 1.5, alpha 0.05
  EXPECT_TRUE(passes_realism_gate(v, 1.0 / 960, c)) << "2 of 960 against 1.5 expected: noise";
  c.realism_alpha = 0.0;
  EXPECT_FALSE(passes_realism_gate(v, 1.0 / 960, c)) << "alpha 0: the ratio alone";
  c.realism_alpha = 0.05;
  v.kinematic_attacker = 10.0 / 960;
  EXPECT_LT(tail(10, 1.5), 0.05);
  EXPECT_FALSE(passes_realism_gate(v, 1.0 / 960, c)) << "10 of 960 against 1.5 expected: an excess";
  v.kinematic_attacker = 0.002, v.attacker_steps = 96000;  // 192 against 144 expected
  EXPECT_FALSE(passes_realism_gate(v, 0.001, c)) << "the same rates over 100x the steps are significant";
  v.attacker_steps = 0;
  EXPECT_FALSE(passes_realism_gate(v, 0.001, c)) << "no step count: the ratio alone";
}

TEST(StageA, ResumingGivesTheBundleOfAnUninterruptedRun) {
  const testing::TrainingData& d = data();
  const auto root = std::filesystem::temp_directory_path() / "awm_test_stage_a_resume";
  std::filesystem::remove_all(root);
  std::filesystem::create_directories(root);
  TokenModel world = random_model(21), planner = random_model(22);
  StageAConfig c = short_run(2, 2);
  c.world_model = (root / "world.pt").string();
  c.planner = (root / "planner.pt").string();
  save_checkpoint(c.world_model, world, nullptr, 0);
  save_checkpoint(c.planner, planner, nullptr, 0);
  StageAResult straight, resumed;
  {
    RunDirectory run(root.string(), "straight", "");
    straight = run_stage_a(c, tiny_model(), d.vocab, d.train, {}, run, false, "cfg");
  }
  {
    RunDirectory run(root.string(), "killed", "");
    StageAConfig part = c;
    part.iterations = 1;
    part.calibrator_iterations = 0;
    run_stage_a(part, tiny_model(), d.vocab, d.train, {}, run, false, "cfg");  // killed after iteration 1
    part.iterations = 2;
    part.calibrator_iterations = 1;
    run_stage_a(part, tiny_model(), d.vocab, d.train, {}, run, true, "cfg");   // killed inside Stage II
    resumed = run_stage_a(c, tiny_model(), d.vocab, d.train, {}, run, true, "cfg");
  }
  EXPECT_EQ(straight.iterations_done, 2);
  EXPECT_EQ(resumed.calibrator_iterations_done, 2);
  const AwmBundle a = load_awm_bundle(straight.awm_checkpoint), b = load_awm_bundle(resumed.awm_checkpoint);
  const auto pb = b.host->named_parameters();
  for (const auto& p : a.host->named_parameters()) EXPECT_TRUE(torch::equal(p.value(), pb[p.key()])) << p.key();
  for (auto [ma, mb] : {std::pair{a.search->selector.ptr(), b.search->selector.ptr()},
                        std::pair{a.search->ranker.ptr(), b.search->ranker.ptr()},
                        std::pair{a.search->calibrator.ptr(), b.search->calibrator.ptr()}}) {
    const auto qb = mb->named_parameters();
    for (const auto& p : ma->named_parameters()) EXPECT_TRUE(torch::equal(p.value(), qb[p.key()])) << p.key();
  }
  // The run moved the atk rows away from pi_pred's bg rows.
  TokenModel start = random_model(21);
  start->init_attacker_from_background();
  bool moved = false;
  const auto ps = start->named_parameters();
  for (const auto& p : a.host->named_parameters()) moved |= !torch::equal(p.value(), ps[p.key()]);
  EXPECT_TRUE(moved);
  std::filesystem::remove_all(root);
}

}  // namespace
}  // namespace awm
