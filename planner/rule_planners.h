// Rule-based planners (DESIGN.md 4.4, paper Table 1 "Rule" rows): IDM along
// the route and a PDM-Closed-style planner (Dauner et al.): centerline
// proposals at lateral offsets x IDM speed fractions, simulated forward,
// scored against constant-velocity forecasts with nuPlan-like terms.
#pragma once

#include <memory>
#include <string>

#include "planner/route_path.h"
#include "sim/closed_loop.h"

namespace awm {

struct IdmParams {
  double accel = 1.5;
  double decel = 2.5;
  double min_gap = 2.5;
  double headway = 1.5;
  double speed_fraction = 1.0;  ///< desired speed / speed limit
  double max_decel = 6.0;       ///< the acceleration is clamped to [-max_decel, accel]

  /// nuplan-devkit's IDMPlanner baseline (idm_planner.yaml): accel_max 1,
  /// decel_max 3 (also the clamp), min gap 1 m, headway 1.5 s.
  static IdmParams nuplan_baseline() { return {1.0, 3.0, 1.0, 1.5, 1.0, 3.0}; }
};

/// Integrates IDM along `path` at lateral offset `lateral` for `steps` of
/// `dt`, against the leader (moving at constant speed) and red lights seen
/// at planning time; states are poses on the path.
/// `arc` (optional) receives the path arc length of every state; `leader`
/// (optional) is path.leader() for these arguments, when already known;
/// `laterals` (optional, [steps]) places state k at that lateral offset
/// instead of `lateral`.
PlannedTrajectory idm_rollout(const RoutePath& path, const Scene& world, int now, double s0, double v0,
                              double lateral, const IdmParams& params, double ego_length, double ego_width,
                              int steps, double dt, std::vector<double>* arc = nullptr,
                              const RoutePath::Leader* leader = nullptr, const std::vector<double>* laterals = nullptr);

/// A planner along the expert's route: reset() builds the route path from
/// the ego's pose at the history end.
class RoutePlanner : public Planner {
 public:
  void reset(const Scene& log) override;

 protected:
  RoutePath path_;
};

class IdmPlanner : public RoutePlanner {
 public:
  explicit IdmPlanner(IdmParams params = IdmParams::nuplan_baseline()) : params_(params) {}
  std::string name() const override { return "idm"; }
  PlannedTrajectory plan(const PlannerInput& input) override;

 private:
  IdmParams params_;
};

struct PdmOptions {
  std::vector<double> lateral_offsets = {-1.0, 0.0, 1.0};
  std::vector<double> speed_fractions = {0.2, 0.4, 0.6, 0.8, 1.0};
  int proposal_steps = 40;          ///< 4 s at 0.1 s
  double emergency_ttc = 2.0;       ///< brake when an infraction is nearer than this
};

class PdmClosedPlanner : public RoutePlanner {
 public:
  explicit PdmClosedPlanner(PdmOptions options = {}) : options_(std::move(options)) {}
  std::string name() const override { return "pdm-closed"; }
  PlannedTrajectory plan(const PlannerInput& input) override;

 private:
  PdmOptions options_;
};

/// "log-replay", "idm" or "pdm-closed"; throws std::invalid_argument listing them.
std::unique_ptr<Planner> make_rule_planner(const std::string& name);

}  // namespace awm
