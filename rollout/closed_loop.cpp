#include "rollout/closed_loop.h"

#include "rollout/idm.h"
#include "rollout/token_rollout.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace awm {

namespace {


AgentState make_state(double x, double y, double h, double v) {
  return {float(x), float(y), float(wrap_angle(h)), float(v * std::cos(h)), float(v * std::sin(h))};
}

// A logged vehicle driven by IDM along its own logged path (nuPlan's
// reactive agents), stopping for red lights on that path.
struct ReactiveAgent {
  int index = -1;  // into `others`
  Polyline path;
  double s = 0.0, v = 0.0, v0 = 10.0;
  std::vector<std::pair<double, int>> lights;  // (arc length of the connector entry, light index)
};

double idm_accel(double v, double v0, double gap, double v_lead) {
  return std::clamp(idm_acceleration(v, std::max(v0, 0.5), gap, v_lead, 1.5, 2.0, 2.0, 1.5), -6.0, 1.5);
}

ReactiveAgent make_reactive(const Scene& scene, const MapIndex& map, const Agent& a, int start, int index) {
  ReactiveAgent r;
  r.index = index;
  std::vector<Vec2> pts;
  double vmax = 0.0;
  for (int t = start; t < scene.num_steps; ++t) {
    if (!a.valid[t]) continue;
    const Vec2 p(a.states[t].x, a.states[t].y);
    if (pts.empty() || (p - pts.back()).norm() > 2.0) pts.push_back(p);  // the lanes' spacing
    vmax = std::max(vmax, a.states[t].speed());
  }
  // Continue straight beyond the log so agents never run out of path.
  const double h = a.states[start].heading;
  const Vec2 last = pts.empty() ? Vec2(a.states[start].x, a.states[start].y) : pts.back();
  const double h_end = pts.size() >= 2 ? (pts.back() - pts[pts.size() - 2]).angle() : h;
  if (pts.empty()) pts.push_back(last);
  for (int k = 1; k <= 20; ++k) pts.push_back(last + unit_from_angle(h_end) * (10.0 * k));
  r.path = Polyline(pts);
  r.v = a.states[start].speed();
  r.v0 = std::max(3.0, vmax);
  // Signalised connectors along the path.
  int previous = -1;
  for (double s = 0.0; !scene.traffic_lights.empty() && s < r.path.length(); s += 2.0) {
    const LaneMatch m = map.locate(r.path.pose_at(s), 0.0);
    if (m.lane < 0 || m.lane == previous) continue;
    previous = m.lane;
    for (size_t k = 0; k < scene.traffic_lights.size(); ++k)
      if (scene.traffic_lights[k].lane == m.lane) r.lights.push_back({std::max(0.0, s - m.s), static_cast<int>(k)});
  }
  return r;
}

// Pure pursuit on the planned path plus speed tracking with feed-forward.
void track(const PlannedTrajectory& traj, int k, const BicycleModel& bm, double dt, double* x, double* y, double* h,
           double* v, double* steer) {
  const int n = static_cast<int>(traj.states.size());
  k = std::clamp(k, 0, n - 1);
  const double v_ref = traj.states[k].speed();
  // The planned acceleration over [t, t + 1]: from the previous planned
  // speed (the current speed when the plan was just made) to v_ref.
  const double v_prev = k > 0 ? traj.states[k - 1].speed() : *v;
  const double a_ff = (v_ref - v_prev) / traj.dt;
  const Pose2 pose(*x, *y, *h);
  // Along-track position error: where the plan is one step ahead versus
  // where the ego gets at the planned speed.
  const Vec2 ref(traj.states[k].x, traj.states[k].y);
  const double e_s = (ref - pose.position()).dot(unit_from_angle(*h)) - v_ref * traj.dt;
  const double accel = std::clamp(a_ff + 1.5 * (v_ref - *v) + 1.0 * e_s, -bm.max_decel, bm.max_accel);
  const double lookahead = std::max(2.5, 0.6 * *v + 2.0);
  Vec2 target(traj.states[n - 1].x, traj.states[n - 1].y);
  for (int i = k; i < n; ++i) {
    const Vec2 p(traj.states[i].x, traj.states[i].y);
    if ((p - pose.position()).norm() >= lookahead) {
      target = p;
      break;
    }
  }
  const Vec2 local = pose.inverse_transform(target);
  const double ld = std::max(1e-3, local.norm());
  double desired = std::atan2(2.0 * bm.wheelbase * local.y / ld, ld);
  if (*v < 0.2 && v_ref < 0.2) desired = *steer;  // standing still: hold the wheel
  desired = std::clamp(desired, -bm.max_steer, bm.max_steer);
  *steer += std::clamp(desired - *steer, -bm.max_steer_rate * dt, bm.max_steer_rate * dt);
  const double v_new = std::max(0.0, *v + accel * dt);
  const double v_mid = 0.5 * (*v + v_new);
  *x += v_mid * std::cos(*h) * dt;
  *y += v_mid * std::sin(*h) * dt;
  *h = wrap_angle(*h + v_mid / bm.wheelbase * std::tan(*steer) * dt);
  *v = v_new;
}

}  // namespace

