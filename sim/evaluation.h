// Closed-loop evaluation of a planner over the scenes of a dataset, in
// parallel (one planner instance per worker), in scene order.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "rollout/token_rollout.h"
#include "scenario/dataset.h"
#include "sim/closed_loop.h"
#include "sim/nuplan_metrics.h"

namespace awm {

/// Makes one planner; the harness calls it once per worker, before any thread starts.
using PlannerFactory = std::function<std::unique_ptr<Planner>()>;
/// Makes one world policy for the policy-host mode, once per worker (policies
/// hold per-scene state such as map caches).
using WorldPolicyFactory = std::function<std::unique_ptr<TokenPolicy>()>;

/// Evaluates planners made by `make` on the scenes `indices` of `reader`
/// (results in that order). In policy-host mode without
/// options.world_policy, every worker hosts a policy made by `make_world`.
/// `progress(done)` is called from the calling thread. Throws
/// std::runtime_error naming the first failed scene.
/// With `runs`, also returns each scene with its closed-loop window (from the
/// history end) replaced by the simulated ego and agents, ready to be saved
/// and drawn by scripts/render.py.
std::vector<ScenarioResult> evaluate_planner(const DatasetReader& reader, const std::vector<size_t>& indices,
                                             const PlannerFactory& make, const ClosedLoopOptions& options, int threads,
                                             const std::function<void(long)>& progress = {},
                                             std::vector<Scene>* runs = nullptr,
                                             const WorldPolicyFactory& make_world = {});

/// Scenes [0, count) of `reader`, or the first `per_type` of each scenario
/// type (in file order) when per_type > 0.
std::vector<size_t> scene_indices(const DatasetReader& reader, size_t count, int per_type = 0);

/// The same on in-memory scenes (`runs` as above).
std::vector<ScenarioResult> evaluate_planner(const std::vector<const Scene*>& scenes, const PlannerFactory& make,
                                             const ClosedLoopOptions& options, int threads,
                                             const std::function<void(long)>& progress = {},
                                             const WorldPolicyFactory& make_world = {},
                                             std::vector<Scene>* runs = nullptr);

/// The comfort bounds a run broke, '|'-separated ("" when comfortable).
std::string failed_comfort_bounds(const ComfortResult& comfort);

/// Per-scenario results as CSV (header line, then one row per result): the
/// score, every sub-metric and the details behind them.
std::string results_csv(const std::vector<ScenarioResult>& results);

/// Indices of the `per_type` lowest-scoring scenarios of each scenario type
/// (ties: lower index first), in ascending index order: how Test14-hard was
/// selected from a candidate pool with PDM-Closed.
std::vector<size_t> select_hardest(const std::vector<ScenarioResult>& results, int per_type);

}  // namespace awm
