#include "sim/closed_loop.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>

#include "sim/policy_host.h"
#include "sim/reactive_agents.h"

namespace awm {

namespace {

AgentState make_state(double x, double y, double h, double v) {
  return {float(x), float(y), float(wrap_angle(h)), float(v * std::cos(h)), float(v * std::sin(h))};
}

// Pure pursuit on the planned path plus speed tracking with feed-forward,
// the acceleration through nuPlan's first-order lag. `accel` holds what the
// model applied over the last step and receives, with `yaw_rate`, what it
// applies over this one.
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
  const double ideal = std::clamp(a_ff + 1.5 * (v_ref - *v) + 1.0 * e_s, -bm.max_decel, bm.max_accel);
  const double command = *accel + dt / (dt + bm.accel_time_constant) * (ideal - *accel);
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

ClosedLoopEpisode::ClosedLoopEpisode(const Scene& scene, const ClosedLoopOptions& o)
    : scene_(scene), o_(o), start_(scene.history_steps), t_(scene.history_steps) {
  const int H = o.horizon_steps;
  if (scene.agents.empty() || !scene.ego().valid[start_])
    throw std::invalid_argument("scene " + std::to_string(scene.seed) + ": ego not valid at the closed-loop start");
  if (start_ + H >= scene.num_steps)
    throw std::invalid_argument("scene " + std::to_string(scene.seed) + ": log of " + std::to_string(scene.num_steps) +
                                " steps is too short for a horizon of " + std::to_string(H) + " after " +
                                std::to_string(start_) + " history steps");
  map_ = std::make_unique<MapIndex>(scene.map);
  // The world the planner sees: the log up to now, nothing after.
  world_ = scene;
  for (Agent& a : world_.agents)
    for (int t = start_ + 1; t < world_.num_steps; ++t) a.valid[t] = 0;
  if (o.mode == AgentMode::kReactive) reactive_ = std::make_unique<ReactiveAgents>(scene, *map_, start_);
  if (o.mode == AgentMode::kPolicyHost) {
    if (!o.world_policy || !o.world_vocab)
      throw std::invalid_argument("policy-host mode needs a world policy and its token vocabulary");
    host_ = std::make_unique<PolicyHost>(world_, *o.world_policy, *o.world_vocab, o.world_seed, start_);
  }
  const BicycleModel& bm = o.bicycle;
  const AgentState& e0 = scene.ego().states[start_];
  x_ = e0.x, y_ = e0.y, h_ = e0.heading, v_ = e0.speed();
  // The wheel angle the expert was holding (from its last logged yaw rate),
  // as nuPlan starts the ego from the logged dynamic state.
  if (start_ > 0 && scene.ego().valid[start_ - 1] && v_ > 0.5) {
    const double yaw_rate = wrap_angle(e0.heading - scene.ego().states[start_ - 1].heading) / scene.dt;
    steer_ = std::clamp(std::atan(bm.wheelbase * yaw_rate / v_), -bm.max_steer, bm.max_steer);
  }
  // The recorded dynamics: sample 0 is the log's, then what the model applied.
  dynamics_ = dynamics_from_states({e0}, scene.dt,
                                   start_ > 0 && scene.ego().valid[start_ - 1] ? &scene.ego().states[start_ - 1] : nullptr);
}

ClosedLoopEpisode::~ClosedLoopEpisode() = default;

bool ClosedLoopEpisode::done() const { return t_ >= start_ + o_.horizon_steps; }

bool ClosedLoopEpisode::plan_due() const { return !done() && (t_ - start_) % std::max(1, o_.replan_interval) == 0; }

void ClosedLoopEpisode::set_plan(PlannedTrajectory traj, const std::string& planner) {
  if (traj.states.empty()) throw std::runtime_error(planner + " returned an empty trajectory");
  traj_ = std::move(traj);
  planned_at_ = t_;
}

void ClosedLoopEpisode::step() {
  if (traj_.states.empty()) throw std::logic_error("closed loop: step before the first plan");
  const int t = t_;
  const double dt = scene_.dt;
  // Ego.
  const int k = t - planned_at_;  // traj.states[k] is the state at t + 1
  AgentState next;
  double accel = dynamics_.accel.back(), yaw_rate = 0.0;  // the last applied (sample 0: the log's)
  if (o_.perfect_tracking) {
    next = traj_.states[std::min<int>(k, static_cast<int>(traj_.states.size()) - 1)];
    accel = (next.speed() - v_) / dt;
    yaw_rate = wrap_angle(next.heading - h_) / dt;
    x_ = next.x;
    y_ = next.y;
    h_ = next.heading;
    v_ = next.speed();
  } else {
    track(traj_, k, o_.bicycle, dt, &x_, &y_, &h_, &v_, &steer_, &accel, &yaw_rate);
    next = make_state(x_, y_, h_, v_);
  }
  dynamics_.accel.push_back(accel);
  dynamics_.yaw_rate.push_back(yaw_rate);
  world_.agents[0].states[t + 1] = next;
  world_.agents[0].valid[t + 1] = 1;
  // Others: the log, IDM along their logged paths, or the hosted policy.
  if (host_) {
    host_->step(t, &world_);
  } else {
    for (size_t i = 1; i < scene_.agents.size(); ++i) {
      world_.agents[i].states[t + 1] = scene_.agents[i].states[t + 1];
      world_.agents[i].valid[t + 1] = scene_.agents[i].valid[t + 1];
    }
  }
  if (reactive_) reactive_->step(t, dt, &world_);
  ++t_;
}

ClosedLoopRun ClosedLoopEpisode::finish() {
  if (!done()) throw std::logic_error("closed loop: finish before the horizon");
  const int start = start_, H = o_.horizon_steps;
  ClosedLoopRun run;
  run.ego.assign(world_.agents[0].states.begin() + start, world_.agents[0].states.begin() + start + H + 1);
  for (size_t i = 1; i < world_.agents.size(); ++i) {
    Agent a = world_.agents[i];
    a.states.assign(world_.agents[i].states.begin() + start, world_.agents[i].states.begin() + start + H + 1);
    a.valid.assign(world_.agents[i].valid.begin() + start, world_.agents[i].valid.begin() + start + H + 1);
    run.others.push_back(std::move(a));
  }
  MetricOptions mo = o_.metrics;
  mo.dt = scene_.dt;
  run.metrics = evaluate_scenario(scene_, *map_, start, run.ego, dynamics_, run.others, mo);
  run.ego_dynamics = std::move(dynamics_);
  return run;
}

ClosedLoopRun run_closed_loop(const Scene& scene, Planner& planner, const ClosedLoopOptions& o) {
  ClosedLoopEpisode episode(scene, o);
  planner.reset(scene);
  while (!episode.done()) {
    if (episode.plan_due()) episode.set_plan(planner.plan(episode.planner_input()), planner.name());
    episode.step();
  }
  return episode.finish();
}

std::vector<ClosedLoopRun> run_closed_loop_batch(const std::vector<const Scene*>& scenes, Planner& planner,
                                                 const ClosedLoopOptions& o) {
  std::vector<std::unique_ptr<ClosedLoopEpisode>> episodes;
  for (const Scene* s : scenes) episodes.push_back(std::make_unique<ClosedLoopEpisode>(*s, o));
  planner.reset_batch(scenes);
  auto running = [&] { return std::any_of(episodes.begin(), episodes.end(), [](auto& e) { return !e->done(); }); };
  while (running()) {
    std::vector<PlannerInput> inputs;
    std::vector<int> slots;
    for (size_t i = 0; i < episodes.size(); ++i)
      if (episodes[i]->plan_due()) {
        inputs.push_back(episodes[i]->planner_input());
        slots.push_back(static_cast<int>(i));
      }
    if (!inputs.empty()) {
      std::vector<PlannedTrajectory> plans = planner.plan_batch(inputs, slots);
      for (size_t i = 0; i < slots.size(); ++i) episodes[slots[i]]->set_plan(std::move(plans[i]), planner.name());
    }
    for (auto& e : episodes)
      if (!e->done()) e->step();
  }
  std::vector<ClosedLoopRun> runs;
  for (auto& e : episodes) runs.push_back(e->finish());
  return runs;
}

}  // namespace awm
