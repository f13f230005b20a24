// GRPO loss pieces against naive loops, hand values and finite differences,
// and a toy problem on which they raise the expected reward.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include <torch/torch.h>

#include "losses/counterfactual_credit.h"
#include "losses/grpo.h"
#include "losses/next_token_loss.h"

namespace awm {
namespace {

// Naive reference of group_advantages, per step (kStep) ...
std::vector<double> naive_advantages(const torch::Tensor& r, const torch::Tensor& m, double scale, bool group_std);

// ... and Plan-R1's per scene (compute_ae_process_supervision): one mean
// over every counted reward of the scene, then reward-to-go.
std::vector<double> naive_scene_advantages(const torch::Tensor& r, const torch::Tensor& m, double scale, bool group_std) {
  const int S = r.size(0), G = r.size(1), T = r.size(2);
  auto R = r.accessor<float, 3>();
  auto M = m.accessor<float, 3>();
  std::vector<double> out(S * G * T, 0.0);
  for (int s = 0; s < S; ++s) {
    double sum = 0.0, n = 0.0;
    for (int g = 0; g < G; ++g)
      for (int t = 0; t < T; ++t)
        if (M[s][g][t] > 0) sum += R[s][g][t], n += 1;
    const double mean = n > 0 ? sum / n : 0.0;
    double var = 0.0;
    for (int g = 0; g < G; ++g)
      for (int t = 0; t < T; ++t)
        if (M[s][g][t] > 0) var += (R[s][g][t] - mean) * (R[s][g][t] - mean);
    const double div = group_std ? std::sqrt(n > 0 ? var / n : 0.0) + 1e-6 : scale;
    for (int g = 0; g < G; ++g) {
      double to_go = 0.0;
      for (int t = T - 1; t >= 0; --t) {
        if (M[s][g][t] == 0) continue;
        to_go += (R[s][g][t] - mean) / div;
        out[(s * G + g) * T + t] = to_go;
      }
    }
  }
  return out;
}

std::vector<double> naive_advantages(const torch::Tensor& r, const torch::Tensor& m, double scale, bool group_std) {
  const int S = r.size(0), G = r.size(1), T = r.size(2);
  auto R = r.accessor<float, 3>();
  auto M = m.accessor<float, 3>();
  std::vector<double> centred(S * G * T, 0.0), out(S * G * T, 0.0);
  for (int s = 0; s < S; ++s)
    for (int t = 0; t < T; ++t) {
      double sum = 0.0, n = 0.0;
      for (int g = 0; g < G; ++g)
        if (M[s][g][t] > 0) sum += R[s][g][t], n += 1;
      const double mean = n > 0 ? sum / n : 0.0;
      double var = 0.0;
      for (int g = 0; g < G; ++g)
        if (M[s][g][t] > 0) var += (R[s][g][t] - mean) * (R[s][g][t] - mean);
      const double div = group_std ? std::sqrt(n > 0 ? var / n : 0.0) + 1e-6 : scale;
      for (int g = 0; g < G; ++g)
        if (M[s][g][t] > 0) centred[(s * G + g) * T + t] = (R[s][g][t] - mean) / div;
    }
  for (int s = 0; s < S; ++s)
    for (int g = 0; g < G; ++g)
      for (int t = 0; t < T; ++t) {
        if (M[s][g][t] == 0) continue;
        double to_go = 0.0;
        for (int u = t; u < T; ++u) to_go += centred[(s * G + g) * T + u];
        out[(s * G + g) * T + t] = to_go;
      }
  return out;
}

TEST(GroupAdvantages, SmallCaseByHand) {
  // One group of two over two steps: step 0 rewards 1 and 0, step 1 both 0.
  const torch::Tensor r = torch::tensor({1.f, 0.f, 0.f, 0.f}).reshape({1, 2, 2});
  const torch::Tensor m = torch::ones({1, 2, 2});
  // Plan-R1 (per scene): mean 0.25; centred / 0.1 is 7.5, -2.5 | -2.5, -2.5,
  // reward-to-go 5, -2.5 | -5, -2.5.
  const torch::Tensor a = group_advantages(r, m);
  EXPECT_NEAR(a[0][0][0].item<float>(), 5.f, 1e-5);
  EXPECT_NEAR(a[0][0][1].item<float>(), -2.5f, 1e-5);
  EXPECT_NEAR(a[0][1][0].item<float>(), -5.f, 1e-5);
  EXPECT_NEAR(a[0][1][1].item<float>(), -2.5f, 1e-5);
  // Per step: means 0.5 and 0, so +-5 at step 0 and 0 at step 1.
  GroupAdvantageOptions per_step;
  per_step.centre = AdvantageCentre::kStep;
  const torch::Tensor b = group_advantages(r, m, per_step);
  EXPECT_NEAR(b[0][0][0].item<float>(), 5.f, 1e-5);
  EXPECT_NEAR(b[0][0][1].item<float>(), 0.f, 1e-6);
  EXPECT_NEAR(b[0][1][0].item<float>(), -5.f, 1e-5);
  EXPECT_NEAR(b[0][1][1].item<float>(), 0.f, 1e-6);
}

TEST(GroupAdvantages, MatchTheNaiveLoopWithMasksInBothScalings) {
  torch::manual_seed(3);
  const int S = 3, G = 4, T = 6;
  const torch::Tensor r = torch::rand({S, G, T});
  // Each rollout ends (collision) at its own step; one is never masked.
  torch::Tensor m = torch::ones({S, G, T});
  m[0][1].narrow(0, 2, T - 2).zero_();
  m[1][0].narrow(0, 4, T - 4).zero_();
  m[2][3].narrow(0, 1, T - 1).zero_();
  m[2][2].zero_();
  for (AdvantageCentre centre : {AdvantageCentre::kScene, AdvantageCentre::kStep})
    for (bool group_std : {false, true}) {
      GroupAdvantageOptions o;
      o.centre = centre;
      o.scale = 0.1;
      o.group_std = group_std;
      const torch::Tensor a = group_advantages(r, m, o).contiguous();
      const std::vector<double> want = centre == AdvantageCentre::kScene ? naive_scene_advantages(r, m, o.scale, group_std)
                                                                         : naive_advantages(r, m, o.scale, group_std);
      const float* got = a.data_ptr<float>();
      for (int i = 0; i < S * G * T; ++i)
        EXPECT_NEAR(got[i], want[i], 1e-4 * (1 + std::abs(want[i]))) << i << " std " << group_std << " scene "
                                                                       << (centre == AdvantageCentre::kScene);
    }
  // Masked steps (after the first collision) carry no advantage.
  EXPECT_EQ(group_advantages(r, m).masked_select(m == 0).abs().sum().item<float>(), 0.f);
}

TEST(KlEstimate, HandValues) {
  // pi = 0.5, ref = 0.25: d = ln 0.5, exp(d) - d - 1 = 0.5 + ln 2 - 1.
  const torch::Tensor logp = torch::tensor({std::log(0.5f), std::log(0.3f)});
  const torch::Tensor ref = torch::tensor({std::log(0.25f), std::log(0.3f)});
  const torch::Tensor kl = kl_estimate(logp, ref);
  EXPECT_NEAR(kl[0].item<float>(), 0.5f + std::log(2.f) - 1.f, 1e-6);
  EXPECT_NEAR(kl[1].item<float>(), 0.f, 1e-7);
  // Non-negative everywhere.
  EXPECT_GE(kl_estimate(torch::randn({100}), torch::randn({100})).min().item<float>(), 0.f);
}

TEST(ClippedSurrogate, ClipFractionAndValueByHand) {
  // Ratios 1, 1.5, 0.7 with clip 0.2; advantages 1, 1, -1:
  // min(1, 1) = 1; min(1.5, 1.2) = 1.2; min(-0.7, -0.8) = -0.8.
  const torch::Tensor old_logp = torch::zeros({3});
  const torch::Tensor logp = torch::tensor({0.f, std::log(1.5f), std::log(0.7f)});
  const torch::Tensor adv = torch::tensor({1.f, 1.f, -1.f});
  const SurrogateResult r = clipped_surrogate(logp, old_logp, adv, torch::ones({3}), 0.2);
  EXPECT_NEAR(r.loss.item<float>(), -(1.f + 1.2f - 0.8f) / 3.f, 1e-6);
  EXPECT_NEAR(r.clip_fraction.item<float>(), 2.f / 3.f, 1e-6);
  // A masked step changes nothing.
  const SurrogateResult m = clipped_surrogate(logp, old_logp, adv, torch::tensor({1.f, 1.f, 0.f}), 0.2);
  EXPECT_NEAR(m.loss.item<float>(), -(1.f + 1.2f) / 2.f, 1e-6);
}

TEST(ClippedSurrogate, GradientsMatchFiniteDifferences) {
  // A toy policy: logits theta [B, K], tokens drawn earlier, log-probs of
  // an older theta; surrogate + KL, both in double precision.
  torch::manual_seed(5);
  const auto f64 = torch::kFloat64;
  const int B = 6, K = 4;
  const torch::Tensor theta0 = torch::randn({B, K}, f64);
  const torch::Tensor tokens = torch::tensor({0, 1, 2, 3, 1, 2}, torch::kInt64).unsqueeze(-1);
  const torch::Tensor old_logp = torch::log_softmax(theta0, -1).gather(-1, tokens).squeeze(-1);
  const torch::Tensor ref_logp = torch::log_softmax(torch::randn({B, K}, f64), -1).gather(-1, tokens).squeeze(-1);
  const torch::Tensor adv = torch::tensor({1.0, -0.5, 2.0, -1.5, 0.3, 0.8}, f64);
  const torch::Tensor mask = torch::tensor({1.0, 1.0, 1.0, 1.0, 1.0, 0.0}, f64);
  const torch::Tensor theta = (theta0 + 0.3 * torch::randn({B, K}, f64)).requires_grad_(true);
  auto loss_of = [&](const torch::Tensor& th) {
    const torch::Tensor logp = torch::log_softmax(th, -1).gather(-1, tokens).squeeze(-1);
    return clipped_surrogate(logp, old_logp, adv, mask, 0.2).loss + 0.1 * masked_mean(kl_estimate(logp, ref_logp), mask);
  };
  loss_of(theta).backward();
  const torch::Tensor grad = theta.grad().clone();
  const double h = 1e-6;
  torch::NoGradGuard no_grad;
  for (int b = 0; b < B; ++b)
    for (int k = 0; k < K; ++k) {
      torch::Tensor plus = theta.detach().clone(), minus = theta.detach().clone();
      plus[b][k] += h;
      minus[b][k] -= h;
      const double fd = (loss_of(plus).item<double>() - loss_of(minus).item<double>()) / (2 * h);
      EXPECT_NEAR(grad[b][k].item<double>(), fd, 1e-6) << b << "," << k;
    }
  // The masked row gets no gradient.
  EXPECT_EQ(grad[5].abs().sum().item<double>(), 0.0);
}

TEST(Grpo, RaisesTheExpectedRewardOfAToyPolicy) {
  // One state, five tokens, reward 1 for token 3 only. G = 8 samples per
  // iteration from a seeded generator; two epochs of the clipped surrogate
  // with a KL to the initial policy. The probability of the best token
  // must rise from 0.2 to most of the mass.
  torch::manual_seed(11);
  const int K = 5, G = 8;
  torch::Tensor theta = torch::zeros({K}, torch::requires_grad());
  const torch::Tensor ref_logits = torch::zeros({K});
  torch::optim::Adam opt({theta}, torch::optim::AdamOptions(0.1));
  auto expected_reward = [&] { return torch::softmax(theta.detach(), 0)[3].item<float>(); };
  const float before = expected_reward();
  auto gen = at::make_generator<at::CPUGeneratorImpl>(42);
  for (int it = 0; it < 40; ++it) {
    const torch::Tensor probs = torch::softmax(theta.detach(), 0);
    const torch::Tensor tokens = torch::multinomial(probs, G, true, gen);
    const torch::Tensor reward = (tokens == 3).to(torch::kFloat32).reshape({1, G, 1});
    const torch::Tensor adv = group_advantages(reward, torch::ones({1, G, 1})).reshape({G});
    const torch::Tensor ref = torch::log_softmax(ref_logits, 0).index_select(0, tokens);
    torch::Tensor old;
    for (int epoch = 0; epoch < 2; ++epoch) {
      const torch::Tensor logp = torch::log_softmax(theta, 0).index_select(0, tokens);
      if (epoch == 0) old = logp.detach();
      const torch::Tensor mask = torch::ones({G});
      const torch::Tensor loss = clipped_surrogate(logp, old, adv, mask, 0.2).loss + 0.01 * masked_mean(kl_estimate(logp, ref), mask);
      opt.zero_grad();
      loss.backward();
      opt.step();
    }
  }
  EXPECT_NEAR(before, 0.2f, 1e-6);
  EXPECT_GT(expected_reward(), 0.8f);
}

}  // namespace
}  // namespace awm

