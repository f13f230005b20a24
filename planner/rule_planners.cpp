#include "planner/rule_planners.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "rollout/comfort.h"

namespace awm {

namespace {

double speed_of(const AgentState& s) { return std::sqrt(double(s.vx) * s.vx + double(s.vy) * s.vy); }

double idm(const IdmParams& p, double v, double v0, double gap, double v_lead) {
  const double r = v / std::max(v0, 0.1);
  double acc = p.accel * (1.0 - r * r * r * r);
  if (gap < 1e8) {
    const double s_star = p.min_gap + std::max(0.0, v * p.headway + v * (v - v_lead) / (2.0 * std::sqrt(p.accel * p.decel)));
    const double q = s_star / std::max(gap, 0.1);
    acc -= p.accel * q * q;
  }
  return std::clamp(acc, -p.max_decel, p.accel);
}

// Constant-velocity forecast of agent j at `tau` seconds after `now`.
OrientedBox forecast(const Agent& a, int now, double tau) {
  const AgentState& s = a.states[now];
  return {{s.x + s.vx * tau, s.y + s.vy * tau}, s.heading, a.length, a.width};
}

}  // namespace

PlannedTrajectory idm_rollout(const RoutePath& path, const Scene& world, int now, double s0, double v0,
                              double lateral, const IdmParams& p, double ego_length, double ego_width, int steps,
                              double dt) {
  PlannedTrajectory out;
  out.dt = dt;
  const RoutePath::Leader lead = path.leader(world, now, s0, lateral, ego_length, 0.5 * ego_width + 0.3);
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
    const double v_des = p.speed_fraction * path.speed_limit(s);
    const double a = idm(p, v, v_des, gap, v_lead);
    const double v_new = std::max(0.0, v + a * dt);
    s += 0.5 * (v + v_new) * dt;
    v = v_new;
    lead_s += lead.v * dt;
    const Pose2 pose = path.line().pose_at(s, lateral);
    out.states.push_back({float(pose.x), float(pose.y), float(pose.heading), float(v * std::cos(pose.heading)),
                          float(v * std::sin(pose.heading))});
  }
  return out;
}

void IdmPlanner::reset(const Scene& log) {
  const AgentState& e = log.ego().states[log.history_steps];
  path_ = RoutePath(log, e.pose());
}

PlannedTrajectory IdmPlanner::plan(const PlannerInput& in) {
  const Agent& ego = in.world.ego();
  const AgentState& e = ego.states[in.now];
  const double s0 = path_.line().project({e.x, e.y}).s;
  return idm_rollout(path_, in.world, in.now, s0, speed_of(e), 0.0, params_, ego.length, ego.width, 80, in.world.dt);
}

void PdmClosedPlanner::reset(const Scene& log) {
  const AgentState& e = log.ego().states[log.history_steps];
  path_ = RoutePath(log, e.pose());
}

PlannedTrajectory PdmClosedPlanner::plan(const PlannerInput& in) {
  const Agent& ego = in.world.ego();
  const AgentState& e = ego.states[in.now];
  const double dt = in.world.dt;
  const PolylineProjection pr = path_.line().project({e.x, e.y});
  const double v0 = speed_of(e);

  struct Proposal {
    PlannedTrajectory traj;
    double multiplier = 1.0, progress = 0.0, ttc = 1.0, comfort = 1.0, score = 0.0;
    double first_infraction = 1e9;  // seconds
  };
  std::vector<Proposal> proposals;
  for (double offset : options_.lateral_offsets)
    for (double fraction : options_.speed_fractions) {
      IdmParams p;
      p.speed_fraction = fraction;
      Proposal prop;
      // Start from the ego's own offset and blend to the proposal's over the horizon.
      prop.traj = idm_rollout(path_, in.world, in.now, pr.s, v0, offset, p, ego.length, ego.width,
                              options_.proposal_steps, dt);
      const int n = static_cast<int>(prop.traj.states.size());
      for (int k = 0; k < n; ++k) {
        const double w = std::min(1.0, (k + 1) / 15.0);  // reach the offset within 1.5 s
        AgentState& st = prop.traj.states[k];
        const double s_k = path_.line().project({st.x, st.y}).s;
        const Pose2 pose = path_.line().pose_at(s_k, (1.0 - w) * pr.lateral + w * offset);
        st.x = float(pose.x);
        st.y = float(pose.y);
      }
      proposals.push_back(std::move(prop));
    }

  const MapIndex& map = in.map;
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
      for (size_t j = 1; j < in.world.agents.size(); ++j) {
        const Agent& a = in.world.agents[j];
        if (!a.valid[in.now]) continue;
        const OrientedBox ab = forecast(a, in.now, tau);
        const double r = eb.radius() + ab.radius();
        if ((eb.center - ab.center).squared_norm() > r * r) continue;
        if (boxes_overlap(eb, ab)) {
          // Contacts from behind are the follower's fault: ignore them, as PDM does.
          if (Pose2(eb.center, eb.heading).inverse_transform(ab.center).x < -0.5 * ego.length) continue;
          prop.multiplier = 0.0;
          prop.first_infraction = std::min(prop.first_infraction, tau);
        }
      }
      // TTC: the same check one second ahead at constant velocity.
      if (prop.ttc > 0.0 && tau <= 3.0)
        for (size_t j = 1; j < in.world.agents.size(); ++j) {
          const Agent& a = in.world.agents[j];
          if (!a.valid[in.now]) continue;
          OrientedBox ef = eb;
          ef.center += Vec2(st[k].vx, st[k].vy) * 0.95;
          const OrientedBox af = forecast(a, in.now, tau + 0.95);
          if (Pose2(eb.center, eb.heading).inverse_transform(af.center).x < 0.0) continue;
          const double r = ef.radius() + af.radius();
          if ((ef.center - af.center).squared_norm() <= r * r && boxes_overlap(ef, af)) {
            prop.ttc = 0.0;
            break;
          }
        }
    }
    prop.progress = path_.line().project({st.back().x, st.back().y}).s - pr.s;
    std::vector<AgentState> with_now{e};
    with_now.insert(with_now.end(), st.begin(), st.end());
    prop.comfort = check_comfort(with_now, dt).comfortable() ? 1.0 : 0.0;
    if (prop.multiplier > 0.0) best_progress = std::max(best_progress, prop.progress);
  }
  const Proposal* best = nullptr;
  for (Proposal& prop : proposals) {
    const double progress = best_progress > 1e-6 ? std::max(0.0, prop.progress) / best_progress : 1.0;
    prop.score = prop.multiplier * (5.0 * progress + 5.0 * prop.ttc + 2.0 * prop.comfort) / 12.0;
    if (!best || prop.score > best->score) best = &prop;
  }
  PlannedTrajectory out = best->traj;
  if (best->score <= 0.0 || best->first_infraction < options_.emergency_ttc) {
    // Emergency brake along the path.
    out.states.clear();
    double s = pr.s, v = v0;
    for (int k = 0; k < options_.proposal_steps; ++k) {
      const double v_new = std::max(0.0, v - 5.0 * dt);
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
