#include "rollout/agent_signals.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>

namespace awm {

namespace {


// What the signals need of a scene, built once however many rollouts play it.
struct SceneContext {
  explicit SceneContext(const Scene& s) : map(s.map) {
    std::vector<Vec2> points;
    for (const int32_t l : s.route)
      for (const Vec2f& p : s.map.lanes.at(l).centerline)
        if (points.empty() || (to_vec2(p) - points.back()).norm() > 0.5) points.push_back(to_vec2(p));
    if (points.size() < 2)  // no route: the ego's logged path
      for (int k = s.history_steps; k < s.num_steps; ++k)
        if (s.ego().valid[k]) {
          const Vec2 p(s.ego().states[k].x, s.ego().states[k].y);
          if (points.empty() || (p - points.back()).norm() > 2.0) points.push_back(p);
        }
    if (points.size() >= 2) corridor = Polyline(points);
    for (const Agent& a : s.agents)
      if (a.type == AgentType::kStatic) statics.push_back(&a);
  }
  MapIndex map;
  Polyline corridor;
  std::vector<const Agent*> statics;
};

OrientedBox box_of(const AgentState& s, const Agent& a) { return {{s.x, s.y}, s.heading, a.length, a.width}; }

bool in_lane_ahead(const MapIndex& map, const Pose2& ego, int ego_lane, const Vec2& p, double length) {
  if (ego_lane < 0) return false;
  const LaneMatch m = map.locate(Pose2(p.x, p.y, ego.heading));
  const double ahead = ego.inverse_transform(p).x;
  return m.lane == ego_lane && ahead > 0.0 && ahead <= length;
}

}  // namespace

double constant_velocity_ttc(const OrientedBox& a, const Vec2& va, const OrientedBox& b, const Vec2& vb, double horizon) {
  const int steps = static_cast<int>(std::lround(horizon / 0.1));
  for (int q = 0; q <= steps; ++q) {
    OrientedBox af = a, bf = b;
    af.center += va * (0.1 * q);
    bf.center += vb * (0.1 * q);
    if (boxes_overlap(af, bf)) return 0.1 * q;
  }
  return std::numeric_limits<double>::infinity();
}

AgentSignals agent_signals(const RolloutBatch& batch, const RolloutRecord& rec, const AgentSignalOptions& o) {
  AgentSignals out;
  out.B = rec.B;
  out.N = rec.N;
  out.T = rec.T;
  out.cpa_horizon = o.cpa_horizon;
  const size_t n = size_t(rec.B) * rec.N * rec.T;
  out.valid.assign(n, 0);
  for (std::vector<float>* v : {&out.distance, &out.cpa_time, &out.cpa_distance, &out.ttc, &out.ttc_indicator,
                                &out.collision, &out.blocking, &out.cut_in, &out.kinematic, &out.offroad,
                                &out.static_contact})
    v->assign(n, 0.f);
  std::map<const Scene*, std::unique_ptr<SceneContext>> contexts;
  for (int b = 0; b < rec.B; ++b) {
    const Scene& scene = *batch.scenes[b];
    std::unique_ptr<SceneContext>& ctx = contexts[&scene];
    if (!ctx) ctx = std::make_unique<SceneContext>(scene);
    const Agent& ego = scene.ego();
    const int agents = std::min<int>(rec.N, static_cast<int>(scene.agents.size()));
    for (int t = 0; t < rec.T; ++t) {
      const int k = kStepsPerToken * (t + 1);
      const AgentState& e = rec.state(b, 0, k);
      const Pose2 ego_pose = e.pose();
      const int ego_lane = ctx->map.locate(ego_pose).lane;
      const Pose2 ego_before = rec.state(b, 0, k - kStepsPerToken).pose();
      const int ego_lane_before = ctx->map.locate(ego_before).lane;
      const double ego_s = ctx->corridor.empty() ? 0.0 : ctx->corridor.project(ego_pose.position()).s;
      for (int i = 1; i < agents; ++i) {
        const size_t slot = size_t(b) * rec.N + i;
        const Agent& agent = scene.agents[i];
        const int type = token_type_index(agent.type);
        if (type < 0 || !rec.alive[slot] || !rec.present[slot * rec.T + t]) continue;
        const size_t idx = out.index(b, i, t);
        out.valid[idx] = 1;
        const AgentState& a = rec.state(b, i, k);
        const OrientedBox ab = box_of(a, agent), eb = box_of(e, ego);
        out.distance[idx] = static_cast<float>(box_distance(eb, ab));
        // Closest point of approach of the centres at constant velocity.
        const Vec2 dp(a.x - e.x, a.y - e.y), dv(a.vx - e.vx, a.vy - e.vy);
        const double vv = dv.dot(dv);
        const double t_cpa = vv > 1e-9 ? std::clamp(-dp.dot(dv) / vv, 0.0, o.cpa_horizon) : 0.0;
        out.cpa_time[idx] = static_cast<float>(t_cpa);
        out.cpa_distance[idx] = static_cast<float>(std::max(0.0, (dp + dv * t_cpa).norm() - eb.radius() - ab.radius()));
        const double ttc = constant_velocity_ttc(eb, {e.vx, e.vy}, ab, {a.vx, a.vy}, o.ttc_horizon);
        out.ttc[idx] = static_cast<float>(std::isfinite(ttc) ? ttc : o.ttc_horizon + 1.0);
        out.ttc_indicator[idx] = out.ttc[idx] <= o.ttc_threshold ? 1.f : 0.f;
        for (int q = k - kStepsPerToken + 1; q <= k && out.collision[idx] == 0.f; ++q)
          if (boxes_overlap(box_of(rec.state(b, 0, q), ego), box_of(rec.state(b, i, q), agent))) out.collision[idx] = 1.f;
        if (!ctx->corridor.empty()) {
          const PolylineProjection pr = ctx->corridor.project(ab.center);
          const double ahead = pr.s - ego_s;
          if (ahead > 0.0 && ahead <= o.corridor_length && std::abs(pr.lateral) <= o.corridor_half_width + 0.5 * agent.width)
            out.blocking[idx] = 1.f;
        }
        const AgentState& before = rec.state(b, i, k - kStepsPerToken);
        if (in_lane_ahead(ctx->map, ego_pose, ego_lane, ab.center, o.corridor_length) &&
            !in_lane_ahead(ctx->map, ego_before, ego_lane_before, {before.x, before.y}, o.corridor_length))
          out.cut_in[idx] = 1.f;
        const double accel = std::abs(a.speed() - before.speed()) / kTokenSeconds;
        const double yaw_rate = std::abs(wrap_angle(a.heading - before.heading)) / kTokenSeconds;
        const double excess = std::max(0.0, accel / o.max_accel[type] - 1.0) + std::max(0.0, yaw_rate / o.max_yaw_rate[type] - 1.0);
        out.kinematic[idx] = static_cast<float>(std::min(1.0, excess));
        if (agent.type == AgentType::kVehicle) {
          Vec2 corners[4];
          ab.corners(corners);
          for (const Vec2& c : corners)
            if (ctx->map.distance_outside_drivable(c, 1.0) > o.offroad_tolerance) out.offroad[idx] = 1.f;
        }
        const int scene_step = std::min(scene.num_steps - 1, scene.history_steps + k);
        for (const Agent* s : ctx->statics)
          if (s->valid[scene_step] && boxes_overlap(ab, s->box_at(scene_step))) out.static_contact[idx] = 1.f;
      }
    }
  }
  return out;
}

TrackDeviation& TrackDeviation::operator+=(const TrackDeviation& o) {
  ade += o.ade, fde += o.fde, tracks += o.tracks, spread += o.spread, pairs += o.pairs;
  return *this;
}

TrackDeviation track_deviation(const RolloutBatch& batch, const RolloutRecord& record, const std::vector<int>& rollouts,
                               const std::vector<int>& slots) {
  TrackDeviation d;
  const int K = 5 * record.T;
  for (const int i : slots) {
    if (i >= record.N) continue;
    std::vector<const AgentState*> finals;
    for (const int b : rollouts) {
      const size_t slot = size_t(b) * record.N + i;
      if (!record.alive[slot]) continue;
      const auto present = [&](int k) { return record.present[slot * record.T + (k - 1) / 5] != 0; };
      const Scene& scene = *batch.scenes.at(b);
      const Agent& log = scene.agents.at(i);
      double sum = 0.0, last = 0.0;
      int n = 0;
      for (int k = 1; k <= K && scene.history_steps + k < scene.num_steps; ++k) {
        if (!log.valid[scene.history_steps + k] || !present(k)) continue;
        const AgentState& s = record.state(b, i, k);
        const AgentState& l = log.states[scene.history_steps + k];
        last = std::hypot(double(s.x) - l.x, double(s.y) - l.y);
        sum += last, ++n;
      }
      if (n > 0) d.ade += sum / n, d.fde += last, ++d.tracks;
      if (present(K)) finals.push_back(&record.state(b, i, K));
    }
    for (size_t a = 0; a < finals.size(); ++a)
      for (size_t c = a + 1; c < finals.size(); ++c) {
        d.spread += std::hypot(double(finals[a]->x) - finals[c]->x, double(finals[a]->y) - finals[c]->y);
        ++d.pairs;
      }
  }
  return d;
}

}  // namespace awm
