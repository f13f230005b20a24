#include "planner/rule_planners.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "scenario/comfort.h"
#include "scenario/idm.h"
#include "sim/nuplan_metrics.h"

namespace awm {

namespace {


double idm(const IdmParams& p, double v, double v0, double gap, double v_lead) {
  return std::clamp(idm_acceleration(v, v0, gap, v_lead, p.accel, p.decel, p.min_gap, p.headway), -p.max_decel, p.accel);
}

// Constant-speed forecasts of the other agents: along their lane (and its
// first successor) when they drive on one in its direction, else straight
// at constant velocity. Straight-line extrapolation on curved roads would
// sweep oncoming traffic into the ego's lane.
class Forecasts {
 public:
  /// Agents that cannot come within `reach` metres plus their own travel
  /// over `horizon` seconds of `ego` are left out (relevant() is false).
  Forecasts(const Scene& world, const MapIndex& map, int now, const Vec2& ego, double reach, double horizon)
      : world_(world), now_(now) {
    paths_.resize(world.agents.size());
    relevant_.assign(world.agents.size(), 0);
    for (size_t j = 1; j < world.agents.size(); ++j) {
      const Agent& a = world.agents[j];
      if (!a.valid[now]) continue;
      const AgentState& s = a.states[now];
      const double r = reach + s.speed() * horizon + 0.5 * std::hypot(a.length, a.width);
      relevant_[j] = (Vec2(s.x, s.y) - ego).squared_norm() <= r * r;
      if (!relevant_[j] || a.type == AgentType::kPedestrian || s.speed() < 0.5) continue;
      const LaneMatch m = map.locate(a.states[now].pose(), 0.0);
      if (m.lane < 0 || std::abs(m.heading_error) > 0.5) continue;
      Polyline path = map.path_ahead({a.states[now].x, a.states[now].y}, m);
      if (path.size() >= 2) paths_[j] = std::move(path);
    }
  }
  /// Boxes at tau = k * step for k = 1 .. count, computed once and shared by
  /// every proposal: boxes()[j][k - 1].
  void precompute(double step, int count) {
    step_ = step;
    boxes_.assign(world_.agents.size(), {});
    for (size_t j = 1; j < world_.agents.size(); ++j) {
      if (!relevant_[j]) continue;
      boxes_[j].reserve(count);
      for (int k = 1; k <= count; ++k) boxes_[j].push_back(at(j, k * step));
    }
  }
  /// The precomputed box nearest to tau.
  const OrientedBox& cached(size_t j, double tau) const {
    const int k = std::clamp(static_cast<int>(std::lround(tau / step_)), 1, static_cast<int>(boxes_[j].size()));
    return boxes_[j][k - 1];
  }
  OrientedBox at(size_t j, double tau) const {
    const Agent& a = world_.agents[j];
    const AgentState& s = a.states[now_];
    const Polyline& path = paths_[j];
    const double d = s.speed() * tau;
    if (path.size() >= 2 && d < path.length()) {
      const Pose2 p = path.pose_at(d);
      return {p.position(), p.heading, a.length, a.width};
    }
    return {{s.x + s.vx * tau, s.y + s.vy * tau}, s.heading, a.length, a.width};
  }

  bool relevant(size_t j) const { return relevant_[j]; }

 private:
  const Scene& world_;
  int now_;
  std::vector<uint8_t> relevant_;
  std::vector<Polyline> paths_;
  double step_ = 0.05;
  std::vector<std::vector<OrientedBox>> boxes_;
};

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

