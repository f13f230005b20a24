#include "scenario/dataset_checks.h"

#include <cmath>
#include <cstring>

namespace awm::dataset_detail {

bool states_plausible(const AgentState* p, size_t n) {
  bool ok = true;
  for (size_t i = 0; i < n; ++i) {
    const AgentState& x = p[i];
    ok &= std::fabs(x.x) <= kMaxCoordinate && std::fabs(x.y) <= kMaxCoordinate &&
          std::fabs(x.heading) <= kMaxHeading && x.vx * x.vx + x.vy * x.vy <= kMaxSpeed * kMaxSpeed;
  }
  return ok;
}

bool points_plausible(const Vec2f* p, size_t n) {
  bool ok = true;
  for (size_t i = 0; i < n; ++i) ok &= std::fabs(p[i].x) <= kMaxCoordinate && std::fabs(p[i].y) <= kMaxCoordinate;
  return ok;
}

bool flags_binary(const uint8_t* v, size_t n) {
  unsigned acc = 0;
  for (size_t i = 0; i < n; ++i) acc |= v[i] & 0xfeu;
  return acc == 0;
}

[[noreturn]] void fail(const std::string& where, const std::string& what) {
  throw DatasetError(where + ": " + what);
}

namespace {

void check_points(const std::vector<Vec2f>& pts, const std::string& where, const char* kind, size_t index,
                  const char* part = "") {
  if (points_plausible(pts.data(), pts.size())) return;
  for (size_t i = 0; i < pts.size(); ++i)
    if (!points_plausible(&pts[i], 1))
      fail(where, fmt::format("{} {}: {}point {} is not finite within {} m ({}, {})", kind, index, part, i,
                              kMaxCoordinate, pts[i].x, pts[i].y));
}

}  // namespace

void validate_scene(const Scene& s, int T, const std::string& where, bool states_checked, bool points_checked) {
  const int st = static_cast<int>(s.type), sp = static_cast<int>(s.split);
  if (st >= kNumScenarioTypes)
    fail(where, fmt::format("scenario type code {} out of range [0, {})", st, kNumScenarioTypes));
  if (sp >= kNumSplits) fail(where, fmt::format("split code {} out of range [0, {})", sp, kNumSplits));
  if (s.num_steps != T) fail(where, fmt::format("num_steps {} differs from the file's {}", s.num_steps, T));
  if (s.history_steps < 0 || s.history_steps > s.num_steps)
    fail(where, fmt::format("history_steps {} outside [0, num_steps = {}]", s.history_steps, s.num_steps));
  if (!(s.dt > 0.f && s.dt <= kMaxDt)) fail(where, fmt::format("dt {} is outside (0, {}] s", s.dt, kMaxDt));
  if (!points_plausible(&s.goal, 1))
    fail(where, fmt::format("goal ({}, {}) is not finite within {} m", s.goal.x, s.goal.y, kMaxCoordinate));
  if (s.agents.empty()) fail(where, "has no agents (agent 0 must be the ego)");

  for (size_t a = 0; a < s.agents.size(); ++a) {
    const Agent& ag = s.agents[a];
    const int code = static_cast<int>(ag.type);
    if (code >= kNumAgentTypes)
      fail(where, fmt::format("agent {}: type code {} out of range [0, {})", a, code, kNumAgentTypes));
    if (!(ag.length >= 0.f && ag.length <= kMaxBoxSide && ag.width >= 0.f && ag.width <= kMaxBoxSide))
      fail(where, fmt::format("agent {}: box {} x {} is not a size in [0, {}] m", a, ag.length, ag.width, kMaxBoxSide));
    if (ag.states.size() != static_cast<size_t>(T) || ag.valid.size() != static_cast<size_t>(T))
      fail(where, fmt::format("agent {}: has {} states and {} valid flags, expected num_steps = {}", a,
                              ag.states.size(), ag.valid.size(), T));
    if (states_checked ||
        (states_plausible(ag.states.data(), ag.states.size()) && flags_binary(ag.valid.data(), ag.valid.size())))
      continue;
    for (int t = 0; t < T; ++t) {
      const AgentState& x = ag.states[t];
      if (ag.valid[t] > 1)
        fail(where, fmt::format("agent {}: valid flag {} at step {} (must be 0 or 1)", a, ag.valid[t], t));
      if (ag.valid[t] && !states_plausible(&x, 1))
        fail(where,
             fmt::format("agent {}: state at step {} is not finite within {} m, {} rad, {} m/s (x={}, y={}, "
                         "heading={}, vx={}, vy={})",
                         a, t, kMaxCoordinate, kMaxHeading, kMaxSpeed, x.x, x.y, x.heading, x.vx, x.vy));
    }
  }

  const int n = static_cast<int>(s.map.lanes.size());
  auto check_link = [&](int32_t v, int lo, size_t lane, const char* what) {
    if (v < lo || v >= n)
      fail(where, fmt::format("lane {}: {} {} out of range [{}, {}) (the scene has {} lanes)", lane, what, v,
                              lo, n, n));
  };
  for (size_t l = 0; l < s.map.lanes.size(); ++l) {
    const Lane& lane = s.map.lanes[l];
    if (!points_checked) {
      check_points(lane.centerline, where, "lane", l, "centerline ");
      check_points(lane.left_boundary, where, "lane", l, "left boundary ");
      check_points(lane.right_boundary, where, "lane", l, "right boundary ");
    }
    if (!(lane.width >= 0.f && lane.width <= kMaxLaneWidth && lane.speed_limit >= 0.f &&
          lane.speed_limit <= kMaxSpeed))
      fail(where, fmt::format("lane {}: width {} m / speed limit {} m/s outside [0, {}] / [0, {}]", l, lane.width,
                              lane.speed_limit, kMaxLaneWidth, kMaxSpeed));
    check_link(lane.left, -1, l, "left neighbour");
    check_link(lane.right, -1, l, "right neighbour");
    if (lane.lane_group < -1) fail(where, fmt::format("lane {}: lane_group {} < -1", l, lane.lane_group));
    for (int32_t v : lane.successors) check_link(v, 0, l, "successor");
    for (int32_t v : lane.predecessors) check_link(v, 0, l, "predecessor");
  }
  for (size_t c = 0; c < s.map.crosswalks.size() && !points_checked; ++c)
    check_points(s.map.crosswalks[c].polygon, where, "crosswalk", c);
  for (size_t d = 0; d < s.map.drivable_area.size() && !points_checked; ++d)
    check_points(s.map.drivable_area[d], where, "drivable polygon", d);
  for (size_t r = 0; r < s.route.size(); ++r)
    if (s.route[r] < 0 || s.route[r] >= n)
      fail(where, fmt::format("route entry {}: lane {} out of range [0, {})", r, s.route[r], n));
  for (size_t g = 0; g < s.traffic_lights.size(); ++g) {
    const TrafficLight& tl = s.traffic_lights[g];
    if (tl.lane < 0 || tl.lane >= n)
      fail(where, fmt::format("traffic light {}: lane {} out of range [0, {})", g, tl.lane, n));
    if (tl.status.size() != static_cast<size_t>(T))
      fail(where, fmt::format("traffic light {}: has {} status entries, expected num_steps = {}", g,
                              tl.status.size(), T));
    for (int t = 0; t < T; ++t)
      if (tl.status[t] >= kNumTrafficLightStatuses)
        fail(where, fmt::format("traffic light {}: status code {} at step {} out of range [0, {})", g,
                                tl.status[t], t, kNumTrafficLightStatuses));
  }
}

}  // namespace awm::dataset_detail
