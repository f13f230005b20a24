// The learned planner in the closed loop (paper Sec. 2.1, App. B.4): every
// replanning it rolls out 16 tokens (8 s) from the last token boundary, the
// planner model driving the ego and a world policy the other agents, and
// hands the ego's rolled-out states to the tracker. Scenes in lock-step
// (run_closed_loop_batch) share one batched rollout per replanning.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "models/learned_policy.h"
#include "sim/closed_loop.h"

namespace awm {

class TokenPlanner : public Planner {
 public:
  /// `planner` drives the ego, `world` the other agents inside the plan (the
  /// benign world model, or constant velocity when null). Plans see the ego
  /// and its max_agents - 1 nearest moving agents (static objects all), as
  /// the models were trained. `batch_size`: scenes per batched rollout.
  TokenPlanner(std::shared_ptr<TokenPolicy> planner, std::shared_ptr<TokenPolicy> world, const TokenVocabulary& vocab,
               std::string name, int max_agents = 32, int batch_size = 1);
  std::string name() const override { return name_; }
  void reset(const Scene& log) override { reset_batch({&log}); }
  PlannedTrajectory plan(const PlannerInput& input) override;
  int batch_size() const override { return batch_size_; }
  void reset_batch(const std::vector<const Scene*>& logs) override;
  std::vector<PlannedTrajectory> plan_batch(const std::vector<PlannerInput>& inputs,
                                            const std::vector<int>& slots) override;

 private:
  /// A slot's last rollout: the ego's states from token boundary t0 on. A
  /// rollout sees the world only up to t0, so every plan until the next
  /// boundary is a window of it.
  struct Rollout {
    const Scene* world = nullptr;
    uint64_t seed = 0;
    int t0 = -1;
    std::vector<AgentState> ego;  ///< [5 * 17 + 1]
  };
  /// The world up to t0 as the models see it, extended past the log's end.
  Scene view(const PlannerInput& input, int t0, int tokens) const;

  std::shared_ptr<TokenPolicy> policy_;
  std::shared_ptr<TokenPolicy> world_;
  const TokenVocabulary& vocab_;
  std::string name_;
  int max_agents_;
  int batch_size_;
  std::vector<Rollout> rolled_;  ///< [scene slots]
};

}  // namespace awm
