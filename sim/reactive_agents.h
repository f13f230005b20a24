// nuPlan's reactive traffic (R mode, DESIGN.md 4.4): every logged vehicle
// present at the closed-loop start is driven by IDM along its own logged
// path, following the nearest agent ahead on that path and stopping for red
// lights on it.
#pragma once

#include <utility>
#include <vector>

#include "core/geometry.h"
#include "scenario/map_index.h"
#include "scenario/scene.h"
#include "sim/agent_grid.h"

namespace awm {

class ReactiveAgents {
 public:
  /// The vehicles of `log` valid at scene step `start`.
  ReactiveAgents(const Scene& log, const MapIndex& map, int start);

  /// Advances every reactive vehicle from step t to t + 1 of `world` (the
  /// simulated scene: its states at t are read, its states at t + 1 of the
  /// reactive vehicles written).
  void step(int t, double dt, Scene* world);

  size_t size() const { return vehicles_.size(); }

 private:
  struct Vehicle {
    int index = -1;  // into the scene's agents
    Polyline path;
    double s = 0.0, v = 0.0, v0 = 10.0;
    std::vector<std::pair<double, int>> lights;  // (arc length of the connector entry, light index)
  };
  static Vehicle make(const Scene& log, const MapIndex& map, const Agent& a, int start, int index);

  const Scene& log_;
  std::vector<Vehicle> vehicles_;
  AgentGrid grid_;                             // the world's agents at the current step
  std::vector<int> near_;                      // scratch: grid candidates
  std::vector<std::pair<double, int>> ahead_;  // scratch: (distance ahead, agent)
};

}  // namespace awm
