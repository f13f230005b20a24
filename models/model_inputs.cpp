#include "models/model_inputs.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <set>

#include <torch/types.h>

#include "core/geometry.h"
#include "core/random.h"


namespace awm {

namespace {

struct Polygon {
  std::vector<Vec2> points;
  int type = 0;
  float speed = 0.f;
  int route = 0;
};

// Splits a polyline into pieces of kPolygonPoints points sharing their ends.
void add_pieces(const std::vector<Vec2f>& line, int type, float speed, int route, std::vector<Polygon>* out) {
  if (line.size() < 2) return;
  for (size_t begin = 0; begin + 1 < line.size(); begin += kPolygonPoints - 1) {
    Polygon p;
    p.type = type;
    p.speed = speed;
    p.route = route;
    for (size_t i = begin; i < std::min(line.size(), begin + kPolygonPoints); ++i) p.points.push_back(to_vec2(line[i]));
    out->push_back(std::move(p));
  }
}

}  // namespace

std::array<float, kLaneFeatures> lane_features(const LaneFrame& lane) {
  if (!lane.on_lane) return {};
  return {1.f, float(lane.lateral / 2.0), float(lane.heading_error), float(lane.turn_near), float(lane.turn_far)};
}

ModelInputs allocate_inputs(int B, int N, int T, int P) {
  ModelInputs in;
  const auto f = torch::dtype(torch::kFloat32), l = torch::dtype(torch::kInt64), b = torch::dtype(torch::kBool);
  in.agent_pose = torch::zeros({B, N, T, 3}, f);
  in.agent_speed = torch::zeros({B, N, T}, f);
  in.agent_size = torch::zeros({B, N, 2}, f);
  in.agent_type = torch::zeros({B, N}, l);
  in.agent_token = torch::full({B, N, T}, -1, l);
  in.agent_valid = torch::zeros({B, N, T}, b);
  in.agent_signal = torch::zeros({B, N, T}, l);
  in.agent_signal_distance = torch::zeros({B, N, T}, f);
  in.agent_lane = torch::zeros({B, N, T, kLaneFeatures}, f);
  in.role = torch::full({B, N}, static_cast<int64_t>(Role::kBackground), l);
  in.map_points = torch::zeros({B, P, kPolygonPoints, 2}, f);
  in.map_pose = torch::zeros({B, P, 3}, f);
  in.map_type = torch::zeros({B, P}, l);
  in.map_speed = torch::zeros({B, P}, f);
  in.map_route = torch::zeros({B, P}, l);
  in.map_valid = torch::zeros({B, P}, b);
  return in;
}

AgentFieldWriter::AgentFieldWriter(ModelInputs* in)
    : pose_(in->agent_pose.accessor<float, 4>()),
      speed_(in->agent_speed.accessor<float, 3>()),
      size_(in->agent_size.accessor<float, 3>()),
      type_(in->agent_type.accessor<int64_t, 2>()),
      role_(in->role.accessor<int64_t, 2>()),
      token_(in->agent_token.accessor<int64_t, 3>()),
      signal_(in->agent_signal.accessor<int64_t, 3>()),
      signal_distance_(in->agent_signal_distance.accessor<float, 3>()),
      lane_(in->agent_lane.accessor<float, 4>()),
      valid_(in->agent_valid.accessor<bool, 3>()) {}

void AgentFieldWriter::slot(int b, int n, const Agent& agent, Role role) {
  size_[b][n][0] = agent.length;
  size_[b][n][1] = agent.width;
  type_[b][n] = std::max(0, token_type_index(agent.type));
  this->role(b, n, role);
}

void AgentFieldWriter::role(int b, int n, Role role) { role_[b][n] = static_cast<int64_t>(role); }

void AgentFieldWriter::step(int b, int n, int t, const Pose2& pose, double speed, int64_t token,
                            const SignalAhead& signal, const LaneFrame& lane) {
  pose_[b][n][t][0] = float(pose.x);
  pose_[b][n][t][1] = float(pose.y);
  pose_[b][n][t][2] = float(pose.heading);
  speed_[b][n][t] = float(speed);
  token_[b][n][t] = token;
  signal_[b][n][t] = signal.status;
  signal_distance_[b][n][t] = float(signal.distance);
  const std::array<float, kLaneFeatures> f = lane_features(lane);
  for (int k = 0; k < kLaneFeatures; ++k) lane_[b][n][t][k] = f[k];
  valid_[b][n][t] = true;
}

void AgentFieldWriter::logged_steps(int b, int n, const Agent& agent, const TokenizedAgent& log, int first, int end,
                                    const SignalLocator& signals, bool ego) {
  for (int t = first; t < end; ++t) {
    const int k = t * kStepsPerToken;
    if (!agent.valid[k]) continue;
    const Pose2& pose = log.reconstructed[k];
    const auto [signal, lane] = signals.read(pose, k, ego);
    step(b, n, t - first, pose, agent.states[k].speed(), t > 0 ? log.tokens[t - 1] : -1, signal, lane);
  }
}

std::vector<Vec2> route_anchors(const Scene& scene, const Vec2& from, double ahead) {
  std::vector<Vec2> points;
  for (int32_t l : scene.route)
    if (l >= 0 && l < static_cast<int32_t>(scene.map.lanes.size()))
      for (const Vec2f& p : scene.map.lanes[l].centerline) points.push_back(to_vec2(p));
  if (points.empty() || ahead <= 0.0) return {};
  const Polyline route(std::move(points));
  const double start = route.project(from).s, end = std::min(route.length(), start + ahead);
  std::vector<Vec2> anchors{route.point_at(start)};
  for (double s = start + kRouteAnchorSpacing; s <= end + 1e-9; s += kRouteAnchorSpacing) anchors.push_back(route.point_at(s));
  return anchors;
}

void fill_map_inputs(const Scene& scene, int step, const InputOptions& options, int b, ModelInputs* in, int path_end) {
  std::vector<Polygon> polys;
  const std::set<int32_t> route(scene.route.begin(), scene.route.end());
  for (size_t l = 0; l < scene.map.lanes.size(); ++l) {
    const Lane& lane = scene.map.lanes[l];
    const int on_route = route.count(static_cast<int32_t>(l)) ? 1 : 0;
    add_pieces(lane.centerline, lane.is_connector ? 1 : 0, lane.speed_limit, on_route, &polys);
    add_pieces(lane.left_boundary, 2, 0.f, 0, &polys);
    add_pieces(lane.right_boundary, 2, 0.f, 0, &polys);
  }
  for (const Crosswalk& c : scene.map.crosswalks) {
    Polygon p;
    p.type = 3;
    for (const Vec2f& v : c.polygon) p.points.push_back(to_vec2(v));
    if (p.points.size() > static_cast<size_t>(kPolygonPoints)) p.points.resize(kPolygonPoints);
    if (p.points.size() >= 2) polys.push_back(std::move(p));
  }
  for (const Agent& a : scene.agents)
    if (a.type == AgentType::kStatic && a.valid[step]) {
      Polygon p;
      p.type = 4;
      Vec2 c[4];
      a.box_at(step).corners(c);
      p.points.assign(c, c + 4);
      polys.push_back(std::move(p));
    }
  // Nearest polygons (by their nearest point) to the ego, to its route ahead
  // (map_route_ahead) or to its logged path (path_end).
  const Agent& ego = scene.ego();
  std::vector<Vec2> anchors{Vec2(ego.states[step].x, ego.states[step].y)};
  for (const Vec2& a : route_anchors(scene, anchors[0], options.map_route_ahead)) anchors.push_back(a);
  for (int k = step + kStepsPerToken; k <= std::min(path_end, scene.num_steps - 1); k += kStepsPerToken)
    if (ego.valid[k]) anchors.emplace_back(ego.states[k].x, ego.states[k].y);
  std::vector<double> dist(polys.size(), 1e18);
  for (size_t i = 0; i < polys.size(); ++i)
    for (const Vec2& p : polys[i].points)
      for (const Vec2& a : anchors) dist[i] = std::min(dist[i], (p - a).squared_norm());
  std::vector<size_t> order(polys.size());
  std::iota(order.begin(), order.end(), 0);
  const size_t P = std::min<size_t>(polys.size(), static_cast<size_t>(options.max_polygons));
  std::partial_sort(order.begin(), order.begin() + P, order.end(),
                    [&](size_t a, size_t c) { return dist[a] < dist[c] || (dist[a] == dist[c] && a < c); });
  auto points = in->map_points.accessor<float, 4>();
  auto pose = in->map_pose.accessor<float, 3>();
  auto type = in->map_type.accessor<int64_t, 2>();
  auto speed = in->map_speed.accessor<float, 2>();
  auto on_route = in->map_route.accessor<int64_t, 2>();
  auto valid = in->map_valid.accessor<bool, 2>();
  for (size_t k = 0; k < P; ++k) {
    const Polygon& p = polys[order[k]];
    // Frame: the polygon's middle point, heading along the polygon.
    const Vec2 mid = p.points[p.points.size() / 2];
    const Vec2 dir = p.points.back() - p.points.front();
    const Pose2 frame(mid.x, mid.y, dir.norm() > 1e-6 ? dir.angle() : 0.0);
    pose[b][k][0] = float(frame.x);
    pose[b][k][1] = float(frame.y);
    pose[b][k][2] = float(frame.heading);
    for (int j = 0; j < kPolygonPoints; ++j) {
      const Vec2 local = frame.inverse_transform(p.points[std::min<size_t>(j, p.points.size() - 1)]);
      points[b][k][j][0] = float(local.x);
      points[b][k][j][1] = float(local.y);
    }
    type[b][k] = p.type;
    speed[b][k] = p.speed;
    on_route[b][k] = p.route;
    valid[b][k] = true;
  }
}

TokenBatch make_token_batch(const std::vector<const Scene*>& scenes, const TokenVocabulary& vocab,
                            const InputOptions& options) {
  const int B = static_cast<int>(scenes.size());
  int T = 0;
  std::vector<std::vector<int>> slots(B);  // scene agent index per slot
  for (int b = 0; b < B; ++b) {
    T = std::max(T, scenes[b]->num_steps / kStepsPerToken);
    slots[b] = agents_nearest_ego(*scenes[b], options.max_agents);
  }
  int N = 1;
  for (const auto& s : slots) N = std::max<int>(N, static_cast<int>(s.size()));
  TokenBatch batch;
  batch.inputs = allocate_inputs(B, N, T, options.max_polygons);
  batch.target = torch::full({B, N, T}, -1, torch::kInt64);
  batch.is_ego = torch::zeros({B, N}, torch::kBool);
  ModelInputs& in = batch.inputs;
  AgentFieldWriter writer(&in);
  auto target = batch.target.accessor<int64_t, 3>();
  for (int b = 0; b < B; ++b) {
    const Scene& s = *scenes[b];
    const SignalLocator signals(s, kSignalReach);
    batch.is_ego[b][0] = true;
    for (size_t n = 0; n < slots[b].size(); ++n) {
      const Agent& a = s.agents[slots[b][n]];
      writer.slot(b, n, a, n == 0 ? Role::kEgo : Role::kBackground);
      if (token_type_index(a.type) < 0) continue;  // a static ego cannot happen in generated scenes; keep it invalid
      TokenNoise noise = options.token_noise;
      noise.seed = derive_seed(noise.seed, static_cast<uint64_t>(b) * 65536 + n);
      const TokenizedAgent tok = tokenize_agent(vocab, a, 0, noise);
      const int steps = s.num_steps / kStepsPerToken;
      writer.logged_steps(b, n, a, tok, 0, steps, signals, n == 0);
      for (int t = 0; t < std::min<int>(steps, static_cast<int>(tok.tokens.size())); ++t)
        if (a.valid[t * kStepsPerToken]) target[b][n][t] = tok.targets[t];
    }
    fill_map_inputs(s, s.history_steps, options, b, &in, options.map_along_ego_path ? s.num_steps - 1 : -1);
  }
  return batch;
}

void drop_ego_targets_before(TokenBatch* batch, int b, int token_step) {
  const int64_t T = batch->target.size(2);
  if (token_step > 0) batch->target[b][0].slice(0, 0, std::min<int64_t>(token_step, T)).fill_(-1);
}

RolloutInputs::RolloutInputs(const RolloutBatch& batch, const TokenVocabulary& vocab, const InputOptions& options)
    : batch_(batch), vocab_(vocab), options_(options) {}

const std::vector<TokenizedAgent>& RolloutInputs::logs(int b) const {
  const Scene* scene = batch_.scenes[b];
  auto [it, fresh] = logs_.try_emplace(scene);
  if (fresh)
    for (const Agent& a : scene->agents) it->second.push_back(tokenize_agent(vocab_, a, 0, {}, scene->history_steps));
  return it->second;
}

const SignalLocator& RolloutInputs::signals(int b) const {
  const Scene* scene = batch_.scenes[b];
  std::unique_ptr<SignalLocator>& s = signals_[scene];
  if (!s) s = std::make_unique<SignalLocator>(*scene, kSignalReach);
  return *s;
}

int32_t RolloutInputs::entry_token(int b, int n) const {
  const Scene& scene = *batch_.scenes[b];
  const int now = scene.history_steps / kStepsPerToken;
  if (now == 0 || token_type_index(scene.agents[n].type) < 0) return -1;
  const std::vector<int32_t>& tokens = logs(b)[n].tokens;
  return now - 1 < static_cast<int>(tokens.size()) ? tokens[now - 1] : -1;
}

void RolloutInputs::write_slots(AgentFieldWriter* writer) const {
  for (int b = 0; b < batch_.B; ++b) {
    const std::vector<Agent>& agents = batch_.scenes[b]->agents;
    for (int n = 0; n < batch_.N; ++n) {
      Role role = batch_.roles[size_t(b) * batch_.N + n];
      if (role == Role::kAttacker && !options_.sees_attackers) role = Role::kBackground;
      if (n < static_cast<int>(agents.size()))
        writer->slot(b, n, agents[n], role);
      else
        writer->role(b, n, role);
    }
  }
}

void RolloutInputs::write_history(int first, int end, AgentFieldWriter* writer) const {
  write_slots(writer);
  if (end <= first) return;
  for (int b = 0; b < batch_.B; ++b) {
    const std::vector<Agent>& agents = batch_.scenes[b]->agents;
    for (int n = 0; n < batch_.N && n < static_cast<int>(agents.size()); ++n)
      if (token_type_index(agents[n].type) >= 0)
        writer->logged_steps(b, n, agents[n], logs(b)[n], first, end, signals(b), n == 0);
  }
}

void RolloutInputs::fill_map(int scene_step, ModelInputs* in) const {
  std::map<const Scene*, int> first_row;  // a scene's map is built once and copied to its other rollouts
  for (int b = 0; b < batch_.B; ++b) {
    const auto [it, fresh] = first_row.try_emplace(batch_.scenes[b], b);
    if (fresh) {
      fill_map_inputs(*batch_.scenes[b], scene_step, options_, b, in);
      continue;
    }
    for (torch::Tensor* t : {&in->map_points, &in->map_pose, &in->map_type, &in->map_speed, &in->map_route,
                             &in->map_valid})
      (*t)[b].copy_((*t)[it->second]);
  }
}

ModelInputs RolloutInputs::map(int scene_step) const {
  ModelInputs in = allocate_inputs(batch_.B, batch_.N, 1, options_.max_polygons);
  fill_map(scene_step, &in);
  return in;
}

ModelInputs RolloutInputs::history(int first, int end) const {
  ModelInputs in = allocate_inputs(batch_.B, batch_.N, std::max(0, end - first), 0);
  AgentFieldWriter writer(&in);
  write_history(first, end, &writer);
  return in;
}

ModelInputs RolloutInputs::state(const RolloutState& s) const {
  ModelInputs in = allocate_inputs(batch_.B, batch_.N, 1, 0);
  AgentFieldWriter writer(&in);
  write_slots(&writer);
  for (int b = 0; b < batch_.B; ++b) {
    const int agents = static_cast<int>(batch_.scenes[b]->agents.size());
    for (int n = 0; n < batch_.N && n < agents; ++n) {
      const size_t slot = size_t(b) * batch_.N + n;
      if (!s.alive[slot] || token_type_index(s.type[slot]) < 0) continue;
      const int32_t token = s.token_step == 0 ? entry_token(b, n) : s.last_token[slot];
      const auto [signal, lane] = signals(b).read(s.pose[slot], s.scene_step, n == 0);
      writer.step(b, n, 0, s.pose[slot], s.velocity[slot].norm(), token, signal, lane);
    }
  }
  return in;
}

ModelInputs RolloutInputs::record(const RolloutRecord& rec, int reach, int* history_steps) const {
  const int now = batch_.scenes.at(0)->history_steps / kStepsPerToken;
  const int first = std::max(0, now - reach), H = now - first, T = rec.T;
  ModelInputs in = allocate_inputs(batch_.B, batch_.N, H + T, options_.max_polygons);
  fill_map(batch_.scenes[0]->history_steps, &in);
  AgentFieldWriter writer(&in);
  write_history(first, now, &writer);
  const int K = kStepsPerToken * T + 1;
  for (int b = 0; b < batch_.B; ++b) {
    const std::vector<Agent>& agents = batch_.scenes[b]->agents;
    for (int n = 0; n < batch_.N && n < static_cast<int>(agents.size()); ++n) {
      if (token_type_index(agents[n].type) < 0) continue;
      const size_t slot = size_t(b) * batch_.N + n;
      for (int t = 0; t < T; ++t) {
        const bool alive = t == 0 ? rec.alive[slot] : rec.present[slot * T + t - 1];
        if (!alive) break;
        const AgentState& st = rec.states[slot * K + size_t(kStepsPerToken) * t];
        const int32_t token = t == 0 ? entry_token(b, n) : rec.tokens[slot * T + t - 1];
        const int step = batch_.scenes[0]->history_steps + kStepsPerToken * t;
        const auto [signal, lane] = signals(b).read(st.pose(), step, n == 0);
        writer.step(b, n, H + t, st.pose(), st.speed(), token, signal, lane);
      }
    }
  }
  if (history_steps) *history_steps = H;
  return in;
}

torch::Tensor token_speeds(const TokenVocabulary& vocab) {
  int vmax = 1;
  for (const auto& t : vocab.tokens) vmax = std::max<int>(vmax, static_cast<int>(t.size()));
  torch::Tensor speed = torch::zeros({kNumTokenTypes, vmax});
  auto a = speed.accessor<float, 2>();
  for (int ty = 0; ty < kNumTokenTypes; ++ty)
    for (int k = 0; k < vocab.size(ty); ++k) {
      const Pose2& e = vocab.tokens[ty][k].end();
      a[ty][k] = static_cast<float>(std::hypot(e.x, e.y) / kTokenSeconds);
    }
  return speed;
}

}  // namespace awm
