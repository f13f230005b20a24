#include "rollout/token_rollout.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <numeric>
#include <stdexcept>

#include "scenario/idm.h"
#include "rollout/at_fault.h"
#include "core/random.h"

namespace awm {

namespace {

constexpr double kSubstepDt = 0.1;

AgentState to_state(const Pose2& p, const Vec2& v) {
  return {float(p.x), float(p.y), float(p.heading), float(v.x), float(v.y)};
}

}  // namespace

RolloutBatch RolloutBatch::make(const std::vector<const Scene*>& scenes, int samples,
                                const std::vector<std::vector<Role>>& role_tables) {
  std::vector<Branch> branches;
  const size_t tables = std::max<size_t>(1, role_tables.size());
  for (const Scene* s : scenes)
    for (int g = 0; g < samples; ++g)
      for (size_t r = 0; r < tables; ++r)
        branches.push_back({s, g, static_cast<int>(r), role_tables.empty() ? std::vector<Role>{} : role_tables[r]});
  return from_branches(branches);
}

RolloutBatch RolloutBatch::from_branches(const std::vector<Branch>& branches) {
  RolloutBatch b;
  for (const Branch& br : branches) b.N = std::max(b.N, static_cast<int>(br.scene->agents.size()));
  for (const Branch& br : branches) {
    b.scenes.push_back(br.scene);
    b.sample.push_back(br.sample);
    b.branch.push_back(br.branch);
    for (int i = 0; i < b.N; ++i)
      b.roles.push_back(i < static_cast<int>(br.roles.size()) ? br.roles[i] : i == 0 ? Role::kEgo : Role::kBackground);
  }
  b.B = static_cast<int>(b.scenes.size());
  return b;
}

bool RolloutState::place(size_t slot, const Agent& a, int step) {
  type[slot] = a.type;
  if (!a.valid[step]) return false;
  alive[slot] = 1;
  pose[slot] = a.states[step].pose();
  velocity[slot] = {a.states[step].vx, a.states[step].vy};
  return true;
}

double crn_uniform(uint64_t seed, uint64_t scene_seed, int agent, int token_step, int sample) {
  uint64_t s = seed ^ (scene_seed * 0x9E3779B97F4A7C15ull) ^ (uint64_t(agent + 1) * 0xC2B2AE3D27D4EB4Full) ^
               (uint64_t(token_step + 1) * 0x165667B19E3779F9ull) ^ (uint64_t(sample + 1) * 0xD6E8FEB86659FD93ull);
  splitmix64(s);
  return static_cast<double>(splitmix64(s) >> 11) * 0x1.0p-53;
}

namespace {

// The softmax at `temperature` over the top_k largest logits (top_k <= 0:
// all), largest first (ties by index): token order[i] has mass p[i] / z.
struct TopKDistribution {
  std::vector<int> order;
  std::vector<double> p;
  double z = 0.0;

