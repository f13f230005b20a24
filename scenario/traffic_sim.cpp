#include "scenario/traffic_sim.h"

#include "scenario/idm.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>

namespace awm {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kLaneChangeCost = 15.0;  // metres-equivalent of one planned lane change

}  // namespace

TrafficSim::TrafficSim(const MapBuilder& map, double dt, uint64_t seed)
    : map_(map), dt_(dt), rng_(seed) {
  const int n = map.num_lanes();
  conflicts_ = map.compute_conflicts();
  conflicts_of_lane_.resize(n);
  for (size_t i = 0; i < conflicts_.size(); ++i) {
    conflicts_of_lane_[conflicts_[i].a].push_back(static_cast<int>(i));
    conflicts_of_lane_[conflicts_[i].b].push_back(static_cast<int>(i));
  }
  curvature_.resize(n);
  for (int l = 0; l < n; ++l) {
    const auto& pts = map.centerline(l).points();
    std::vector<double>& k = curvature_[l];
    k.assign(pts.size(), 0.0);
    for (size_t i = 1; i + 1 < pts.size(); ++i) {
      const Vec2 a = pts[i] - pts[i - 1], b = pts[i + 1] - pts[i];
      const double len = 0.5 * (a.norm() + b.norm());
      if (len > 1e-6) k[i] = std::abs(wrap_angle(b.angle() - a.angle())) / len;
    }
  }
  curvature_rate_.resize(n);
  for (int l = 0; l < n; ++l) {
    const auto& s = map.centerline(l).arc_lengths();
    const std::vector<double>& k = curvature_[l];
    std::vector<double>& dk = curvature_rate_[l];
    dk.assign(k.size(), 0.0);
    for (size_t i = 1; i + 1 < k.size(); ++i)
      if (s[i + 1] - s[i - 1] > 1e-6) dk[i] = std::abs(k[i + 1] - k[i - 1]) / (s[i + 1] - s[i - 1]);
  }
  signal_of_lane_.assign(n, {-1, 0u});
  occupancy_.resize(n);
  static_occupancy_.resize(n);
}

int TrafficSim::new_agent(AgentType type, double length, double width) {
  Agent a;
  a.type = type;
  a.length = static_cast<float>(length);
  a.width = static_cast<float>(width);
  a.states.resize(num_steps_);
  a.valid.assign(num_steps_, 0);
  agents_.push_back(std::move(a));
  return static_cast<int>(agents_.size()) - 1;
}

int TrafficSim::add_vehicle(const VehicleSpec& spec) {
  Vehicle veh;
  veh.spec = spec;
  veh.agent = new_agent(spec.type, spec.length, spec.width);
  veh.s = spec.s;
  veh.v = spec.speed;
  veh.d = veh.d_target = spec.lateral;
  veh.rng = Rng(derive_seed(rng_.next(), static_cast<uint64_t>(veh.agent)));
  veh.path = {spec.lane};
  if (spec.destination >= 0) {
    // Cost-to-go by Dijkstra on the reversed lane graph (successor edges cost
    // the lane length, lateral edges a fixed penalty).
    const int n = map_.num_lanes();
    veh.cost_to_go.assign(n, kInf);
    using Item = std::pair<double, int>;
    std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
    veh.cost_to_go[spec.destination] = 0.0;
    queue.push({0.0, spec.destination});
    while (!queue.empty()) {
      const auto [c, y] = queue.top();
      queue.pop();
      if (c > veh.cost_to_go[y]) continue;
      const Lane& ly = map_.lane(y);
      auto relax = [&](int x, double cost) {
        if (x >= 0 && c + cost < veh.cost_to_go[x]) {
          veh.cost_to_go[x] = c + cost;
          queue.push({c + cost, x});
        }
      };
      for (int x : ly.predecessors) relax(x, lane_length(x));
      if (!ly.is_connector) {
        // x -> y laterally when y is x's neighbour; neighbours are symmetric.
        relax(ly.left, kLaneChangeCost);
        relax(ly.right, kLaneChangeCost);
      }
    }
    plan_route(veh);
  } else {
    wander_path(veh, spec.lane);
  }
  if (veh.agent == 0) ego_visited_.push_back(spec.lane);
  vehicles_.push_back(std::move(veh));
  return vehicles_.back().agent;
}

