#include "scenario/scenario_generator.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <mutex>
#include <stdexcept>
#include <thread>

#include "scenario/map_builder.h"
#include "scenario/map_index.h"
#include "core/random.h"
#include "scenario/comfort.h"
#include "scenario/scenario_checks.h"
#include "scenario/traffic_sim.h"

namespace awm {

namespace {

using T = ScenarioType;
constexpr double kLaneWidth = 3.5;
const double kSpeedLimits[] = {8.33, 11.11, 13.89, 16.67, 19.44, 22.22};

// Drivers: a heterogeneous population with assertive and cautious tails.
enum class Temper { kMixed, kAssertive, kCautious };

DriverProfile background_driver(Rng& rng, Temper temper) {
  if (temper == Temper::kMixed) {
    const double u = rng.uniform();
    temper = u < 0.2 ? Temper::kAssertive : u < 0.4 ? Temper::kCautious : Temper::kMixed;
  }
  // Ranges of speed factor, headway, min gap, max accel, politeness, lane-change
  // threshold and gap acceptance per temper (drawn in that order).
  struct Ranges {
    double lo, hi;
  };
  static const Ranges kRanges[3][7] = {
      /* mixed */ {{0.85, 1.05}, {1.2, 1.7}, {2.0, 2.5}, {1.3, 1.9}, {0.2, 0.5}, {0.15, 0.3}, {1.3, 2.0}},
      /* assertive */ {{1.0, 1.15}, {0.8, 1.1}, {1.5, 2.0}, {1.8, 2.5}, {0.0, 0.1}, {0.05, 0.15}, {0.8, 1.2}},
      /* cautious */ {{0.75, 0.9}, {1.8, 2.4}, {2.5, 3.5}, {1.0, 1.4}, {0.4, 0.8}, {0.3, 0.5}, {2.0, 3.0}},
  };
  const Ranges* r = kRanges[static_cast<int>(temper)];
  DriverProfile p;
  double* const fields[7] = {&p.speed_factor, &p.headway,      &p.min_gap,       &p.max_accel,
                             &p.politeness,   &p.lc_threshold, &p.gap_acceptance};
  for (int k = 0; k < 7; ++k) *fields[k] = rng.uniform(r[k].lo, r[k].hi);
  if (temper == Temper::kAssertive) p.max_jerk = 5.0;
  p.comfort_decel = rng.uniform(1.8, 2.6);
  p.max_lat_accel = rng.uniform(1.8, 2.8);
  return p;
}

DriverProfile expert_driver(Rng& rng) {
  DriverProfile p;
  p.speed_factor = rng.uniform(0.9, 1.0);
  p.headway = rng.uniform(1.4, 1.8);
  p.min_gap = rng.uniform(2.5, 3.0);
  p.max_accel = rng.uniform(1.2, 1.6);
  p.comfort_decel = 2.0;
  p.max_decel = 3.5;
  p.max_jerk = 2.5;
  p.max_emergency_jerk = 3.8;
  p.max_lat_accel = rng.uniform(1.6, 2.2);
  p.safe_decel = 2.0;
  p.gap_acceptance = rng.uniform(1.5, 2.0);
  p.lane_changes = false;
  return p;
}

struct Leg {
  Road road;  // reference points outward: fwd lanes leave, bwd lanes arrive
  double heading = 0.0;
};

// Builds one scene attempt: a map, the actors and their simulation.
class Composer {
 public:
  Composer(const GeneratorConfig& cfg, ScenarioType type, uint64_t seed)
      : cfg_(cfg), type_(type), seed_(seed), rng_(seed), mb_(cfg.lane_point_spacing) {
    frame_ = Pose2(rng_.uniform(-500, 500), rng_.uniform(-500, 500), rng_.uniform(-kPi, kPi));
  }

  Scene compose();

 private:
  // --- topologies ---
  Road straight_road(double back, double ahead, int n_fwd, int n_bwd, double limit, double kappa);
  void intersection(int legs, int lanes, double limit, bool signalised, int minor_leg_mask);
  /// An on-ramp joining the rightmost forward lane of main_ two pieces ahead.
  void add_on_ramp(double limit);
  // --- helpers ---
  Polyline local_line(const std::vector<Vec2>& local) const;
  std::pair<int, double> locate(const std::vector<int>& chain, double s_along) const;
  int last(const std::vector<int>& chain) const { return chain.back(); }
  int add_ego(int lane, double s, double speed, int destination, DriverProfile p);
  /// A vehicle `gap_ahead` metres ahead of the ego in its lane chain.
  int add_lead(double gap_ahead, double speed, double length = 4.6, double width = 1.9,
               AgentType t = AgentType::kVehicle, double stop_time = -1.0, double max_speed = 1e9,
               double stop_decel = 1.6);
  /// (lane, s) `ahead` metres down the ego's lane chain from its start.
  std::pair<int, double> along_from_ego(double ahead) const;
  void fill_traffic(double spacing, Temper temper, double radius);
  void add_sidewalk_pedestrians(int count);
  void add_crossing(const Vec2& a, const Vec2& b, double trigger, double start_time, bool cautious,
                    bool crosswalk, double speed);
  void add_parked(int lane, double s, double intrusion, AgentType type = AgentType::kVehicle);
  void add_cones(int lane, double s0, double length);
  Vec2 lane_point(int lane, double s, double lateral = 0.0) const;
  void crosswalk_across(const Road& road, double s_ref, std::vector<Vec2>* path);
  double ego_distance_to_lane_end() const { return mb_.centerline(ego_lane_).length() - ego_s_; }
  // --- scenario recipes (compose_type dispatches on the type) ---
  /// What every recipe starts from: drawn first, then adapted by the recipe.
  struct Recipe {
    double limit = 0.0;
    DriverProfile expert;
    double spacing = 0.0;
    double radius = 170.0;
    double ramp_chance = 0.1;
  };
  using RecipeFn = void (Composer::*)(Recipe&);
  static RecipeFn recipe_of(ScenarioType type);
  void compose_type();
  void lane_following(Recipe& r);
  void multi_lane(Recipe& r);
  void junction(Recipe& r);
  void urban_crossing(Recipe& r);
  void new_sim();
  /// A straight (or curved) road with the ego on forward lane `lane`; returns its lane chain.
  std::vector<int> road_scene(const Recipe& r, int n_fwd, int n_bwd, double lim, double kappa, int lane, double v_frac);
  /// The ego at the start chosen by the recipe, driving to `dest_lane`.
  void place_ego(const Recipe& r, int dest_lane);
  void reserve_ahead(double length);
  /// Intersection approach: ego on incoming lane `lane` of leg 0, `dist` m before the stop line.
  void junction_scene(const Recipe& r, int legs, int lanes, bool signalised, int minor_mask, int lane, double dist,
                      double v);
  int exit_lane(int leg, int lane) const;
  /// Signal offset so that phase k (0: protected left of legs 0/2, 1: legs
  /// 0/2, the ego's approach) turns green at time t.
  void green_at(int k, double t);

