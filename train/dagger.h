// DAgger for the planner (issue 13, closing the teacher-forcing gap): the
// learned planner drives the closed loop on training scenes, a rule expert
// drives on from the states it reached, and the planner is trained on the
// expert's continuations next to the logs. Ross et al.'s dataset
// aggregation, one round; the expert is our own closed-loop rule planner
// (the logs' drivers cannot be queried off their log). No torch here.
#pragma once

#include <string>
#include <vector>

#include "scenario/scene.h"
#include "sim/evaluation.h"

namespace awm {

struct DaggerConfig {
  std::string planner;         ///< planner whose states are relabelled; empty = the experiment's planner/checkpoint.pt
  std::string world_model;     ///< world model inside its plans; empty = the experiment's world/checkpoint.pt
  std::string expert = "idm";  ///< rule planner that drives on from the planner's states
  int scenes = 400;            ///< training scenes the planner drives (the first N of the training split)
  int branch_every = 20;       ///< steps (10 Hz) between the branch points of a run
  int min_label_steps = 40;    ///< steps of expert driving a branch needs at least
  bool safe_labels = true;     ///< keep only the branches the expert drove without an at-fault collision or leaving the road
  double share = 0.5;          ///< of each training batch's scenes, the share drawn from the relabelled ones
  int steps = 300;             ///< optimiser steps on the aggregated data (the rest of the schedule: pretrain)
  double lr = 5.0e-4;
  int warmup_steps = 20;

  template <class V>
  void visit(V& v) {
    v("planner", planner, "planner checkpoint whose closed-loop states are relabelled (empty: the experiment's planner/checkpoint.pt)");
    v("world_model", world_model, "world model inside the planner's plans (empty: the experiment's world/checkpoint.pt)");
    v("expert", expert, "rule planner that drives on from the planner's states and so gives their targets (idm, pdm-closed)");
    v("scenes", scenes, "training scenes the planner drives in the closed loop (the first N of the training split)");
    v("branch_every", branch_every, "steps (10 Hz) between a run's branch points: the expert takes over at every one");
    v("min_label_steps", min_label_steps, "steps of expert driving a branch needs at least (later branch points are not taken)");
    v("safe_labels", safe_labels,
      "keep only the branches whose expert drive has no at-fault collision and stays on the drivable area (the expert's own failures are no targets)");
    v("share", share, "share of each training batch's scenes drawn from the relabelled branches (at least one); the rest are logs");
    v("steps", steps, "optimiser steps on logs and branches together, from the planner's weights; the other training keys are pretrain's");
    v("lr", lr, "peak learning rate of those steps");
    v("warmup_steps", warmup_steps, "linear warm-up steps before the cosine decay");
  }
};

/// Throws std::invalid_argument naming the first `dagger.` key out of range.
void validate(const DaggerConfig& config);

/// The branch scenes of one closed-loop run: for every step t = h + k *
/// branch_every (k >= 1, h the log's history end) that the run reached and
/// that leaves at least min_label_steps of log after it (t + min_label_steps
/// < num_steps), the log with the ego's states from h to t replaced by the
/// run's and history_steps = t. The other agents keep the log (the run's
/// non-reactive mode). Expert driving from there relabels the ego's future.
std::vector<Scene> branch_scenes(const Scene& log, const Scene& run, int branch_every, int min_label_steps);

/// Drives `expert` in the closed loop from the history end of every branch
/// to the end of its log (the horizon num_steps - 1 - history_steps, one
/// evaluation per distinct horizon): each branch with the ego's states from
/// its history end on replaced by the expert's, in the order of `branches`.
/// The expert's results go to `results` (its own metrics over the shorter
/// horizons). `options` gives the protocol (its horizon is ignored).
std::vector<Scene> relabel_branches(const std::vector<Scene>& branches, const PlannerFactory& expert,
                                    const ClosedLoopOptions& options, int threads,
                                    std::vector<ScenarioResult>* results = nullptr,
                                    const std::function<void(long)>& progress = {});

/// The relabelled branches (results: the expert's, in the same order) whose
/// expert drive has no at-fault collision and stays on the drivable area.
std::vector<Scene> safe_branches(std::vector<Scene> relabelled, const std::vector<ScenarioResult>& results);

}  // namespace awm
