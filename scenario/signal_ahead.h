// The traffic signal an agent drives towards, as the learned models read it:
// the rule planners and the logged drivers stop at red connectors, so a
// learned driver needs the same cue as an input (DESIGN.md 4.5).
#pragma once

#include <utility>
#include <vector>

#include "scenario/map_index.h"

namespace awm {

/// The next signalised connector ahead of an agent.
struct SignalAhead {
  int status = 0;         ///< 0: none within reach; else 1 + TrafficLightStatus (1 green, 2 yellow, 3 red, 4 unknown)
  double distance = 0.0;  ///< along the lanes to the connector's entry, m (0 when none)
  bool operator==(const SignalAhead& o) const { return status == o.status && distance == o.distance; }
};
constexpr int kNumSignalStates = 5;

/// The lane an agent drives on, in its own terms: where it sits on the lane
/// and how the lane bends ahead of it (the ego along its route, others along
/// the straightest successors).
struct LaneFrame {
  bool on_lane = false;        ///< a lane was found within its half width (+ 0.5 m)
  double lateral = 0.0;        ///< left of the centreline, m
  double heading_error = 0.0;  ///< pose heading minus lane direction, rad (wrapped)
  double turn_near = 0.0;      ///< lane direction kLaneTurnNear m ahead minus the agent's heading, rad
  double turn_far = 0.0;       ///< the same kLaneTurnFar m ahead
  bool operator==(const LaneFrame& o) const {
    return on_lane == o.on_lane && lateral == o.lateral && heading_error == o.heading_error &&
           turn_near == o.turn_near && turn_far == o.turn_far;
  }
};
constexpr double kLaneTurnNear = 10.0, kLaneTurnFar = 30.0;  ///< m

/// Looks up SignalAhead for poses of one scene. From the lane the pose is
/// on, it walks the successors up to `reach` metres and reports the first
/// signalised connector: on the scene's route when `follow_route` (the ego),
/// else the straightest one (other agents' turns are not known). An agent
/// on a signalised connector within 1 m of its entry still faces it; one
/// further inside the junction faces none.
class SignalLocator {
 public:
  explicit SignalLocator(const Scene& scene, double reach = 60.0);
  SignalAhead at(const Pose2& pose, int step, bool follow_route) const;
  /// The lane `pose` is on (MapIndex::locate) and its direction ahead.
  LaneFrame lane_at(const Pose2& pose, bool follow_route) const;
  /// at() and lane_at() of one pose from one map lookup (what the model
  /// inputs read at every agent step).
  std::pair<SignalAhead, LaneFrame> read(const Pose2& pose, int step, bool follow_route) const;

 private:
  SignalAhead signal_on(const LaneMatch& m, int step, bool follow_route) const;
  LaneFrame frame_on(const LaneMatch& m, const Pose2& pose, bool follow_route) const;
  /// The successor of `lane` to follow: on the route, else the straightest.
  int next_lane(int lane, bool follow_route, bool signalised_only) const;

  const Scene& scene_;
  /// Lane direction `ahead` metres past arc length s of `lane`, through successors.
  double heading_ahead(int lane, double s, double ahead, bool follow_route) const;

  MapIndex index_;
  bool has_signals_;
  double reach_;
  std::vector<int> light_of_lane_;  ///< index into scene.traffic_lights, -1 if none
  std::vector<double> turn_;        ///< |heading change| from a lane's first to its last segment
  std::vector<uint8_t> on_route_;
};

}  // namespace awm