int TrafficSim::add_pedestrian(const PedestrianSpec& spec) {
  Pedestrian ped;
  ped.spec = spec;
  ped.path = Polyline(spec.path);
  const bool vru_small = spec.type == AgentType::kPedestrian;
  ped.agent = new_agent(spec.type, vru_small ? 0.6 : 1.8, vru_small ? 0.6 : 0.6);
  const auto& pp = ped.path.points();
  const auto& ps = ped.path.arc_lengths();
  ped.s_enter = kInf;
  Vec2 lo{kInf, kInf}, hi{-kInf, -kInf};
  for (const Vec2& p : pp) {
    lo = {std::min(lo.x, p.x), std::min(lo.y, p.y)};
    hi = {std::max(hi.x, p.x), std::max(hi.y, p.y)};
  }
  for (int l = 0; l < map_.num_lanes(); ++l) {
    const auto& lp = map_.centerline(l).points();
    const auto& ls = map_.centerline(l).arc_lengths();
    Vec2 llo{kInf, kInf}, lhi{-kInf, -kInf};
    for (const Vec2& p : lp) {
      llo = {std::min(llo.x, p.x), std::min(llo.y, p.y)};
      lhi = {std::max(lhi.x, p.x), std::max(lhi.y, p.y)};
    }
    if (llo.x > hi.x || lhi.x < lo.x || llo.y > hi.y || lhi.y < lo.y) continue;  // boxes apart
    for (size_t i = 0; i + 1 < pp.size(); ++i)
      for (size_t j = 0; j + 1 < lp.size(); ++j) {
        double t, u;
        if (segment_intersection(pp[i], pp[i + 1], lp[j], lp[j + 1], &t, &u)) {
          Crossing c{l, ls[j] + u * (ls[j + 1] - ls[j]), ps[i] + t * (ps[i + 1] - ps[i])};
          ped.crossings.push_back(c);
          ped.s_enter = std::min(ped.s_enter, c.s_path - 0.5 * map_.lane(l).width);
        }
      }
  }
  pedestrians_.push_back(std::move(ped));
  return pedestrians_.back().agent;
}

int TrafficSim::add_static(const StaticSpec& spec) {
  const int agent = new_agent(spec.type, spec.length, spec.width);
  statics_.push_back({agent, AgentState{static_cast<float>(spec.pose.x), static_cast<float>(spec.pose.y),
                                        static_cast<float>(spec.pose.heading), 0.f, 0.f}});
  // Occupy every lane the box reaches into, with its lateral extent.
  const OrientedBox box{spec.pose.position(), spec.pose.heading, spec.length, spec.width};
  Vec2 corners[4];
  box.corners(corners);
  for (int l = 0; l < map_.num_lanes(); ++l) {
    const Polyline& c = map_.centerline(l);
    const double half_w = 0.5 * map_.lane(l).width;
    double lo = kInf, hi = -kInf, s_lo = kInf, s_hi = -kInf;
    for (const Vec2& p : corners) {
      const PolylineProjection pr = c.project(p);
      lo = std::min(lo, pr.lateral);
      hi = std::max(hi, pr.lateral);
      s_lo = std::min(s_lo, pr.s);
      s_hi = std::max(s_hi, pr.s);
    }
    // Registered on neighbouring lanes too: a vehicle mid lane change spans
    // both, and the lateral test in find_leader decides.
    if (hi < -half_w - 2.0 || lo > half_w + 2.0 || s_hi <= 0.0 || s_lo >= c.length()) continue;
    static_occupancy_[l].push_back({0.5 * (s_lo + s_hi), 0.5 * (s_hi - s_lo), lo, hi, 0.0, -1, true});
  }
  return agent;
}

void TrafficSim::add_signal(const SignalPlan& plan) {
  const int id = static_cast<int>(signals_.size());
  signals_.push_back(plan);
  for (size_t k = 0; k < plan.phase_lanes.size(); ++k)
    for (int lane : plan.phase_lanes[k]) {
      signal_of_lane_[lane].first = id;
      signal_of_lane_[lane].second |= 1u << k;
    }
}

void TrafficSim::add_inflow(int lane, double rate, const DriverProfile& profile, double speed) {
  inflows_.push_back({lane, rate, profile, speed});
}

bool TrafficSim::is_free(int lane, double s, double length, double margin) const {
  auto clear = [&](const std::vector<Occupant>& occ, double shift) {
    for (const Occupant& o : occ)
      if (std::abs(o.s + shift - s) < o.half_length + 0.5 * length + margin) return false;
    return true;
  };
  if (!clear(static_occupancy_[lane], 0.0)) return false;
  for (const Vehicle& veh : vehicles_) {
    if (!veh.active) continue;
    const int l = lane_at(veh);
    const double half = 0.5 * veh.spec.length;
    double pos = kInf;
    if (l == lane) pos = veh.s;
    else if (std::count(map_.lane(lane).successors.begin(), map_.lane(lane).successors.end(), l)) pos = lane_length(lane) + veh.s;
    else if (std::count(map_.lane(lane).predecessors.begin(), map_.lane(lane).predecessors.end(), l)) pos = veh.s - lane_length(l);
    if (pos != kInf && std::abs(pos - s) < half + 0.5 * length + margin) return false;
  }
  return true;
}

