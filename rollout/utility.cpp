#include "rollout/utility.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <stdexcept>

#include "core/config_checks.h"
#include "rollout/agent_signals.h"
#include "scenario/comfort.h"

namespace awm {

const char* safety_cost_name(int m) {
  static const char* const names[kNumSafetyCosts] = {"collision", "offroad", "ttc", "direction", "speed", "comfort"};
  return m >= 0 && m < kNumSafetyCosts ? names[m] : "invalid";
}

StepTerms step_terms(const RolloutBatch& batch, const RolloutRecord& rec) {
  StepTerms out;
  out.B = rec.B;
  out.T = rec.T;
  const size_t n = size_t(rec.B) * rec.T;
  out.progress.assign(n, 0.f);
  out.ego_metres.assign(n, 0.f);
  out.expert_metres.assign(n, 0.f);
  out.at_fault.assign(n, 0.f);
  for (auto& c : out.cost) c.assign(n, 0.f);
  const int K = kStepsPerToken * rec.T + 1;
  MapIndexCache own;
  const std::vector<const MapIndex*> maps = map_indices(batch, {}, &own);
  const ComfortBounds bounds;
  for (int b = 0; b < rec.B; ++b) {
    const Scene& scene = *batch.scenes[b];
    const MapIndex& map = *maps[b];
    const Agent& ego = scene.ego();
    const int start = scene.history_steps;
    std::vector<AgentState> ego_states(K);
    for (int k = 0; k < K; ++k) ego_states[k] = rec.state(b, 0, k);
    // Comfort signals over the ego's whole rollout, history in front.
    std::vector<AgentState> with_history(ego.states.begin(), ego.states.begin() + start);
    with_history.insert(with_history.end(), ego_states.begin(), ego_states.end());
    const ComfortSignals sig = comfort_signals(with_history, scene.dt);
    for (int t = 0; t < rec.T; ++t) {
      const size_t i = size_t(b) * rec.T + t;
      out.cost[kCostCollision][i] = rec.ego_collision[i];
      out.at_fault[i] = rec.ego_at_fault[i];
      out.cost[kCostOffroad][i] = rec.ego_offroad[i];
      // Progress against the expert's logged progress over the same step.
      const int s0 = start + kStepsPerToken * t, s1 = s0 + kStepsPerToken;
      double expert = 0.0;
      if (s1 < scene.num_steps && ego.valid[s0] && ego.valid[s1])
        expert = (Vec2(ego.states[s1].x, ego.states[s1].y) - Vec2(ego.states[s0].x, ego.states[s0].y)).norm();
      const double mine = rec.ego_progress[i];
      out.ego_metres[i] = static_cast<float>(mine);
      out.expert_metres[i] = static_cast<float>(expert);
      out.progress[i] = static_cast<float>(expert < 0.5 ? (mine > -0.5 ? 1.0 : 0.0) : std::clamp(mine / expert, 0.0, 1.0));
      double wrong = 0.0, over = 0.0;
      bool uncomfortable = false;
      for (int j = 1; j <= kStepsPerToken; ++j) {
        const int k = kStepsPerToken * t + j;
        const AgentState& now = ego_states[k];
        const AgentState& prev = ego_states[k - 1];
        const LaneMatch lane = map.locate(now.pose(), 0.0);
        if (lane.lane >= 0) {
          const Vec2 dir = unit_from_angle(map.centerlines()[lane.lane].heading_at(lane.s));
          wrong += std::max(0.0, -(Vec2(now.x, now.y) - Vec2(prev.x, prev.y)).dot(dir));
          over += std::max(0.0, now.speed() - scene.map.lanes[lane.lane].speed_limit) / kStepsPerToken;
        }
        const int h = start + k;
        uncomfortable = uncomfortable || !(sig.lon_accel[h] > bounds.min_lon_accel && sig.lon_accel[h] < bounds.max_lon_accel &&
                                           std::abs(sig.lat_accel[h]) < bounds.max_abs_lat_accel &&
                                           std::abs(sig.jerk[h]) < bounds.max_abs_jerk &&
                                           std::abs(sig.lon_jerk[h]) < bounds.max_abs_lon_jerk &&
                                           std::abs(sig.yaw_rate[h]) < bounds.max_abs_yaw_rate &&
                                           std::abs(sig.yaw_accel[h]) < bounds.max_abs_yaw_accel);
      }
      out.cost[kCostDirection][i] = static_cast<float>(std::min(1.0, wrong / 2.0));
      out.cost[kCostSpeed][i] = static_cast<float>(std::min(1.0, over / 2.23));
      out.cost[kCostComfort][i] = uncomfortable ? 1.f : 0.f;
      // TTC from the step's end state at constant velocity.
      const int k_end = kStepsPerToken * (t + 1);
      const AgentState& e = ego_states[k_end];
      if (e.speed() > 5e-3) {
        const OrientedBox eb{{e.x, e.y}, e.heading, ego.length, ego.width};
        bool close = false;
        for (int a = 1; a < rec.N && a < static_cast<int>(scene.agents.size()) && !close; ++a) {
          if (!rec.present[(size_t(b) * rec.N + a) * rec.T + t]) continue;  // gone: no ghost obstacles
          const AgentState& o = rec.state(b, a, k_end);
          const OrientedBox ob{{o.x, o.y}, o.heading, scene.agents[a].length, scene.agents[a].width};
          if (boxes_overlap(eb, ob) || e.pose().inverse_transform(ob.center).x < -0.5 * ego.length) continue;
          // The bound is 0.95 s: 0.1 .. 0.9 s suffice.
          close = std::isfinite(constant_velocity_ttc(eb, {e.vx, e.vy}, ob, {o.vx, o.vy}, 0.9));
        }
        out.cost[kCostTtc][i] = close ? 1.f : 0.f;
      }
    }
  }
  return out;
}

std::vector<float> step_utility(const StepTerms& terms, const UtilityConfig& cfg) {
  const auto w = cfg.cost_weights();
  std::vector<float> u(terms.progress.size());
  for (size_t i = 0; i < u.size(); ++i) {
    double v = cfg.progress_weight * terms.progress[i];
    for (int m = 0; m < kNumSafetyCosts; ++m) v -= w[m] * terms.cost[m][i];
    u[i] = static_cast<float>(v);
  }
  return u;
}

std::vector<float> scene_utility(const StepTerms& terms, const UtilityConfig& cfg) {
  const std::vector<float> u = step_utility(terms, cfg);
  std::vector<float> U(terms.B, 0.f);
  for (int b = 0; b < terms.B; ++b) {
    double acc = 0.0, g = 1.0;
    for (int t = 0; t < terms.T; ++t, g *= cfg.discount) acc += g * u[size_t(b) * terms.T + t];
    U[b] = static_cast<float>(acc);
  }
  return U;
}

std::vector<float> rollout_progress_ratio(const StepTerms& terms) {
  constexpr double kFloor = 2.0;  // m, nuPlan's score_progress_threshold and Plan-R1's progress_threshold
  const size_t n = size_t(terms.B) * terms.T;
  if (terms.ego_metres.size() != n || terms.expert_metres.size() != n)
    throw std::invalid_argument("rollout_progress_ratio: the terms carry no per-step metres (ego_metres, expert_metres)");
  std::vector<float> ratio(terms.B, 1.f);
  for (int b = 0; b < terms.B; ++b) {
    double ego = 0.0, expert = 0.0;
    for (int t = 0; t < terms.T; ++t) {
      ego += terms.at(terms.ego_metres, b, t);
      expert += terms.at(terms.expert_metres, b, t);
    }
    ratio[b] = static_cast<float>(std::min(1.0, std::max(ego, kFloor) / std::max(expert, kFloor)));
  }
  return ratio;
}

void validate(const Planr1RewardOptions& o, const std::string& section) {
  const SectionChecks check(section);
  check.in_range("comfort_weight", o.comfort_weight, 0.0, 1e6);
  check.in_range("ttc_weight", o.ttc_weight, 0.0, 1e6);
  check.in_range("speed_limit_weight", o.speed_limit_weight, 0.0, 1e6);
  check.in_range("progress_weight", o.progress_weight, 0.0, 1e6);
  if (!(o.comfort_weight + o.ttc_weight + o.speed_limit_weight + o.progress_weight > 0.0))
    throw std::invalid_argument(section + ": at least one of the four reward weights must be > 0");
  if (o.progress != "step" && o.progress != "outcome")
    throw std::invalid_argument(section + ".progress must be step or outcome, got '" + o.progress + "'");
  check.in_range("making_progress", o.making_progress, 0.0, 1.0);
}

void planr1_reward(const StepTerms& terms, std::vector<float>* reward, std::vector<float>* mask, bool at_fault_only,
                   const Planr1RewardOptions& o) {
  const size_t n = terms.progress.size();
  reward->assign(n, 0.f);
  mask->assign(n, 1.f);
  const double total = o.comfort_weight + o.ttc_weight + o.speed_limit_weight + o.progress_weight;
  const bool outcome = o.progress == "outcome";
  const std::vector<float> ratio =
      outcome || o.making_progress > 0.0 ? rollout_progress_ratio(terms) : std::vector<float>(terms.B, 1.f);
  for (int b = 0; b < terms.B; ++b) {
    const double making = o.making_progress > 0.0 && ratio[b] < o.making_progress ? 0.0 : 1.0;
    bool ended = false;
    for (int t = 0; t < terms.T; ++t) {
      const size_t i = size_t(b) * terms.T + t;
      if (ended) {
        (*mask)[i] = 0.f;
        continue;
      }
      const double on_road = 1.0 - terms.cost[kCostOffroad][i];
      const double no_collision = 1.0 - (at_fault_only ? terms.at_fault[i] : terms.cost[kCostCollision][i]);
      const double progress = outcome ? ratio[b] : terms.progress[i];
      const double weighted = o.comfort_weight * (1.0 - terms.cost[kCostComfort][i]) +
                              o.ttc_weight * (1.0 - terms.cost[kCostTtc][i]) +
                              o.speed_limit_weight * (1.0 - terms.cost[kCostSpeed][i]) + o.progress_weight * progress;
      (*reward)[i] = static_cast<float>(making * on_road * no_collision * weighted / total);
      ended = on_road < 1.0 || terms.cost[kCostCollision][i] > 0.f;
    }
  }
}

}  // namespace awm
