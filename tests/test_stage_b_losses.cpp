// Stage B's objective pieces (losses/regret_cvar.h, losses/safety_duals.h)
// against hand cases, naive references written from the paper's formulas
// (the CVaR as a greedy fill of the tail mass and as Rockafellar-Uryasev's
// minimum), autograd, and a toy bandit whose margin gradient is known.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include <torch/torch.h>

#include "losses/grpo.h"
#include "losses/regret_cvar.h"
#include "losses/safety_duals.h"

namespace awm {
namespace {

// CVaR_tau of a discrete distribution by filling the tail mass tau from the
// worst point down: the weight of each point is the mass taken / tau.
std::vector<double> naive_tail_weights(std::vector<double> value, std::vector<double> mass, double tau) {
  std::vector<int> order(value.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return value[a] > value[b]; });
  std::vector<double> w(value.size(), 0.0);
  double left = tau;
  for (const int i : order) {
    const double take = std::min(mass[i], left);
    w[i] = take / tau;
    left -= take;
  }
  return w;
}

// Rockafellar-Uryasev: CVaR_tau = min_a a + E[(X - a)_+] / tau; on a discrete
// distribution the minimum is reached at a support point.
double rockafellar_uryasev(const std::vector<double>& value, const std::vector<double>& mass, double tau) {
  double best = INFINITY;
  for (const double a : value) {
    double e = 0.0;
    for (size_t i = 0; i < value.size(); ++i) e += mass[i] * std::max(0.0, value[i] - a);
    best = std::min(best, a + e / tau);
  }
  return best;
}

torch::Tensor t1(std::vector<float> v) { return torch::tensor(v); }

TEST(RegretCvar, RegretIsReferenceMinusPlanner) {
  EXPECT_TRUE(torch::equal(branch_regret(t1({3.f, -1.f}), t1({1.f, 2.f})), t1({2.f, -3.f})));
}

TEST(RegretCvar, HandCases) {
  // columns: top-1, pair
  struct Case { float d1, d2, p; double tau; float w1, w2; };
  const Case cases[] = {
      {1.f, 3.f, 0.1f, 0.25, 0.6f, 0.4f},   // rare pair is worse: p / tau
      {1.f, 3.f, 0.5f, 0.25, 0.0f, 1.0f},   // pair is worse and holds the tail
      {3.f, 1.f, 0.9f, 0.25, 0.4f, 0.6f},   // rare top-1 is worse: (1 - p) / tau
      {3.f, 1.f, 0.3f, 0.25, 1.0f, 0.0f},
      {1.f, 3.f, 0.0f, 0.25, 1.0f, 0.0f},   // p = 0: the pair has no mass
      {3.f, 1.f, 1.0f, 0.25, 0.0f, 1.0f},   // p = 1: top-1 has no mass
      {1.f, 3.f, 0.25f, 0.25, 0.0f, 1.0f},  // p exactly tau
      {2.f, 2.f, 0.3f, 0.25, 0.7f, 0.3f},   // tie: in proportion to the masses
      {1.f, 3.f, 0.1f, 1.0, 0.9f, 0.1f},    // tau = 1: the expected regret
      {3.f, 1.f, 0.1f, 1.0, 0.9f, 0.1f},
  };
  for (const Case& c : cases) {
    const torch::Tensor w = cvar_branch_weights(t1({c.d1}), t1({c.d2}), t1({c.p}), c.tau);
    EXPECT_NEAR(w[0][0].item<float>(), c.w1, 1e-6) << c.d1 << " " << c.d2 << " p " << c.p << " tau " << c.tau;
    EXPECT_NEAR(w[0][1].item<float>(), c.w2, 1e-6) << c.d1 << " " << c.d2 << " p " << c.p << " tau " << c.tau;
  }
}

TEST(RegretCvar, MatchesTheTailFillAndRockafellarUryasev) {
  torch::manual_seed(3);
  const int S = 400;
  const torch::Tensor d1 = torch::randn({S}), d2 = torch::randn({S});
  torch::Tensor p = torch::rand({S});
  p.narrow(0, 0, 20).fill_(0.0);
  p.narrow(0, 20, 20).fill_(1.0);
  for (const double tau : {0.05, 0.25, 0.5, 0.8, 1.0}) {
    const torch::Tensor w = cvar_branch_weights(d1, d2, p, tau);
    for (int s = 0; s < S; ++s) {
      const std::vector<double> value = {d1[s].item<double>(), d2[s].item<double>()};
      const std::vector<double> mass = {1.0 - p[s].item<double>(), p[s].item<double>()};
      const std::vector<double> ref = naive_tail_weights(value, mass, tau);
      EXPECT_NEAR(w[s][0].item<double>(), ref[0], 1e-5) << "scene " << s << " tau " << tau;
      EXPECT_NEAR(w[s][1].item<double>(), ref[1], 1e-5) << "scene " << s << " tau " << tau;
      const double cvar = w[s][0].item<double>() * value[0] + w[s][1].item<double>() * value[1];
      EXPECT_NEAR(cvar, rockafellar_uryasev(value, mass, tau), 1e-5) << "scene " << s << " tau " << tau;
    }
  }
}

TEST(RegretCvar, WeightsAreDetachedAndTauIsChecked) {
  const torch::Tensor d = t1({1.f}).requires_grad_(), p = t1({0.1f}).requires_grad_();
  EXPECT_FALSE(cvar_branch_weights(d, d * 2, p, 0.25).requires_grad());
  EXPECT_THROW(cvar_branch_weights(d, d, p, 0.0), std::invalid_argument);
  EXPECT_THROW(cvar_branch_weights(d, d, p, 1.5), std::invalid_argument);
}

TEST(RetentionMargin, PenaltyAndWeightHandValues) {
  const torch::Tensor m = t1({-2.f, -0.5f, 0.f, 1.f});
  const torch::Tensor psi = retention_penalty(m, 0.5), w = retention_weight(m, 0.5);
  const float want_psi[] = {2.25f, 0.f, 0.f, 0.f}, want_w[] = {3.f, 0.f, 0.f, 0.f};
  for (int i = 0; i < 4; ++i) {
    EXPECT_FLOAT_EQ(psi[i].item<float>(), want_psi[i]);
    EXPECT_FLOAT_EQ(w[i].item<float>(), want_w[i]);
  }
}

// A one-step bandit: pi_theta = softmax(theta) over three actions with
// utilities J(a), the reference's utility J_ref. The margin penalty psi(E J)
// has an exact gradient (autograd through E_theta J); its score-function
// form, retention_weight(m) times the policy-gradient loss -E[(J - b) log pi],
// must give the same gradient, exactly over all actions and approximately
// from samples.
TEST(RetentionMargin, ScoreFunctionFormGivesTheExactGradientOnABandit) {
  const torch::Tensor J = t1({1.0f, -2.0f, 0.5f});
  const double j_ref = 0.8, eps = 0.1;
  const torch::Tensor theta = t1({0.2f, 0.9f, -0.3f});

  torch::Tensor th = theta.clone().requires_grad_();
  const torch::Tensor expected_j = (torch::softmax(th, 0) * J).sum();
  retention_penalty(expected_j - j_ref, eps).backward();
  const torch::Tensor exact = th.grad().clone();
  ASSERT_GT(exact.abs().sum().item<double>(), 1e-3);  // the penalty is active here

  torch::Tensor th2 = theta.clone().requires_grad_();
  const torch::Tensor logp = torch::log_softmax(th2, 0);
  const torch::Tensor prob = logp.exp().detach();
  const torch::Tensor b = (prob * J).sum();
  const torch::Tensor w = retention_weight(b - j_ref, eps);
  (w * -(prob * (J - b) * logp).sum()).backward();
  EXPECT_TRUE(torch::allclose(th2.grad(), exact, 1e-5, 1e-6)) << th2.grad() << exact;

  torch::Tensor th3 = theta.clone().requires_grad_();
  const torch::Tensor logp3 = torch::log_softmax(th3, 0);
  torch::manual_seed(11);
  const torch::Tensor a = torch::multinomial(logp3.exp().detach(), 200000, /*replacement=*/true);
  const torch::Tensor ja = J.index_select(0, a);
  const torch::Tensor w3 = retention_weight(ja.mean() - j_ref, eps);
  (w3 * -((ja - ja.mean()) * logp3.index_select(0, a)).mean()).backward();
  EXPECT_TRUE(torch::allclose(th3.grad(), exact, 0.0, 0.03)) << th3.grad() << exact;
}

// A T-step bandit, the shape of Stage B's normal branch: every step draws
// an action from pi_theta = softmax(theta) (three actions, utilities u(a)),
// J = sum_t u_t / Z (gamma = 1, Z = T). The loss the trainer builds is the
// token mean over the group of the clipped surrogate with reward-to-go
// advantages of u_t centred on the group mean and divided by sigma, times
// lambda_pg + margin_surrogate_weight. Taken exactly over all 27 action
// sequences, its margin part must give lambda_margin d psi(E J) / d theta;
// a weight without the tokens-per-rollout factor n is T times too small.
TEST(RetentionMargin, MarginWeightOnTheTokenMeanSurrogateGivesTheExactGradientOverSteps) {
  const int T = 3;
  const std::vector<float> u = {1.0f, -2.0f, 0.5f};
  const double j_ref = 0.8, eps = 0.1, lambda_margin = 10.0, sigma = 0.25;
  const torch::Tensor theta = t1({0.2f, 0.9f, -0.3f});

  torch::Tensor th = theta.clone().requires_grad_();
  const torch::Tensor expected_u = (torch::softmax(th, 0) * t1(u)).sum();
  const double Z = T;  // sum_t gamma^t at gamma = 1
  const torch::Tensor expected_j = double(T) * expected_u / Z;  // J = sum_t E u_t / Z
  (lambda_margin * retention_penalty(expected_j - j_ref, eps)).backward();
  const torch::Tensor exact = th.grad().clone();
  ASSERT_GT(exact.abs().sum().item<double>(), 1e-3);

  torch::Tensor th2 = theta.clone().requires_grad_();
  const torch::Tensor logp = torch::log_softmax(th2, 0);
  const std::vector<float> prob = {logp[0].exp().item<float>(), logp[1].exp().item<float>(), logp[2].exp().item<float>()};
  const double b = prob[0] * u[0] + prob[1] * u[1] + prob[2] * u[2];  // the group mean of u_t
  std::vector<torch::Tensor> token_logp;
  std::vector<float> advantage, weight;
  for (int seq = 0; seq < 27; ++seq) {
    const int a[T] = {seq % 3, (seq / 3) % 3, seq / 9};
    const double p_seq = double(prob[a[0]]) * prob[a[1]] * prob[a[2]];
    for (int t = 0; t < T; ++t) {
      double to_go = 0.0;
      for (int k = t; k < T; ++k) to_go += u[a[k]] - b;
      token_logp.push_back(logp[a[t]]);
      advantage.push_back(static_cast<float>(to_go / sigma));
      weight.push_back(static_cast<float>(p_seq / T));  // the token mean over a rollout's T tokens, in expectation
    }
  }
  const torch::Tensor lp = torch::stack(token_logp);
  const torch::Tensor margin = t1({static_cast<float>(b - j_ref)});
  const torch::Tensor w = margin_surrogate_weight(margin, eps, lambda_margin, t1({static_cast<float>(sigma)}),
                                                  t1({static_cast<float>(T)}), Z);
  const SurrogateResult sur = weighted_clipped_surrogate(lp, lp.detach(), t1(advantage), t1(weight), 0.2);
  (w[0] * sur.loss).backward();
  EXPECT_TRUE(torch::allclose(th2.grad(), exact, 1e-4, 1e-5)) << th2.grad() << exact;
  EXPECT_THROW(margin_surrogate_weight(margin, eps, 1.0, t1({1.f}), t1({1.f}), 0.0), std::invalid_argument);
}

TEST(SafetyDuals, MultipliersStartProportionalToTheWeights) {
  const torch::Tensor w = t1({1.f, 10.f, 5.f, 1.f});
  const torch::Tensor lambda = safety_multipliers(0.0, zeta_for_weights(0.0, w));
  EXPECT_TRUE(torch::allclose(lambda, w / w.sum(), 1e-6, 1e-7));
  EXPECT_NEAR(lambda.sum().item<double>(), 1.0, 1e-6);
  EXPECT_THROW(zeta_for_weights(0.0, t1({1.f, 0.f})), std::invalid_argument);
}

TEST(SafetyDuals, ObjectiveAgainstALoopAndTheStepAgainstAutograd) {
  // vbar by loop over scenes, then sum_m lambda_m (E vbar_m - kappa_m).
  const torch::Tensor v1 = t1({1.f, 0.f, 0.5f, 0.f, 1.f, 0.f}).reshape({3, 2});
  const torch::Tensor v2 = t1({1.f, 1.f, 0.f, 0.f, 0.f, 1.f}).reshape({3, 2});
  const torch::Tensor p = t1({0.f, 0.5f, 1.f});
  const torch::Tensor kappa = t1({0.2f, 0.4f});
  const torch::Tensor zeta = t1({0.3f, -0.7f});
  double mean[2] = {0, 0};
  for (int s = 0; s < 3; ++s)
    for (int m = 0; m < 2; ++m)
      mean[m] += ((1 - p[s].item<double>()) * v1[s][m].item<double>() + p[s].item<double>() * v2[s][m].item<double>()) / 3;
  const torch::Tensor vbar = mixed_violation(v1, v2, p).mean(0);
  EXPECT_NEAR(vbar[0].item<double>(), mean[0], 1e-6);
  EXPECT_NEAR(vbar[1].item<double>(), mean[1], 1e-6);
  const double e0 = std::exp(0.0), e1 = std::exp(0.3), e2 = std::exp(-0.7), z = e0 + e1 + e2;
  const double want = e1 / z * (mean[0] - 0.2) + e2 / z * (mean[1] - 0.4);
  EXPECT_NEAR(dual_objective(0.0, zeta, vbar, kappa).item<double>(), want, 1e-6);

  torch::Tensor zg = zeta.clone().requires_grad_();
  dual_objective(0.0, zg, vbar, kappa).backward();
  const torch::Tensor stepped = dual_ascent_step(0.0, zeta, vbar, kappa, 0.5);
  EXPECT_TRUE(torch::allclose(stepped, zeta + 0.5 * zg.grad(), 1e-6, 1e-7));
}

TEST(SafetyDuals, HandStepRaisesTheViolatedChannel) {
  SafetyDuals duals(0.0, t1({1.f, 1.f, 1.f}));  // lambda = 1/3 each, zeta = 0
  const double before = duals->ascend(t1({0.5f, 0.1f}), t1({0.2f, 0.2f}), 1.0);  // g = (0.3, -0.1)
  EXPECT_NEAR(before, (0.3 - 0.1) / 3, 1e-6);
  // dL/dzeta_k = lambda_k (g_k - L): (1/3)(0.3 - 1/15), (1/3)(-0.1 - 1/15)
  EXPECT_NEAR(duals->zeta()[0].item<double>(), (0.3 - 1.0 / 15) / 3, 1e-6);
  EXPECT_NEAR(duals->zeta()[1].item<double>(), (-0.1 - 1.0 / 15) / 3, 1e-6);
  const torch::Tensor lambda = duals->multipliers();
  EXPECT_GT(lambda[1].item<double>(), 1.0 / 3);
  EXPECT_LT(lambda[2].item<double>(), 1.0 / 3);
  EXPECT_EQ(duals->parameters().size(), 1u);  // zeta travels with the module's state
}

}  // namespace
}  // namespace awm
