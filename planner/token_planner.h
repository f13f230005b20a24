// The learned planner in the closed loop (paper Sec. 2.1, App. B.4): every
// replanning it rolls out 16 tokens (8 s) from the last token boundary, the
// planner model driving the ego and a world policy the other agents, and
// hands the ego's rolled-out states to the tracker.
#pragma once

#include <memory>
#include <string>

#include "models/learned_policy.h"
#include "sim/closed_loop.h"

namespace awm {

class TokenPlanner : public Planner {
 public:
  /// `planner` drives the ego, `world` the other agents inside the plan (the
  /// benign world model, or constant velocity when null). Plans see the ego
  /// and its max_agents - 1 nearest moving agents (static objects all), as
  /// the models were trained.
  TokenPlanner(std::shared_ptr<TokenPolicy> planner, std::shared_ptr<TokenPolicy> world, const TokenVocabulary& vocab,
               std::string name, int max_agents = 32);
  std::string name() const override { return name_; }
  PlannedTrajectory plan(const PlannerInput& input) override;

 private:
  std::shared_ptr<TokenPolicy> policy_;
  std::shared_ptr<TokenPolicy> world_;
  const TokenVocabulary& vocab_;
  std::string name_;
  int max_agents_;
};

}  // namespace awm
