#include "sim/open_loop.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include <fmt/format.h>

#include "scenario/map_index.h"

namespace awm {

namespace {

constexpr int kTokens = 16, kSteps = kTokens * kStepsPerToken;

// What one 8 s trajectory of vehicle i does: its first contact's partner
// type (-1: none) and where it first leaves the drivable area.
struct TrajectoryEvents {
  int hit_type = -1;
  OffroadPlace off = OffroadPlace::kNone;
};

// `state(j, k)` is agent j at step k after the history end, `present(j, k)`
// whether it is there.
TrajectoryEvents trajectory_events(const Scene& scene, const MapIndex& map, int i,
                                   const std::function<AgentState(int, int)>& state,
                                   const std::function<bool(int, int)>& present) {
  TrajectoryEvents e;
  const Agent& a = scene.agents[i];
  for (int k = 1; k <= kSteps; ++k) {
    const AgentState s = state(i, k);
    const OrientedBox box{{s.x, s.y}, s.heading, a.length, a.width};
    if (e.off == OffroadPlace::kNone) {
      Vec2 c[4];
      box.corners(c);
      bool out = false;
      for (const Vec2& p : c) out = out || map.distance_outside_drivable(p) > 0.3;
      if (out) {
        const std::vector<LaneMatch> lanes = map.lanes_at(box.center, 2.0);
        const bool junction = std::any_of(lanes.begin(), lanes.end(),
                                          [&](const LaneMatch& m) { return scene.map.lanes[m.lane].is_connector; });
        e.off = lanes.empty() ? OffroadPlace::kAwayFromLanes : junction ? OffroadPlace::kJunction : OffroadPlace::kRoadEdge;
      }
    }
    for (int j = 0; j < static_cast<int>(scene.agents.size()) && e.hit_type < 0; ++j) {
      if (j == i || !present(j, k)) continue;
      const AgentState o = state(j, k);
      const Agent& other = scene.agents[j];
      const OrientedBox ob{{o.x, o.y}, o.heading, other.length, other.width};
      const double rr = box.radius() + ob.radius();
      if ((box.center - ob.center).squared_norm() <= rr * rr && boxes_overlap(box, ob)) e.hit_type = static_cast<int>(other.type);
    }
  }
  return e;
}

bool scored_vehicle(const Scene& scene, const Agent& a) {
  const int h = scene.history_steps;
  return a.type == AgentType::kVehicle && h + kSteps < scene.num_steps && a.valid[h] && a.valid[h + kSteps] &&
         a.states[h].speed() >= 1.0;
}

void add_events(const TrajectoryEvents& e, double weight, OpenLoopFigures* f) {
  if (e.hit_type >= 0) {
    f->collision_rate += weight;
    f->collision_with[e.hit_type] += weight;
  }
  if (e.off != OffroadPlace::kNone) {
    f->offroad_rate += weight;
    f->offroad_at[static_cast<int>(e.off)] += weight;
  }
}

void normalise(double ade, double fde, OpenLoopFigures* f) {
  if (f->vehicles == 0) return;
  const double n = f->vehicles;
  f->min_ade = ade / n;
  f->min_fde = fde / n;
  f->collision_rate /= n;
  f->offroad_rate /= n;
  for (double& r : f->collision_with) r /= n;
  for (double& r : f->offroad_at) r /= n;
}

}  // namespace

const char* offroad_place_name(OffroadPlace p) {
  switch (p) {
    case OffroadPlace::kNone: return "none";
    case OffroadPlace::kRoadEdge: return "road_edge";
    case OffroadPlace::kJunction: return "junction";
    case OffroadPlace::kAwayFromLanes: return "away_from_lanes";
  }
  return "invalid";
}

OpenLoopFigures evaluate_open_loop(TokenPolicy& policy, const TokenVocabulary& vocab,
                                   const std::vector<const Scene*>& scenes, int samples, uint64_t seed) {
  OpenLoopFigures f;
  f.samples = samples;
  double ade = 0.0, fde = 0.0;
  for (const Scene* scene : scenes) {
    const RolloutBatch batch = RolloutBatch::make({scene}, samples);
    const RolloutRecord r = rollout(batch, vocab, policy, policy, kTokens, seed);
    const MapIndex map(scene->map);
    const int h = scene->history_steps;
    for (int i = 0; i < static_cast<int>(scene->agents.size()); ++i) {
      const Agent& a = scene->agents[i];
      if (i >= r.N || !scored_vehicle(*scene, a)) continue;
      double best_ade = 1e18, best_fde = 1e18;
      for (int b = 0; b < r.B; ++b) {
        double sum = 0.0;
        int n = 0;
        for (int k = 1; k <= kSteps; ++k) {
          const AgentState& s = r.state(b, i, k);
          if (!a.valid[h + k]) continue;
          sum += std::hypot(double(s.x) - a.states[h + k].x, double(s.y) - a.states[h + k].y);
          ++n;
        }
        auto state = [&](int j, int k) { return r.state(b, j, k); };
        auto present = [&](int j, int) { return j < r.N && r.alive[size_t(b) * r.N + j] != 0; };
        const TrajectoryEvents e = trajectory_events(*scene, map, i, state, present);
        add_realism_features(*scene, map, i, kSteps, state, present, 1.0 / r.B, &f.realism);
        const AgentState& last = r.state(b, i, kSteps);
        best_ade = std::min(best_ade, sum / std::max(1, n));
        best_fde = std::min(best_fde, std::hypot(double(last.x) - a.states[h + kSteps].x, double(last.y) - a.states[h + kSteps].y));
        add_events(e, 1.0 / r.B, &f);
      }
      ade += best_ade;
      fde += best_fde;
      ++f.vehicles;
    }
  }
  normalise(ade, fde, &f);
  return f;
}

std::array<double, kNumRealismFeatures> realism_divergence(const OpenLoopFigures& a, const OpenLoopFigures& b) {
  std::array<double, kNumRealismFeatures> d{};
  for (int f = 0; f < kNumRealismFeatures; ++f) d[f] = js_divergence(a.realism.features[f], b.realism.features[f]);
  return d;
}

OpenLoopFigures evaluate_logged_open_loop(const std::vector<const Scene*>& scenes) {
  OpenLoopFigures f;
  f.samples = 1;
  for (const Scene* scene : scenes) {
    const MapIndex map(scene->map);
    const int h = scene->history_steps;
    for (int i = 0; i < static_cast<int>(scene->agents.size()); ++i) {
      if (!scored_vehicle(*scene, scene->agents[i])) continue;
      auto state = [&](int j, int k) { return scene->agents[j].states[h + k]; };
      auto present = [&](int j, int k) { return scene->agents[j].valid[h + k] != 0; };
      const TrajectoryEvents e = trajectory_events(*scene, map, i, state, present);
      add_realism_features(*scene, map, i, kSteps, state, present, 1.0, &f.realism);
      add_events(e, 1.0, &f);
      ++f.vehicles;
    }
  }
  normalise(0.0, 0.0, &f);
  return f;
}

}  // namespace awm

