#include "sim/nuplan_metrics.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>

#include "scenario/comfort.h"
#include "sim/lane_route.h"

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

// no_ego_at_fault_collisions: every agent at its first contact, classified
// as nuPlan does. Fills the collision fields; returns the first contact step
// per agent (-1 for none).
std::vector<int> score_collisions(const MapIndex& map, const std::vector<OrientedBox>& ego_boxes,
                                  const std::vector<AgentState>& ego, const std::vector<Agent>& others,
                                  const MetricOptions& o, ScenarioMetrics* m) {
  const int n = static_cast<int>(ego_boxes.size());
  std::vector<int> collided_at(others.size(), -1);
  for (int t = 0; t < n; ++t) {
    const OrientedBox& eb = ego_boxes[t];
    for (size_t i = 0; i < others.size(); ++i) {
      const Agent& a = others[i];
      if (collided_at[i] >= 0 || t >= static_cast<int>(a.valid.size()) || !a.valid[t]) continue;
      const OrientedBox ab = a.box_at(t);
      const double r = eb.radius() + ab.radius();
      if ((eb.center - ab.center).squared_norm() > r * r || !boxes_overlap(eb, ab)) continue;
      collided_at[i] = t;
      CollisionEvent ev;
      ev.step = t;
      ev.agent = static_cast<int>(i);
      ev.cls = class_of(a.type);
      ev.type = classify_collision(map, eb, ego[t].speed(), ab, a.type, a.states[t].speed(), o.collision_stopped_speed,
                                   &ev.at_fault);
      if (ev.at_fault) ++m->at_fault_collisions[static_cast<int>(ev.cls)];
      m->collisions.push_back(ev);
    }
  }
  m->no_at_fault_collisions = 1.0;
  for (int c = 0; c < 3; ++c)
    m->no_at_fault_collisions *=
        std::max(0.0, 1.0 - double(m->at_fault_collisions[c]) / (o.collision_thresholds[c] + 1));
  return collided_at;
}

// driving_direction_compliance: per sample the progress along the baseline
// of the first route object; 0 off the lanes (keeping the lane and its last
// distance, so a re-entry counts the whole way since), 0 on entering a lane
// and on the sample after (nuPlan resets its previous distance there), 0
// where the projection is exactly 0. The worst sum over n + 1 samples,
// n = horizon / dt, decides.
double worst_wrong_way(const MapIndex& map, const DrivenRoute& route, const std::vector<Vec2>& centres, double dt,
                       double horizon) {
  const int n = static_cast<int>(centres.size());
  std::vector<double> along(n, 0.0);
  int prev_lane = route.empty() || route[0].empty() ? -1 : route[0][0];
  bool have_prev = false;
  double prev_distance = 0.0;
  for (int i = 0; i < n; ++i) {
    if (route[i].empty()) continue;
    const int lane = route[i][0];
    if (prev_lane >= 0 && lane == prev_lane) {
      const double d = map.centerlines()[lane].project(centres[i]).s;
      along[i] = have_prev && d != 0.0 ? d - prev_distance : 0.0;
      prev_distance = d;
      have_prev = true;
    } else {
      have_prev = false;
      prev_lane = lane;
    }
  }
  const int window = static_cast<int>(horizon / dt + 1e-9);
  double worst = 0.0;
  for (int i = 0; i < n; ++i) {
    double sum = 0.0;
    for (int k = std::max(0, i - window); k <= i; ++k) sum += along[k];
    worst = std::min(worst, sum);
  }
  return -worst;
}

