#include <gtest/gtest.h>

#include <cmath>

#include <torch/torch.h>

#include "awm/coalition_search.h"

namespace awm {
namespace {

TEST(CoalitionSearch, SelectorFeaturesFollowThePaperLayout) {
  const torch::Tensor h = torch::tensor({1.f, 2.f, 3.f, 4.f}).view({2, 2});
  const std::vector<Proposal> c = {{4, 0, 1.5, 1.2, 1.5}, {7, 1, 0.8, 0.5, 0.6}};
  const torch::Tensor x = selector_features(h, c, {1, 1}, 4);
  ASSERT_EQ(x.sizes(), (std::vector<int64_t>{2, 2 + kSelectorStats}));
  // [h, 1(in P), rank / B_prop, q, qbar, psi, m]
  EXPECT_TRUE(torch::allclose(x[0], torch::tensor({1.f, 2.f, 1.f, 0.f, 1.5f, 1.2f, 1.5f, 1.f})));
  EXPECT_TRUE(torch::allclose(x[1], torch::tensor({3.f, 4.f, 1.f, 0.25f, 0.8f, 0.5f, 0.6f, 0.f})));
  const torch::Tensor outside = selector_features(h.narrow(0, 1, 1), {c[1]}, {0}, 4);
  EXPECT_TRUE(torch::allclose(outside[0], torch::tensor({3.f, 4.f, 0.f, 0.f, 0.8f, 0.5f, 0.f, 0.f})));
  EXPECT_THROW(selector_features(h, {c[0]}, {1}, 4), c10::Error);
}

TEST(CoalitionSearch, PairAndCalibratorFeaturesFollowThePaperLayout) {
  const torch::Tensor hi = torch::tensor({1.f, -2.f});
  const torch::Tensor hj = torch::tensor({3.f, 1.f, 0.f, 0.5f}).view({2, 2});
  const torch::Tensor phi =
      pair_features(hi, 0.9, 2.0, hj, torch::tensor({0.4f, 0.1f}), torch::tensor({0.3f, 0.2f}), torch::tensor({1.5f, -1.f}));
  ASSERT_EQ(phi.sizes(), (std::vector<int64_t>{2, 4 * 2 + kPairStats}));
  // [h_i*, h_j, |h_i* - h_j|, h_i* (.) h_j, qbar_i*, qbar_j, psi_j, a_i* - a_j]
  EXPECT_TRUE(torch::allclose(phi[0], torch::tensor({1.f, -2.f, 3.f, 1.f, 2.f, 3.f, 3.f, -2.f, 0.9f, 0.4f, 0.3f, 0.5f})));
  EXPECT_TRUE(torch::allclose(phi[1], torch::tensor({1.f, -2.f, 0.f, 0.5f, 1.f, 2.5f, 0.f, -1.f, 0.9f, 0.1f, 0.2f, 3.f})));
  const torch::Tensor psi = calibrator_features(phi[0], 0.7, 2.0, 5, 2);
  ASSERT_EQ(psi.size(0), 4 * 2 + kPairStats + kCalibratorStats);
  EXPECT_TRUE(torch::allclose(psi.narrow(0, 12, 5),
                              torch::tensor({0.7f, 2.f, float(1.0 / (1.0 + std::exp(-2.0))), 5.f, 2.f})));
}

TEST(CoalitionSearch, ScorersAndTheRunnerUpPool) {
  torch::manual_seed(0);
  CoalitionSearch search(8, 16);
  EXPECT_EQ(search.selector->forward(torch::randn({5, 8 + kSelectorStats})).sizes(), (std::vector<int64_t>{5}));
  EXPECT_EQ(search.ranker->forward(torch::randn({3, 32 + kPairStats})).sizes(), (std::vector<int64_t>{3}));
  EXPECT_EQ(search.calibrator->forward(torch::randn({32 + kPairStats + kCalibratorStats})).dim(), 0);
  // R_s: the best B_pair of the others by a, ties in index order.
  const torch::Tensor a = torch::tensor({0.5f, 2.f, 0.5f, 1.f, -3.f});
  EXPECT_EQ(runner_up_pool(a, 1, 2), (std::vector<int>{3, 0}));
  EXPECT_EQ(runner_up_pool(a, 1, 3), (std::vector<int>{3, 0, 2}));
  EXPECT_EQ(runner_up_pool(a, 3, 10), (std::vector<int>{1, 0, 2, 4}));
  EXPECT_TRUE(runner_up_pool(a, 1, 0).empty());
}

}  // namespace
}  // namespace awm
