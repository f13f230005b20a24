// The microscopic traffic simulator behind the synthetic suite: IDM car
// following with MOBIL lane changes on the lane graph, traffic signals,
// yielding at lane conflicts, pedestrians with gap acceptance, cyclists,
// parked vehicles and static objects, and a competent expert (the ego) that
// follows a lane-level plan to a destination lane. It records 10 Hz logs.
//
// This is the *generator's* world; closed-loop evaluation has its own
// batched simulator (rollout/, issue 3).
#pragma once

#include <cstdint>
#include <vector>

#include "core/geometry.h"
#include "scenario/map_builder.h"
#include "core/random.h"
#include "scenario/scene.h"

namespace awm {

/// Driver parameters (IDM: Treiber et al.; MOBIL: Kesting et al.).
struct DriverProfile {
  double speed_factor = 1.0;   ///< desired speed / speed limit
  double headway = 1.5;        ///< s
  double min_gap = 2.0;        ///< m
  double max_accel = 1.5;      ///< m/s^2
  double comfort_decel = 2.0;  ///< m/s^2
  double max_decel = 6.0;      ///< emergency braking, m/s^2
  double max_jerk = 3.0;       ///< m/s^3, bound on the change of acceleration
  double max_lat_accel = 2.0;  ///< curve speed, m/s^2
  double politeness = 0.3;     ///< MOBIL p
  double lc_threshold = 0.2;   ///< MOBIL a_thr, m/s^2
  double safe_decel = 3.0;     ///< MOBIL b_safe, m/s^2
  double gap_acceptance = 3.0; ///< s of margin when yielding at a conflict
  double max_speed = 1e9;      ///< absolute cap on the desired speed, m/s
  double max_emergency_jerk = 12.0;  ///< jerk bound while braking hard, m/s^3
  bool lane_changes = true;
  bool obeys_lights = true;
};

struct VehicleSpec {
  AgentType type = AgentType::kVehicle;
  double length = 4.6;
  double width = 1.9;
  int lane = -1;
  double s = 0.0;
  double speed = 0.0;
  DriverProfile profile;
  double lateral = 0.0;       ///< fixed offset from the lane centre (cyclists)
  int destination = -1;       ///< lane to reach by a lane-level plan; -1 wanders
  double lane_change_after = 0.0;  ///< planned lane changes wait until this time
  double stop_time = -1.0;    ///< scripted: brake to a stop at this time...
  double stop_duration = 0.0; ///< ...and hold for this long
  double stop_decel = 1.6;    ///< ...braking at about this rate, m/s^2
  bool can_nudge = false;     ///< shifts within the lane around parked obstacles
};

struct PedestrianSpec {
  AgentType type = AgentType::kPedestrian;
  std::vector<Vec2> path;
  double speed = 1.3;
  double start_time = 0.0;            ///< starts walking at this time...
  double trigger_ego_distance = -1.0; ///< ...and once the ego is this close (if > 0)
  double delay = 0.0;                 ///< seconds between the trigger and setting off
  bool cautious = true;               ///< waits for a gap before stepping onto the road
  bool at_crosswalk = true;           ///< vehicles anticipate crosswalk users
};

struct StaticSpec {
  AgentType type = AgentType::kStatic;  ///< kStatic or a parked kVehicle
  Pose2 pose;
  double length = 0.5;
  double width = 0.5;
};

class TrafficSim {
 public:
  TrafficSim(const MapBuilder& map, double dt, uint64_t seed);

  /// The first agent added (agent 0) must be the ego.
  int add_vehicle(const VehicleSpec& spec);
  int add_pedestrian(const PedestrianSpec& spec);
  int add_static(const StaticSpec& spec);
  void add_signal(const SignalPlan& plan);
  /// New vehicles enter at the start of `lane` (a lane without predecessors)
  /// at `rate` vehicles per second when its first metres are free.
  void add_inflow(int lane, double rate, const DriverProfile& profile, double speed);

  /// True when a vehicle of `length` at (lane, s) keeps `margin` metres to
  /// every vehicle and obstacle already on that lane.
  bool is_free(int lane, double s, double length, double margin) const;

  /// Simulates `num_steps` steps of `dt`, recording every agent.
  void run(int num_steps);

