#include "scenario/dataset_checks.h"

#include <cmath>
#include <cstring>

namespace awm::dataset_detail {

bool floats_finite(const void* p, size_t n) {
  const auto* bytes = static_cast<const unsigned char*>(p);
  uint32_t bad = 0;
  for (size_t i = 0; i < n; ++i) {
    uint32_t w;
    std::memcpy(&w, bytes + 4 * i, 4);
    bad |= static_cast<uint32_t>((w & 0x7f800000u) == 0x7f800000u);
  }
  return bad == 0;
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

bool state_finite(const AgentState& x) {
  return std::isfinite(x.x) && std::isfinite(x.y) && std::isfinite(x.heading) && std::isfinite(x.vx) &&
         std::isfinite(x.vy);
}

void check_points(const std::vector<Vec2f>& pts, const std::string& where, const char* kind, size_t index,
                  const char* part = "") {
  if (floats_finite(pts.data(), 2 * pts.size())) return;
  for (size_t i = 0; i < pts.size(); ++i)
    if (!std::isfinite(pts[i].x) || !std::isfinite(pts[i].y))
      fail(where,
           fmt::format("{} {}: {}point {} is not finite ({}, {})", kind, index, part, i, pts[i].x, pts[i].y));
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
  if (!std::isfinite(s.dt) || s.dt <= 0.f)
    fail(where, fmt::format("dt {} is not a positive finite number", s.dt));
  if (!std::isfinite(s.goal.x) || !std::isfinite(s.goal.y))
    fail(where, fmt::format("goal ({}, {}) is not finite", s.goal.x, s.goal.y));
  if (s.agents.empty()) fail(where, "has no agents (agent 0 must be the ego)");

  for (size_t a = 0; a < s.agents.size(); ++a) {
    const Agent& ag = s.agents[a];
    const int code = static_cast<int>(ag.type);
    if (code >= kNumAgentTypes)
      fail(where, fmt::format("agent {}: type code {} out of range [0, {})", a, code, kNumAgentTypes));
    if (!std::isfinite(ag.length) || !std::isfinite(ag.width) || ag.length < 0.f || ag.width < 0.f)
      fail(where,
           fmt::format("agent {}: box {} x {} is not a finite non-negative size", a, ag.length, ag.width));
    if (ag.states.size() != static_cast<size_t>(T) || ag.valid.size() != static_cast<size_t>(T))
      fail(where, fmt::format("agent {}: has {} states and {} valid flags, expected num_steps = {}", a,
                              ag.states.size(), ag.valid.size(), T));
    if (states_checked || (floats_finite(ag.states.data(), 5 * ag.states.size()) &&
                           flags_binary(ag.valid.data(), ag.valid.size())))
      continue;
    for (int t = 0; t < T; ++t) {
      const AgentState& x = ag.states[t];
      if (ag.valid[t] > 1)
        fail(where, fmt::format("agent {}: valid flag {} at step {} (must be 0 or 1)", a, ag.valid[t], t));
      if (ag.valid[t] && !state_finite(x))
        fail(where,
             fmt::format("agent {}: state at step {} is not finite (x={}, y={}, heading={}, vx={}, vy={})", a,
                         t, x.x, x.y, x.heading, x.vx, x.vy));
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
    if (!std::isfinite(lane.width) || !std::isfinite(lane.speed_limit))
      fail(where,
           fmt::format("lane {}: width {} / speed limit {} not finite", l, lane.width, lane.speed_limit));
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