namespace awm {

OpenLoopTable open_loop_table(const std::vector<OpenLoopPolicy>& policies, const TokenVocabulary& vocab,
                              const std::vector<const Scene*>& scenes, uint64_t seed) {
  OpenLoopTable t;
  for (const OpenLoopPolicy& p : policies)
    t.models.push_back({p, evaluate_open_loop(*p.policy, vocab, scenes, p.samples, seed)});
  ConstantVelocityTokenPolicy cv(vocab);
  t.models.push_back({{"constant velocity", "constant_velocity", nullptr, 1}, evaluate_open_loop(cv, vocab, scenes, 1, seed)});
  t.logged = evaluate_logged_open_loop(scenes);
  LogReplayTokenPolicy replay(vocab);
  t.logged_tokens = evaluate_open_loop(replay, vocab, scenes, 1, seed);
  std::vector<const Scene*> halves[2];
  for (size_t i = 0; i < scenes.size(); ++i) halves[i % 2].push_back(scenes[i]);
  t.logged_even = evaluate_logged_open_loop(halves[0]);
  t.logged_odd = evaluate_logged_open_loop(halves[1]);
  return t;
}

std::vector<std::string> open_loop_table_lines(const OpenLoopTable& t) {
  // Rates per generated vehicle; collisions split by the first agent hit,
  // off-road by where the vehicle first left the drivable area.
  std::vector<std::string> out;
  out.push_back(fmt::format("{:<34} {:>7} {:>7} | {:>7} {:>7} {:>7} {:>7} {:>7} | {:>7} {:>7} {:>7} {:>7}",
                            "open loop, 8 s", "minADE", "minFDE", "collide", "vehicle", "ped", "cyclist", "object",
                            "offroad", "edge", "junct", "away"));
  std::vector<std::pair<std::string, const OpenLoopFigures*>> rows;
  for (const auto& [p, f] : t.models) rows.push_back({p.name, &f});
  rows.push_back({"log", &t.logged});
  rows.push_back({"log, replayed as tokens", &t.logged_tokens});
  for (const auto& [name, f] : rows)
    out.push_back(fmt::format(
        "{:<34} {:>7.2f} {:>7.2f} | {:>7.3f} {:>7.3f} {:>7.3f} {:>7.3f} {:>7.3f} | {:>7.3f} {:>7.3f} {:>7.3f} {:>7.3f}", name,
        f->min_ade, f->min_fde, f->collision_rate, f->collision_with[0], f->collision_with[1], f->collision_with[2],
        f->collision_with[3], f->offroad_rate, f->offroad_at[1], f->offroad_at[2], f->offroad_at[3]));
  out.push_back(fmt::format("({} vehicles moving at the history end)", t.logged.vehicles));
  // WOSAC-style distribution match against the log on the same scenes.
  out.push_back("");
  out.push_back(fmt::format("{:<34} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}", "realism: JSD to the log", "speed", "accel",
                            "yaw_rate", "nearest", "ttc", "lane_off"));
  std::vector<std::pair<std::string, std::array<double, kNumRealismFeatures>>> divergences;
  for (const auto& [p, f] : t.models) divergences.push_back({p.name, realism_divergence(f, t.logged)});
  divergences.push_back({"log, even vs odd scenes", realism_divergence(t.logged_even, t.logged_odd)});
  for (const auto& [name, d] : divergences)
    out.push_back(fmt::format("{:<34} {:>8.4f} {:>8.4f} {:>8.4f} {:>8.4f} {:>8.4f} {:>8.4f}", name, d[0], d[1], d[2], d[3],
                              d[4], d[5]));
  out.push_back("(Jensen-Shannon divergence of per-step feature histograms, 0 = same distribution, ln 2 = disjoint)");
  return out;
}

std::vector<std::pair<std::string, std::vector<std::pair<std::string, double>>>> open_loop_table_metrics(
    const OpenLoopTable& t) {
  std::vector<std::pair<std::string, std::vector<std::pair<std::string, double>>>> out;
  auto rates = [](const OpenLoopFigures& f) {
    return std::vector<std::pair<std::string, double>>{
        {"min_ade", f.min_ade}, {"min_fde", f.min_fde}, {"collision_rate", f.collision_rate},
        {"collision_vehicle", f.collision_with[0]}, {"collision_pedestrian", f.collision_with[1]},
        {"collision_cyclist", f.collision_with[2]}, {"collision_object", f.collision_with[3]},
        {"offroad_rate", f.offroad_rate}, {"offroad_road_edge", f.offroad_at[1]}, {"offroad_junction", f.offroad_at[2]},
        {"offroad_away", f.offroad_at[3]}, {"vehicles", double(f.vehicles)}};
  };
  for (const auto& [p, f] : t.models) out.push_back({p.event, rates(f)});
  out.push_back({"logged", rates(t.logged)});
  out.push_back({"logged_tokens", rates(t.logged_tokens)});
  auto jsd = [](const std::array<double, kNumRealismFeatures>& d) {
    std::vector<std::pair<std::string, double>> fields;
    for (int f = 0; f < kNumRealismFeatures; ++f)
      fields.emplace_back(std::string("jsd_") + realism_feature_name(static_cast<RealismFeature>(f)), d[f]);
    return fields;
  };
  for (const auto& [p, f] : t.models) out.push_back({"realism_" + p.event, jsd(realism_divergence(f, t.logged))});
  out.push_back({"realism_log_halves", jsd(realism_divergence(t.logged_even, t.logged_odd))});
  return out;
}

}  // namespace awm