  TopKDistribution(const float* logits, int K, double temperature, int top_k) : order(K) {
    std::iota(order.begin(), order.end(), 0);
    const int k = (top_k <= 0 || top_k > K) ? K : top_k;
    std::partial_sort(order.begin(), order.begin() + k, order.end(),
                      [&](int a, int b) { return logits[a] > logits[b] || (logits[a] == logits[b] && a < b); });
    order.resize(k);
    const double t = std::max(temperature, 1e-6);
    const double top = logits[order[0]] / t;
    p.resize(k);
    for (int i = 0; i < k; ++i) z += (p[i] = std::exp(logits[order[i]] / t - top));
  }
  // The position in `order` the inverse CDF at u picks.
  int pick(double u) const {
    const int k = static_cast<int>(p.size());
    double acc = 0.0;
    const double target = u * z;
    int i = 0;
    for (; i < k - 1; ++i) {
      acc += p[i];
      if (target < acc) break;
    }
    return i;
  }
  double log_prob(int position) const { return std::log(p[position] / z); }
};

// log softmax(logits)[k] at temperature 1.
double full_log_prob(const float* logits, int K, int k) {
  const float top = *std::max_element(logits, logits + K);
  double z = 0.0;
  for (int i = 0; i < K; ++i) z += std::exp(double(logits[i]) - top);
  return double(logits[k]) - top - std::log(z);
}

}  // namespace

int sample_token(const float* logits, int K, double temperature, int top_k, bool greedy, double u, double* log_prob) {
  if (K <= 0) throw std::invalid_argument("sample_token: no logits");
  if (greedy) {  // the first of the largest logits
    const int best = static_cast<int>(std::max_element(logits, logits + K) - logits);
    if (log_prob) *log_prob = full_log_prob(logits, K, best);
    return best;
  }
  const TopKDistribution d(logits, K, temperature, top_k);
  const int pick = d.pick(u);
  if (log_prob) *log_prob = d.log_prob(pick);
  return d.order[pick];
}

int sample_feasible_token(const float* logits, int K, double temperature, int top_k, bool greedy, double u,
                          double u_redraw, const std::function<bool(int)>& feasible, double* log_prob) {
  double plain_lp = 0.0;
  const int plain = sample_token(logits, K, temperature, top_k, greedy, u, &plain_lp);
  if (log_prob) *log_prob = plain_lp;
  if (feasible(plain)) return plain;
  // The distribution the pick came from, then (none of it passing) the
  // whole vocabulary's at the same temperature, its most likely token.
  const bool one_stage = greedy || top_k <= 0 || top_k >= K;
  for (const int stage : {0, 1}) {
    if (stage == 1 && one_stage) break;  // stage 0 was the whole vocabulary already
    const int k = stage == 0 && !one_stage ? top_k : K;
    const bool most_likely = greedy || (stage == 1 && !one_stage);
    const TopKDistribution d(logits, K, greedy ? 1.0 : temperature, k);
    std::vector<uint8_t> ok(d.order.size());
    double mass = 0.0;
    for (size_t i = 0; i < d.order.size(); ++i) {
      if (most_likely && mass > 0.0) break;  // the most likely token that passes
      if ((ok[i] = feasible(d.order[i]))) mass += d.p[i];
    }
    if (mass <= 0.0) continue;
    const double target = u_redraw * mass;
    double acc = 0.0;
    size_t pick = 0;
    for (size_t i = 0; i < d.order.size(); ++i) {
      if (!ok[i]) continue;
      pick = i;
      acc += d.p[i];
      if (most_likely || target < acc) break;
    }
    const int token = d.order[pick];
    if (log_prob) *log_prob = greedy ? full_log_prob(logits, K, token) : d.log_prob(static_cast<int>(pick));
    return token;
  }
  return plain;
}

std::vector<uint8_t> standing_tokens(const std::vector<MotionToken>& tokens) {
  std::vector<uint8_t> stands(tokens.size());
  for (size_t k = 0; k < tokens.size(); ++k)
    stands[k] = std::hypot(tokens[k].end().x, tokens[k].end().y) < kStandingDisplacement;
  return stands;
}

int departing_greedy_token(const float* logits, int K, const uint8_t* stands, int horizon, double* log_prob) {
  if (K <= 0) throw std::invalid_argument("departing_greedy_token: no logits");
  const int best = static_cast<int>(std::max_element(logits, logits + K) - logits);
  int best_moving = -1;
  double z = 0.0, standing = 0.0;
  for (int i = 0; i < K; ++i) {
    const double p = std::exp(double(logits[i]) - logits[best]);
    z += p;
    if (stands[i]) standing += p;
    else if (best_moving < 0 || logits[i] > logits[best_moving]) best_moving = i;
  }
  const bool departs = stands[best] && best_moving >= 0 && std::pow(standing / z, horizon) < 0.5;
  const int pick = departs ? best_moving : best;
  if (log_prob) *log_prob = double(logits[pick]) - logits[best] - std::log(z);
  return pick;
}

void LogReplayTokenPolicy::act(const RolloutState& state, const std::vector<uint8_t>& control, uint64_t,
                               std::vector<int32_t>* tokens, std::vector<float>* log_probs) {
  const RolloutBatch& batch = *state.batch;
  for (int b = 0; b < batch.B; ++b)
    for (int i = 0; i < batch.N; ++i) {
      const size_t slot = size_t(b) * batch.N + i;
      if (!control[slot]) continue;
      const Scene& scene = *batch.scenes[b];
      const int target = state.scene_step + kStepsPerToken;
      const int type = token_type_index(state.type[slot]);
      (*log_probs)[slot] = 0.f;
      if (type < 0 || target >= scene.num_steps || !scene.agents[i].valid[target]) {
        (*tokens)[slot] = -1;  // the agent leaves the scene
        continue;
      }
      (*tokens)[slot] = vocab_.nearest(type, state.pose[slot], scene.agents[i].states[target].pose());
    }
}

void ConstantVelocityTokenPolicy::act(const RolloutState& state, const std::vector<uint8_t>& control, uint64_t,
                                      std::vector<int32_t>* tokens, std::vector<float>* log_probs) {
  for (size_t slot = 0; slot < control.size(); ++slot) {
    if (!control[slot]) continue;
    const int type = token_type_index(state.type[slot]);
    (*log_probs)[slot] = 0.f;
    if (type < 0) {
      (*tokens)[slot] = -1;
      continue;
    }
    const Vec2 v = state.velocity[slot];
    const double h = v.norm() > 0.5 ? v.angle() : state.pose[slot].heading;
    const Pose2 target(state.pose[slot].position() + v * (kStepsPerToken * kSubstepDt), h);
    (*tokens)[slot] = vocab_.nearest(type, state.pose[slot], target);
  }
}

std::vector<const MapIndex*> map_indices(const RolloutBatch& batch, const std::vector<const MapIndex*>& given,
                                         MapIndexCache* own) {
  if (given.size() == size_t(batch.B)) return given;
  own->clear();
  std::vector<const MapIndex*> out(batch.B);
  for (int b = 0; b < batch.B; ++b) {
    auto& m = (*own)[batch.scenes[b]];
    if (!m) m = std::make_unique<MapIndex>(batch.scenes[b]->map);
    out[b] = m.get();
  }
  return out;
}

void IdmTokenPolicy::act(const RolloutState& state, const std::vector<uint8_t>& control, uint64_t,
                         std::vector<int32_t>* tokens, std::vector<float>* log_probs) {
  const RolloutBatch& batch = *state.batch;
  const double horizon = kStepsPerToken * kSubstepDt;
  // The rollout's map indices, else indices for this call only.
  MapIndexCache own;
  const std::vector<const MapIndex*> maps = map_indices(batch, state.maps, &own);
  for (int b = 0; b < batch.B; ++b) {
    const Scene& scene = *batch.scenes[b];
    const MapIndex& map = *maps[b];
    for (int i = 0; i < batch.N; ++i) {
      const size_t slot = size_t(b) * batch.N + i;
      if (!control[slot]) continue;
      (*log_probs)[slot] = 0.f;
      const int type = token_type_index(state.type[slot]);
      if (type < 0) {
        (*tokens)[slot] = -1;
        continue;
      }
      const Pose2& pose = state.pose[slot];
      const double v = state.velocity[slot].norm();
      const LaneMatch m = map.locate(pose, 0.5);
      Pose2 target(pose.position() + state.velocity[slot] * horizon, pose.heading);
      if (m.lane >= 0 && std::abs(m.heading_error) < 0.8) {
        Polyline path = map.path_ahead(pose.position(), m);
        if (path.size() < 2) path = Polyline({pose.position(), pose.transform({50.0, 0.0})});
        double gap = 1e9, v_lead = 0.0;
        const double half_len = 0.5 * scene.agents[i].length;
        for (int j = 0; j < batch.N; ++j) {
          const size_t o = size_t(b) * batch.N + j;
          if (j == i || !state.alive[o]) continue;
          const Vec2 rel = pose.inverse_transform(state.pose[o].position());
          if (rel.x <= 0.0 || rel.x > 60.0 || std::abs(rel.y) > 6.0) continue;
          const PolylineProjection pr = path.project(state.pose[o].position());
          if (std::abs(pr.lateral) > 0.5 * (scene.agents[i].width + scene.agents[j].width) + 0.3) continue;
          const double g = pr.s - half_len - 0.5 * scene.agents[j].length;
          if (g < gap) {
            gap = g;
            v_lead = state.velocity[o].norm();
          }
        }
        const double v0 = std::max(2.0, double(scene.map.lanes[m.lane].speed_limit));
        const double a = std::clamp(idm_acceleration(v, v0, gap, v_lead, 1.5, 2.5, 2.0, 1.5), -6.0, 1.5);
        const double v1 = std::max(0.0, v + a * horizon);
        target = path.pose_at(0.5 * (v + v1) * horizon);
      }
      (*tokens)[slot] = vocab_.nearest(type, pose, target);
    }
  }
}

void transition(const TokenVocabulary& vocab, const std::vector<int32_t>& tokens, RolloutState* state,
                std::vector<AgentState>* substeps) {
  const size_t slots = state->pose.size();
  substeps->resize(slots * kStepsPerToken);
  for (size_t s = 0; s < slots; ++s) {
    const int type = token_type_index(state->type[s]);
    if (state->alive[s] && type >= 0 && tokens[s] < 0) state->alive[s] = 0;  // left the scene
    if (!state->alive[s] || type < 0) {
      for (int j = 0; j < kStepsPerToken; ++j) (*substeps)[s * kStepsPerToken + j] = to_state(state->pose[s], {0.0, 0.0});
      if (type < 0) state->velocity[s] = {0.0, 0.0};
      continue;
    }
    const MotionToken& tok = vocab.tokens[type].at(tokens[s]);
    Pose2 prev = state->pose[s];
    for (int j = 0; j < kStepsPerToken; ++j) {
      const Pose2 p = state->pose[s].compose(tok.poses[j]);
      const Vec2 v = (p.position() - prev.position()) / kSubstepDt;
      (*substeps)[s * kStepsPerToken + j] = to_state(p, v);
      prev = p;
      state->velocity[s] = v;
    }
    state->pose[s] = prev;
    state->last_token[s] = tokens[s];
  }
  ++state->token_step;
  state->scene_step += kStepsPerToken;
}

RolloutRecord rollout(const RolloutBatch& batch, const TokenVocabulary& vocab, TokenPolicy& ego_policy,
                      TokenPolicy& world_policy, int num_tokens, uint64_t seed) {
  const int B = batch.B, N = batch.N, T = num_tokens, K = kStepsPerToken * T + 1;
  const size_t slots = size_t(B) * N;
  RolloutRecord rec;
  rec.B = B;
  rec.N = N;
  rec.T = T;
  rec.branch = batch.branch;
  rec.states.assign(slots * K, AgentState{});
  rec.tokens.assign(slots * T, -1);
  rec.log_probs.assign(slots * T, 0.f);
  rec.alive.assign(slots, 0);
  rec.present.assign(slots * T, 0);
  rec.ego_collision.assign(size_t(B) * T, 0.f);
  rec.ego_at_fault.assign(size_t(B) * T, 0.f);
  rec.ego_offroad.assign(size_t(B) * T, 0.f);
  rec.ego_progress.assign(size_t(B) * T, 0.f);

  RolloutState state;
  state.batch = &batch;
  state.pose.assign(slots, Pose2());
  state.velocity.assign(slots, Vec2());
  state.alive.assign(slots, 0);
  state.type.assign(slots, AgentType::kStatic);
  state.last_token.assign(slots, -1);
  int start = -1;
  for (int b = 0; b < B; ++b) {
    const Scene& scene = *batch.scenes[b];
    const int h = scene.history_steps;
    if (start >= 0 && h != start) throw std::invalid_argument("rollout: scenes of one batch must share history_steps");
    start = h;
    if (h + kStepsPerToken * T >= scene.num_steps)
      throw std::invalid_argument("rollout: scene " + std::to_string(scene.seed) + " is too short for " +
                                  std::to_string(T) + " tokens");
    for (int i = 0; i < N && i < static_cast<int>(scene.agents.size()); ++i) {
      const size_t s = size_t(b) * N + i;
      const Agent& a = scene.agents[i];
      if (!state.place(s, a, h)) continue;
      rec.alive[s] = 1;
      rec.states[s * K] = a.states[h];
    }
  }
  MapIndexCache maps;
  state.maps = map_indices(batch, {}, &maps);
  state.scene_step = start;

  std::vector<uint8_t> ego_ctrl(slots), world_ctrl(slots);
  std::vector<int32_t> ego_tok(slots), world_tok(slots), tokens(slots);
  std::vector<float> ego_lp(slots), world_lp(slots);
  std::vector<AgentState> sub;
  for (int t = 0; t < T; ++t) {
    for (size_t s = 0; s < slots; ++s) {
      const bool movable = state.alive[s] && token_type_index(state.type[s]) >= 0;
      ego_ctrl[s] = movable && batch.roles[s] == Role::kEgo;
      world_ctrl[s] = movable && batch.roles[s] != Role::kEgo;
    }
    std::fill(ego_tok.begin(), ego_tok.end(), -1);
    std::fill(world_tok.begin(), world_tok.end(), -1);
    ego_policy.act(state, ego_ctrl, seed, &ego_tok, &ego_lp);
    world_policy.act(state, world_ctrl, seed, &world_tok, &world_lp);
    std::vector<Pose2> before = state.pose;
    for (size_t s = 0; s < slots; ++s) {
      tokens[s] = ego_ctrl[s] ? ego_tok[s] : world_ctrl[s] ? world_tok[s] : -1;
      rec.tokens[s * T + t] = tokens[s];
      rec.log_probs[s * T + t] = ego_ctrl[s] ? ego_lp[s] : world_ctrl[s] ? world_lp[s] : 0.f;
    }
    const std::vector<uint8_t> alive_before = state.alive;
    transition(vocab, tokens, &state, &sub);
    for (size_t s = 0; s < slots; ++s) {
      for (int j = 0; j < kStepsPerToken; ++j) rec.states[s * K + 1 + kStepsPerToken * t + j] = sub[s * kStepsPerToken + j];
      rec.present[s * T + t] = state.alive[s];
    }
    // Per-step costs of the ego (slot 0 of each rollout).
    for (int b = 0; b < B; ++b) {
      const size_t e = size_t(b) * N;
      if (!alive_before[e]) continue;
      const Scene& scene = *batch.scenes[b];
      const Agent& ego = scene.ego();
      const MapIndex& map = *state.maps[b];
      const Vec2 d = state.pose[e].position() - before[e].position();
      rec.ego_progress[size_t(b) * T + t] = static_cast<float>(d.dot(unit_from_angle(before[e].heading)));
      for (int j = 0; j < kStepsPerToken; ++j) {
        const AgentState& es = sub[e * kStepsPerToken + j];
        const OrientedBox eb{{es.x, es.y}, es.heading, ego.length, ego.width};
        Vec2 c[4];
        eb.corners(c);
        for (const Vec2& p : c)
          if (map.distance_outside_drivable(p) > 0.3) rec.ego_offroad[size_t(b) * T + t] = 1.f;
        for (int i = 1; i < N && i < static_cast<int>(scene.agents.size()); ++i) {
          const size_t s = e + i;
          if (!alive_before[s] || !state.alive[s]) continue;  // absent, or left during this token
          const AgentState& o = sub[s * kStepsPerToken + j];
          const OrientedBox ob{{o.x, o.y}, o.heading, scene.agents[i].length, scene.agents[i].width};
          const double r = eb.radius() + ob.radius();
          if ((eb.center - ob.center).squared_norm() > r * r || !boxes_overlap(eb, ob)) continue;
          rec.ego_collision[size_t(b) * T + t] = 1.f;
          bool at_fault = false;
          classify_collision(map, eb, std::hypot(es.vx, es.vy), ob, scene.agents[i].type, std::hypot(o.vx, o.vy),
                             kCollisionStoppedSpeed, &at_fault);
          if (at_fault) rec.ego_at_fault[size_t(b) * T + t] = 1.f;
        }
      }
    }
  }
  return rec;
}

std::vector<int64_t> RolloutRecord::ego_tokens() const {
  std::vector<int64_t> out(size_t(B) * T);
  for (int b = 0; b < B; ++b)
    for (int t = 0; t < T; ++t) out[size_t(b) * T + t] = tokens[size_t(b) * N * T + t];
  return out;
}

RolloutRecord gather_rollouts(const std::vector<RolloutPick>& picks, int N) {
  if (picks.empty()) throw std::invalid_argument("gather_rollouts: no rollouts picked");
  const int B = static_cast<int>(picks.size()), T = picks.front().record->T, K = kStepsPerToken * T + 1;
  RolloutRecord out;
  out.B = B;
  out.N = N;
  out.T = T;
  out.branch.assign(B, 0);
  out.states.assign(size_t(B) * N * K, AgentState{});
  out.tokens.assign(size_t(B) * N * T, -1);
  out.log_probs.assign(size_t(B) * N * T, 0.f);
  out.alive.assign(size_t(B) * N, 0);
  out.present.assign(size_t(B) * N * T, 0);
  for (auto* v : {&out.ego_collision, &out.ego_at_fault, &out.ego_offroad, &out.ego_progress}) v->assign(size_t(B) * T, 0.f);
  for (int o = 0; o < B; ++o) {
    const RolloutRecord& r = *picks[o].record;
    const int b = picks[o].b;
    if (r.T != T)
      throw std::invalid_argument("gather_rollouts: pick " + std::to_string(o) + " has " + std::to_string(r.T) +
                                  " tokens, the first " + std::to_string(T));
    if (b < 0 || b >= r.B) throw std::invalid_argument("gather_rollouts: pick " + std::to_string(o) + " out of range");
    out.branch[o] = r.branch.empty() ? 0 : r.branch[b];
    for (int i = N; i < r.N; ++i)
      if (r.alive[size_t(b) * r.N + i])
        throw std::invalid_argument("gather_rollouts: pick " + std::to_string(o) + " holds an agent in slot " +
                                    std::to_string(i) + ", beyond the " + std::to_string(N) + " slots gathered");
    for (int i = 0; i < std::min(N, r.N); ++i) {
      const size_t from = size_t(b) * r.N + i, to = size_t(o) * N + i;
      std::copy_n(r.states.begin() + from * K, K, out.states.begin() + to * K);
      std::copy_n(r.tokens.begin() + from * T, T, out.tokens.begin() + to * T);
      std::copy_n(r.log_probs.begin() + from * T, T, out.log_probs.begin() + to * T);
      std::copy_n(r.present.begin() + from * T, T, out.present.begin() + to * T);
      out.alive[to] = r.alive[from];
    }
    for (auto [src, dst] : {std::pair{&r.ego_collision, &out.ego_collision}, std::pair{&r.ego_at_fault, &out.ego_at_fault},
                            std::pair{&r.ego_offroad, &out.ego_offroad}, std::pair{&r.ego_progress, &out.ego_progress}})
      std::copy_n(src->begin() + size_t(b) * T, T, dst->begin() + size_t(o) * T);
  }
  return out;
}

Scene record_scene(const RolloutBatch& batch, const RolloutRecord& record, int b) {
  Scene out = *batch.scenes.at(b);
  const int start = out.history_steps, K = 5 * record.T;
  out.num_steps = std::min(out.num_steps, start + K + 1);
  for (TrafficLight& light : out.traffic_lights) light.status.resize(out.num_steps);
  for (size_t i = 0; i < out.agents.size(); ++i) {
    Agent& a = out.agents[i];
    a.states.resize(out.num_steps);
    a.valid.resize(out.num_steps);
    if (static_cast<int>(i) >= record.N) continue;
    const bool alive = record.alive[size_t(b) * record.N + i];
    for (int k = 0; start + k < out.num_steps; ++k) {
      const bool present = k == 0 || record.present[(size_t(b) * record.N + i) * record.T + (k - 1) / 5];
      a.valid[start + k] = alive && present;
      if (alive && present) a.states[start + k] = record.state(b, static_cast<int>(i), k);
    }
  }
  return out;
}

}  // namespace awm