  const GeneratorConfig& cfg_;
  ScenarioType type_;
  uint64_t seed_;
  Rng rng_;
  Pose2 frame_;
  MapBuilder mb_;
  std::unique_ptr<TrafficSim> sim_;
  std::vector<SignalPlan> signals_;
  std::vector<Leg> legs_;
  std::vector<std::vector<Vec2>> crosswalk_paths_;
  std::vector<std::pair<int, std::pair<double, double>>> reserved_;  // lane, [s0, s1]
  Road main_;
  int ego_lane_ = -1;
  double ego_s_ = 0.0, ego_v_ = 0.0, ego_lane_change_after_ = 0.0;
  Temper temper_ = Temper::kMixed;
  bool bg_nudge_ = false;
  double inflow_scale_ = 1.0;
  std::vector<PedestrianSpec> pending_peds_;
  std::vector<StaticSpec> pending_static_;
};

Polyline Composer::local_line(const std::vector<Vec2>& local) const {
  std::vector<Vec2> pts;
  pts.reserve(local.size());
  for (const Vec2& p : local) pts.push_back(frame_.transform(p));
  return Polyline(std::move(pts));
}

Vec2 Composer::lane_point(int lane, double s, double lateral) const {
  return mb_.centerline(lane).pose_at(s, lateral).position();
}

std::pair<int, double> Composer::locate(const std::vector<int>& chain, double s_along) const {
  for (int lane : chain) {
    const double len = mb_.centerline(lane).length();
    if (s_along <= len || lane == chain.back()) return {lane, std::min(s_along, len - 0.5)};
    s_along -= len;
  }
  return {chain.back(), 0.0};
}

Road Composer::straight_road(double back, double ahead, int n_fwd, int n_bwd, double limit,
                             double kappa) {
  Polyline ref;
  if (kappa == 0.0) {
    std::vector<Vec2> pts;
    for (double x = -back; x <= ahead + 1e-9; x += 10.0) pts.push_back({x, 0.0});
    ref = local_line(pts);
  } else {
    const double s1 = back + rng_.uniform(0.0, 40.0);
    const double ramp = 30.0;
    const double arc = std::min(rng_.uniform(60.0, 200.0), 1.8 / std::abs(kappa));
    const double s2 = std::max(50.0, back + ahead - s1 - 2 * ramp - arc);
    const Polyline local = clothoid_road({-back, 0.0}, 0.0, s1, ramp, kappa, arc, s2, 2.0);
    ref = local_line(local.points());
  }
  return mb_.add_road(ref, n_fwd, n_bwd, kLaneWidth, limit, rng_.uniform(50.0, 80.0));
}

void Composer::intersection(int n_legs, int lanes, double limit, bool signalised, int minor_mask) {
  const double r = lanes * kLaneWidth + 5.0;
  const double leg_len = 180.0 + limit * 8.0;
  legs_.clear();
  std::vector<Vec2> hull;
  for (int k = 0; k < n_legs; ++k) {
    const double h = k * kPi / 2.0 + rng_.uniform(-0.08, 0.08);
    std::vector<Vec2> pts;
    for (double d = r; d <= r + leg_len + 1e-9; d += 10.0) pts.push_back(unit_from_angle(h) * d);
    Leg leg;
    leg.heading = h;
    leg.road = mb_.add_road(local_line(pts), lanes, lanes, kLaneWidth, limit, rng_.uniform(45.0, 70.0));
    const double half = lanes * kLaneWidth;
    hull.push_back(leg.road.reference.pose_at(0.0, half).position());
    hull.push_back(leg.road.reference.pose_at(0.0, -half).position());
    legs_.push_back(std::move(leg));
  }
  mb_.add_drivable_hull(hull);
  // Connectors: incoming = bwd (arriving) lanes, outgoing = fwd lanes.
  const double turn_limit = std::min(limit, 8.0);
  // Phases: protected left for legs 0/2, then all of legs 0/2 (lefts
  // permissive), the same for legs 1/3.
  std::vector<std::vector<int>> phase(4);
  for (int k = 0; k < n_legs; ++k) {
    const Leg& in = legs_[k];
    const bool minor = (minor_mask >> k) & 1;
    for (int i = 0; i < lanes; ++i) {
      const int from = in.road.bwd[i].back();
      // Right-hand traffic: the leg at heading +90 deg from ours is to the right.
      auto connect = [&](int target_leg, int target_lane, double lim, int prio) {
        if (target_leg >= n_legs) return;
        const int to = legs_[target_leg].road.fwd[target_lane].front();
        const int c = mb_.add_connector(from, to, lim, minor ? 0 : prio);
        if (prio == 1) phase[2 * (k % 2)].push_back(c);
        phase[2 * (k % 2) + 1].push_back(c);
      };
      const bool left_ok = i == 0;
      const bool right_ok = i == lanes - 1;
      const bool straight_ok = !(lanes >= 3 && i == 0);
      if (left_ok) connect((k + 3) % 4, 0, turn_limit * 0.9, 1);
      if (straight_ok) connect((k + 2) % 4, i, limit, 2);
      if (right_ok) connect((k + 1) % 4, lanes - 1, turn_limit * 0.7, 2);
    }
    // Crosswalk across this leg just outside the intersection.
    std::vector<Vec2> path;
    crosswalk_across(in.road, -2.5, &path);  // between the stop line and the junction
    crosswalk_paths_.push_back(path);
  }
  if (signalised) {
    SignalPlan plan;
    plan.phase_lanes = phase;
    plan.green = {rng_.uniform(4.0, 7.0), rng_.uniform(12.0, 20.0), rng_.uniform(4.0, 7.0), rng_.uniform(12.0, 20.0)};
    plan.offset = rng_.uniform(0.0, plan.cycle());
    signals_.push_back(plan);
  }
}

void Composer::crosswalk_across(const Road& road, double s_ref, std::vector<Vec2>* path) {
  const double half = road.bwd.size() * kLaneWidth + 0.3;
  const double half_r = road.fwd.size() * kLaneWidth + 0.3;
  // Negative s_ref extrapolates before the road start (into an intersection).
  const Pose2 at = road.reference.pose_at(std::max(0.0, s_ref));
  const Pose2 base(at.position() + unit_from_angle(at.heading) * std::min(0.0, s_ref), at.heading);
  const Vec2 a = base.transform({0.0, -half_r});
  const Vec2 b = base.transform({0.0, half});
  mb_.add_crosswalk(a, b, 3.0);
  const Vec2 dir = (b - a).normalized();
  *path = {a - dir * 3.0, b + dir * 3.0};
}

void Composer::add_on_ramp(double limit) {
  const auto& chain = main_.fwd.back();
  const int k = std::min<int>(2, chain.size() - 1);
  const int join = chain[k];
  const Pose2 at = mb_.centerline(join).pose_at(0.0);
  const Vec2 back = unit_from_angle(at.heading);
  const Vec2 right = -back.perp();
  const Vec2 end = at.position() - back * 45.0 + right * 6.0;
  const Vec2 start = end - back * 160.0 + right * 25.0;
  std::vector<Vec2> pts;
  for (int i = 0; i <= 16; ++i) pts.push_back(start + (end - start) * (i / 16.0));
  const Road ramp = mb_.add_road(Polyline(pts), 1, 0, kLaneWidth, limit * 0.8, 60.0);
  mb_.add_connector(ramp.fwd[0].back(), join, limit * 0.8, 0);
  legs_.push_back({ramp, 0.0});
}

int Composer::add_ego(int lane, double s, double speed, int destination, DriverProfile p) {
  VehicleSpec spec;
  spec.length = 4.9;
  spec.width = 2.0;
  spec.lane = lane;
  spec.s = s;
  spec.speed = speed;
  spec.profile = p;
  spec.destination = destination;
  spec.lane_change_after = ego_lane_change_after_;
  spec.can_nudge = true;
  ego_lane_ = lane;
  ego_s_ = s;
  ego_v_ = speed;
  return sim_->add_vehicle(spec);
}

std::pair<int, double> Composer::along_from_ego(double ahead) const {
  int l = ego_lane_;
  double s = ego_s_ + ahead;
  while (s > mb_.centerline(l).length() - 1.0 && !mb_.lane(l).successors.empty()) {
    s -= mb_.centerline(l).length();
    l = mb_.lane(l).successors.front();
  }
  return {l, std::min(s, mb_.centerline(l).length() - 0.5)};
}

int Composer::add_lead(double gap, double speed, double length, double width, AgentType t,
                       double stop_time, double max_speed, double stop_decel) {
  const auto [l, s] = along_from_ego(gap + 0.5 * (4.9 + length));
  VehicleSpec spec;
  spec.stop_time = stop_time;
  spec.stop_decel = stop_decel;
  spec.stop_duration = 1e9;
  spec.type = t;
  spec.length = length;
  spec.width = width;
  spec.lane = l;
  spec.s = std::max(0.5 * length, s);
  spec.speed = speed;
  spec.profile = background_driver(rng_, temper_);
  spec.profile.lane_changes = false;
  spec.profile.max_speed = max_speed;
  if (t == AgentType::kCyclist) spec.lateral = -(0.5 * mb_.lane(l).width - 0.7);
  spec.can_nudge = bg_nudge_;
  return sim_->add_vehicle(spec);
}

void Composer::add_parked(int lane, double s, double intrusion, AgentType type) {
  const double w = type == AgentType::kVehicle ? 1.9 : 1.0;
  const double len = type == AgentType::kVehicle ? rng_.uniform(4.3, 5.0) : 1.0;
  const double lat = -(0.5 * kLaneWidth + 0.5 * w - intrusion);
  const Pose2 p = mb_.centerline(lane).pose_at(s, lat);
  pending_static_.push_back({type, p, len, w});
}

void Composer::add_cones(int lane, double s0, double length) {
  for (double s = s0; s < s0 + length; s += 3.0) {
    const Pose2 p = mb_.centerline(lane).pose_at(std::min(s, mb_.centerline(lane).length()), 0.0);
    pending_static_.push_back({AgentType::kStatic, p, 0.5, 0.5});
  }
  const Pose2 p = mb_.centerline(lane).pose_at(s0 - 2.0, 0.0);
  pending_static_.push_back({AgentType::kStatic, p, 0.6, 2.6});  // barrier
}

void Composer::add_crossing(const Vec2& a, const Vec2& b, double trigger, double start_time,
                            bool cautious, bool crosswalk, double speed) {
  PedestrianSpec ped;
  ped.path = {a, b};
  ped.speed = speed;
  ped.trigger_ego_distance = trigger;
  ped.start_time = start_time;
  ped.cautious = cautious;
  ped.at_crosswalk = crosswalk;
  pending_peds_.push_back(ped);
}

void Composer::add_sidewalk_pedestrians(int count) {
  // Walk along the outer edge of a random road, 2 m beyond its boundary.
  std::vector<const Road*> roads;
  if (!main_.fwd.empty()) roads.push_back(&main_);
  for (const Leg& l : legs_) roads.push_back(&l.road);
  if (roads.empty()) return;
  for (int i = 0; i < count; ++i) {
    const Road& road = *roads[rng_.uniform_int(0, static_cast<int>(roads.size()) - 1)];
    const bool right = rng_.bernoulli(0.5) || road.bwd.empty();
    const double lat = right ? -(road.fwd.size() * kLaneWidth + 2.0) : road.bwd.size() * kLaneWidth + 2.0;
    const double len = road.reference.length();
    const double s0 = rng_.uniform(0.0, len * 0.8);
    const double s1 = std::min(len, s0 + rng_.uniform(25.0, 40.0));
    std::vector<Vec2> path;
    for (double s = s0; s <= s1; s += 4.0) path.push_back(road.reference.pose_at(s, lat).position());
    if (rng_.bernoulli(0.5)) std::reverse(path.begin(), path.end());
    if (path.size() < 2) continue;
    PedestrianSpec ped;
    ped.path = path;
    ped.speed = rng_.uniform(0.9, 1.6);
    pending_peds_.push_back(ped);
  }
}

void Composer::fill_traffic(double spacing, Temper temper, double radius) {
  const Vec2 ego = lane_point(ego_lane_, ego_s_);
  for (int lane = 0; lane < mb_.num_lanes(); ++lane) {
    const Lane& ln = mb_.lane(lane);
    if (ln.is_connector) continue;
    const Polyline& c = mb_.centerline(lane);
    const bool stop_line = !ln.successors.empty() && mb_.lane(ln.successors.front()).is_connector;
    for (double s = rng_.uniform(3.0, spacing); s < c.length() - 3.0; s += spacing * rng_.uniform(0.6, 1.4)) {
      if ((c.point_at(s) - ego).norm() > radius) continue;
      bool reserved = false;
      for (const auto& [l, range] : reserved_) reserved = reserved || (l == lane && s > range.first && s < range.second);
      if (reserved) continue;
      VehicleSpec spec;
      spec.profile = background_driver(rng_, temper);
      const double u = rng_.uniform();
      if (u < 0.07) {
        spec.length = rng_.uniform(9.0, 16.0);
        spec.width = 2.5;
        spec.profile.max_accel *= 0.6;
      } else if (u < 0.11 && ln.right < 0) {
        spec.type = AgentType::kCyclist;
        spec.length = 1.8;
        spec.width = 0.7;
        spec.lateral = -(0.5 * ln.width - 0.7);
        spec.profile.max_speed = rng_.uniform(3.5, 6.0);
        spec.profile.lane_changes = false;
      } else {
        spec.length = rng_.uniform(4.2, 5.2);
        spec.width = rng_.uniform(1.8, 2.0);
      }
      double v = std::min(spec.profile.max_speed, ln.speed_limit * spec.profile.speed_factor) * rng_.uniform(0.6, 1.0);
      if (stop_line) v = std::min(v, std::sqrt(2.0 * 1.5 * std::max(0.0, c.length() - s - 3.0)));
      const double margin = 3.0 + v * 1.2;
      if (!sim_->is_free(lane, s, spec.length, margin)) continue;
      spec.lane = lane;
      spec.s = s;
      spec.speed = v;
      spec.can_nudge = bg_nudge_;
      sim_->add_vehicle(spec);
    }
  }
  // Keep traffic coming from the map boundary.
  for (int lane = 0; lane < mb_.num_lanes(); ++lane)
    if (mb_.lane(lane).predecessors.empty() && !mb_.lane(lane).is_connector)
      sim_->add_inflow(lane, inflow_scale_ * 3.2 / std::max(spacing, 10.0),  // vehicles/s
                       background_driver(rng_, temper), mb_.lane(lane).speed_limit * 0.8);
}

Scene Composer::compose() {
  sim_ = nullptr;
  compose_type();
  const int num_steps = static_cast<int>(std::lround(cfg_.duration_s * 10.0));
  sim_->run(num_steps);

  Scene scene;
  scene.seed = seed_;
  scene.type = type_;
  scene.dt = 0.1f;
  scene.num_steps = num_steps;
  scene.history_steps = static_cast<int>(std::lround(cfg_.history_s * 10.0));
  scene.map = mb_.build();
  scene.agents = sim_->agents();
  scene.route = sim_->ego_route();
  scene.traffic_lights = sim_->traffic_lights();
  const Agent& ego = scene.agents[0];
  int last = num_steps - 1;
  while (last > 0 && !ego.valid[last]) --last;
  scene.goal = {ego.states[last].x, ego.states[last].y};
  return scene;
}

// Scenario recipes: where the ego is, what it must do, who is around. One
// function per family of scenario types, dispatched by kRecipes.
void Composer::compose_type() {
  Recipe r;
  r.limit = kSpeedLimits[rng_.uniform_int(1, 5)];
  r.expert = expert_driver(rng_);
  r.spacing = rng_.uniform(18.0, 40.0);
  r.ramp_chance = type_ == T::kNearMultipleVehicles ? 0.6 : type_ == T::kFollowingLaneWithLead ? 0.3 : 0.1;
  (this->*recipe_of(type_))(r);
  if (ego_lane_ < 0) throw std::logic_error("scenario recipe placed no ego");
  add_sidewalk_pedestrians(rng_.uniform_int(0, 4));
  for (const StaticSpec& st : pending_static_) sim_->add_static(st);
  for (const PedestrianSpec& p : pending_peds_) sim_->add_pedestrian(p);
  for (const SignalPlan& plan : signals_) sim_->add_signal(plan);
  fill_traffic(r.spacing, temper_, r.radius);
}

Composer::RecipeFn Composer::recipe_of(ScenarioType type) {
  static const std::array<RecipeFn, kNumScenarioTypes> table = [] {
    std::array<RecipeFn, kNumScenarioTypes> t{};
    const std::pair<ScenarioType, RecipeFn> recipes[] = {
        {T::kFollowingLaneWithLead, &Composer::lane_following},
        {T::kBehindLongVehicle, &Composer::lane_following},
        {T::kStoppingWithLead, &Composer::lane_following},
        {T::kHighLateralAcceleration, &Composer::lane_following},
        {T::kHighMagnitudeSpeed, &Composer::lane_following},
        {T::kLowMagnitudeSpeed, &Composer::lane_following},
        {T::kChangingLane, &Composer::multi_lane},
        {T::kNearMultipleVehicles, &Composer::multi_lane},
        {T::kDenseLaneChanges, &Composer::multi_lane},
        {T::kOvertake, &Composer::multi_lane},
        {T::kConstructionZone, &Composer::multi_lane},
        {T::kStartingLeftTurn, &Composer::junction},
        {T::kStartingRightTurn, &Composer::junction},
        {T::kStartingStraightTrafficLightIntersectionTraversal, &Composer::junction},
        {T::kStationaryInTraffic, &Composer::junction},
        {T::kLeftTurnYield, &Composer::junction},
        {T::kMediumLeftYield, &Composer::junction},
        {T::kMediumStraightYield, &Composer::junction},
        {T::kRightTurnYield, &Composer::junction},
        {T::kWaitingForPedestrianToCross, &Composer::urban_crossing},
        {T::kDualPedestrianChain, &Composer::urban_crossing},
        {T::kTraversingPickupDropoff, &Composer::urban_crossing},
        {T::kJaywalker, &Composer::urban_crossing},
        {T::kCloseStraightAssertive, &Composer::urban_crossing},
        {T::kCloseStraightCautious, &Composer::urban_crossing},
        {T::kCloseStraightMixed, &Composer::urban_crossing},
        {T::kNudgeAroundParkedVehicle, &Composer::urban_crossing},
    };
    for (const auto& [type, fn] : recipes) t[static_cast<int>(type)] = fn;
    return t;
  }();
  const RecipeFn fn = table[static_cast<int>(type)];
  if (!fn) throw std::logic_error(std::string("no scenario recipe for ") + scenario_type_name(type));
  return fn;
}

void Composer::new_sim() { sim_ = std::make_unique<TrafficSim>(mb_, 0.1, derive_seed(seed_, 1)); }

std::vector<int> Composer::road_scene(const Recipe& r, int n_fwd, int n_bwd, double lim, double kappa, int lane,
                                      double v_frac) {
  main_ = straight_road(150.0, lim * 20.0 + 150.0, n_fwd, n_bwd, lim, kappa);
  if (kappa == 0.0 && rng_.bernoulli(r.ramp_chance)) add_on_ramp(lim);
  new_sim();
  const auto [l, s] = locate(main_.fwd[lane], 150.0 + rng_.uniform(-10.0, 10.0));
  ego_lane_ = l;
  ego_s_ = s;
  ego_v_ = lim * r.expert.speed_factor * v_frac;
  return main_.fwd[lane];
}

void Composer::place_ego(const Recipe& r, int dest_lane) { add_ego(ego_lane_, ego_s_, ego_v_, dest_lane, r.expert); }

void Composer::reserve_ahead(double length) {
  reserved_.push_back({ego_lane_, {ego_s_ - 12.0, ego_s_ + length}});
  for (int succ : mb_.lane(ego_lane_).successors)
    reserved_.push_back({succ, {0.0, length - (mb_.centerline(ego_lane_).length() - ego_s_)}});
}

void Composer::junction_scene(const Recipe& r, int legs, int lanes, bool signalised, int minor_mask, int lane,
                              double dist, double v) {
  intersection(legs, lanes, r.limit, signalised, minor_mask);
  new_sim();
  const std::vector<int>& chain = legs_[0].road.bwd[lane];
  const int l = chain.back();
  ego_lane_ = l;
  ego_s_ = std::max(3.0, mb_.centerline(l).length() - dist);
  ego_v_ = v;
}

int Composer::exit_lane(int leg, int lane) const { return legs_[leg].road.fwd[lane].back(); }

void Composer::green_at(int k, double t) {
  if (signals_.empty()) return;
  SignalPlan& p = signals_.back();
  const double c = p.cycle();
  p.offset = std::fmod(p.phase_start(k) - t + 10.0 * c, c);
}

// Lane following on a straight or curved road: leads that cruise, stop or
// crawl, long vehicles, kerb parking, mid-block crossings.
void Composer::lane_following(Recipe& r) {
  double lim = r.limit, kappa = 0.0;
  int n = rng_.uniform_int(1, 3);
  if (type_ == T::kHighMagnitudeSpeed) {
    lim = rng_.uniform(25.0, 30.0);
    n = rng_.uniform_int(2, 3);
    kappa = rng_.bernoulli(0.3) ? rng_.uniform(-1.0, 1.0) / 800.0 : 0.0;
  } else if (type_ == T::kHighLateralAcceleration) {
    const double radius_m = rng_.uniform(35.0, 70.0);
    kappa = (rng_.bernoulli(0.5) ? 1.0 : -1.0) / radius_m;
    lim = 16.67;
    r.expert.max_lat_accel = rng_.uniform(2.2, 3.0);
  } else if (rng_.bernoulli(0.35)) {
    kappa = (rng_.bernoulli(0.5) ? 1.0 : -1.0) / rng_.uniform(80.0, 300.0);
  }
  const int lane = rng_.uniform_int(0, n - 1);
  const std::vector<int> chain = road_scene(r, n, rng_.uniform_int(0, 2) ? n : 0, lim, kappa, lane,
                                            type_ == T::kLowMagnitudeSpeed ? 0.1 : rng_.uniform(0.6, 0.95));
  place_ego(r, last(chain));
  reserve_ahead(70.0);
  // Urban kerb lanes: cars parked along the kerb, now and then one
  // double-parked half in the lane, which traffic passes with a nudge.
  const bool kerb_parking = lim <= 17.0 && lane == n - 1 && type_ != T::kHighLateralAcceleration && rng_.bernoulli(0.6);
  if (kerb_parking) bg_nudge_ = true;
  if (type_ == T::kLowMagnitudeSpeed) {
    // Crawling queue ahead.
    // A crawling queue ahead (congestion).
    const double crawl = rng_.uniform(1.0, 2.5);
    for (int i = 0; i < 4; ++i)
      add_lead(6.0 + i * 9.0, crawl, 4.6, 1.9, AgentType::kVehicle, -1.0, crawl * rng_.uniform(1.0, 1.15));
    r.spacing = rng_.uniform(12.0, 20.0);
  } else if (type_ == T::kBehindLongVehicle) {
    add_lead(rng_.uniform(12.0, 30.0), ego_v_ * 0.9, rng_.uniform(10.0, 17.0), 2.6);
  } else if (type_ != T::kHighLateralAcceleration || rng_.bernoulli(0.5)) {
    const double stop_time = type_ == T::kStoppingWithLead ? rng_.uniform(2.5, 6.0) : -1.0;
    // Some leads stop hard (a sudden obstacle for them), most gently.
    const double stop_decel = rng_.bernoulli(0.4) ? rng_.uniform(3.5, 5.0) : 1.6;
    add_lead(rng_.uniform(15.0, 40.0), ego_v_ * rng_.uniform(0.8, 1.0), 4.6, 1.9,
             AgentType::kVehicle, stop_time, 1e9, stop_decel);
  }
  // Urban streets: now and then someone crosses mid-block ahead, timed to
  // meet the ego a few seconds in (cautious walkers wait for a gap).
  if (lim <= 14.0 && type_ != T::kHighLateralAcceleration && rng_.bernoulli(0.3)) {
    const double v = std::max(ego_v_, 3.0);
    const double meet = v * v / 6.0 + rng_.uniform(8.0, 20.0);
    const double trigger = meet + v * 1.6;
    const double s_ref = 150.0 + trigger + v * 2.5 + rng_.uniform(0.0, 15.0);
    const int n_bwd = static_cast<int>(main_.bwd.size());
    Vec2 a = main_.reference.pose_at(s_ref, -(n * kLaneWidth + 2.0)).position();
    Vec2 c = main_.reference.pose_at(s_ref, n_bwd * kLaneWidth + 2.0).position();
    if (rng_.bernoulli(0.5)) std::swap(a, c);
    add_crossing(a, c, trigger, 2.0, rng_.bernoulli(0.5), false, rng_.uniform(1.1, 1.7));
  }
  if (kerb_parking) {
    const bool double_parked = rng_.bernoulli(0.5);
    double ahead = rng_.uniform(30.0, 70.0);
    for (int i = 0, k = rng_.uniform_int(1, 3); i < k; ++i, ahead += rng_.uniform(7.0, 12.0)) {
      const auto [l, s] = along_from_ego(ahead);
      add_parked(l, std::min(s, mb_.centerline(l).length() - 3.0),
                 double_parked && i == 0 ? rng_.uniform(0.6, 1.2) : rng_.uniform(0.0, 0.4));
    }
  }
}

// Multi-lane roads: lane changes, dense traffic, overtaking, construction.
void Composer::multi_lane(Recipe& r) {
  const int n = type_ == T::kDenseLaneChanges || type_ == T::kNearMultipleVehicles ? rng_.uniform_int(3, 4) : rng_.uniform_int(2, 3);
  // Overtaking starts from the rightmost lane, with room to pull out.
  const int lane = type_ == T::kOvertake ? n - 1 : rng_.uniform_int(0, n - 1);
  const std::vector<int> chain = road_scene(r, n, rng_.bernoulli(0.5) ? n : 0, r.limit, 0.0, lane, rng_.uniform(0.6, 0.9));
  int dest = last(chain);
  if (type_ == T::kChangingLane) {
    const int side = lane == 0 ? 1 : lane == n - 1 ? -1 : (rng_.bernoulli(0.5) ? 1 : -1);
    dest = last(main_.fwd[lane + side]);
    ego_lane_change_after_ = rng_.uniform(2.5, 6.0);
    place_ego(r, dest);
    reserve_ahead(40.0);
    r.spacing = rng_.uniform(10.0, 24.0);  // into a gap in moving traffic
  } else if (type_ == T::kConstructionZone) {
    const int side = lane == 0 ? 1 : lane == n - 1 ? -1 : (rng_.bernoulli(0.5) ? 1 : -1);
    dest = last(main_.fwd[lane + side]);
    place_ego(r, dest);
    // Cones close the ego lane from 60-90 m ahead for up to 40 m.
    const double ahead = rng_.uniform(60.0, 90.0);
    const auto [l, s] = along_from_ego(ahead);
    add_cones(l, s, std::min(40.0, mb_.centerline(l).length() - s));
    reserve_ahead(ahead + 45.0);
  } else if (type_ == T::kOvertake) {
    r.expert.lane_changes = true;
    r.expert.lc_threshold = 0.6;
    place_ego(r, dest);
    reserve_ahead(60.0);
    for (const std::vector<int>& passing : main_.fwd)
      if (passing != main_.fwd[lane])
        for (int l : passing) reserved_.push_back({l, {0.0, 1e9}});
    r.spacing = rng_.uniform(25.0, 45.0);
    const bool bike = rng_.bernoulli(0.4);
    const double slow = bike ? rng_.uniform(4.0, 5.5) : rng_.uniform(5.0, 7.0);
    add_lead(rng_.uniform(25.0, 45.0), slow, bike ? 1.8 : 9.0, bike ? 0.7 : 2.5,
             bike ? AgentType::kCyclist : AgentType::kVehicle, -1.0, slow);
  } else {
    if (type_ == T::kDenseLaneChanges) temper_ = Temper::kAssertive;
    r.spacing = type_ == T::kNearMultipleVehicles ? rng_.uniform(7.0, 11.0) : rng_.uniform(12.0, 20.0);
    if (type_ == T::kNearMultipleVehicles && rng_.bernoulli(0.5)) {
      // Half of them work their way to a neighbouring lane (an exit ahead).
      const int side = lane == 0 ? 1 : lane == n - 1 ? -1 : (rng_.bernoulli(0.5) ? 1 : -1);
      dest = last(main_.fwd[lane + side]);
      ego_lane_change_after_ = rng_.uniform(1.0, 5.0);
    }
    place_ego(r, dest);
    reserve_ahead(25.0);
  }
}

// Intersection approaches: turns and straight traversals, signalised or
// yielding, queues at the line, crosswalks on the exit leg.
void Composer::junction(Recipe& r) {
  const bool yield_tpl = type_ == T::kMediumLeftYield || type_ == T::kMediumStraightYield || type_ == T::kRightTurnYield;
  const bool signalised = !yield_tpl;
  const int lanes = type_ == T::kMediumLeftYield || type_ == T::kRightTurnYield ? 1 : rng_.uniform_int(1, 2);
  const int legs = (type_ == T::kStartingLeftTurn || type_ == T::kStartingRightTurn) && rng_.bernoulli(0.3) ? 3 : 4;
  const int minor_mask = yield_tpl ? 0b0101 : 0;  // legs 0 and 2 minor: the ego yields
  const bool left = type_ == T::kStartingLeftTurn || type_ == T::kLeftTurnYield || type_ == T::kMediumLeftYield;
  const bool right = type_ == T::kStartingRightTurn || type_ == T::kRightTurnYield;
  const int lane = left ? 0 : right ? lanes - 1 : lanes - 1;
  const bool stopped = type_ == T::kStationaryInTraffic || rng_.bernoulli(0.3);
  const bool starting = type_ == T::kStartingLeftTurn || type_ == T::kStartingRightTurn ||
                        type_ == T::kStartingStraightTrafficLightIntersectionTraversal;
  const double dist = type_ == T::kStationaryInTraffic ? rng_.uniform(25.0, 40.0)
                      : starting                       ? rng_.uniform(8.0, 25.0)
                                                       : rng_.uniform(20.0, 45.0);
  junction_scene(r, legs, lanes, signalised, minor_mask, lane, dist, stopped ? 0.0 : rng_.uniform(3.0, 7.0));
  const int target_leg = left ? 3 : right ? 1 : 2;
  int dest = exit_lane(target_leg < legs ? target_leg : 2, left ? 0 : right ? lanes - 1 : lane);
  if (legs == 3 && left) dest = exit_lane(2, 0);  // no leg 3: left is unavailable, go straight
  place_ego(r, dest);
  if (type_ == T::kStationaryInTraffic) {
    green_at(1, rng_.uniform(9.0, 14.0));
    // A queue stopped at the line ahead of the ego.
    const double line = mb_.centerline(ego_lane_).length();
    for (double s = line - 4.0; s > ego_s_ + 9.0; s -= rng_.uniform(6.5, 8.0)) {
      VehicleSpec q;
      q.lane = ego_lane_;
      q.s = s;
      q.speed = 0.0;
      q.profile = background_driver(rng_, temper_);
      q.profile.lane_changes = false;
      sim_->add_vehicle(q);
    }
    reserved_.push_back({ego_lane_, {0.0, 1e9}});
  } else if (signalised && left && type_ != T::kLeftTurnYield && rng_.bernoulli(0.5)) {
    green_at(0, rng_.uniform(0.5, 4.0));  // a protected left arrow
  } else if (type_ == T::kStartingLeftTurn) {
    // Or a permissive green: the ego turns through a gap in the
    // oncoming traffic.
    green_at(1, rng_.uniform(-6.0, 2.0));
  } else if (type_ == T::kLeftTurnYield) {
    // The permissive green is already running: the ego turns through a
    // gap or clears at the change, as drivers do.
    green_at(1, rng_.uniform(-12.0, -4.0));
  } else if (signalised) {
    green_at(1, rng_.uniform(-3.0, 4.0));
  }
  reserve_ahead(dist + 5.0);
  // Medium density: gaps exist, but the ego has to wait for one.
  if (type_ == T::kLeftTurnYield) r.spacing = rng_.uniform(35.0, 50.0);
  if (yield_tpl) {
    r.spacing = rng_.uniform(50.0, 80.0);
    inflow_scale_ = 0.4;
  }
  if (type_ == T::kRightTurnYield || rng_.bernoulli(0.4)) {
    // Pedestrians on the crosswalk of the exit leg.
    const auto& path = crosswalk_paths_[target_leg < legs ? target_leg : 2];
    add_crossing(path[0], path[1], 40.0, 0.0, true, true, rng_.uniform(1.0, 1.5));
  }
}

// Urban streets with pedestrians: crosswalks, jaywalkers, pickup / drop-off
// rows, parked vehicles to nudge around, close-call long-tail templates.
void Composer::urban_crossing(Recipe& r) {
  const bool nudge = type_ == T::kNudgeAroundParkedVehicle;
  const int n = nudge ? 1 : rng_.uniform_int(1, 2);
  if (type_ == T::kCloseStraightAssertive) temper_ = Temper::kAssertive;
  if (type_ == T::kCloseStraightCautious) temper_ = Temper::kCautious;
  const double lim = std::min(r.limit, 13.89);
  const std::vector<int> chain = road_scene(r, n, n, lim, 0.0, n - 1, rng_.uniform(0.6, 0.9));
  place_ego(r, last(chain));
  // Pedestrians set off when the ego is `trigger` metres away, so that it
  // meets them at a chosen distance: comfortably far at a crosswalk,
  // close for the long-tail jaywalkers. The spot is placed so that this
  // happens after the history (t > 2 s).
  const bool crosswalk = type_ == T::kWaitingForPedestrianToCross || type_ == T::kDualPedestrianChain;
  const bool close = type_ == T::kCloseStraightAssertive || type_ == T::kCloseStraightCautious ||
                     type_ == T::kCloseStraightMixed;
  const double v_lim = lim * r.expert.speed_factor;
  const double meet = crosswalk ? v_lim * v_lim / 4.0 + rng_.uniform(10.0, 25.0)
                      : close   ? v_lim * v_lim / 7.0 + rng_.uniform(6.0, 14.0)
                                : v_lim * v_lim / 6.0 + rng_.uniform(8.0, 20.0);
  const double trigger = meet + v_lim * (crosswalk ? 2.5 : 1.6);
  const double event = trigger + v_lim * 2.5 + rng_.uniform(0.0, 15.0);
  const double s_ref = 150.0 + event;
  std::vector<Vec2> path;
  if (crosswalk) {
    crosswalk_across(main_, s_ref, &path);
  } else {
    const double half_r = n * kLaneWidth + 2.0;
    path = {main_.reference.pose_at(s_ref, -half_r).position(), main_.reference.pose_at(s_ref, half_r).position()};
  }
  if (rng_.bernoulli(0.5)) std::swap(path[0], path[1]);
  reserve_ahead(event + 30.0);
  switch (type_) {
    case T::kWaitingForPedestrianToCross:
      for (int i = 0, k = rng_.uniform_int(1, 3); i < k; ++i)
        add_crossing(path[0] + (path[1] - path[0]).perp().normalized() * rng_.uniform(-1.0, 1.0),
                     path[1], trigger, 2.0, false, true, rng_.uniform(0.9, 1.4));
      break;
    case T::kDualPedestrianChain: {
      const double v1 = rng_.uniform(1.0, 1.4);
      add_crossing(path[0], path[1], trigger, 2.0, false, true, v1);
      // The second walker sets off when the first is about halfway.
      add_crossing(path[0], path[1], trigger, 2.0, false, true, rng_.uniform(1.0, 1.4));
      pending_peds_.back().delay = 0.5 * (path[1] - path[0]).norm() / v1;
      break;
    }
    case T::kTraversingPickupDropoff:
    case T::kNudgeAroundParkedVehicle: {
      const auto [l, s] = along_from_ego(event);
      if (nudge) {
        add_parked(l, s, rng_.uniform(0.6, 1.0));
        bg_nudge_ = true;
        r.spacing = rng_.uniform(10.0, 18.0);  // one lane each way: denser to reach min_agents
      } else {
        // A row at the kerb; the first one double-parked half in the
        // lane (the pickup), which the ego passes with a nudge.
        for (int i = 0, k = rng_.uniform_int(2, 4); i < k; ++i) {
          const double si = std::min(s + i * rng_.uniform(7.0, 10.0), mb_.centerline(l).length() - 3.0);
          add_parked(l, si, i == 0 ? rng_.uniform(0.6, 1.2) : rng_.uniform(0.0, 0.4));
        }
        bg_nudge_ = true;
        add_sidewalk_pedestrians(rng_.uniform_int(3, 6));
      }
      break;
    }
    default:  // jaywalkers
      add_crossing(path[0], path[1], trigger, 2.0, false, false, rng_.uniform(1.2, 1.8));
      if (type_ == T::kJaywalker) {
        const auto [l, s] = along_from_ego(event - 8.0);
        add_parked(l, s, 0.0);
      }
      break;
  }
}

std::vector<Vec2> box_corners(const Agent& a, int t) {
  Vec2 c[4];
  a.box_at(t).corners(c);
  return {c[0], c[1], c[2], c[3]};
}

// Drops agents that never come within `radius` of the ego, and lanes (with
// their links, crosswalks and drivable polygons) farther than `map_radius`
// from every ego pose.
void crop(Scene& scene, double radius, double map_radius) {
  const Agent& ego = scene.agents[0];
  std::vector<Vec2> ego_pts;
  for (int t = 0; t < scene.num_steps; t += 5)
    if (ego.valid[t]) ego_pts.push_back({ego.states[t].x, ego.states[t].y});
  auto near_ego = [&](const Vec2& p, double r) {
    for (const Vec2& e : ego_pts)
      if ((p - e).squared_norm() < r * r) return true;
    return false;
  };
  std::vector<Agent> kept{scene.agents[0]};
  for (size_t i = 1; i < scene.agents.size(); ++i) {
    const Agent& a = scene.agents[i];
    bool keep = false;
    for (int t = 0; t < scene.num_steps && !keep; t += 5)
      if (a.valid[t]) {
        const AgentState& s = a.states[t];
        const AgentState& e = ego.states[t];
        keep = ego.valid[t] && (Vec2(s.x, s.y) - Vec2(e.x, e.y)).squared_norm() < radius * radius;
      }
    if (keep) kept.push_back(a);
  }
  scene.agents = std::move(kept);

  MapData& map = scene.map;
  const int n = static_cast<int>(map.lanes.size());
  std::vector<int> remap(n, -1);
  std::vector<Lane> lanes;
  for (int l = 0; l < n; ++l) {
    bool keep = std::find(scene.route.begin(), scene.route.end(), l) != scene.route.end() &&
                near_ego(to_vec2(map.lanes[l].centerline.front()), map_radius * 1.5);
    for (const Vec2f& p : map.lanes[l].centerline) keep = keep || near_ego(to_vec2(p), map_radius);
    if (keep) {
      remap[l] = static_cast<int>(lanes.size());
      lanes.push_back(map.lanes[l]);
    }
  }
  auto fix = [&](int32_t idx) { return idx < 0 ? -1 : remap[idx]; };
  auto fix_list = [&](std::vector<int32_t>& v) {
    std::vector<int32_t> out;
    for (int32_t x : v)
      if (remap[x] >= 0) out.push_back(remap[x]);
    v = std::move(out);
  };
  for (Lane& l : lanes) {
    l.left = fix(l.left);
    l.right = fix(l.right);
    fix_list(l.successors);
    fix_list(l.predecessors);
  }
  // Lane groups renumbered densely in order of appearance.
  std::vector<int> group_map;
  for (Lane& l : lanes) {
    auto it = std::find(group_map.begin(), group_map.end(), l.lane_group);
    if (it == group_map.end()) {
      group_map.push_back(l.lane_group);
      l.lane_group = static_cast<int32_t>(group_map.size()) - 1;
    } else {
      l.lane_group = static_cast<int32_t>(it - group_map.begin());
    }
  }
  map.lanes = std::move(lanes);
  std::vector<int32_t> route;
  for (int32_t l : scene.route)
    if (remap[l] >= 0) route.push_back(remap[l]);
    else break;  // keep the route a connected prefix
  scene.route = std::move(route);
  std::vector<TrafficLight> lights;
  for (TrafficLight& tl : scene.traffic_lights)
    if (remap[tl.lane] >= 0) {
      tl.lane = remap[tl.lane];
      lights.push_back(std::move(tl));
    }
  scene.traffic_lights = std::move(lights);
  auto poly_near = [&](const std::vector<Vec2f>& poly) {
    for (const Vec2f& p : poly)
      if (near_ego(to_vec2(p), map_radius)) return true;
    return false;
  };
  std::vector<Crosswalk> cws;
  for (Crosswalk& c : map.crosswalks)
    if (poly_near(c.polygon)) cws.push_back(std::move(c));
  map.crosswalks = std::move(cws);
  std::vector<std::vector<Vec2f>> drivable;
  for (auto& p : map.drivable_area)
    if (poly_near(p)) drivable.push_back(std::move(p));
  map.drivable_area = std::move(drivable);
}

}  // namespace

bool first_collision(const Scene& scene, int* agent_a, int* agent_b, int* step) {
  const int n = static_cast<int>(scene.agents.size());
  std::vector<double> radius(n);
  for (int i = 0; i < n; ++i) radius[i] = 0.5 * std::sqrt(double(scene.agents[i].length) * scene.agents[i].length +
                                                         double(scene.agents[i].width) * scene.agents[i].width);
  std::vector<int> ids;
  for (int t = 0; t < scene.num_steps; ++t) {
    ids.clear();
    for (int i = 0; i < n; ++i)
      if (scene.agents[i].valid[t]) ids.push_back(i);
    for (size_t p = 0; p < ids.size(); ++p) {
      const Agent& a = scene.agents[ids[p]];
      const bool soft_a = a.type == AgentType::kPedestrian || a.type == AgentType::kStatic;
      for (size_t q = p + 1; q < ids.size(); ++q) {
        const Agent& b = scene.agents[ids[q]];
        if (soft_a && (b.type == AgentType::kPedestrian || b.type == AgentType::kStatic)) continue;
        // Bounding circles first; boxes only for the few close pairs.
        const double r = radius[ids[p]] + radius[ids[q]];
        const double dx = double(a.states[t].x) - b.states[t].x, dy = double(a.states[t].y) - b.states[t].y;
        if (dx * dx + dy * dy > r * r) continue;
        if (boxes_overlap(a.box_at(t), b.box_at(t))) {
          *agent_a = ids[p];
          *agent_b = ids[q];
          *step = t;
          return true;
        }
      }
    }
  }
  return false;
}

int agents_near_ego(const Scene& scene, int step, double radius) {
  const Agent& ego = scene.agents[0];
  if (!ego.valid[step]) return 0;
  int count = 0;
  for (size_t i = 1; i < scene.agents.size(); ++i) {
    const Agent& a = scene.agents[i];
    if (!a.valid[step]) continue;
    const Vec2 d(a.states[step].x - ego.states[step].x, a.states[step].y - ego.states[step].y);
    count += d.squared_norm() < radius * radius;
  }
  return count;
}

bool ego_in_drivable_area(const Scene& scene, double tolerance) {
  const MapIndex map(scene.map);
  const Agent& ego = scene.agents[0];
  for (int t = 0; t < scene.num_steps; ++t) {
    if (!ego.valid[t]) continue;
    for (const Vec2& c : box_corners(ego, t))
      if (map.distance_outside_drivable(c, tolerance + 1.0) > tolerance) return false;
  }
  return true;
}

void validate(const GeneratorConfig& cfg) {
  auto fail = [](const std::string& key, const std::string& why) {
    throw std::invalid_argument("generate." + key + ": " + why);
  };
  if (cfg.num_train < 0) fail("num_train", "must be >= 0");
  if (cfg.val14_per_type < 0 || cfg.test14_random_per_type < 0 || cfg.test14_hard_pool_per_type < 0 ||
      cfg.interplan_per_template < 0)
    fail("*_per_type", "split sizes must be >= 0");
  if (cfg.duration_s < cfg.history_s + 1.0) fail("duration_s", "must exceed history_s by at least 1 s");
  if (cfg.history_s < 0.0) fail("history_s", "must be >= 0");
  if (cfg.min_agents < 1 || cfg.max_agents < cfg.min_agents)
    fail("min_agents", "need 1 <= min_agents <= max_agents");
  if (cfg.max_agents > 4096) fail("max_agents", "must be at most 4096 (what a scene file may hold)");
  if (cfg.agent_radius <= 0.0) fail("agent_radius", "must be > 0");
  if (cfg.map_radius <= 0.0) fail("map_radius", "must be > 0");
  if (cfg.lane_point_spacing <= 0.1) fail("lane_point_spacing", "must be > 0.1");
  if (cfg.max_attempts < 1) fail("max_attempts", "must be >= 1");
  if (cfg.threads < 0) fail("threads", "must be >= 0");
  if (cfg.output_dir.empty()) fail("output_dir", "is empty: name the directory the split files go to");
  if (cfg.duration_s > 3600.0) fail("duration_s", "must be at most 3600 s");
  for (const std::string& s : cfg.splits) {
    try {
      const Split sp = split_from_name(s);
      if (sp == Split::kTest14Hard) fail("splits", "test14-hard is selected by `awm select-hard`, not generated");
    } catch (const std::invalid_argument& e) {
      fail("splits", e.what());
    }
  }
  for (const std::string& t : cfg.train_types) {
    try {
      scenario_type_from_name(t);
    } catch (const std::invalid_argument& e) {
      fail("train_types", e.what());
    }
  }
}

int split_size(const GeneratorConfig& cfg, Split split) {
  switch (split) {
    case Split::kTrain: return cfg.num_train;
    case Split::kVal14: return cfg.val14_per_type * kNumNuplanScenarioTypes;
    case Split::kTest14Random: return cfg.test14_random_per_type * kNumNuplanScenarioTypes;
    case Split::kTest14HardPool: return cfg.test14_hard_pool_per_type * kNumNuplanScenarioTypes;
    case Split::kInterplan: return cfg.interplan_per_template * (kNumScenarioTypes - kNumNuplanScenarioTypes);
    case Split::kTest14Hard: return 0;
  }
  return 0;
}

uint64_t scene_seed(const GeneratorConfig& cfg, Split split, int index) {
  return derive_seed(derive_seed(cfg.seed, 1000 + static_cast<uint64_t>(split)), static_cast<uint64_t>(index));
}

ScenarioType scene_type(const GeneratorConfig& cfg, Split split, int index) {
  switch (split) {
    case Split::kTrain: {
      if (!cfg.train_types.empty())
        return scenario_type_from_name(cfg.train_types[index % cfg.train_types.size()]);
      return static_cast<ScenarioType>(index % kNumScenarioTypes);
    }
    case Split::kInterplan:
      return static_cast<ScenarioType>(kNumNuplanScenarioTypes + index % (kNumScenarioTypes - kNumNuplanScenarioTypes));
    default:
      return static_cast<ScenarioType>(index % kNumNuplanScenarioTypes);
  }
}

Scene compose_scene(const GeneratorConfig& cfg, Split split, ScenarioType type, uint64_t seed) {
  Composer composer(cfg, type, seed);
  Scene scene = composer.compose();
  scene.split = split;
  crop(scene, cfg.agent_radius, cfg.map_radius);
  return scene;
}

Scene generate_scene(const GeneratorConfig& cfg, Split split, ScenarioType type, uint64_t seed,
                     GenerationStats* stats) {
  GenerationStats local;
  for (int attempt = 0; attempt < cfg.max_attempts; ++attempt) {
    ++local.attempts;
    Scene scene = compose_scene(cfg, split, type, attempt == 0 ? seed : derive_seed(seed, 100 + attempt));
    scene.seed = seed;
    const int n = agents_near_ego(scene, scene.history_steps, cfg.agent_radius);
    bool ok = true;
    if (n < cfg.min_agents || n > cfg.max_agents) {
      ++local.rejected_agent_count;
      local.last_rejection = std::to_string(n) + " agents near the ego";
      ok = false;
    }
    // Collision-free logs: re-check on the stored (cropped, float) scene.
    int ci, cj, ct;
    if (ok && first_collision(scene, &ci, &cj, &ct)) {
      ok = false;
      ++local.rejected_collision;
      local.last_rejection = "agents " + std::to_string(ci) + " (" + agent_type_name(scene.agents[ci].type) +
                             ") and " + std::to_string(cj) + " (" + agent_type_name(scene.agents[cj].type) +
                             ") overlap at step " + std::to_string(ct);
    }
    if (ok && !ego_in_drivable_area(scene)) {
      ++local.rejected_offroad;
      local.last_rejection = "ego leaves the drivable area";
      ok = false;
    }
    std::string why;
    if (ok && !matches_scenario_type(scene, &why)) {
      ++local.rejected_type;
      local.last_rejection = why;
      ok = false;
    }
    if (ok) {
      if (stats) *stats += local;
      return scene;
    }
  }
  throw std::runtime_error("scene seed " + std::to_string(seed) + " (" + scenario_type_name(type) +
                           "): no valid scene in " + std::to_string(cfg.max_attempts) +
                           " attempts (collisions " + std::to_string(local.rejected_collision) +
                           ", agent count " + std::to_string(local.rejected_agent_count) +
                           ", off-road " + std::to_string(local.rejected_offroad) + ", type " +
                           std::to_string(local.rejected_type) + "; last: " +
                           local.last_rejection + ")");
}

std::vector<Scene> generate_split(const GeneratorConfig& cfg, Split split,
                                  const std::function<void(int, int)>& progress,
                                  GenerationStats* total_stats) {
  const int total = split_size(cfg, split);
  std::vector<Scene> scenes(total);
  std::vector<GenerationStats> stats(total);
  std::vector<std::string> errors;
  std::mutex error_mutex;
  std::atomic<int> next{0}, done{0};
  const int workers = std::max(1, std::min(total, cfg.threads > 0 ? cfg.threads : static_cast<int>(std::thread::hardware_concurrency())));
  // Workers take scene indices in turn; the calling thread, which also
  // works, reports progress. Results land at their index: order and content
  // do not depend on the number of threads.
  auto work = [&](bool report) {
    for (int i; (i = next.fetch_add(1)) < total;) {
      try {
        scenes[i] = generate_scene(cfg, split, scene_type(cfg, split, i), scene_seed(cfg, split, i), &stats[i]);
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(error_mutex);
        errors.push_back(e.what());
      }
      const int finished = done.fetch_add(1) + 1;
      if (report && progress) progress(finished, total);
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < workers; ++w) pool.emplace_back(work, false);
  work(true);
  for (auto& t : pool) t.join();
  if (progress) progress(total, total);
  if (!errors.empty()) {
    std::sort(errors.begin(), errors.end());
    throw std::runtime_error(std::to_string(errors.size()) + " scene(s) of split " + split_name(split) +
                             " failed; first: " + errors.front());
  }
  if (total_stats)
    for (const GenerationStats& s : stats) *total_stats += s;
  return scenes;
}

SplitStatistics split_statistics(const std::vector<Scene>& scenes, double radius) {
  SplitStatistics r;
  r.scenes = static_cast<int>(scenes.size());
  int comfortable = 0;
  long agents = 0;
  for (const Scene& s : scenes) {
    comfortable += check_comfort_in_context(s.ego().states, s.dt, s.history_steps).comfortable();
    const int n = agents_near_ego(s, s.history_steps, radius);
    agents += n;
    r.agents_max = std::max(r.agents_max, n);
    ++r.per_type[static_cast<int>(s.type)];
  }
  if (!scenes.empty()) {
    r.comfortable = double(comfortable) / scenes.size();
    r.agents_mean = double(agents) / scenes.size();
  }
  return r;
}

}  // namespace awm