AgentMode agent_mode_from_name(const std::string& name) {
  if (name == "nr") return AgentMode::kNonReactive;
  if (name == "r") return AgentMode::kReactive;
  if (name == "host") return AgentMode::kPolicyHost;
  throw std::invalid_argument("unknown agent mode '" + name + "' (valid: nr, r, host)");
}

PlannedTrajectory LogReplayPlanner::plan(const PlannerInput& input) {
  PlannedTrajectory out;
  const Agent& expert = log_->ego();
  int last = input.now;
  for (int t = input.now + 1; t <= input.now + 80; ++t) {
    if (t < log_->num_steps && expert.valid[t]) last = t;
    AgentState s = expert.states[last];
    if (last != t) s.vx = s.vy = 0.f;  // past the end of the log: hold still
    out.states.push_back(s);
  }
  return out;
}

ClosedLoopRun run_closed_loop(const Scene& scene, Planner& planner, const ClosedLoopOptions& o) {
  const int start = scene.history_steps, H = o.horizon_steps;
  if (scene.agents.empty() || !scene.ego().valid[start])
    throw std::invalid_argument("scene " + std::to_string(scene.seed) + ": ego not valid at the closed-loop start");
  if (start + H >= scene.num_steps)
    throw std::invalid_argument("scene " + std::to_string(scene.seed) + ": log of " + std::to_string(scene.num_steps) +
                                " steps is too short for a horizon of " + std::to_string(H) + " after " +
                                std::to_string(start) + " history steps");
  const MapIndex map(scene.map);
  // The world the planner sees: the log up to now, nothing after.
  Scene world = scene;
  for (Agent& a : world.agents)
    for (int t = start + 1; t < world.num_steps; ++t) a.valid[t] = 0;
  planner.reset(scene);

  std::vector<ReactiveAgent> reactive;
  if (o.mode == AgentMode::kReactive)
    for (size_t i = 1; i < scene.agents.size(); ++i) {
      const Agent& a = scene.agents[i];
      if (a.type == AgentType::kVehicle && a.valid[start])
        reactive.push_back(make_reactive(scene, map, a, start, static_cast<int>(i)));
    }

  if (o.mode == AgentMode::kPolicyHost && (!o.world_policy || !o.world_vocab))
    throw std::invalid_argument("policy-host mode needs a world policy and its token vocabulary");
  if (o.mode == AgentMode::kPolicyHost && start % kStepsPerToken != 0)
    throw std::invalid_argument("policy-host mode needs history_steps to be a multiple of 5");
  // The host's view of the world: one rollout slot per scene agent.
  const RolloutBatch host_batch = RolloutBatch::make({&world}, 1);
  std::vector<AgentState> host_substeps;
  std::vector<uint8_t> host_alive;

  const BicycleModel& bm = o.bicycle;
  const AgentState& e0 = scene.ego().states[start];
  double x = e0.x, y = e0.y, h = e0.heading, v = e0.speed();
  // The wheel angle the expert was holding (from its last logged yaw rate),
  // as nuPlan starts the ego from the logged dynamic state.
  double steer = 0.0;
  if (start > 0 && scene.ego().valid[start - 1] && v > 0.5) {
    const double yaw_rate = wrap_angle(e0.heading - scene.ego().states[start - 1].heading) / scene.dt;
    steer = std::clamp(std::atan(bm.wheelbase * yaw_rate / v), -bm.max_steer, bm.max_steer);
  }
  PlannedTrajectory traj;
  int planned_at = start;
  const double dt = scene.dt;
  for (int t = start; t < start + H; ++t) {
    if ((t - start) % std::max(1, o.replan_interval) == 0) {
      traj = planner.plan({world, map, t});
      planned_at = t;
      if (traj.states.empty()) throw std::runtime_error(planner.name() + " returned an empty trajectory");
    }
    // Ego.
    const int k = t - planned_at;  // traj.states[k] is the state at t + 1
    AgentState next;
    if (o.perfect_tracking) {
      next = traj.states[std::min<int>(k, static_cast<int>(traj.states.size()) - 1)];
      x = next.x;
      y = next.y;
      h = next.heading;
      v = next.speed();
    } else {
      track(traj, k, bm, dt, &x, &y, &h, &v, &steer);
      next = make_state(x, y, h, v);
    }
    world.agents[0].states[t + 1] = next;
    world.agents[0].valid[t + 1] = 1;
    // Others: the log, IDM along their logged paths, or the hosted policy.
    if (o.mode == AgentMode::kPolicyHost) {
      if ((t - start) % kStepsPerToken == 0) {
        // Tokens for every non-ego agent from the simulated world now.
        RolloutState rs;
        rs.batch = &host_batch;
        rs.token_step = (t - start) / kStepsPerToken;
        rs.scene_step = t;
        const size_t n = world.agents.size();
        rs.pose.resize(n);
        rs.velocity.resize(n);
        rs.alive.assign(n, 0);
        rs.type.resize(n);
        rs.last_token.assign(n, -1);
        std::vector<uint8_t> control(n, 0);
        for (size_t i = 0; i < n; ++i) {
          const Agent& a = world.agents[i];
          rs.type[i] = a.type;
          if (!a.valid[t]) continue;
          rs.alive[i] = 1;
          rs.pose[i] = a.states[t].pose();
          rs.velocity[i] = {a.states[t].vx, a.states[t].vy};
          control[i] = i > 0 && token_type_index(a.type) >= 0;
        }
        std::vector<int32_t> tokens(n, -1);
        std::vector<float> log_probs(n, 0.f);
        o.world_policy->act(rs, control, o.world_seed, &tokens, &log_probs);
        transition(*o.world_vocab, tokens, &rs, &host_substeps);
        host_alive = rs.alive;
      }
      // Revealed one step at a time, so the planner never sees ahead.
      const int j = (t - start) % kStepsPerToken;
      for (size_t i = 1; i < world.agents.size(); ++i) {
        world.agents[i].states[t + 1] = host_substeps[i * kStepsPerToken + j];
        world.agents[i].valid[t + 1] = host_alive[i];
      }
    } else {
      for (size_t i = 1; i < scene.agents.size(); ++i) {
        world.agents[i].states[t + 1] = scene.agents[i].states[t + 1];
        world.agents[i].valid[t + 1] = scene.agents[i].valid[t + 1];
      }
    }
    std::vector<std::pair<double, int>> ahead;  // (distance ahead, agent)
    for (ReactiveAgent& r : reactive) {
      const Agent& me = scene.agents[r.index];
      const Pose2 pose = r.path.pose_at(r.s);
      const Vec2 forward = unit_from_angle(pose.heading);
      ahead.clear();
      for (size_t j = 0; j < world.agents.size(); ++j) {
        if (static_cast<int>(j) == r.index || !world.agents[j].valid[t]) continue;
        const AgentState& o_state = world.agents[j].states[t];
        const Vec2 d = Vec2(o_state.x, o_state.y) - pose.position();
        const double along = d.dot(forward), across = d.x * forward.y - d.y * forward.x;
        if (along > 0.0 && along <= 80.0 && std::abs(across) <= 40.0) ahead.push_back({along, static_cast<int>(j)});
      }
      // Nearest first. The path's arc length to a leader is at least its
      // distance ahead less its lateral offset, so once a gap is known most
      // agents further on need no projection.
      std::sort(ahead.begin(), ahead.end());
      double gap = 1e9, v_lead = 0.0;
      for (const auto& [dx, j] : ahead) {
        const Agent& other = world.agents[j];
        const double lateral_tolerance = 0.5 * (me.width + other.width) + 0.3;
        if (dx - lateral_tolerance - 0.5 * (me.length + other.length) >= gap) continue;
        const AgentState& o_state = other.states[t];
        // Only the stretch of path ahead can hold a leader.
        const PolylineProjection pr =
            r.path.project({o_state.x, o_state.y}, r.path.segment_at(r.s), r.path.segment_at(r.s + 90.0));
        if (pr.s <= r.s || std::abs(pr.lateral) > lateral_tolerance) continue;
        const double g = pr.s - r.s - 0.5 * (me.length + other.length);
        if (g < gap) {
          gap = g;
          v_lead = o_state.speed() * std::cos(wrap_angle(o_state.heading - r.path.heading_at(pr.s)));
        }
      }
      for (const auto& [s_light, k_light] : r.lights) {
        if (s_light < r.s + 0.5 * me.length) continue;
        const auto status = static_cast<TrafficLightStatus>(scene.traffic_lights[k_light].status[t]);
        const double stop_gap = s_light - r.s - 0.5 * me.length - 1.0;
        if (status == TrafficLightStatus::kRed ||
            (status == TrafficLightStatus::kYellow && stop_gap > r.v * r.v / 4.0))
          if (stop_gap < gap) {
            gap = stop_gap;
            v_lead = 0.0;
          }
        break;  // only the next signal matters
      }
      const double a = idm_accel(r.v, r.v0, gap, v_lead);
      const double v_new = std::max(0.0, r.v + a * dt);
      r.s += 0.5 * (r.v + v_new) * dt;
      r.v = v_new;
      const Pose2 p = r.path.pose_at(r.s);
      world.agents[r.index].states[t + 1] = make_state(p.x, p.y, p.heading, r.v);
      world.agents[r.index].valid[t + 1] = 1;
    }
  }

  ClosedLoopRun run;
  run.ego.assign(world.agents[0].states.begin() + start, world.agents[0].states.begin() + start + H + 1);
  for (size_t i = 1; i < world.agents.size(); ++i) {
    Agent a = world.agents[i];
    a.states.assign(world.agents[i].states.begin() + start, world.agents[i].states.begin() + start + H + 1);
    a.valid.assign(world.agents[i].valid.begin() + start, world.agents[i].valid.begin() + start + H + 1);
    run.others.push_back(std::move(a));
  }
  MetricOptions mo = o.metrics;
  mo.dt = dt;
  run.metrics = evaluate_scenario(scene, map, start, run.ego, run.others, mo);
  return run;
}

}  // namespace awm
