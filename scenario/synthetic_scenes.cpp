#include "scenario/synthetic_scenes.h"

namespace awm {

Scene straight_road_scene(const StraightRoad& r) {
  Scene s;
  s.num_steps = r.num_steps;
  s.history_steps = r.history_steps;
  Lane lane;
  for (int x = r.x_begin; x <= r.x_end; x += 2) lane.centerline.push_back({float(x), 0.f});
  lane.left_boundary = lane.right_boundary = lane.centerline;
  lane.speed_limit = r.speed_limit;
  s.map.lanes = {lane};
  const float x0 = float(r.x_begin), x1 = float(r.x_end), w = r.drivable_half_width;
  s.map.drivable_area = {{{x0, -w}, {x1, -w}, {x1, w}, {x0, w}}};
  if (r.on_route) s.route = {0};
  return s;
}

Agent straight_agent(double x0, double y, double speed, int num_steps) {
  Agent a;
  a.states.resize(num_steps);
  a.valid.assign(num_steps, 1);
  for (int t = 0; t < num_steps; ++t)
    a.states[t] = {float(x0 + speed * 0.1 * t), float(y), 0.f, float(speed), 0.f};
  return a;
}

Scene platoon_road_scene(int agents) {
  Scene scene;
  scene.num_steps = 200;
  scene.history_steps = 20;
  const int pieces = 60, x0 = -200;
  for (int k = 0; k < 5; ++k) {
    const float y = 3.5f * (k - 2);
    for (int p = 0; p < pieces; ++p) {
      Lane lane;
      for (int x = x0 + 50 * p; x <= x0 + 50 * (p + 1); x += 2) {
        lane.centerline.push_back({float(x), y});
        lane.left_boundary.push_back({float(x), y + 1.75f});
        lane.right_boundary.push_back({float(x), y - 1.75f});
      }
      lane.width = 3.5f;
      lane.speed_limit = 12.f;
      const int id = k * pieces + p;
      if (p > 0) lane.predecessors = {id - 1};
      if (p + 1 < pieces) lane.successors = {id + 1};
      scene.map.lanes.push_back(lane);
      if (k == 2 && p >= 4) scene.route.push_back(id);  // from the piece holding x = 0
    }
  }
  scene.map.drivable_area = {{{float(x0), -8.75f}, {float(x0 + 50 * pieces), -8.75f},
                              {float(x0 + 50 * pieces), 8.75f}, {float(x0), 8.75f}}};
  for (int i = 0; i < agents; ++i) {
    // The ego (i = 0) in the middle lane; the others 14 m apart per lane,
    // half of them behind it.
    const int lane = i == 0 ? 2 : i % 5, slot = i == 0 ? 0 : i / 5 + (lane == 2 ? 1 : 0);
    const double start = i == 0 ? 0.0 : 14.0 * (slot - agents / 10);
    // At `start` when the closed loop begins, at the end of the history.
    const double speed = 10.0;
    scene.agents.push_back(
        straight_agent(start - speed * 0.1 * scene.history_steps, 3.5 * (lane - 2), speed, scene.num_steps));
  }
  return scene;
}

}  // namespace awm