TrafficLightStatus TrafficSim::light(int lane) const {
  const auto [plan, phases] = signal_of_lane_[lane];
  if (plan < 0) return TrafficLightStatus::kUnknown;
  return signals_[plan].status(phases, time_);
}

void TrafficSim::wander_path(Vehicle& veh, int from_lane) {
  veh.path = {from_lane};
  veh.path_idx = 0;
  veh.pending_lc = -1;
  veh.wall_at_path_end = false;
  double total = 0.0;
  while (total < 800.0 && veh.path.size() < 64) {
    const auto& succ = map_.lane(veh.path.back()).successors;
    if (succ.empty()) break;
    total += lane_length(veh.path.back());
    int next = succ[veh.rng.uniform_int(0, static_cast<int>(succ.size()) - 1)];
    if (veh.spec.length > 7.0) {
      // Long vehicles avoid tight turns: their boxes would sweep other lanes.
      auto sharpness = [&](int l) { return *std::max_element(curvature_[l].begin(), curvature_[l].end()); };
      for (int c : succ)
        if (sharpness(c) < sharpness(next)) next = c;
    }
    veh.path.push_back(next);
  }
}

void TrafficSim::plan_route(Vehicle& veh) {
  // The path follows the cheapest successors to the destination; a lateral
  // move is pending when changing from the current lane is at least as cheap
  // (within half a metre: ties change early). If no successor leads on, the lane end is a wall.
  const int start = lane_at(veh);
  const std::vector<double>& cost = veh.cost_to_go;
  wander_path(veh, start);
  if (cost[start] == kInf) return;  // destination unreachable: wander
  veh.path = {start};
  auto best_successor = [&](int x, double* c) {
    int best = -1;
    *c = kInf;
    for (int y : map_.lane(x).successors)
      if (lane_length(x) + cost[y] < *c) {
        *c = lane_length(x) + cost[y];
        best = y;
      }
    return best;
  };
  double succ_cost;
  best_successor(start, &succ_cost);
  const Lane& ls = map_.lane(start);
  if (!ls.is_connector)
    for (int nb : {ls.left, ls.right})
      if (nb >= 0 && kLaneChangeCost + cost[nb] <= succ_cost + 0.5 &&
          (veh.pending_lc < 0 || cost[nb] < cost[veh.pending_lc]))
        veh.pending_lc = nb;
  veh.wall_at_path_end = succ_cost == kInf;
  while (veh.path.size() < 64) {
    const int x = veh.path.back();
    if (x == veh.spec.destination) {
      // Past the destination, keep driving along the road.
      Vehicle tail = veh;
      wander_path(tail, x);
      veh.path.insert(veh.path.end(), tail.path.begin() + 1, tail.path.end());
      return;
    }
    double c;
    const int y = best_successor(x, &c);
    if (y < 0 || c == kInf) return;
    veh.path.push_back(y);
  }
}

void TrafficSim::build_occupancy() {
  for (int l = 0; l < map_.num_lanes(); ++l) occupancy_[l] = static_occupancy_[l];
  for (const Vehicle& veh : vehicles_) {
    if (!veh.active) continue;
    const int lane = lane_at(veh);
    const double half_w = 0.5 * veh.spec.width, half_l = 0.5 * veh.spec.length;
    occupancy_[lane].push_back({veh.s, half_l, veh.d - half_w, veh.d + half_w, veh.v, index_of(veh), false});
    // A vehicle that must change lanes and is held up (behind an obstacle or
    // near the end of its lane) shows up in the target lane too, so that
    // drivers there open a gap for it (zipper merge).
    if (veh.pending_lc >= 0) {
      const double to_end = lane_length(lane) - veh.s;
      const bool held_up = (veh.lead_gap < 40.0 && veh.lead_v < 2.0) || (veh.wall_at_path_end && to_end < 60.0);
      const Lane& ln = map_.lane(lane);
      if (held_up && (ln.left == veh.pending_lc || ln.right == veh.pending_lc)) {
        const double s_t = veh.s * lane_length(veh.pending_lc) / std::max(1e-6, lane_length(lane));
        occupancy_[veh.pending_lc].push_back({s_t, half_l, -half_w, half_w, veh.v, index_of(veh), false});
      }
    }
    // Mid lane change the vehicle still covers part of its old lane.
    if (std::abs(veh.d) > 0.5) {
      const Lane& ln = map_.lane(lane);
      const int old = veh.d < 0 ? ln.right : ln.left;
      if (old >= 0) {
        const double shift = veh.d < 0 ? ln.width : -ln.width;
        const double s_old = veh.s * lane_length(old) / std::max(1e-6, lane_length(lane));
        occupancy_[old].push_back({s_old, half_l, veh.d + shift - half_w, veh.d + shift + half_w, veh.v, index_of(veh), false});
      }
    }
  }
  // Pedestrians block the lanes they are about to cross. Crosswalk users
  // block every lane still ahead of them from a few metres before the curb
  // (drivers yield to the whole crossing); jaywalkers only the next lane.
  for (const Pedestrian& ped : pedestrians_) {
    if (!ped.active) continue;
    const bool on_road = ped.s >= ped.s_enter;
    const bool at_crosswalk = ped.spec.at_crosswalk && ped.started && ped.s > ped.s_enter - 4.0;
    const double before = ped.spec.at_crosswalk ? 2.0 : 1.0;
    for (const Crossing& c : ped.crossings) {
      const double half_w = 0.5 * map_.lane(c.lane).width;
      const double ahead = c.s_path - ped.s;  // > 0 while the lane is still ahead
      if (ahead < -(half_w + 0.7)) continue;
      const bool blocks = at_crosswalk ||
                          ahead < half_w + (on_road || ped.v > 0.1 ? before : 0.3);
      if (blocks) occupancy_[c.lane].push_back({c.s_lane, 2.0, -kInf, kInf, 0.0, -1, false});
    }
  }
}

