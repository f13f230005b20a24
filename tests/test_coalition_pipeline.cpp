#include <gtest/gtest.h>

#include "awm/coalition_pipeline.h"
#include "tests/model_test_support.h"

namespace awm {
namespace {

struct Setup {
  testing::TokenFixture f = testing::token_fixture(3, 5, 64, 64);
  TokenModel awm{nullptr};
  InputOptions io;
  Setup() {
    torch::manual_seed(0);
    awm = TokenModel(testing::small_options(32, 4, 2, 64));
    awm->eval();
    io.max_agents = 12;
    io.max_polygons = 64;
  }
  std::vector<const Scene*> scenes() { return {&f.scenes[0], &f.scenes[1], &f.scenes[2]}; }
};

Setup& setup() {
  static Setup s;
  return s;
}

std::vector<Coalition> run(const std::vector<const Scene*>& scenes, const CoalitionOptions& o) {
  Setup& s = setup();
  torch::manual_seed(1);
  CoalitionSearch search(32, 16);
  ConstantVelocityTokenPolicy planner(s.f.vocab);
  return find_coalitions(scenes, s.awm, planner, search, s.f.vocab, s.io, o, 3);
}

TEST(CoalitionPipeline, CoalitionsAreSparseConsistentAndIndependentOfTheBatch) {
  CoalitionOptions o;
  o.horizon_tokens = 8;
  o.selector = "heuristic";
  const std::vector<Coalition> all = run(setup().scenes(), o);
  int attacked = 0;
  for (size_t b = 0; b < all.size(); ++b) {
    const Coalition& c = all[b];
    if (c.pool.empty()) {
      EXPECT_EQ(c.primary, -1);
      continue;
    }
    ++attacked;
    EXPECT_LE(static_cast<int>(c.pool.size()), o.proposal.budget);
    EXPECT_EQ(c.primary, c.pool[0].slot) << "heuristic: the highest qbar, admitted first";
    EXPECT_LE(static_cast<int>(c.runner_ups.size()), o.pair_budget);
    for (const int r : c.runner_ups) EXPECT_NE(c.pool[r].slot, c.primary);
    if (!c.runner_ups.empty()) {
      EXPECT_GT(c.partner, 0);
      EXPECT_GE(c.p_pair, 0.0);
      EXPECT_LE(c.p_pair, 1.0);
    }
    const std::vector<Role> roles = c.roles(static_cast<int>(setup().scenes()[b]->agents.size()));
    EXPECT_EQ(roles[0], Role::kEgo);
    EXPECT_EQ(std::count(roles.begin(), roles.end(), Role::kAttacker), 1 + (c.pair_admitted ? 1 : 0));
    // The same scene alone gives the same coalition.
    const Coalition alone = run({setup().scenes()[b]}, o).front();
    EXPECT_EQ(alone.primary, c.primary);
    EXPECT_EQ(alone.partner, c.partner);
    EXPECT_EQ(alone.pool.size(), c.pool.size());
    EXPECT_NEAR(alone.p_pair, c.p_pair, 1e-5);
  }
  EXPECT_GT(attacked, 0);
  // Fixed coalitions: never a pair (k1), a pair wherever there is a partner (k2).
  o.coalition = "k1";
  for (const Coalition& c : run(setup().scenes(), o)) EXPECT_FALSE(c.pair_admitted || c.partner >= 0);
  o.coalition = "k2";
  for (const Coalition& c : run(setup().scenes(), o)) EXPECT_EQ(c.pair_admitted, !c.runner_ups.empty());
  o.coalition = "k3";
  EXPECT_THROW(run(setup().scenes(), o), std::invalid_argument);
}

TEST(CoalitionPipeline, NoThreatNoAttackAndTheLearnedSelectorPicksItsArgmax) {
  CoalitionOptions o;
  o.horizon_tokens = 8;
  o.threat.w_prox = o.threat.w_cpa = o.threat.w_block = o.threat.w_cutin = 0.0;
  o.threat.lambda_ttc = o.threat.lambda_col = 0.0;
  for (const Coalition& c : run(setup().scenes(), o)) {
    EXPECT_TRUE(c.pool.empty());
    EXPECT_EQ(c.primary, -1);
    EXPECT_EQ(c.roles(3), (std::vector<Role>{Role::kEgo, Role::kBackground, Role::kBackground}));
  }
  CoalitionOptions learned;
  learned.horizon_tokens = 8;
  for (const Coalition& c : run(setup().scenes(), learned)) {
    if (c.pool.empty()) continue;
    ASSERT_EQ(c.selector_score.size(), c.pool.size());
    const size_t best = std::max_element(c.selector_score.begin(), c.selector_score.end()) - c.selector_score.begin();
    EXPECT_EQ(c.primary, c.pool[best].slot);
  }
}

}  // namespace
}  // namespace awm