namespace awm {
namespace {

TEST(CounterfactualCredit, SynergyCaseByHandAndEveryModeAgainstTheNaiveLoop) {
  // Scene 0: a pair {i, j}, each weak alone (U({i}) = 0.9, U({j}) = 0.95
  // against U(empty) = 1) and strong together (U({i, j}) = 0.2).
  // Scene 1: one attacker, U(A) = 0.4, U(empty) = 0.7; its second slot is empty.
  const torch::Tensor u_fact = torch::tensor({0.2, 0.4}, torch::kDouble);
  const torch::Tensor u_without = torch::tensor({0.95, 0.9, 0.7, 0.0}, torch::kDouble).reshape({2, 2});
  const torch::Tensor u_bg = torch::tensor({1.0, 0.7}, torch::kDouble);
  const torch::Tensor active = torch::tensor({true, true, true, false}).reshape({2, 2});
  CreditWeights w;
  const torch::Tensor hyb = counterfactual_credit(u_fact, u_without, u_bg, active, w);
  EXPECT_NEAR(hyb[0][0].item<double>(), 0.5 * 0.75 + 0.5 * 0.8, 1e-12);
  EXPECT_NEAR(hyb[0][1].item<double>(), 0.5 * 0.7 + 0.5 * 0.8, 1e-12);
  EXPECT_NEAR(hyb[1][0].item<double>(), 0.3, 1e-12) << "alone, leave-one-out is the team term";
  EXPECT_EQ(hyb[1][1].item<double>(), 0.0);
  for (const CreditMode mode : {CreditMode::kHybrid, CreditMode::kGlobalBroadcast, CreditMode::kAssignmentOnly}) {
    w.mode = mode;
    w.loo = 0.3;
    w.team = 0.9;
    const torch::Tensor got = counterfactual_credit(u_fact, u_without, u_bg, active, w);
    for (int s = 0; s < 2; ++s)
      for (int k = 0; k < 2; ++k) {
        double want = 0.0;
        if (active[s][k].item<bool>()) {
          const double loo = u_without[s][k].item<double>() - u_fact[s].item<double>();
          const double team = u_bg[s].item<double>() - u_fact[s].item<double>();
          want = mode == CreditMode::kHybrid ? 0.3 * loo + 0.9 * team : mode == CreditMode::kGlobalBroadcast ? team : loo;
        }
        EXPECT_NEAR(got[s][k].item<double>(), want, 1e-12) << int(mode) << " " << s << " " << k;
      }
  }
}

TEST(CounterfactualCredit, SelectorAndPairTargetsAndTheCalibratorLoss) {
  const torch::Tensor y_pri = selector_target(torch::tensor({1.0}), torch::tensor({0.9, 0.95, 1.2}).reshape({1, 3}));
  EXPECT_TRUE(torch::allclose(y_pri, torch::tensor({0.1, 0.05, -0.2}).reshape({1, 3})));
  const torch::Tensor y_pair = pair_target(torch::tensor({0.9}), torch::tensor({0.2, 0.95}).reshape({1, 2}));
  EXPECT_TRUE(torch::allclose(y_pair, torch::tensor({0.7, -0.05}).reshape({1, 2})));
  // Labels 1[G > 0] = (1, 0, -): the third scene is masked out.
  const torch::Tensor logits = torch::tensor({0.0, 2.0, -5.0}).requires_grad_(true);
  const torch::Tensor loss = calibrator_loss(logits, torch::tensor({0.1, -0.1, 0.3}), torch::tensor({1.0, 1.0, 0.0}));
  EXPECT_NEAR(loss.item<double>(), 0.5 * (std::log(2.0) + std::log(1.0 + std::exp(2.0))), 1e-6);
  loss.backward();
  EXPECT_LT(logits.grad()[0].item<double>(), 0.0) << "a positive gain pushes its logit up";
  EXPECT_GT(logits.grad()[1].item<double>(), 0.0);
  EXPECT_EQ(logits.grad()[2].item<double>(), 0.0);
  EXPECT_EQ(calibrator_loss(torch::zeros({2}), torch::ones({2}), torch::zeros({2})).item<double>(), 0.0);
}

// Departures by hand: vehicle tokens of 0 / 2 / 4 / 10 m/s, pedestrian
// tokens of 0 / 1 m/s. A step departs when the speed changes by more than
// 0.75 m/s (1.5 m/s^2 over a token) between the token that reached it and
// its target.
TEST(DepartureWeights, MarkTheStepsWhoseSpeedChanges) {
  const torch::Tensor speed = torch::tensor({0.f, 2.f, 4.f, 10.f, 0.f, 1.f, 0.f, 0.f}).view({2, 4});
  const torch::Tensor type = torch::tensor({int64_t{0}, int64_t{1}}).view({1, 2});
  const torch::Tensor prev = torch::tensor(std::vector<int64_t>{-1, 1, 1, 2, 0, 0, 1, 1}).view({1, 2, 4});
  const torch::Tensor next = torch::tensor(std::vector<int64_t>{1, 1, 2, -1, 0, 1, 1, 0}).view({1, 2, 4});
  const torch::Tensor w = departure_weights(prev, next, type, speed, 0.75, 3.0);
  const std::vector<float> expected = {1, 1, 3, 1, 1, 3, 1, 3};
  ASSERT_EQ(w.sizes(), next.sizes());
  for (int i = 0; i < 8; ++i) EXPECT_FLOAT_EQ(w.view({-1})[i].item<float>(), expected[i]) << "step " << i;
  // 2 -> 4 m/s is a change of 2 m/s: a departure at 1.95, not at 2.05.
  EXPECT_FLOAT_EQ(departure_weights(prev, next, type, speed, 1.95, 3.0)[0][0][2].item<float>(), 3.0f);
  EXPECT_FLOAT_EQ(departure_weights(prev, next, type, speed, 2.05, 3.0)[0][0][2].item<float>(), 1.0f);
}

// The weighted, label-smoothed cross-entropy against a loop over its formula:
// CE_i = -(1 - eps) log p(t_i) - eps / V sum_k log p(k), mean weighted by w_i.
TEST(NextTokenLoss, WeightedAndPlainEqualTheNaiveFormula) {
  torch::manual_seed(3);
  const int B = 2, N = 2, T = 3, V = 5;
  const double eps = 0.1;
  const torch::Tensor logits = torch::randn({B, N, T, V}, torch::kFloat64);
  const torch::Tensor target = torch::randint(0, V, {B, N, T}, torch::kInt64);
  const torch::Tensor mask = torch::rand({B, N, T}) > 0.3;
  const torch::Tensor weights = 1.0 + torch::randint(0, 3, {B, N, T}).to(torch::kFloat32);
  double num = 0.0, den = 0.0, plain = 0.0;
  int rows = 0;
  for (int b = 0; b < B; ++b)
    for (int n = 0; n < N; ++n)
      for (int t = 0; t < T; ++t) {
        if (!mask[b][n][t].item<bool>()) continue;
        double z = 0.0;
        for (int k = 0; k < V; ++k) z += std::exp(logits[b][n][t][k].item<double>());
        double ce = -(1 - eps) * (logits[b][n][t][target[b][n][t].item<int64_t>()].item<double>() - std::log(z));
        for (int k = 0; k < V; ++k) ce -= eps / V * (logits[b][n][t][k].item<double>() - std::log(z));
        const double w = weights[b][n][t].item<double>();
        num += w * ce;
        den += w;
        plain += ce;
        ++rows;
      }
  ASSERT_GT(rows, 0);
  EXPECT_NEAR(next_token_loss(logits, target, mask, eps, weights).item<double>(), num / den, 1e-9);
  EXPECT_NEAR(next_token_loss(logits, target, mask, eps).item<double>(), plain / rows, 1e-9);
}

}  // namespace
}  // namespace awm