double TrafficSim::idm(const DriverProfile& p, double v, double v0, const Obstacle& lead) const {
  return idm_acceleration(v, v0, lead.gap < kInf ? lead.gap : 1e9, lead.v, p.max_accel, p.comfort_decel, p.min_gap,
                          p.headway);
}

double TrafficSim::desired_speed(const Vehicle& veh) const {
  const DriverProfile& p = veh.spec.profile;
  const int lane = lane_at(veh);
  double v0 = std::min(p.max_speed, p.speed_factor * map_.lane(lane).speed_limit);
  double offset = -veh.s;
  for (size_t k = veh.path_idx; k < veh.path.size() && offset < 80.0; ++k) {
    const int l = veh.path[k];
    if (k > veh.path_idx) {
      const double lim = std::min(p.max_speed, p.speed_factor * map_.lane(l).speed_limit);
      v0 = std::min(v0, std::sqrt(lim * lim + 2.0 * p.comfort_decel * std::max(0.0, offset)));
    }
    const auto& s = map_.centerline(l).arc_lengths();
    const auto& kap = curvature_[l];
    for (size_t i = 0; i < kap.size(); ++i) {
      const double dist = offset + s[i];
      if (dist < -2.0 || kap[i] < 1e-4) continue;
      if (dist > 80.0) break;
      // Lateral acceleration, yaw rate and yaw acceleration v^2 dkappa/ds
      // (nuPlan bounds 4.89 m/s^2, 0.95 rad/s, 1.93 rad/s^2).
      const double dk = curvature_rate_[l][i];
      const double vc2 = std::min({p.max_lat_accel / kap[i], (0.8 / kap[i]) * (0.8 / kap[i]),
                                   dk > 1e-6 ? 1.0 / dk : kInf});
      v0 = std::min(v0, std::sqrt(vc2 + 2.0 * p.comfort_decel * std::max(0.0, dist - 3.0)));
    }
    offset += lane_length(l);
  }
  return v0;
}

double TrafficSim::cached_desired_speed(Vehicle& veh) const {
  if (step_ - veh.v0_step >= 5) {
    veh.v0 = desired_speed(veh);
    veh.v0_step = step_;
  }
  return veh.v0;
}

bool TrafficSim::conflict_threat(const Vehicle& veh, int other_lane, double s_other, double t_clear,
                                 bool zone_only) const {
  const int me = index_of(veh);
  auto threat = [&](const Occupant& o, double dist) {
    if (o.vehicle < 0 || o.vehicle == me || o.is_static) return false;
    if (dist < -(o.half_length + 1.0)) return false;
    if (std::abs(dist) <= o.half_length + 3.0) return true;  // inside the conflict zone
    if (zone_only || o.v < 0.3 || dist > 80.0) return false;
    return dist / o.v < t_clear + veh.spec.profile.gap_acceptance;
  };
  for (const Occupant& o : occupancy_[other_lane])
    if (threat(o, s_other - o.s)) return true;
  // Vehicles still approaching on a predecessor are never inside the zone.
  if (zone_only) return false;
  for (int pred : map_.lane(other_lane).predecessors)
    for (const Occupant& o : occupancy_[pred]) {
      const double dist = lane_length(pred) - o.s + s_other;
      if (dist > o.half_length + 3.0 && threat(o, dist)) return true;
    }
  return false;
}

