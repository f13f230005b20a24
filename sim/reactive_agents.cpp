#include "sim/reactive_agents.h"

#include <algorithm>
#include <cmath>

#include "scenario/idm.h"

namespace awm {

namespace {

constexpr double kAheadRange = 80.0;  // m along the path direction in which leaders are looked for
constexpr double kSideRange = 40.0;   // m either side

double idm_accel(double v, double v0, double gap, double v_lead) {
  return std::clamp(idm_acceleration(v, std::max(v0, 0.5), gap, v_lead, 1.5, 2.0, 2.0, 1.5), -6.0, 1.5);
}

AgentState make_state(double x, double y, double h, double v) {
  return {float(x), float(y), float(wrap_angle(h)), float(v * std::cos(h)), float(v * std::sin(h))};
}

}  // namespace

ReactiveAgents::ReactiveAgents(const Scene& log, const MapIndex& map, int start) : log_(log) {
  for (size_t i = 1; i < log.agents.size(); ++i) {
    const Agent& a = log.agents[i];
    if (a.type == AgentType::kVehicle && a.valid[start]) vehicles_.push_back(make(log, map, a, start, static_cast<int>(i)));
  }
}

ReactiveAgents::Vehicle ReactiveAgents::make(const Scene& scene, const MapIndex& map, const Agent& a, int start,
                                             int index) {
  Vehicle r;
  r.index = index;
  std::vector<Vec2> pts;
  double vmax = 0.0;
  for (int t = start; t < scene.num_steps; ++t) {
    if (!a.valid[t]) continue;
    const Vec2 p(a.states[t].x, a.states[t].y);
    if (pts.empty() || (p - pts.back()).norm() > 2.0) pts.push_back(p);  // the lanes' spacing
    vmax = std::max(vmax, a.states[t].speed());
  }
  // Continue straight beyond the log so agents never run out of path.
  const double h = a.states[start].heading;
  const Vec2 last = pts.empty() ? Vec2(a.states[start].x, a.states[start].y) : pts.back();
  const double h_end = pts.size() >= 2 ? (pts.back() - pts[pts.size() - 2]).angle() : h;
  if (pts.empty()) pts.push_back(last);
  for (int k = 1; k <= 20; ++k) pts.push_back(last + unit_from_angle(h_end) * (10.0 * k));
  r.path = Polyline(pts);
  r.v = a.states[start].speed();
  r.v0 = std::max(3.0, vmax);
  // Signalised connectors along the path.
  int previous = -1;
  for (double s = 0.0; !scene.traffic_lights.empty() && s < r.path.length(); s += 2.0) {
    const LaneMatch m = map.locate(r.path.pose_at(s), 0.0);
    if (m.lane < 0 || m.lane == previous) continue;
    previous = m.lane;
    for (size_t k = 0; k < scene.traffic_lights.size(); ++k)
      if (scene.traffic_lights[k].lane == m.lane) r.lights.push_back({std::max(0.0, s - m.s), static_cast<int>(k)});
  }
  return r;
}

void ReactiveAgents::step(int t, double dt, Scene* world_scene) {
  Scene& world = *world_scene;
  if (!vehicles_.empty()) grid_.build(world, t);
  double widest = 0.0;
  for (const Agent& a : world.agents) widest = std::max(widest, double(a.width));
  for (Vehicle& r : vehicles_) {
    const Agent& me = log_.agents[r.index];
    const Pose2 pose = r.path.pose_at(r.s);
    const Vec2 forward = unit_from_angle(pose.heading);
    // Only the stretch of path ahead can hold a leader; a point farther than
    // the lateral tolerance from the stretch's bounding box is farther than
    // that from the stretch, so it needs no projection. The candidates are
    // the agents of the grid cells under that box grown by the widest
    // tolerance, ahead of the vehicle (80 m along, 40 m either side).
    const int first = r.path.segment_at(r.s), last = r.path.segment_at(r.s + 90.0);
    const Box2 stretch = r.path.section_box(first, last);
    const double reach = 0.5 * (me.width + widest) + 0.3;
    near_.clear();
    grid_.query(stretch.lo - Vec2(reach, reach), stretch.hi + Vec2(reach, reach), &near_);
    ahead_.clear();
    for (const int j : near_) {
      if (j == r.index) continue;
      const AgentState& o_state = world.agents[j].states[t];
      const Vec2 d = Vec2(o_state.x, o_state.y) - pose.position();
      const double along = d.dot(forward), across = d.x * forward.y - d.y * forward.x;
      if (along > 0.0 && along <= kAheadRange && std::abs(across) <= kSideRange) ahead_.push_back({along, j});
    }
    // Nearest first. The path's arc length to a leader is at least its
    // distance ahead less its lateral offset, so once a gap is known most
    // agents further on need no projection.
    std::sort(ahead_.begin(), ahead_.end());
    double gap = 1e9, v_lead = 0.0;
    for (const auto& [dx, j] : ahead_) {
      const Agent& other = world.agents[j];
      const double lateral_tolerance = 0.5 * (me.width + other.width) + 0.3;
      if (dx - lateral_tolerance - 0.5 * (me.length + other.length) >= gap) continue;
      const AgentState& o_state = other.states[t];
      if (stretch.farther_than({o_state.x, o_state.y}, lateral_tolerance)) continue;
      const PolylineProjection pr = r.path.project({o_state.x, o_state.y}, first, last);
      if (pr.s <= r.s || std::abs(pr.lateral) > lateral_tolerance) continue;
      const double g = pr.s - r.s - 0.5 * (me.length + other.length);
      if (g < gap) {
        gap = g;
        v_lead = o_state.speed() * std::cos(wrap_angle(o_state.heading - r.path.heading_at(pr.s)));
      }
    }
    for (const auto& [s_light, k_light] : r.lights) {
      if (s_light < r.s + 0.5 * me.length) continue;
      const auto status = static_cast<TrafficLightStatus>(log_.traffic_lights[k_light].status[t]);
      const double stop_gap = s_light - r.s - 0.5 * me.length - 1.0;
      if (status == TrafficLightStatus::kRed || (status == TrafficLightStatus::kYellow && stop_gap > r.v * r.v / 4.0))
        if (stop_gap < gap) {
          gap = stop_gap;
          v_lead = 0.0;
        }
      break;  // only the next signal matters
    }
    const double a = idm_accel(r.v, r.v0, gap, v_lead);
    const double v_new = std::max(0.0, r.v + a * dt);
    r.s += 0.5 * (r.v + v_new) * dt;
    r.v = v_new;
    const Pose2 p = r.path.pose_at(r.s);
    world.agents[r.index].states[t + 1] = make_state(p.x, p.y, p.heading, r.v);
    world.agents[r.index].valid[t + 1] = 1;
  }
}

}  // namespace awm
