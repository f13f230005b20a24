#include "scenario/scene.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace awm {

namespace {

const char* const kAgentTypeNames[kNumAgentTypes] = {"vehicle", "pedestrian", "cyclist", "static"};

const char* const kScenarioTypeNames[kNumScenarioTypes] = {
    "following_lane_with_lead",
    "changing_lane",
    "starting_left_turn",
    "starting_right_turn",
    "stopping_with_lead",
    "stationary_in_traffic",
    "near_multiple_vehicles",
    "behind_long_vehicle",
    "waiting_for_pedestrian_to_cross",
    "high_magnitude_speed",
    "low_magnitude_speed",
    "high_lateral_acceleration",
    "traversing_pickup_dropoff",
    "starting_straight_traffic_light_intersection_traversal",
    "close_straight_assertive",
    "close_straight_cautious",
    "close_straight_mixed",
    "dual_pedestrian_chain",
    "left_turn_yield",
    "medium_left_yield",
    "medium_straight_yield",
    "right_turn_yield",
    "dense_lane_changes",
    "jaywalker",
    "construction_zone",
    "nudge_around_parked_vehicle",
    "overtake",
};

const char* const kSplitNames[kNumSplits] = {"train",           "val14",      "test14-random",
                                             "test14-hard-pool", "test14-hard", "interplan"};

template <size_t N>
int index_of(const char* const (&names)[N], const std::string& name, const char* what) {
  for (size_t i = 0; i < N; ++i)
    if (name == names[i]) return static_cast<int>(i);
  std::string valid;
  for (size_t i = 0; i < N; ++i) valid += (i ? ", " : "") + std::string(names[i]);
  throw std::invalid_argument("unknown " + std::string(what) + " '" + name + "' (valid: " + valid + ")");
}

}  // namespace

std::vector<Vec2> to_vec2(const std::vector<Vec2f>& pts) {
  std::vector<Vec2> out;
  out.reserve(pts.size());
  for (const Vec2f& p : pts) out.push_back(to_vec2(p));
  return out;
}

std::vector<Vec2f> to_vec2f(const std::vector<Vec2>& pts) {
  std::vector<Vec2f> out;
  out.reserve(pts.size());
  for (const Vec2& p : pts) out.push_back(to_vec2f(p));
  return out;
}

const char* agent_type_name(AgentType t) {
  const int i = static_cast<int>(t);
  return i >= 0 && i < kNumAgentTypes ? kAgentTypeNames[i] : "invalid";
}

const char* scenario_type_name(ScenarioType t) {
  const int i = static_cast<int>(t);
  return i >= 0 && i < kNumScenarioTypes ? kScenarioTypeNames[i] : "invalid";
}

ScenarioType scenario_type_from_name(const std::string& name) {
  return static_cast<ScenarioType>(index_of(kScenarioTypeNames, name, "scenario type"));
}

const char* split_name(Split s) {
  const int i = static_cast<int>(s);
  return i >= 0 && i < kNumSplits ? kSplitNames[i] : "invalid";
}

Split split_from_name(const std::string& name) {
  return static_cast<Split>(index_of(kSplitNames, name, "split"));
}

bool Lane::operator==(const Lane& o) const {
  return centerline == o.centerline && left_boundary == o.left_boundary &&
         right_boundary == o.right_boundary && width == o.width && speed_limit == o.speed_limit &&
         left == o.left && right == o.right && lane_group == o.lane_group &&
         is_connector == o.is_connector && successors == o.successors &&
         predecessors == o.predecessors;
}

bool Scene::operator==(const Scene& o) const {
  return seed == o.seed && type == o.type && split == o.split && dt == o.dt &&
         num_steps == o.num_steps && history_steps == o.history_steps && map == o.map &&
         agents == o.agents && route == o.route && goal == o.goal &&
         traffic_lights == o.traffic_lights;
}

std::vector<int> agents_nearest_ego(const Scene& s, int max_agents) {
  if (s.agents.empty()) throw std::invalid_argument("scene " + std::to_string(s.seed) + " has no agents");
  const int h = s.history_steps;
  const AgentState& e = s.ego().states[h];
  std::vector<std::pair<double, int>> others;
  for (size_t i = 1; i < s.agents.size(); ++i) {
    const Agent& a = s.agents[i];
    if (a.type == AgentType::kStatic) continue;
    const int t = a.valid[h] ? h : static_cast<int>(std::find(a.valid.begin(), a.valid.end(), 1) - a.valid.begin());
    if (t >= s.num_steps) continue;
    others.push_back({std::hypot(a.states[t].x - e.x, a.states[t].y - e.y), static_cast<int>(i)});
  }
  std::sort(others.begin(), others.end());
  std::vector<int> picked{0};
  for (const auto& [d, i] : others)
    if (static_cast<int>(picked.size()) < max_agents) picked.push_back(i);
  return picked;
}

Scene with_nearest_agents(Scene scene, int max_agents) {
  std::vector<Agent> kept;
  for (int i : agents_nearest_ego(scene, max_agents)) kept.push_back(std::move(scene.agents[i]));
  for (size_t i = 1; i < scene.agents.size(); ++i)
    if (scene.agents[i].type == AgentType::kStatic) kept.push_back(std::move(scene.agents[i]));
  scene.agents = std::move(kept);
  return scene;
}

}  // namespace awm
