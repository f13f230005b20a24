#include "sim/closed_loop.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>

#include "sim/policy_host.h"
#include "sim/reactive_agents.h"

namespace awm {

namespace {

AgentState make_state(double x, double y, double h, double v) {
  return {float(x), float(y), float(wrap_angle(h)), float(v * std::cos(h)), float(v * std::sin(h))};
}

// Pure pursuit on the planned path plus speed tracking with feed-forward.
// `accel` and `yaw_rate` receive what the model applied over the step.
void track(const PlannedTrajectory& traj, int k, const BicycleModel& bm, double dt, double* x, double* y, double* h,
           double* v, double* steer, double* accel, double* yaw_rate) {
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
  const double command = std::clamp(a_ff + 1.5 * (v_ref - *v) + 1.0 * e_s, -bm.max_decel, bm.max_accel);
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
  const double v_new = std::max(0.0, *v + command * dt);
  const double v_mid = 0.5 * (*v + v_new);
  *accel = (v_new - *v) / dt;  // the command, unless the ego came to a stop
  *yaw_rate = v_mid / bm.wheelbase * std::tan(*steer);
  *x += v_mid * std::cos(*h) * dt;
  *y += v_mid * std::sin(*h) * dt;
  *h = wrap_angle(*h + *yaw_rate * dt);
  *v = v_new;
}

}  // namespace

AgentMode agent_mode_from_name(const std::string& name) {
  if (name == "nr") return AgentMode::kNonReactive;
  if (name == "r") return AgentMode::kReactive;
  if (name == "host") return AgentMode::kPolicyHost;
  throw std::invalid_argument("unknown agent mode '" + name + "' (valid: nr, r, host)");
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

  std::optional<ReactiveAgents> reactive;
  if (o.mode == AgentMode::kReactive) reactive.emplace(scene, map, start);
  std::optional<PolicyHost> host;
  if (o.mode == AgentMode::kPolicyHost) {
    if (!o.world_policy || !o.world_vocab)
      throw std::invalid_argument("policy-host mode needs a world policy and its token vocabulary");
    host.emplace(world, *o.world_policy, *o.world_vocab, o.world_seed, start);
  }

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
  // The recorded dynamics: sample 0 is the log's, then what the model applied.
  EgoDynamics dynamics = dynamics_from_states({e0}, dt, start > 0 && scene.ego().valid[start - 1]
                                                            ? &scene.ego().states[start - 1]
                                                            : nullptr);
  for (int t = start; t < start + H; ++t) {
    if ((t - start) % std::max(1, o.replan_interval) == 0) {
      traj = planner.plan({world, map, t});
      planned_at = t;
      if (traj.states.empty()) throw std::runtime_error(planner.name() + " returned an empty trajectory");
    }
    // Ego.
    const int k = t - planned_at;  // traj.states[k] is the state at t + 1
    AgentState next;
    double accel = 0.0, yaw_rate = 0.0;
    if (o.perfect_tracking) {
      next = traj.states[std::min<int>(k, static_cast<int>(traj.states.size()) - 1)];
      accel = (next.speed() - v) / dt;
      yaw_rate = wrap_angle(next.heading - h) / dt;
      x = next.x;
      y = next.y;
      h = next.heading;
      v = next.speed();
    } else {
      track(traj, k, bm, dt, &x, &y, &h, &v, &steer, &accel, &yaw_rate);
      next = make_state(x, y, h, v);
    }
    dynamics.accel.push_back(accel);
    dynamics.yaw_rate.push_back(yaw_rate);
    world.agents[0].states[t + 1] = next;
    world.agents[0].valid[t + 1] = 1;
    // Others: the log, IDM along their logged paths, or the hosted policy.
    if (host) {
      host->step(t, &world);
    } else {
      for (size_t i = 1; i < scene.agents.size(); ++i) {
        world.agents[i].states[t + 1] = scene.agents[i].states[t + 1];
        world.agents[i].valid[t + 1] = scene.agents[i].valid[t + 1];
      }
    }
    if (reactive) reactive->step(t, dt, &world);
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
  run.metrics = evaluate_scenario(scene, map, start, run.ego, dynamics, run.others, mo);
  run.ego_dynamics = std::move(dynamics);
  return run;
}

}  // namespace awm
