#include "train/dagger.h"

#include <map>
#include <stdexcept>

#include "core/config_checks.h"
#include "rollout/motion_tokens.h"

namespace awm {

void validate(const DaggerConfig& c) {
  const SectionChecks check("dagger");
  check.at_least("scenes", c.scenes, 1);
  check.at_least("branch_every", c.branch_every, kStepsPerToken);
  if (c.branch_every % kStepsPerToken != 0)
    throw std::invalid_argument("dagger.branch_every must be a multiple of " + std::to_string(kStepsPerToken) +
                                " (a token boundary), got " + std::to_string(c.branch_every));
  check.at_least("min_label_steps", c.min_label_steps, kStepsPerToken);
  check.in_range("share", c.share, 0.0, 1.0);
  check.at_least("steps", c.steps, 1);
  check.positive("lr", c.lr);
  check.at_least("warmup_steps", c.warmup_steps, 0);
  if (c.expert.empty()) throw std::invalid_argument("dagger.expert is empty: name a rule planner (idm, pdm-closed)");
}

std::vector<Scene> branch_scenes(const Scene& log, const Scene& run, int branch_every, int min_label_steps) {
  if (log.agents.empty() || run.agents.empty() || run.num_steps != log.num_steps)
    throw std::invalid_argument("branch_scenes: scene " + std::to_string(log.seed) + ": the run does not match its log");
  const Agent& driven = run.agents[0];
  const int h = log.history_steps;
  std::vector<Scene> out;
  for (int t = h + branch_every; t + min_label_steps < log.num_steps && driven.valid[t]; t += branch_every) {
    Scene branch = log;
    for (int k = h; k <= t; ++k) {
      branch.agents[0].states[k] = driven.states[k];
      branch.agents[0].valid[k] = 1;
    }
    branch.history_steps = t;
    out.push_back(std::move(branch));
  }
  return out;
}

std::vector<Scene> relabel_branches(const std::vector<Scene>& branches, const PlannerFactory& expert,
                                    const ClosedLoopOptions& options, int threads, std::vector<ScenarioResult>* results,
                                    const std::function<void(long)>& progress) {
  std::map<int, std::vector<size_t>> by_horizon;
  for (size_t i = 0; i < branches.size(); ++i)
    by_horizon[branches[i].num_steps - 1 - branches[i].history_steps].push_back(i);
  std::vector<Scene> out(branches.size());
  if (results) results->assign(branches.size(), ScenarioResult{});
  long done = 0;
  for (const auto& [horizon, indices] : by_horizon) {
    ClosedLoopOptions o = options;
    o.horizon_steps = horizon;
    std::vector<const Scene*> scenes;
    for (size_t i : indices) scenes.push_back(&branches[i]);
    std::vector<Scene> runs;
    const std::vector<ScenarioResult> r = evaluate_planner(
        scenes, expert, o, threads, [&](long d) { if (progress) progress(done + d); }, {}, &runs);
    for (size_t k = 0; k < indices.size(); ++k) {
      out[indices[k]] = std::move(runs[k]);
      if (results) (*results)[indices[k]] = r[k];
    }
    done += static_cast<long>(indices.size());
  }
  return out;
}

std::vector<Scene> safe_branches(std::vector<Scene> relabelled, const std::vector<ScenarioResult>& results) {
  if (results.size() != relabelled.size())
    throw std::invalid_argument("safe_branches: " + std::to_string(results.size()) + " results for " +
                                std::to_string(relabelled.size()) + " branches");
  std::vector<Scene> out;
  for (size_t i = 0; i < relabelled.size(); ++i)
    if (results[i].metrics.no_at_fault_collisions >= 1.0 && results[i].metrics.drivable_area_compliance > 0.0)
      out.push_back(std::move(relabelled[i]));
  return out;
}

}  // namespace awm