  /// The recorded logs, [num agents] with states [num_steps].
  const std::vector<Agent>& agents() const { return agents_; }
  /// Lanes agent 0 (the ego) drove, in order, followed by its remaining plan.
  std::vector<int32_t> ego_route() const;
  /// Traffic-light states of every signalised connector.
  std::vector<TrafficLight> traffic_lights() const;

 private:
  struct Occupant {
    double s;
    double half_length;
    double lo, hi;  ///< lateral extent relative to the lane centre
    double v;
    int vehicle;    ///< index into vehicles_, -1 for others
    bool is_static;
  };
  struct Vehicle {
    int agent = -1;
    VehicleSpec spec;
    std::vector<int> path;
    size_t path_idx = 0;
    double s = 0.0, v = 0.0, a = 0.0;
    double d = 0.0, d_dot = 0.0, d_target = 0.0;
    double odometer = 0.0, stop_wall = -1.0;
    int pending_lc = -1;       ///< planned lateral move to this lane
    bool wall_at_path_end = false;
    bool active = true;
    double last_idm = 0.0;
    double lead_gap = 1e9, lead_v = 0.0;  ///< leader at the last step
    double v0 = 0.0;          ///< desired speed, refreshed every 0.5 s
    int v0_step = -1000;
    std::vector<double> cost_to_go;  ///< metres to the destination per lane (plan)
    Rng rng;
  };
  struct Crossing {
    int lane;
    double s_lane;
    double s_path;
  };
  struct Pedestrian {
    int agent = -1;
    PedestrianSpec spec;
    Polyline path;
    std::vector<Crossing> crossings;
    double s = 0.0, v = 0.0, s_enter = 0.0;
    double triggered_at = -1.0;
    bool started = false, active = true;
  };
  struct Obstacle {
    double gap;
    double v;
  };

  int lane_at(const Vehicle& veh) const { return veh.path[veh.path_idx]; }
  double lane_length(int lane) const { return map_.centerline(lane).length(); }
  void plan_route(Vehicle& veh);
  void wander_path(Vehicle& veh, int from_lane);
  void build_occupancy();
  int index_of(const Vehicle& veh) const { return static_cast<int>(&veh - vehicles_.data()); }
  Obstacle find_leader(const Vehicle& veh) const;
  double desired_speed(const Vehicle& veh) const;
  double cached_desired_speed(Vehicle& veh) const;
  double idm(const DriverProfile& p, double v, double v0, const Obstacle& lead) const;
  void update_nudge(Vehicle& veh) const;
  void consider_lane_change(Vehicle& veh);
  bool lane_change_safe(const Vehicle& veh, int target, double* gain) const;
  void execute_lane_change(Vehicle& veh, int target);
  bool conflict_threat(const Vehicle& veh, int other_lane, double s_other, double t_clear,
                       bool zone_only) const;
  void settle_initial_speeds();
  void step_vehicle(Vehicle& veh);
  void step_pedestrian(Pedestrian& ped);
  void record(int step);
  void spawn_inflow();
  TrafficLightStatus light(int lane) const;
  int new_agent(AgentType type, double length, double width);

  const MapBuilder& map_;
  double dt_;
  Rng rng_;
  int num_steps_ = 0;
  int step_ = 0;
  double time_ = 0.0;
  std::vector<LaneConflict> conflicts_;
  std::vector<std::vector<int>> conflicts_of_lane_;  ///< indices into conflicts_
  std::vector<std::vector<double>> curvature_;       ///< |kappa| per lane vertex
  std::vector<std::vector<double>> curvature_rate_;  ///< |dkappa/ds| per lane vertex
  std::vector<SignalPlan> signals_;
  std::vector<std::pair<int, uint32_t>> signal_of_lane_;  ///< (plan, phase mask) or (-1, 0)
  std::vector<std::vector<Occupant>> occupancy_;     ///< per lane, rebuilt every step
  std::vector<std::vector<Occupant>> static_occupancy_;
  struct Inflow {
    int lane;
    double rate;
    DriverProfile profile;
    double speed;
  };
  std::vector<Inflow> inflows_;
  std::vector<Vehicle> vehicles_;
  std::vector<Pedestrian> pedestrians_;
  std::vector<Agent> agents_;
  std::vector<std::pair<int, AgentState>> statics_;
  std::vector<int32_t> ego_visited_;
  std::vector<std::vector<uint8_t>> light_log_;     ///< [lanes][steps] for signalised lanes
};

}  // namespace awm