TrafficSim::Obstacle TrafficSim::find_leader(const Vehicle& veh) const {
  Obstacle best{kInf, 0.0};
  auto wall = [&](double gap) {
    if (gap < best.gap) best = {gap, 0.0};
  };
  const int me = index_of(veh);
  const DriverProfile& p = veh.spec.profile;
  const double half = 0.5 * veh.spec.length;
  const double lo = std::min(veh.d, veh.d_target) - 0.5 * veh.spec.width - 0.3;
  const double hi = std::max(veh.d, veh.d_target) + 0.5 * veh.spec.width + 0.3;
  const double lookahead = std::max(50.0, veh.v * 6.0);
  double offset = -veh.s;
  size_t k = veh.path_idx;
  for (; k < veh.path.size() && offset < lookahead; ++k) {
    const int lane = veh.path[k];
    if (k > veh.path_idx && p.obeys_lights) {
      const TrafficLightStatus st = light(lane);
      const double stop_gap = offset - half - 1.0;
      const bool can_stop = stop_gap > veh.v * veh.v / (2.0 * p.comfort_decel);
      if (st == TrafficLightStatus::kRed || (st == TrafficLightStatus::kYellow && can_stop)) wall(stop_gap);
    }
    for (const Occupant& o : occupancy_[lane]) {
      if (o.vehicle == me) continue;
      const double dist = offset + o.s;
      if (dist <= 0.0 || o.hi < lo || o.lo > hi) continue;
      const double gap = dist - o.half_length - half;
      // Already over a pedestrian crossing: clear it rather than stop on it.
      if (o.vehicle < 0 && !o.is_static && gap < -0.5) continue;
      if (gap < best.gap) best = {gap, o.v};
    }
    // Lanes that fork from the same predecessor overlap near their start.
    if (k > veh.path_idx)
      for (int sibling : map_.lane(veh.path[k - 1]).successors) {
        if (sibling == lane) continue;
        for (const Occupant& o : occupancy_[sibling]) {
          if (o.vehicle == me || o.s - o.half_length > 8.0) continue;
          const double gap = offset + o.s - o.half_length - half;
          if (gap < best.gap) best = {gap, o.v};
        }
      }
    for (int ci : conflicts_of_lane_[lane]) {
      const LaneConflict& c = conflicts_[ci];
      const bool is_a = c.a == lane;
      const bool yields = is_a ? c.a_yields : !c.a_yields;
      const double dc = offset + (is_a ? c.s_a : c.s_b);
      const double stop = dc - half - 3.5;
      if (stop < -0.5 || dc > lookahead) continue;  // committed, or too far to matter
      // Decide only once within braking distance of the stop point.
      if (yields && stop > veh.v * veh.v / (2.0 * p.comfort_decel) + 5.0) continue;
      const double clear = dc + half + 3.0;
      // Time to clear the conflict accelerating from the current speed.
      const double t_clear = (std::sqrt(veh.v * veh.v + 2.0 * p.max_accel * clear) - veh.v) / p.max_accel;
      if (conflict_threat(veh, is_a ? c.b : c.a, is_a ? c.s_b : c.s_a, t_clear, !yields))
        wall(std::max(stop, 0.0));
    }
    offset += lane_length(lane);
  }
  if (veh.wall_at_path_end && k == veh.path.size()) wall(offset - half - 1.0);
  if (veh.stop_wall >= 0.0) wall(veh.stop_wall - veh.odometer - half);
  return best;
}

void TrafficSim::update_nudge(Vehicle& veh) const {
  const double half_w = 0.5 * veh.spec.width;
  double target = 0.0;
  double offset = -veh.s;
  for (size_t k = veh.path_idx; k < veh.path.size() && offset < 45.0; ++k) {
    const int lane = veh.path[k];
    for (const Occupant& o : static_occupancy_[lane]) {
      const double dist = offset + o.s;
      if (dist < -(o.half_length + veh.spec.length) || dist > 45.0) continue;
      const double need = (o.lo + o.hi) < 0 ? o.hi + half_w + 0.5 : o.lo - half_w - 0.5;
      if (std::abs(need) > 1.6) continue;  // too far out: blocked, brake instead
      if (std::abs(need) > std::abs(target)) target = need;
    }
    offset += lane_length(lane);
  }
  veh.d_target = target;
}

