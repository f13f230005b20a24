#include "planner/rule_planners.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "planner/proposal_scorer.h"
#include "scenario/idm.h"

namespace awm {

namespace {

double idm(const IdmParams& p, double v, double v0, double gap, double v_lead) {
  return std::clamp(idm_acceleration(v, v0, gap, v_lead, p.accel, p.decel, p.min_gap, p.headway), -p.max_decel, p.accel);
}

}  // namespace

PlannedTrajectory idm_rollout(const RoutePath& path, const Scene& world, int now, double s0, double v0,
                              double lateral, const IdmParams& p, double ego_length, double ego_width, int steps,
                              double dt, std::vector<double>* arc, const RoutePath::Leader* leader,
                              const std::vector<double>* laterals) {
  if (arc) arc->clear();
  PlannedTrajectory out;
  out.dt = dt;
  const RoutePath::Leader lead =
      leader ? *leader : path.leader(world, now, s0, lateral, ego_length, 0.5 * ego_width + 0.3);
  const double stop = path.next_stop_line(world, now, s0 + 0.5 * ego_length, v0);
  const double path_end = path.line().length() - 0.5 * ego_length - 1.0;
  double s = s0, v = v0, lead_s = s0 + lead.gap;
  for (int k = 0; k < steps; ++k) {
    double gap = lead.gap < 1e8 ? lead_s - s : 1e9;
    double v_lead = lead.v;
    if (stop >= 0.0 && stop - s - 0.5 * ego_length - 1.0 < gap) {
      gap = stop - s - 0.5 * ego_length - 1.0;
      v_lead = 0.0;
    }
    if (path_end - s < gap) {
      gap = path_end - s;
      v_lead = 0.0;
    }
    const double v_des = std::min(p.speed_fraction * path.speed_limit(s), path.curve_speed(s));
    const double a = idm(p, v, v_des, gap, v_lead);
    const double v_new = std::max(0.0, v + a * dt);
    s += 0.5 * (v + v_new) * dt;
    v = v_new;
    lead_s += lead.v * dt;
    if (arc) arc->push_back(s);
    const Pose2 pose = path.line().pose_at(s, laterals ? (*laterals)[k] : lateral);
    out.states.push_back({float(pose.x), float(pose.y), float(pose.heading), float(v * std::cos(pose.heading)),
                          float(v * std::sin(pose.heading))});
  }
  return out;
}

void RoutePlanner::reset(const Scene& log) {
  const AgentState& e = log.ego().states[log.history_steps];
  path_ = RoutePath(log, e.pose());
}

PlannedTrajectory IdmPlanner::plan(const PlannerInput& in) {
  const Agent& ego = in.world.ego();
  const AgentState& e = ego.states[in.now];
  const double s0 = path_.line().project({e.x, e.y}).s;
  return idm_rollout(path_, in.world, in.now, s0, e.speed(), 0.0, params_, ego.length, ego.width, 80, in.world.dt);
}

PlannedTrajectory PdmClosedPlanner::plan(const PlannerInput& in) {
  const Agent& ego = in.world.ego();
  const AgentState& e = ego.states[in.now];
  const double dt = in.world.dt;
  const PolylineProjection pr = path_.line().project({e.x, e.y});
  const double v0 = e.speed();

  std::vector<PlannedTrajectory> proposals;
  std::vector<double> progress;  // path arc length gained by each proposal
  // Centre first and faster first: the first best proposal wins ties, so the
  // planner stays on the centerline unless an offset scores strictly higher.
  std::vector<double> offsets = options_.lateral_offsets;
  std::stable_sort(offsets.begin(), offsets.end(), [](double a, double b) { return std::abs(a) < std::abs(b); });
  std::vector<double> fractions = options_.speed_fractions;
  std::sort(fractions.rbegin(), fractions.rend());
  for (double offset : offsets) {
    // The leader depends on the offset only: one search for all speed fractions.
    const RoutePath::Leader lead = path_.leader(in.world, in.now, pr.s, offset, ego.length, 0.5 * ego.width + 0.3);
    // Start from the ego's own offset and blend to the proposal's: smoothstep over 3 s.
    std::vector<double> laterals(options_.proposal_steps);
    for (int k = 0; k < options_.proposal_steps; ++k) {
      const double u = std::min(1.0, (k + 1) / 30.0);
      const double w = u * u * (3.0 - 2.0 * u);
      laterals[k] = (1.0 - w) * pr.lateral + w * offset;
    }
    for (double fraction : fractions) {
      IdmParams p;
      p.speed_fraction = fraction;
      std::vector<double> arc;
      proposals.push_back(idm_rollout(path_, in.world, in.now, pr.s, v0, offset, p, ego.length, ego.width,
                                      options_.proposal_steps, dt, &arc, &lead, &laterals));
      progress.push_back(arc.back() - pr.s);
    }
  }

  const std::vector<ProposalScore> scores = score_proposals(in, proposals, progress, options_.proposal_steps);
  const int best_index = best_proposal(scores);
  const ProposalScore& best = scores[best_index];
  // When every proposal ends in an infraction, keep the one that delays it
  // most, and brake if it is near.
  PlannedTrajectory out = best.score <= 0.0 && best.first_infraction < options_.emergency_ttc
                              ? emergency_brake(path_, pr.s, pr.lateral, v0, options_.proposal_steps, dt)
                              : proposals[best_index];
  // Extend to 8 s at the final velocity.
  while (out.states.size() < 80) {
    AgentState s = out.states.back();
    s.x += s.vx * float(dt);
    s.y += s.vy * float(dt);
    out.states.push_back(s);
  }
  return out;
}

std::unique_ptr<Planner> make_rule_planner(const std::string& name) {
  if (name == "log-replay") return std::make_unique<LogReplayPlanner>();
  if (name == "idm") return std::make_unique<IdmPlanner>();
  if (name == "pdm-closed") return std::make_unique<PdmClosedPlanner>();
  throw std::invalid_argument("unknown planner '" + name + "' (valid: log-replay, idm, pdm-closed)");
}

}  // namespace awm
