// PDM-Closed's proposal scoring (Dauner et al., "Parting with
// Misconceptions about Learning-based Vehicle Motion Planning"): ego
// proposals are checked against constant-speed forecasts of the other
// agents with nuPlan's multipliers (at-fault collision, drivable area,
// driving direction) and
// weighted terms (progress, TTC, comfort). PdmClosedPlanner scores its IDM
// proposals with it, TokenPlanner the token rollouts it samples.
#pragma once

#include <vector>

#include "planner/route_path.h"
#include "sim/planner.h"

namespace awm {

/// One proposal's terms, each in [0, 1] but progress.
struct ProposalScore {
  double multiplier = 1.0;        ///< 0: an at-fault contact with a forecast agent, or > 0.3 m off the drivable area; times direction
  double direction = 1.0;         ///< driving direction: 0.5 from 2 m against the lanes' direction, 0 from 6 m
  double progress = 0.0;          ///< metres along the route (the caller's)
  double ttc = 1.0;               ///< 0: within 3 s, a 0.95 s constant-velocity look-ahead meets an agent ahead
  double comfort = 1.0;           ///< nuPlan's comfort, the last second of the ego's own motion in front
  double first_infraction = 1e9;  ///< seconds to the first multiplier infraction
  double score = 0.0;             ///< multiplier * (5 progress / best progress + 5 ttc + 2 comfort) / 12
};

/// Scores the first `steps` states of each proposal (states from in.now + 1
/// every in.world.dt); `progress[p]` is proposal p's progress in metres.
/// Each agent is judged at its first contact with the proposal, as nuPlan's
/// no_ego_at_fault_collisions judges it (later overlaps are the same event).
/// Progress is normalised by the best of the proposals without infraction.
/// The `stop_steps` states after those (a brake appended by the caller) are
/// checked for at-fault contacts only: a proposal that cannot stop short of
/// a forecast agent after its horizon infracts there. With
/// `braking_forecasts`, an agent whose speed fell by more than 0.5 m/s^2
/// over the last 0.5 s is forecast braking on at that rate to a stop, not
/// keeping its speed (PDM-Closed's forecasts keep it).
std::vector<ProposalScore> score_proposals(const PlannerInput& in, const std::vector<PlannedTrajectory>& proposals,
                                           const std::vector<double>& progress, int steps, int stop_steps = 0,
                                           bool braking_forecasts = false);

/// PDM-Closed's pick: the highest score (the first of equal ones); when
/// every score is 0, the proposal whose first infraction comes latest.
int best_proposal(const std::vector<ProposalScore>& scores);

/// PDM-Closed's emergency brake: `steps` states along `path` from arc length
/// `s` at offset `lateral`, from speed `v0`, the deceleration ramping at
/// 8 m/s^3 to 4 m/s^2 from `decel0` (m/s^2, >= 0: an ego already braking
/// goes on from its deceleration).
PlannedTrajectory emergency_brake(const RoutePath& path, double s, double lateral, double v0, int steps, double dt,
                                  double decel0 = 0.0);

}  // namespace awm