bool TrafficSim::lane_change_safe(const Vehicle& veh, int target, double* gain) const {
  const int me = index_of(veh);
  const int cur = lane_at(veh);
  const double s_t = veh.s * lane_length(target) / std::max(1e-6, lane_length(cur));
  const double half = 0.5 * veh.spec.length;
  Obstacle lead{kInf, 0.0};
  double follow_gap = kInf;
  int follower = -1;
  auto scan = [&](int lane, double shift) {
    for (const Occupant& o : occupancy_[lane]) {
      if (o.vehicle == me) continue;
      const double rel = o.s + shift - s_t;
      const double gap = std::abs(rel) - o.half_length - half;
      if (rel >= 0.0 && gap < lead.gap) lead = {gap, o.v};
      if (rel < 0.0 && gap < follow_gap) {
        follow_gap = gap;
        follower = o.vehicle;
      }
    }
  };
  scan(target, 0.0);
  for (int y : map_.lane(target).successors) scan(y, lane_length(target));
  for (int x : map_.lane(target).predecessors) scan(x, -lane_length(x));
  if (lead.gap < 2.0 || follow_gap < 2.0) return false;
  double follower_gain = 0.0;
  if (follower >= 0) {
    const Vehicle& f = vehicles_[follower];
    if (follow_gap < 2.0 + 0.6 * f.v) return false;
    const double a_after = idm(f.spec.profile, f.v, desired_speed(f), {follow_gap, veh.v});
    if (a_after < -f.spec.profile.safe_decel || a_after < -veh.spec.profile.safe_decel) return false;
    follower_gain = a_after - f.last_idm;
  }
  if (gain) {
    const double a_new = idm(veh.spec.profile, veh.v, desired_speed(veh), lead);
    *gain = a_new - veh.last_idm + veh.spec.profile.politeness * follower_gain;
  }
  return true;
}

void TrafficSim::execute_lane_change(Vehicle& veh, int target) {
  const int cur = lane_at(veh);
  const Lane& lc = map_.lane(cur);
  veh.s *= lane_length(target) / std::max(1e-6, lane_length(cur));
  veh.d += lc.left == target ? -lc.width : lc.width;
  veh.path = {target};
  veh.path_idx = 0;
  if (veh.spec.destination >= 0) plan_route(veh);
  else wander_path(veh, target);
  if (veh.agent == 0) ego_visited_.push_back(target);
}

void TrafficSim::consider_lane_change(Vehicle& veh) {
  const int cur = lane_at(veh);
  const Lane& lc = map_.lane(cur);
  if (lc.is_connector || veh.v < 3.0 || std::abs(veh.d - veh.d_target) > 0.3) return;
  if (lane_length(cur) - veh.s < 20.0) return;
  int best = -1;
  double best_gain = veh.spec.profile.lc_threshold;
  for (int side : {lc.left, lc.right}) {
    if (side < 0) continue;
    double gain = 0.0;
    if (!lane_change_safe(veh, side, &gain)) continue;
    if (side == lc.right) gain += 0.1;  // keep-right bias
    if (gain > best_gain) {
      best_gain = gain;
      best = side;
    }
  }
  if (best >= 0) execute_lane_change(veh, best);
}

void TrafficSim::step_vehicle(Vehicle& veh) {
  const DriverProfile& p = veh.spec.profile;
  const int cur = lane_at(veh);
  const Lane& lc = map_.lane(cur);
  if (veh.pending_lc >= 0) {
    const bool adjacent = lc.left == veh.pending_lc || lc.right == veh.pending_lc;
    if (adjacent && time_ >= veh.spec.lane_change_after && std::abs(veh.d) < 0.2 &&
        std::abs(veh.d_dot) < 0.1 && veh.v > 2.0 && lane_change_safe(veh, veh.pending_lc, nullptr))
      execute_lane_change(veh, veh.pending_lc);
  } else if (p.lane_changes && veh.spec.type == AgentType::kVehicle && (step_ + index_of(veh)) % 10 == 0) {
    // Discretionary (MOBIL) changes; a vehicle with a destination replans
    // afterwards, e.g. back into its lane after overtaking.
    consider_lane_change(veh);
  }
  if (veh.spec.can_nudge) update_nudge(veh);
  if (veh.spec.stop_time >= 0.0 && time_ >= veh.spec.stop_time) {
    if (veh.stop_wall < 0.0 && time_ < veh.spec.stop_time + veh.spec.stop_duration)
      veh.stop_wall = veh.odometer + 0.5 * veh.spec.length + 2.0 + veh.v * veh.v / (2.0 * veh.spec.stop_decel);
    if (time_ >= veh.spec.stop_time + veh.spec.stop_duration) veh.stop_wall = -1.0;
  }

  const Obstacle lead = find_leader(veh);
  veh.lead_gap = lead.gap;
  veh.lead_v = lead.v;
  const double a_idm = idm(p, veh.v, cached_desired_speed(veh), lead);
  veh.last_idm = a_idm;
  double a_cmd = std::clamp(a_idm, -p.max_decel, p.max_accel);
  // Ease into a stop (braking fades with speed) instead of a jolt at v = 0.
  if (a_cmd < 0.0 && veh.v < 2.0) a_cmd = std::max(a_cmd, -std::max(0.3, veh.v / 0.6));
  const bool emergency = a_cmd < -p.comfort_decel - 1.0;
  const double da = (emergency ? p.max_emergency_jerk : p.max_jerk) * dt_;
  veh.a = std::clamp(a_cmd, veh.a - da, veh.a + da);
  double v_new = veh.v + veh.a * dt_;
  if (v_new < 0.0) {
    v_new = 0.0;
    veh.a = std::max(veh.a, 0.0);
  }
  const double ds = 0.5 * (veh.v + v_new) * dt_;
  veh.v = v_new;

  const double d_ddot = std::clamp(0.6 * (veh.d_target - veh.d) - 1.6 * veh.d_dot, -0.8, 0.8);
  // Lateral speed bounded by forward speed: the heading offset stays < 12 deg.
  const double d_dot_max = std::min(1.2, 0.2 * veh.v + 0.05);
  veh.d_dot = std::clamp(veh.d_dot + d_ddot * dt_, -d_dot_max, d_dot_max);
  veh.d += veh.d_dot * dt_;

  veh.s += ds;
  veh.odometer += ds;
  while (veh.s > lane_length(lane_at(veh))) {
    veh.s -= lane_length(lane_at(veh));
    if (veh.path_idx + 1 >= veh.path.size()) {
      veh.active = false;  // drove off the map
      return;
    }
    ++veh.path_idx;
    if (veh.agent == 0) ego_visited_.push_back(lane_at(veh));
    if (veh.spec.destination >= 0) plan_route(veh);
  }
}

