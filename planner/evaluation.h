// Closed-loop evaluation of a planner over the scenes of a dataset, in
// parallel (one planner instance per worker), in scene order.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "rollout/closed_loop.h"
#include "rollout/dataset.h"
#include "rollout/nuplan_metrics.h"
#include "planner/token_planner.h"

namespace awm {

/// Evaluates `planner` (a make_planner name) on the scenes `indices` of
/// `reader` (results in that order). In policy-host mode without a world policy, every worker hosts
/// an IdmTokenPolicy on options.world_vocab. `progress(done)` is called from the calling thread. Throws
/// std::runtime_error naming the first failed scene.
/// With `runs`, also returns each scene with its closed-loop window (from the
/// history end) replaced by the simulated ego and agents, ready to be saved
/// and drawn by scripts/render.py.
std::vector<ScenarioResult> evaluate_planner(const DatasetReader& reader, const std::vector<size_t>& indices,
                                             const std::string& planner,
                                             const ClosedLoopOptions& options, int threads,
                                             const std::function<void(long)>& progress = {},
                                             std::vector<Scene>* runs = nullptr, const PlannerResources& resources = {});

/// Scenes [0, count) of `reader`, or the first `per_type` of each scenario
/// type (in file order) when per_type > 0.
std::vector<size_t> scene_indices(const DatasetReader& reader, size_t count, int per_type = 0);

using PlannerFactory = std::function<std::unique_ptr<Planner>()>;

/// Evaluates planners made by `make` (one per worker, made before any
/// thread starts) on in-memory scenes.
std::vector<ScenarioResult> evaluate_planner(const std::vector<const Scene*>& scenes, const PlannerFactory& make,
                                             const ClosedLoopOptions& options, int threads,
                                             const std::function<void(long)>& progress = {});

/// Indices of the `per_type` lowest-scoring scenarios of each scenario type
/// (ties: lower index first), in ascending index order: how Test14-hard was
/// selected from a candidate pool with PDM-Closed.
std::vector<size_t> select_hardest(const std::vector<ScenarioResult>& results, int per_type);

}  // namespace awm