// speed_limit_compliance: the limit of the ego's lane, or on connectors the
// highest limit of the lanes leading into and out of any of them; a missing
// (0) limit is no violation. Returns the overspeed per sample.
std::vector<double> overspeed(const MapData& map, const DrivenRoute& route, const std::vector<AgentState>& ego) {
  std::vector<double> over(route.size(), 0.0);
  for (size_t i = 0; i < route.size(); ++i) {
    if (route[i].empty()) continue;
    double limit = 0.0;
    bool missing = false;
    auto take = [&](int lane) {
      const double l = map.lanes[lane].speed_limit;
      missing = missing || l <= 0.0;
      limit = std::max(limit, l);
    };
    if (!map.lanes[route[i][0]].is_connector) {
      take(route[i][0]);
    } else {
      for (int c : route[i]) {
        for (int l : map.lanes[c].predecessors) take(l);
        for (int l : map.lanes[c].successors) take(l);
      }
      missing = missing || limit <= 0.0;
    }
    if (!missing) over[i] = std::max(0.0, ego[i].speed() - limit);
  }
  return over;
}

}  // namespace

ScenarioMetrics evaluate_scenario(const Scene& scene, const MapIndex& map, int start,
                                  const std::vector<AgentState>& ego_states, const EgoDynamics& dynamics,
                                  const std::vector<Agent>& others, const MetricOptions& o) {
  ScenarioMetrics m;
  // The scored samples: all but the final state unless asked (nuPlan).
  const int n = static_cast<int>(ego_states.size()) - (o.score_final_state ? 0 : 1);
  if (n < 1) return m;
  const std::vector<AgentState> ego(ego_states.begin(), ego_states.begin() + n);
  const double L = scene.ego().length, W = scene.ego().width;
  std::vector<OrientedBox> boxes(n);
  std::vector<Vec2> centres(n);
  for (int t = 0; t < n; ++t) {
    boxes[t] = box_of(ego[t], L, W);
    centres[t] = boxes[t].center;
  }

  const std::vector<int> collided_at = score_collisions(map, boxes, ego, others, o, &m);
  const bool any_at_fault = m.at_fault_collisions[0] + m.at_fault_collisions[1] + m.at_fault_collisions[2] > 0;

  // --- drivable area ---
  for (const OrientedBox& eb : boxes) {
    Vec2 c[4];
    eb.corners(c);
    for (const Vec2& p : c) m.max_offroad_m = std::max(m.max_offroad_m, map.distance_outside_drivable(p));
  }
  m.drivable_area_compliance = m.max_offroad_m > o.drivable_tolerance ? 0.0 : 1.0;

  // --- driving direction and speed limit, along the lanes the ego drove ---
  const DrivenRoute route = driven_route(map, centres);
  m.max_wrong_way_m = worst_wrong_way(map, route, centres, o.dt, o.direction_horizon);
  m.driving_direction_compliance = m.max_wrong_way_m < 2.0 ? 1.0 : m.max_wrong_way_m < 6.0 ? 0.5 : 0.0;
  for (double v : overspeed(scene.map, route, ego)) m.overspeed_integral += v * o.dt;
  const double duration = (n - 1) * o.dt;
  if (duration > 0.0) m.speed_limit = std::max(0.0, 1.0 - m.overspeed_integral / (o.max_overspeed * duration));

  // --- progress along the expert's route (its roadblocks' baselines) ---
  std::vector<Vec2> expert;
  const Agent& log = scene.ego();
  for (int t = start; t < std::min(scene.num_steps, start + static_cast<int>(ego_states.size())); ++t)
    if (log.valid[t]) expert.push_back({log.states[t].x, log.states[t].y});
  const RouteRoadblocks roadblocks = route_roadblocks(scene.map, driven_route(map, expert));
  if (roadblocks.empty()) {
    m.progress = 1.0;
  } else {
    for (double d : progress_along_route(map, roadblocks, centres)) m.ego_progress_m += d;
    for (double d : progress_along_route(map, roadblocks, expert)) m.expert_progress_m += d;
    m.progress = m.ego_progress_m < o.min_progress
                     ? 0.0
                     : std::min(1.0, std::max(m.ego_progress_m, o.progress_floor) /
                                         std::max(m.expert_progress_m, o.progress_floor));
  }
  m.making_progress = m.progress >= o.making_progress_ratio ? 1.0 : 0.0;

  // --- time to collision at constant velocity ---
  const int n_tau = static_cast<int>(std::lround(o.ttc_horizon / o.ttc_step));
  for (int t = 0; t < n && !any_at_fault; ++t) {
    const double ego_speed = ego[t].speed();
    if (ego_speed <= o.stopped_speed) continue;
    const OrientedBox& eb = boxes[t];
    // Off the ego's lane (straddling or outside) or in an intersection, nuPlan
    // minds every agent not behind; in its lane only those ahead. Asked only
    // for an agent outside the cone.
    std::optional<bool> wide_cache;
    auto wide = [&] {
      if (!wide_cache) {
        bool w = !corners_share_lane(map, eb);
        if (!w)
          for (const LaneMatch& h : map.lanes_containing(rear_axle(eb))) w = w || scene.map.lanes[h.lane].is_connector;
        wide_cache = w;
      }
      return *wide_cache;
    };
    const double reach = ego_speed * o.ttc_horizon + eb.radius();
    for (size_t i = 0; i < others.size(); ++i) {
      const Agent& a = others[i];
      if (t >= static_cast<int>(a.valid.size()) || !a.valid[t]) continue;
      if (collided_at[i] >= 0 && t >= collided_at[i]) continue;  // collided: out of TTC
      const AgentState& s = a.states[t];
      const OrientedBox ab = a.box_at(t);
      const double r = reach + s.speed() * o.ttc_horizon + ab.radius();
      if ((eb.center - ab.center).squared_norm() > r * r) continue;
      const double angle = angle_from_rear_axle(eb, ab.center);
      if (!(angle < o.ttc_cone || (angle <= o.ttc_behind && wide()))) continue;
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

  // --- comfort, on the recorded closed-loop motion as nuPlan does ---
  const EgoDynamics scored{std::vector<double>(dynamics.accel.begin(), dynamics.accel.begin() + n),
                           std::vector<double>(dynamics.yaw_rate.begin(), dynamics.yaw_rate.begin() + n)};
  m.comfort_bounds = check_comfort(ego, scored, o.dt, o.comfort);
  m.comfort = m.comfort_bounds.comfortable() ? 1.0 : 0.0;

  m.score = m.no_at_fault_collisions * m.drivable_area_compliance * m.driving_direction_compliance * m.making_progress *
            (5.0 * m.progress + 5.0 * m.ttc + 4.0 * m.speed_limit + 2.0 * m.comfort) / 16.0;
  return m;
}

ScenarioMetrics evaluate_scenario(const Scene& scene, const MapIndex& map, int start,
                                  const std::vector<AgentState>& ego, const std::vector<Agent>& others,
                                  const MetricOptions& o) {
  const Agent& log = scene.ego();
  const bool has_before = start > 0 && start - 1 < static_cast<int>(log.valid.size()) && log.valid[start - 1];
  return evaluate_scenario(scene, map, start, ego, dynamics_from_states(ego, o.dt, has_before ? &log.states[start - 1] : nullptr),
                           others, o);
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
  auto means = [](const Acc& a) {
    const double k = 100.0 / a.n;
    return MetricMeans{k * a.score, k * a.col, k * a.drv, k * a.dir, k * a.mk, k * a.prog, k * a.ttc, k * a.spd, k * a.cmf};
  };
  int types = 0;
  Acc all;
  for (int t = 0; t < kNumScenarioTypes; ++t) {
    const Acc& a = acc[t];
    s.type_count[t] = a.n;
    if (a.n == 0) continue;
    ++types;
    s.type_metrics[t] = means(a);
    s.type_mean_score += s.type_metrics[t].score;
    all.score += a.score, all.col += a.col, all.drv += a.drv, all.dir += a.dir, all.mk += a.mk;
    all.prog += a.prog, all.ttc += a.ttc, all.spd += a.spd, all.cmf += a.cmf, all.n += a.n;
  }
  s.scenarios = static_cast<int>(results.size());
  if (types > 0) s.type_mean_score /= types;
  if (all.n > 0) static_cast<MetricMeans&>(s) = means(all);
  return s;
}

}  // namespace awm