void TrafficSim::step_pedestrian(Pedestrian& ped) {
  if (!ped.started) {
    if (ped.triggered_at < 0.0) {
      bool go = time_ >= ped.spec.start_time;
      if (ped.spec.trigger_ego_distance > 0.0 && !vehicles_.empty()) {
        const AgentState& e = agents_[0].states[step_];
        go = go && (Vec2(e.x, e.y) - ped.path.point_at(ped.s)).norm() < ped.spec.trigger_ego_distance;
      }
      if (go) ped.triggered_at = time_;
    }
    if (ped.triggered_at < 0.0 || time_ < ped.triggered_at + ped.spec.delay) return;
    ped.started = true;
  }
  double v = ped.spec.speed;
  // A cautious walker waits at the curb for a 5 s gap in every lane. Others
  // check each lane just before stepping into it and go once its traffic can
  // still stop (gently at a crosswalk, harder for a jaywalker).
  const double decel = ped.spec.at_crosswalk ? 3.0 : 4.0;
  auto must_wait = [&](const Crossing& c) {
    auto threat = [&](const Occupant& o, double dist) {
      if (o.vehicle < 0 || dist < -o.half_length || o.v < 0.5) return false;
      if (ped.spec.cautious) return dist / o.v < 5.0;
      return dist < o.v * o.v / (2.0 * decel) + o.half_length + 3.0;
    };
    for (const Occupant& o : occupancy_[c.lane])
      if (threat(o, c.s_lane - o.s)) return true;
    for (int pred : map_.lane(c.lane).predecessors)
      for (const Occupant& o : occupancy_[pred])
        if (threat(o, lane_length(pred) - o.s + c.s_lane)) return true;
    return false;
  };
  for (const Crossing& c : ped.crossings) {
    const double edge = ped.spec.cautious ? ped.s_enter : c.s_path - 0.5 * map_.lane(c.lane).width;
    const bool stepping_in = ped.s < edge && ped.s + v * dt_ >= edge - 0.3;
    if (stepping_in && must_wait(c)) {
      v = 0.0;
      break;
    }
  }
  if (v > 0.0) {
    // Never walk into a vehicle standing in the way.
    const Pose2 pose = ped.path.pose_at(ped.s);
    const Vec2 ahead = pose.position() + unit_from_angle(pose.heading) * 1.0;
    const OrientedBox probe{ahead, pose.heading, 1.4, 1.4};
    for (const Vehicle& veh : vehicles_)
      if (veh.active && boxes_overlap(probe, agents_[veh.agent].box_at(step_))) {
        v = 0.0;
        break;
      }
  }
  ped.v = v;
  ped.s += v * dt_;
  if (ped.s >= ped.path.length()) ped.active = false;
}

void TrafficSim::spawn_inflow() {
  for (const Inflow& in : inflows_) {
    if (!rng_.bernoulli(in.rate * dt_)) continue;
    const double length = rng_.uniform(4.2, 5.2);
    if (!is_free(in.lane, 0.5 * length + 0.5, length, 10.0 + in.speed)) continue;
    VehicleSpec spec;
    spec.length = length;
    spec.width = rng_.uniform(1.8, 2.0);
    spec.lane = in.lane;
    spec.s = 0.5 * length + 0.5;
    spec.speed = in.speed;
    spec.profile = in.profile;
    spec.profile.speed_factor *= rng_.uniform(0.9, 1.1);
    add_vehicle(spec);
  }
}

