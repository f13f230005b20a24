#include <gtest/gtest.h>

#include <cmath>

#include "awm/threat_probe.h"

namespace awm {
namespace {

// G(v)_tau written out as the paper's sum, and its max over tau.
double naive_max_return(const std::vector<double>& v, double gamma) {
  double best = -1e300;
  for (size_t tau = 0; tau < v.size(); ++tau) {
    double g = 0.0;
    for (size_t t = tau; t < v.size(); ++t) g += std::pow(gamma, double(t - tau)) * v[t];
    best = std::max(best, g);
  }
  return v.empty() ? 0.0 : best;
}

AgentThreat threat(int slot, std::vector<double> r, double penalty, double gamma) {
  AgentThreat a;
  a.slot = slot;
  a.r_probe = r;
  for (double& x : r) x -= penalty;
  a.r_bar = r;
  a.q = naive_max_return(a.r_probe, gamma);
  a.q_bar = naive_max_return(a.r_bar, gamma);
  return a;
}

TEST(ThreatProbe, DiscountedReturnsFollowThePaperSum) {
  const std::vector<double> v{0.5, -1.0, 2.0, 0.0, 3.0};
  const std::vector<double> g = discounted_returns(v, 0.9);
  for (size_t tau = 0; tau < v.size(); ++tau) {
    double want = 0.0;
    for (size_t t = tau; t < v.size(); ++t) want += std::pow(0.9, double(t - tau)) * v[t];
    EXPECT_NEAR(g[tau], want, 1e-12) << tau;
  }
  EXPECT_NEAR(max_discounted_return(v, 0.9), naive_max_return(v, 0.9), 1e-12);
  EXPECT_EQ(max_discounted_return({}, 0.9), 0.0);
  EXPECT_NEAR(max_discounted_return({-1.0, -2.0}, 0.5), -2.0, 1e-12) << "the best start may be the last";
}

TEST(ThreatProbe, ThePoolKeepsComplementaryThreatsAndDropsDuplicatesAndImplausibleOnes) {
  const double gamma = 0.9;
  // A threatens early and most; B repeats A; C threatens late; D is a small
  // threat whose off-road penalty outweighs it; E threatens late but a little.
  const std::vector<AgentThreat> threats = {
      threat(1, {0, 1, 1, 0.5, 0}, 0.0, gamma), threat(2, {0, 1, 1, 0.4, 0}, 0.0, gamma),
      threat(3, {0, 0, 0, 1, 1}, 0.0, gamma), threat(4, {0.1, 0, 0, 0, 0}, 1.0, gamma),
      threat(5, {0, 0, 0, 0, 0.3}, 0.0, gamma)};
  ProposalConfig c;
  c.threshold = 0.3;
  const std::vector<Proposal> pool = proposal_pool(threats, c, gamma);
  ASSERT_EQ(pool.size(), 2u);
  EXPECT_EQ(pool[0].slot, 1);
  EXPECT_EQ(pool[0].rank, 0);
  EXPECT_NEAR(pool[0].psi, threats[0].q, 1e-12);
  EXPECT_EQ(pool[1].slot, 3);
  // C's residual over A: (0, 0, 0, 0.5, 1), its best return 0.5 + 0.9.
  EXPECT_NEAR(pool[1].psi, 0.5 + 0.9 * 1.0, 1e-12);
  EXPECT_NEAR(residual_coverage(threats[1], {&threats[0]}, gamma), 0.0, 1e-12);
  // E's residual over {A, C} is 0: covered. With C absent, E joins.
  const std::vector<AgentThreat> without_c = {threats[0], threats[1], threats[3], threats[4]};
  const std::vector<Proposal> p2 = proposal_pool(without_c, c, gamma);
  ASSERT_EQ(p2.size(), 2u);
  EXPECT_EQ(p2[1].slot, 5);
  // The budget caps the pool; no plausible agent, no pool.
  c.budget = 1;
  EXPECT_EQ(proposal_pool(threats, c, gamma).size(), 1u);
  EXPECT_TRUE(proposal_pool({threats[3]}, ProposalConfig{}, gamma).empty());
}

TEST(ThreatProbe, AgentThreatsCombineTheSignals) {
  // One agent, two steps: at step 0 it is 10 m away with a closest approach
  // of 2.5 m in 2 s and blocks; at step 1 it touches the ego and is off-road.
  AgentSignals s;
  s.B = 1;
  s.N = 2;
  s.T = 2;
  s.cpa_horizon = 8.0;
  const size_t n = 4;
  s.valid.assign(n, 0);
  for (std::vector<float>* v : {&s.distance, &s.cpa_time, &s.cpa_distance, &s.ttc, &s.ttc_indicator, &s.collision,
                                &s.blocking, &s.cut_in, &s.kinematic, &s.offroad, &s.static_contact})
    v->assign(n, 0.f);
  const size_t t0 = s.index(0, 1, 0), t1 = s.index(0, 1, 1);
  s.valid[t0] = s.valid[t1] = 1;
  s.distance[t0] = 10.f;
  s.cpa_distance[t0] = 2.5f;
  s.cpa_time[t0] = 2.f;
  s.blocking[t0] = 1.f;
  s.collision[t1] = 1.f;
  s.offroad[t1] = 1.f;
  ThreatConfig c;
  const std::vector<AgentThreat> a = agent_threats(s, 0, c);
  ASSERT_EQ(a.size(), 1u);
  EXPECT_EQ(a[0].slot, 1);
  const double dense0 = 0.3 * (1 - 10.0 / 20) + 0.4 * (1 - 2.5 / 5) * (1 - 2.0 / 8) + 0.2 * 1;
  EXPECT_NEAR(a[0].r_probe[0], dense0, 1e-6);
  EXPECT_NEAR(a[0].r_probe[1], 2.0, 1e-6) << "lambda_col floor";
  EXPECT_NEAR(a[0].r_bar[1], 1.0, 1e-6);
  EXPECT_NEAR(a[0].q, naive_max_return(a[0].r_probe, c.gamma), 1e-9);
  EXPECT_NEAR(a[0].q_bar, naive_max_return(a[0].r_bar, c.gamma), 1e-9);
}

}  // namespace
}  // namespace awm
