#include "planner/token_planner.h"

#include <algorithm>
#include <stdexcept>

#include "core/random.h"
#include "planner/proposal_scorer.h"
#include "planner/speed_smoothing.h"

namespace awm {

namespace {

constexpr int kFollowSteps = 2 * kStepsPerToken;  // the stopping check's slack: one replanning

/// `to` in `from`'s frame: its pose relative to from's, its velocity rotated so.
AgentState relative_state(const AgentState& from, const AgentState& to) {
  const Pose2 p = from.pose().relative(to.pose());
  const Vec2 v = Vec2{to.vx, to.vy}.rotated(-from.heading);
  return {float(p.x), float(p.y), float(p.heading), float(v.x), float(v.y)};
}

/// The inverse of relative_state: `local` in `frame`'s frame, in the world.
AgentState placed_state(const Pose2& frame, const AgentState& local) {
  const Pose2 p = frame.compose(local.pose());
  const Vec2 v = Vec2{local.vx, local.vy}.rotated(frame.heading);
  return {float(p.x), float(p.y), float(p.heading), float(v.x), float(v.y)};
}

/// The acceleration the ego's tracked speed shows over the last step (0 at
/// the first step of a log).
double applied_accel(const PlannerInput& in) {
  const Agent& ego = in.world.ego();
  return in.now > 0 && ego.valid[in.now - 1]
             ? (ego.states[in.now].speed() - ego.states[in.now - 1].speed()) / in.world.dt
             : 0.0;
}

}  // namespace

PlanCandidates plan_candidates(const PlanningOptions& planning, std::shared_ptr<TokenPolicy> sampler) {
  PlanCandidates c;
  c.plan_tokens = planning.plan_tokens;
  c.candidates = planning.candidates;
  c.stopping_check = planning.stopping_check;
  c.braking_forecasts = planning.braking_forecasts;
  c.planned_history = planning.planned_history;
  c.plan_smoothing = planning.plan_smoothing;
  c.sampler = std::move(sampler);
  return c;
}

SamplingOptions candidate_sampling(const PlanningOptions& planning) {
  SamplingOptions s;
  s.top_k = planning.candidate_top_k;
  s.temperature = planning.candidate_temperature;
  s.feasibility = planning.plan_filter;
  return s;
}

SamplingOptions greedy_plan_sampling(const PlanningOptions& planning) {
  SamplingOptions s;
  s.greedy = true;
  s.departure_horizon = planning.departure_horizon;
  s.feasibility = planning.plan_filter;
  return s;
}

SamplingOptions world_plan_sampling(const PlanningOptions& planning) {
  SamplingOptions s = greedy_plan_sampling(planning);
  s.feasibility = planning.world_filter;
  return s;
}

TokenPlanner::TokenPlanner(std::shared_ptr<TokenPolicy> planner, std::shared_ptr<TokenPolicy> world,
                           const TokenVocabulary& vocab, std::string name, int max_agents, int batch_size,
                           PlanCandidates candidates)
    : policy_(std::move(planner)),
      world_(world ? std::move(world) : std::make_shared<ConstantVelocityTokenPolicy>(vocab)),
      vocab_(vocab),
      name_(std::move(name)),
      max_agents_(max_agents),
      batch_size_(std::max(1, batch_size)),
      candidates_(std::move(candidates)),
      rollout_tokens_(candidates_.plan_tokens + 1),
      rollout_states_(rollout_tokens_ * kStepsPerToken + 1) {
  if (candidates_.plan_tokens < 1)
    throw std::invalid_argument("TokenPlanner: plan_tokens must be >= 1, got " +
                                std::to_string(candidates_.plan_tokens));
  if (candidates_.candidates < 1)
    throw std::invalid_argument("TokenPlanner: candidates must be >= 1, got " + std::to_string(candidates_.candidates));
  if (candidates_.candidates > 1 && !candidates_.sampler)
    throw std::invalid_argument("TokenPlanner: " + std::to_string(candidates_.candidates) +
                                " candidates need a sampling policy");
  const int plan_steps = candidates_.plan_tokens * kStepsPerToken;
  if (candidates_.scored() && (candidates_.scored_steps < 1 || candidates_.scored_steps > plan_steps))
    throw std::invalid_argument("TokenPlanner: scored_steps must be in [1, " + std::to_string(plan_steps) +
                                "] (plan_tokens x 5), got " + std::to_string(candidates_.scored_steps));
  if (candidates_.stopping_check && plan_steps < kFollowSteps)
    throw std::invalid_argument("TokenPlanner: the stopping check follows the plan " + std::to_string(kFollowSteps) +
                                " steps: plan_tokens must be >= 2, got " + std::to_string(candidates_.plan_tokens));
  if (candidates_.stop_steps < 0)
    throw std::invalid_argument("TokenPlanner: stop_steps must be >= 0, got " + std::to_string(candidates_.stop_steps));
}

void TokenPlanner::reset_batch(const std::vector<const Scene*>& logs) {
  rolled_.assign(logs.size(), Rollout{});
  executed_.assign(logs.size(), ExecutedPlans{});
  routes_.clear();
  if (candidates_.scored())
    for (const Scene* log : logs) routes_.emplace_back(*log, log->ego().states[log->history_steps].pose());
}

PlannedTrajectory TokenPlanner::plan(const PlannerInput& in) { return plan_batch({in}, {0}).front(); }

Scene TokenPlanner::view(const PlannerInput& in, int t0, int tokens, const ExecutedPlans* executed) const {
  Scene view = in.world;
  const int start = in.world.history_steps;
  Agent& ego = view.agents.front();
  auto tracked_throughout = [&] {
    return std::all_of(ego.valid.begin(), ego.valid.begin() + t0 + 1, [](uint8_t v) { return v != 0; });
  };
  if (executed && start % kStepsPerToken == 0 && t0 > start && tracked_throughout()) {
    // The token intervals since the start, each the relative motion planned
    // there (the tracked one where no plan was recorded), chained from the
    // start and moved rigidly onto the tracked pose at t0.
    std::vector<AgentState> chain(t0 + 1);
    chain[start] = ego.states[start];
    for (int j = start; j < t0; j += kStepsPerToken) {
      const size_t token = j / kStepsPerToken;
      const bool planned = token < executed->recorded.size() && executed->recorded[token];
      for (int m = 1; m <= kStepsPerToken; ++m)
        chain[j + m] = placed_state(chain[j].pose(), planned ? executed->relative[token][m - 1]
                                                            : relative_state(ego.states[j], ego.states[j + m]));
    }
    const Pose2 onto = ego.states[t0].pose().compose(chain[t0].pose().inverse());
    const AgentState tracked = ego.states[t0];
    for (int k = 0; k <= t0; ++k) ego.states[k] = placed_state(onto, k <= start ? ego.states[k] : chain[k]);
    // Never slower than tracked: a tracker lagging a brake leaves the ego
    // faster than planned (docs/models.md, stop 39).
    if (tracked.speed() > ego.states[t0].speed()) ego.states[t0] = tracked;
  }
  view.history_steps = t0;
  view = with_nearest_agents(std::move(view), max_agents_);
  // The planner knows the signals now, not their schedule: they hold their
  // state at t0 through the plan.
  for (TrafficLight& l : view.traffic_lights)
    if (t0 < static_cast<int>(l.status.size())) std::fill(l.status.begin() + t0 + 1, l.status.end(), l.status[t0]);
  // Near the end of the log the plan reaches past it: extend the arrays
  // (nothing valid there, lights holding their last state).
  const int needed = t0 + tokens * kStepsPerToken + 1;
  if (view.num_steps < needed) {
    for (Agent& a : view.agents) {
      a.states.resize(needed, a.states.back());
      a.valid.resize(needed, 0);
    }
    for (TrafficLight& l : view.traffic_lights)
      if (!l.status.empty()) l.status.resize(needed, l.status.back());
    view.num_steps = needed;
  }
  return view;
}

void TokenPlanner::record_executed(const Rollout& r, ExecutedPlans* executed) {
  const size_t token = r.t0 / kStepsPerToken;
  if (executed->recorded.size() <= token) {
    executed->recorded.resize(token + 1, 0);
    executed->relative.resize(token + 1);
  }
  for (int m = 1; m <= kStepsPerToken; ++m) executed->relative[token][m - 1] = relative_state(r.ego[0], r.ego[m]);
  executed->recorded[token] = 1;
}

int TokenPlanner::choose(const PlannerInput& in, const RoutePath& route,
                         const std::vector<std::vector<AgentState>>& sampled, Rollout* r) const {
  const int skip = in.now - r->t0;
  const int steps = candidates_.scored_steps;
  const AgentState& e = in.world.ego().states[in.now];
  const PolylineProjection here = route.line().project({e.x, e.y});
  std::vector<PlannedTrajectory> plans;
  std::vector<double> progress;
  auto add = [&](const std::vector<AgentState>& ego) {
    PlannedTrajectory p;
    p.dt = in.world.dt;
    p.states.assign(ego.begin() + skip + 1, ego.begin() + skip + 1 + steps);
    const AgentState& last = p.states.back();
    progress.push_back(route.line().project({last.x, last.y}).s - here.s);
    plans.push_back(std::move(p));
  };
  add(r->ego);
  for (const auto& c : sampled) add(c);
  const std::vector<ProposalScore> scores = score_proposals(in, plans, progress, steps, 0, candidates_.braking_forecasts);
  const int best = best_proposal(scores);
  const ProposalScore& b = scores[best];
  bool brake_now = b.score <= 0.0 && b.first_infraction < candidates_.emergency_ttc;
  if (!brake_now && !candidates_.stopping_check) {
    if (best > 0) r->ego = sampled[best - 1];
    return best;
  }
  const double decel = -applied_accel(in);
  const PlannedTrajectory brake =
      emergency_brake(route, here.s, here.lateral, e.speed(), rollout_states_ - skip - 1, in.world.dt, decel);
  if (!brake_now) brake_now = must_brake_now(in, route, best == 0 ? r->ego : sampled[best - 1], skip, brake);
  if (brake_now) {
    std::copy(brake.states.begin(), brake.states.end(), r->ego.begin() + skip + 1);
    return -1;
  }
  if (best > 0) r->ego = sampled[best - 1];
  return best;
}

bool TokenPlanner::must_brake_now(const PlannerInput& in, const RoutePath& route, const std::vector<AgentState>& plan,
                                  int skip, const PlannedTrajectory& brake) const {
  // The plan followed for two token steps (one replanning of slack) and
  // braked from there, against the brake from now: at-fault contacts only
  // (score_proposals' stop_steps), over the whole stop.
  const int follow = kFollowSteps;
  PlannedTrajectory late;
  late.dt = in.world.dt;
  late.states.assign(plan.begin() + skip + 1, plan.begin() + skip + 1 + follow);
  const AgentState& last = late.states.back();
  const PolylineProjection from = route.line().project({last.x, last.y});
  const PlannedTrajectory stop =
      emergency_brake(route, from.s, from.lateral, last.speed(), candidates_.stop_steps, in.world.dt);
  late.states.insert(late.states.end(), stop.states.begin(), stop.states.end());
  const std::vector<ProposalScore> s = score_proposals(in, {late, brake}, {0.0, 0.0}, 0, follow + candidates_.stop_steps,
                                                       candidates_.braking_forecasts);
  // Braking now is no worse when it stays clear or meets the agent later.
  return s[0].multiplier <= 0.0 && (s[1].multiplier > 0.0 || s[1].first_infraction >= s[0].first_infraction);
}

std::vector<PlannedTrajectory> TokenPlanner::plan_batch(const std::vector<PlannerInput>& inputs,
                                                        const std::vector<int>& slots) {
  // Roll out from each scene's last token boundary, all scenes whose last
  // rollout does not start there in one batch; the steps up to `now` are
  // already behind the ego.
  std::vector<Scene> views;
  std::vector<size_t> stale;
  for (size_t i = 0; i < inputs.size(); ++i) {
    const PlannerInput& in = inputs[i];
    const int slot = slots[i];
    if (slot >= static_cast<int>(rolled_.size())) rolled_.resize(slot + 1);
    const int t0 = in.now - in.now % kStepsPerToken;
    const Rollout& r = rolled_[slot];
    if (r.world == &in.world && r.seed == in.world.seed && r.t0 == t0) continue;
    ExecutedPlans* executed = nullptr;
    if (candidates_.planned_history) {
      if (slot >= static_cast<int>(executed_.size())) executed_.resize(slot + 1);
      executed = &executed_[slot];
      if (executed->world != &in.world || executed->seed != in.world.seed)
        *executed = ExecutedPlans{&in.world, in.world.seed, {}, {}};
    }
    views.push_back(view(in, t0, rollout_tokens_, executed));
    stale.push_back(i);
  }
  if (!stale.empty()) {
    std::vector<const Scene*> scenes;
    for (const Scene& v : views) scenes.push_back(&v);
    const int boundary = inputs[stale.front()].now - inputs[stale.front()].now % kStepsPerToken;
    RolloutBatch batch = RolloutBatch::make(scenes, 1);
    uint64_t plan_seed = 0;
    if (recording_) {
      plan_seed = derive_seed(recording_->seed, static_cast<uint64_t>(boundary));
      for (int b = 0; b < batch.B; ++b) {
        const auto it = recording_->sample_of_world.find(scenes[b]->seed);
        if (it != recording_->sample_of_world.end()) batch.sample[b] = it->second;
      }
    }
    const RolloutRecord rec = rollout(batch, vocab_, *policy_, *world_, rollout_tokens_, plan_seed);
    const bool record = recording_ && std::find(recording_->token_boundaries.begin(),
                                                recording_->token_boundaries.end(), boundary) !=
                                          recording_->token_boundaries.end();
    // The sampled candidates: rollout b * (K - 1) + c of one batch, random
    // numbers keyed by the token boundary (a pure function of the scene).
    const int sampled = candidates_.candidates - 1;
    RolloutRecord candidates;
    if (sampled > 0) {
      const RolloutBatch many = RolloutBatch::make(scenes, sampled);
      candidates = rollout(many, vocab_, *candidates_.sampler, *world_, rollout_tokens_,
                           derive_seed(0xCA4D1DA7E5ULL, static_cast<uint64_t>(boundary)));
    }
    for (size_t b = 0; b < stale.size(); ++b) {
      const PlannerInput& in = inputs[stale[b]];
      Rollout& r = rolled_[slots[stale[b]]];
      r.world = &in.world;
      r.seed = in.world.seed;
      r.t0 = in.now - in.now % kStepsPerToken;
      r.ego.clear();
      for (int k = 0; k < rollout_states_; ++k) r.ego.push_back(rec.state(int(b), 0, k));
      int chosen = 0;
      if (candidates_.scored()) {
        if (slots[stale[b]] >= static_cast<int>(routes_.size()))
          throw std::logic_error("TokenPlanner: a plan for scene slot " + std::to_string(slots[stale[b]]) +
                                 " before reset_batch gave it a route");
        if (!routes_[slots[stale[b]]].empty()) {
          std::vector<std::vector<AgentState>> drawn(sampled);
          for (int c = 0; c < sampled; ++c)
            for (int k = 0; k < rollout_states_; ++k) drawn[c].push_back(candidates.state(int(b) * sampled + c, 0, k));
          chosen = choose(in, routes_[slots[stale[b]]], drawn, &r);
        }
      }
      if (record && in.now == r.t0) {
        const int agents = std::min<int>(batch.N, static_cast<int>(views[b].agents.size()));
        recording_->plans.push_back(RecordedPlan{in.world.seed, r.t0, std::move(views[b]),
                                                 gather_rollouts({{&rec, int(b)}}, agents), chosen == 0});
      }
      // A rollout made after its boundary (a replanning interval that is
      // no multiple of 5) was not followed from the boundary on: not recorded.
      if (candidates_.planned_history && in.now == r.t0) record_executed(r, &executed_[slots[stale[b]]]);
    }
  }
  std::vector<PlannedTrajectory> out(inputs.size());
  for (size_t i = 0; i < inputs.size(); ++i) {
    const Rollout& r = rolled_[slots[i]];
    const int skip = inputs[i].now - r.t0;
    out[i].dt = inputs[i].world.dt;
    out[i].states.assign(r.ego.begin() + skip + 1, r.ego.begin() + skip + 1 + candidates_.plan_tokens * kStepsPerToken);
    if (candidates_.plan_smoothing > 0.0) {
      const double v0 = inputs[i].world.ego().states[inputs[i].now].speed();
      out[i].states = smooth_speed_along_path(r.ego[skip], out[i].states, v0, applied_accel(inputs[i]), out[i].dt,
                                              candidates_.plan_smoothing);
    }
  }
  return out;
}

}  // namespace awm