void TrafficSim::record(int step) {
  for (const Vehicle& veh : vehicles_) {
    if (!veh.active) continue;
    const Polyline& c = map_.centerline(lane_at(veh));
    const double h = c.heading_at(veh.s);
    const Pose2 pose = c.pose_at(veh.s, veh.d);
    const double heading = wrap_angle(h + std::atan2(veh.d_dot, std::max(veh.v, 0.5)));
    const Vec2 vel = unit_from_angle(h) * veh.v + unit_from_angle(h).perp() * veh.d_dot;
    agents_[veh.agent].states[step] = {static_cast<float>(pose.x), static_cast<float>(pose.y),
                                       static_cast<float>(heading), static_cast<float>(vel.x),
                                       static_cast<float>(vel.y)};
    agents_[veh.agent].valid[step] = 1;
  }
  for (const Pedestrian& ped : pedestrians_) {
    if (!ped.active) continue;
    const Pose2 pose = ped.path.pose_at(ped.s);
    const Vec2 vel = unit_from_angle(pose.heading) * ped.v;
    agents_[ped.agent].states[step] = {static_cast<float>(pose.x), static_cast<float>(pose.y),
                                       static_cast<float>(pose.heading), static_cast<float>(vel.x),
                                       static_cast<float>(vel.y)};
    agents_[ped.agent].valid[step] = 1;
  }
  for (size_t l = 0; l < light_log_.size(); ++l)
    if (!light_log_[l].empty()) light_log_[l][step] = static_cast<uint8_t>(light(static_cast<int>(l)));
}

void TrafficSim::settle_initial_speeds() {
  // Placed vehicles must be able to stop behind whatever is ahead of them.
  for (int pass = 0; pass < 3; ++pass) {
    build_occupancy();
    for (Vehicle& veh : vehicles_) {
      const Obstacle lead = find_leader(veh);
      if (lead.gap == kInf) continue;
      const DriverProfile& p = veh.spec.profile;
      const double room = std::max(0.0, lead.gap - p.min_gap);
      const double v_stop = std::sqrt(lead.v * lead.v + 2.0 * p.comfort_decel * room);
      veh.v = std::min({veh.v, v_stop, room / p.headway + lead.v});
    }
  }
  // Start every vehicle with the acceleration it would already have.
  build_occupancy();
  for (Vehicle& veh : vehicles_) {
    const DriverProfile& p = veh.spec.profile;
    veh.a = std::clamp(idm(p, veh.v, desired_speed(veh), find_leader(veh)), -p.comfort_decel, p.max_accel);
  }
}

void TrafficSim::run(int num_steps) {
  // Agents added before run() were sized for zero steps: size their logs.
  num_steps_ = num_steps;
  for (Agent& a : agents_) {
    a.states.assign(num_steps, AgentState{});
    a.valid.assign(num_steps, 0);
  }
  for (const auto& [agent, state] : statics_) {
    agents_[agent].states.assign(num_steps, state);
    agents_[agent].valid.assign(num_steps, 1);
  }
  light_log_.assign(map_.num_lanes(), {});
  for (int l = 0; l < map_.num_lanes(); ++l)
    if (signal_of_lane_[l].first >= 0) light_log_[l].assign(num_steps, 0);
  settle_initial_speeds();
  for (step_ = 0; step_ < num_steps; ++step_) {
    time_ = step_ * dt_;
    build_occupancy();
    record(step_);
    for (Vehicle& veh : vehicles_)
      if (veh.active) step_vehicle(veh);
    for (Pedestrian& ped : pedestrians_)
      if (ped.active) step_pedestrian(ped);
    spawn_inflow();
  }
}

std::vector<int32_t> TrafficSim::ego_route() const {
  std::vector<int32_t> route;
  for (int32_t l : ego_visited_)
    if (route.empty() || route.back() != l) route.push_back(l);
  if (!vehicles_.empty() && vehicles_[0].active) {
    const Vehicle& ego = vehicles_[0];
    for (size_t k = ego.path_idx + 1; k < ego.path.size(); ++k) route.push_back(ego.path[k]);
  }
  return route;
}

std::vector<TrafficLight> TrafficSim::traffic_lights() const {
  std::vector<TrafficLight> out;
  for (size_t l = 0; l < light_log_.size(); ++l)
    if (!light_log_[l].empty()) out.push_back({static_cast<int32_t>(l), light_log_[l]});
  return out;
}

}  // namespace awm
