#include "sim/nuplan_metrics.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "scenario/comfort.h"

namespace awm {

namespace {

OrientedBox box_of(const AgentState& s, double length, double width) {
  return {{s.x, s.y}, s.heading, length, width};
}

CollisionClass class_of(AgentType t) {
  switch (t) {
    case AgentType::kVehicle: return CollisionClass::kVehicle;
    case AgentType::kPedestrian:
    case AgentType::kCyclist: return CollisionClass::kVru;
    case AgentType::kStatic: return CollisionClass::kObject;
  }
  return CollisionClass::kObject;
}

}  // namespace

ScenarioMetrics evaluate_scenario(const Scene& scene, const MapIndex& map, int start,
                                  const std::vector<AgentState>& ego, const std::vector<Agent>& others,
                                  const MetricOptions& o) {
  ScenarioMetrics m;
  const int H = static_cast<int>(ego.size());
  const double L = scene.ego().length, W = scene.ego().width;
  if (H < 2) return m;

  // --- collisions (each agent counted once, at its first contact) ---
  std::vector<uint8_t> collided(others.size(), 0);
  std::vector<int> collided_at(others.size(), -1);
  for (int t = 0; t < H; ++t) {
    const OrientedBox eb = box_of(ego[t], L, W);
    const double ego_speed = ego[t].speed();
    for (size_t i = 0; i < others.size(); ++i) {
      const Agent& a = others[i];
      if (collided[i] || t >= static_cast<int>(a.valid.size()) || !a.valid[t]) continue;
      const OrientedBox ab = a.box_at(t);
      const double r = eb.radius() + ab.radius();
      if ((eb.center - ab.center).squared_norm() > r * r || !boxes_overlap(eb, ab)) continue;
      collided[i] = 1;
      collided_at[i] = t;
      CollisionEvent ev;
      ev.step = t;
      ev.agent = static_cast<int>(i);
      ev.cls = class_of(a.type);
      ev.type = classify_collision(map, eb, ego_speed, ab, a.type, a.states[t].speed(), o.collision_stopped_speed,
                                   &ev.at_fault);
      if (ev.at_fault) ++m.at_fault_collisions[static_cast<int>(ev.cls)];
      m.collisions.push_back(ev);
    }
  }
  m.no_at_fault_collisions = 1.0;
  for (int c = 0; c < 3; ++c)
    m.no_at_fault_collisions *= std::max(0.0, 1.0 - double(m.at_fault_collisions[c]) / (o.collision_thresholds[c] + 1));
  const bool any_at_fault = m.at_fault_collisions[0] + m.at_fault_collisions[1] + m.at_fault_collisions[2] > 0;

  // --- drivable area, driving direction, speed limit ---
  std::vector<double> forward(H, 0.0);  // progress along the occupied lane per step
  for (int t = 0; t < H; ++t) {
    const OrientedBox eb = box_of(ego[t], L, W);
    Vec2 c[4];
    eb.corners(c);
    for (const Vec2& p : c) m.max_offroad_m = std::max(m.max_offroad_m, map.distance_outside_drivable(p));
    const LaneMatch lane = map.locate(ego[t].pose(), 0.0);
    if (lane.lane >= 0 && t > 0) {
      // Integrated over the H - 1 intervals, at each interval's end.
      const double over = std::max(0.0, ego[t].speed() - scene.map.lanes[lane.lane].speed_limit);
      m.overspeed_integral += over * o.dt;
      {
        const Vec2 dir = unit_from_angle(map.centerlines()[lane.lane].heading_at(lane.s));
        forward[t] = (Vec2(ego[t].x, ego[t].y) - Vec2(ego[t - 1].x, ego[t - 1].y)).dot(dir);
      }
    }
  }
  m.drivable_area_compliance = m.max_offroad_m > o.drivable_tolerance ? 0.0 : 1.0;
  const int window = std::max(1, static_cast<int>(std::lround(1.0 / o.dt)));
  // As nuPlan: the net (signed) progress along the lane over each 1 s
  // window; the worst backward net progress decides.
  for (int t = 0; t < H; ++t) {
    double net = 0.0;
    for (int k = t; k < std::min(H, t + window); ++k) net += forward[k];
    m.max_wrong_way_m = std::max(m.max_wrong_way_m, -net);
  }
  m.driving_direction_compliance = m.max_wrong_way_m < 2.0 ? 1.0 : m.max_wrong_way_m < 6.0 ? 0.5 : 0.0;
  const double duration = (H - 1) * o.dt;
  m.speed_limit = std::max(0.0, 1.0 - m.overspeed_integral / (o.max_overspeed * duration));

  // --- progress along the expert route ---
  std::vector<Vec2> expert_path;
  const Agent& expert = scene.ego();
  for (int t = start; t < std::min(scene.num_steps, start + H); ++t)
    if (expert.valid[t] && (expert_path.empty() || (Vec2(expert.states[t].x, expert.states[t].y) - expert_path.back()).norm() > 1e-3))
      expert_path.push_back({expert.states[t].x, expert.states[t].y});
  if (expert_path.size() >= 2) {
    const Polyline route(expert_path);
    m.expert_progress_m = route.length();
    const double s0 = route.project({ego.front().x, ego.front().y}).s;
    m.ego_progress_m = std::max(0.0, route.project({ego.back().x, ego.back().y}).s - s0);
  }
  m.progress = std::min(1.0, std::max(m.ego_progress_m, o.progress_floor) / std::max(m.expert_progress_m, o.progress_floor));
  m.making_progress = m.progress >= o.making_progress_ratio ? 1.0 : 0.0;

  // --- time to collision at constant velocity ---
  for (int t = 0; t < H && !any_at_fault; ++t) {
    const double ego_speed = ego[t].speed();
    if (ego_speed <= o.stopped_speed) continue;
    const Pose2 ego_pose = ego[t].pose();
    const OrientedBox eb = box_of(ego[t], L, W);
    const double reach = ego_speed * o.ttc_horizon + eb.radius();
    for (size_t i = 0; i < others.size(); ++i) {
      const Agent& a = others[i];
      if (t >= static_cast<int>(a.valid.size()) || !a.valid[t]) continue;
      if (collided_at[i] >= 0 && t >= collided_at[i]) continue;  // already collided: out of TTC
      const AgentState& s = a.states[t];
      const OrientedBox ab = a.box_at(t);
      const double r = reach + s.speed() * o.ttc_horizon + ab.radius();
      if ((eb.center - ab.center).squared_norm() > r * r || boxes_overlap(eb, ab)) continue;
      // Agents behind the ego do not count (they are the follower's business).
      if (ego_pose.inverse_transform(ab.center).x < -0.5 * L) continue;
      const int n_tau = static_cast<int>(std::lround(o.ttc_horizon / o.ttc_step));
      for (int k = 1; k <= n_tau && k * o.ttc_step < m.min_ttc_s; ++k) {
        const double tau = k * o.ttc_step;
        // Constant speed along each heading, as nuplan-devkit projects.
        OrientedBox ef = eb, af = ab;
        ef.center += unit_from_angle(ego[t].heading) * (ego_speed * tau);
        af.center += unit_from_angle(s.heading) * (s.speed() * tau);
        if (boxes_overlap(ef, af)) {
          m.min_ttc_s = tau;
          break;
        }
      }
    }
  }
  m.ttc = any_at_fault ? 0.0 : (m.min_ttc_s > o.ttc_threshold ? 1.0 : 0.0);
  if (any_at_fault) m.min_ttc_s = 0.0;

  // --- comfort, on the closed-loop trajectory as nuPlan does ---
  m.comfort_bounds = check_comfort(ego, o.dt);
  m.comfort = m.comfort_bounds.comfortable() ? 1.0 : 0.0;

  m.score = m.no_at_fault_collisions * m.drivable_area_compliance * m.driving_direction_compliance * m.making_progress *
            (5.0 * m.progress + 5.0 * m.ttc + 4.0 * m.speed_limit + 2.0 * m.comfort) / 16.0;
  return m;
}

SplitSummary summarize_split(const std::vector<ScenarioResult>& results) {
  SplitSummary s;
  struct Acc {
    double score = 0, col = 0, drv = 0, dir = 0, mk = 0, prog = 0, ttc = 0, spd = 0, cmf = 0;
    int n = 0;
  };
  std::array<Acc, kNumScenarioTypes> acc;
  for (const ScenarioResult& r : results) {
    Acc& a = acc[static_cast<int>(r.type)];
    const ScenarioMetrics& m = r.metrics;
    a.score += m.score;
    a.col += m.no_at_fault_collisions;
    a.drv += m.drivable_area_compliance;
    a.dir += m.driving_direction_compliance;
    a.mk += m.making_progress;
    a.prog += m.progress;
    a.ttc += m.ttc;
    a.spd += m.speed_limit;
    a.cmf += m.comfort;
    ++a.n;
  }
  int types = 0;
  Acc all;
  for (int t = 0; t < kNumScenarioTypes; ++t) {
    const Acc& a = acc[t];
    s.type_count[t] = a.n;
    if (a.n == 0) continue;
    ++types;
    s.type_score[t] = 100.0 * a.score / a.n;
    s.type_mean_score += s.type_score[t];
    all.score += a.score, all.col += a.col, all.drv += a.drv, all.dir += a.dir, all.mk += a.mk;
    all.prog += a.prog, all.ttc += a.ttc, all.spd += a.spd, all.cmf += a.cmf, all.n += a.n;
  }
  s.scenarios = static_cast<int>(results.size());
  if (types > 0) s.type_mean_score /= types;
  if (all.n > 0) {
    const double k = 100.0 / all.n;
    s.score = k * all.score;
    s.no_at_fault_collisions = k * all.col;
    s.drivable_area_compliance = k * all.drv;
    s.driving_direction_compliance = k * all.dir;
    s.making_progress = k * all.mk;
    s.progress = k * all.prog;
    s.ttc = k * all.ttc;
    s.speed_limit = k * all.spd;
    s.comfort = k * all.cmf;
  }
  return s;
}

}  // namespace awm
