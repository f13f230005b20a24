// The ego planner interface of the closed loop (DESIGN.md 4.4): every
// replanning interval a planner sees the simulated world up to now and
// returns a trajectory, which the ego's tracker follows.
#pragma once

#include <string>
#include <vector>

#include "scenario/map_index.h"
#include "scenario/scene.h"

namespace awm {

/// A planned ego trajectory: states every `dt` seconds, the first one `dt`
/// after the planning time.
struct PlannedTrajectory {
  double dt = 0.1;
  std::vector<AgentState> states;
};

/// What a planner sees: the simulated world up to `now` (agent 0 is the ego;
/// steps after `now` are invalid) and its map index.
struct PlannerInput {
  const Scene& world;
  const MapIndex& map;
  int now = 0;
};

class Planner {
 public:
  virtual ~Planner() = default;
  virtual std::string name() const = 0;
  /// Called once per scenario before the first plan.
  virtual void reset(const Scene& /*log*/) {}
  virtual PlannedTrajectory plan(const PlannerInput& input) = 0;

  /// Lock-step closed loops over several scenes (run_closed_loop_batch):
  /// how many scenes one plan_batch call serves with a gain (1: batching
  /// brings nothing, the harness runs scenes one at a time).
  virtual int batch_size() const { return 1; }
  /// Called once before the first plan_batch, scene slot i playing logs[i].
  virtual void reset_batch(const std::vector<const Scene*>& logs);
  /// Plans for inputs[i] of scene slot slots[i]. The default plans one scene
  /// at a time and supports a single slot only (plan() keeps per-scene state).
  virtual std::vector<PlannedTrajectory> plan_batch(const std::vector<PlannerInput>& inputs,
                                                    const std::vector<int>& slots);
};

/// Replays the expert log (the "Log-Replay" row of the paper's tables).
class LogReplayPlanner : public Planner {
 public:
  std::string name() const override { return "log-replay"; }
  void reset(const Scene& log) override { log_ = &log; }
  PlannedTrajectory plan(const PlannerInput& input) override;

 private:
  const Scene* log_ = nullptr;
};

}  // namespace awm
