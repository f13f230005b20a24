// Hand-built scenes with known geometry: the straight roads and platoons
// that unit tests reason about exactly and that `awm bench` times the
// simulator on (the generated suite's scenes vary too much to time).
#pragma once

#include "scenario/scene.h"

namespace awm {

/// One lane along +x at y = 0, its centreline every 2 m from x_begin to
/// x_end (boundaries on the centreline), inside a drivable rectangle.
struct StraightRoad {
  int x_begin = 0;
  int x_end = 400;
  float drivable_half_width = 3.5f;  ///< the drivable rectangle spans y in [-w, w]
  float speed_limit = 13.9f;         ///< m/s
  int num_steps = 121;
  int history_steps = 20;
  bool on_route = false;             ///< the lane is the ego's route
};

/// The road with no agents yet.
Scene straight_road_scene(const StraightRoad& road);

/// An agent valid at every step of `num_steps`, driving along +x at y at
/// constant `speed`: x = x0 + speed * 0.1 * t at step t.
Agent straight_agent(double x0, double y, double speed, int num_steps);

/// A 5-lane straight road in 50 m lane pieces (as generated maps are) with
/// `agents` vehicles (the ego included, in the middle lane) in platoons 14 m
/// apart at 10 m/s, their logs straight on: the closed-loop benchmark scene.
Scene platoon_road_scene(int agents);

}  // namespace awm