  struct Proposal {
    PlannedTrajectory traj;
    std::vector<double> arc;  // path arc length of each state
    double multiplier = 1.0, progress = 0.0, ttc = 1.0, comfort = 1.0, score = 0.0;
    double first_infraction = 1e9;  // seconds
  };
  std::vector<Proposal> proposals;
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
      Proposal prop;
      prop.traj = idm_rollout(path_, in.world, in.now, pr.s, v0, offset, p, ego.length, ego.width,
                              options_.proposal_steps, dt, &prop.arc, &lead, &laterals);
      proposals.push_back(std::move(prop));
    }
  }

  const MapIndex& map = in.map;
  // Every proposal step (0.1 s) and its TTC look-ahead (+0.95 s) on a 0.05 s
  // grid, for the agents that can come near the ego in that time (the
  // proposals' IDM accelerates by at most 1.5 m/s^2).
  const double horizon = options_.proposal_steps * dt + 1.0;
  const double reach = (v0 + 1.5 * horizon) * horizon + 0.5 * std::hypot(ego.length, ego.width) + 1.0;
  Forecasts forecasts(in.world, map, in.now, {e.x, e.y}, reach, horizon);
  forecasts.precompute(0.05, static_cast<int>(std::lround(horizon / 0.05)));
  // Per step, the agents whose forecast box can meet any proposal's ego box
  // (a circle around all of them) at that time, and those whose box can meet
  // a 0.95 s constant-velocity look-ahead of one: the proposals check only
  // these, in index order as before.
  const double ego_radius = 0.5 * std::hypot(ego.length, ego.width);
  size_t steps = 0;
  for (const Proposal& prop : proposals) steps = std::max(steps, prop.traj.states.size());
  std::vector<std::vector<int>> near(steps), near_ahead(steps);
  for (size_t k = 0; k < steps; ++k) {
    const double tau = (k + 1) * dt;
    for (int ahead = 0; ahead < 2; ++ahead) {
      if (ahead && tau > 3.0) continue;
      auto centre_of = [&](const AgentState& a) {
        return ahead ? Vec2(a.x, a.y) + Vec2(a.vx, a.vy) * 0.95 : Vec2(a.x, a.y);
      };
      Box2 box;
      for (const Proposal& prop : proposals)
        if (k < prop.traj.states.size()) box.add(centre_of(prop.traj.states[k]));
      const Vec2 mid = (box.lo + box.hi) * 0.5;
      const double r = 0.5 * (box.hi - box.lo).norm() + ego_radius;
      for (size_t j = 1; j < in.world.agents.size(); ++j) {
        if (!forecasts.relevant(j)) continue;
        const OrientedBox& ab = forecasts.cached(j, ahead ? tau + 0.95 : tau);
        const double reach = r + ab.radius();
        if ((ab.center - mid).squared_norm() <= reach * reach) (ahead ? near_ahead : near)[k].push_back(static_cast<int>(j));
      }
    }
  }
  double best_progress = 0.0;
  for (Proposal& prop : proposals) {
    const auto& st = prop.traj.states;
    const int n = static_cast<int>(st.size());
    for (int k = 0; k < n && prop.multiplier > 0.0; ++k) {
      const double tau = (k + 1) * dt;
      const OrientedBox eb{{st[k].x, st[k].y}, st[k].heading, ego.length, ego.width};
      Vec2 c[4];
      eb.corners(c);
      for (const Vec2& p : c)
        if (map.distance_outside_drivable(p) > 0.3) {
          prop.multiplier = 0.0;
          prop.first_infraction = std::min(prop.first_infraction, tau);
        }
      for (int j : near[k]) {
        const Agent& a = in.world.agents[j];
        const OrientedBox& ab = forecasts.cached(j, tau);
        const double r = eb.radius() + ab.radius();
        if ((eb.center - ab.center).squared_norm() > r * r) continue;
        if (boxes_overlap(eb, ab)) {
          // Only contacts the ego would be at fault for, as nuPlan judges them.
          bool at_fault = false;
          classify_collision(map, eb, st[k].speed(), ab, a.type, a.states[in.now].speed(), kCollisionStoppedSpeed,
                             &at_fault);
          if (!at_fault) continue;
          prop.multiplier = 0.0;
          prop.first_infraction = std::min(prop.first_infraction, tau);
        }
      }
      // TTC: the same check one second ahead at constant velocity.
      if (prop.ttc > 0.0 && tau <= 3.0) {
        const Vec2 forward = unit_from_angle(eb.heading);
        for (int j : near_ahead[k]) {
          OrientedBox ef = eb;
          ef.center += Vec2(st[k].vx, st[k].vy) * 0.95;
          const OrientedBox& af = forecasts.cached(j, tau + 0.95);
          if ((af.center - eb.center).dot(forward) < 0.0) continue;  // behind the ego
          const double r = ef.radius() + af.radius();
          if ((ef.center - af.center).squared_norm() <= r * r && boxes_overlap(ef, af)) {
            prop.ttc = 0.0;
            break;
          }
        }
      }
    }
    prop.progress = prop.arc.back() - pr.s;
    // Comfort with the last second of the ego's own motion in front, so that
    // a proposal that jerks away from the current acceleration loses.
    std::vector<AgentState> with_past;
    for (int t = std::max(0, in.now - 10); t <= in.now; ++t)
      if (ego.valid[t]) with_past.push_back(ego.states[t]);
    const int past = static_cast<int>(with_past.size());
    with_past.insert(with_past.end(), st.begin(), st.end());
    prop.comfort = check_comfort_in_context(with_past, dt, std::max(0, past - 1)).comfortable() ? 1.0 : 0.0;
    if (prop.multiplier > 0.0) best_progress = std::max(best_progress, prop.progress);
  }
  const Proposal* best = nullptr;
  for (Proposal& prop : proposals) {
    const double progress = best_progress > 1e-6 ? std::max(0.0, prop.progress) / best_progress : 1.0;
    prop.score = prop.multiplier * (5.0 * progress + 5.0 * prop.ttc + 2.0 * prop.comfort) / 12.0;
    if (!best || prop.score > best->score + 1e-9) best = &prop;
  }
  // When every proposal ends in an infraction, keep the one that delays it
  // most, and brake if it is near.
  if (best->score <= 0.0)
    for (const Proposal& prop : proposals)
      if (prop.first_infraction > best->first_infraction) best = &prop;
  PlannedTrajectory out = best->traj;
  if (best->score <= 0.0 && best->first_infraction < options_.emergency_ttc) {
    // Emergency brake along the path, ramping the deceleration up.
    out.states.clear();
    double s = pr.s, v = v0, a = 0.0;
    for (int k = 0; k < options_.proposal_steps; ++k) {
      a = std::max(-4.0, a - 8.0 * dt);
      const double v_new = std::max(0.0, v + a * dt);
      s += 0.5 * (v + v_new) * dt;
      v = v_new;
      const Pose2 pose = path_.line().pose_at(s, pr.lateral);
      out.states.push_back({float(pose.x), float(pose.y), float(pose.heading), float(v * std::cos(pose.heading)),
                            float(v * std::sin(pose.heading))});
    }
  }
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
