// The traffic signal an agent drives towards, as the learned models read it:
// the rule planners and the logged drivers stop at red connectors, so a
// learned driver needs the same cue as an input (DESIGN.md 4.5).
#pragma once

#include <optional>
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

 private:
  /// The successor of `lane` to follow: on the route, else the straightest.
  int next_lane(int lane, bool follow_route, bool signalised_only) const;

  const Scene& scene_;
  std::optional<MapIndex> index_;   ///< only for a scene with signals
  double reach_;
  std::vector<int> light_of_lane_;  ///< index into scene.traffic_lights, -1 if none
  std::vector<double> turn_;        ///< |heading change| from a lane's first to its last segment
  std::vector<uint8_t> on_route_;
};

}  // namespace awm
