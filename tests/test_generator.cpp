#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <set>

#include "scenario/comfort.h"
#include "scenario/dataset.h"
#include "scenario/scenario_checks.h"
#include "scenario/scenario_generator.h"

namespace awm {
namespace {

GeneratorConfig small_config() {
  GeneratorConfig cfg;
  cfg.seed = 11;
  cfg.num_train = 27 * 10;  // ten of every scenario type
  cfg.val14_per_type = 1;
  cfg.test14_random_per_type = 1;
  cfg.test14_hard_pool_per_type = 1;
  cfg.interplan_per_template = 1;
  cfg.threads = 2;
  return cfg;
}

// A few hundred scenes, generated once for the property tests.
class GeneratedSuite : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    try {
      scenes_ = new std::vector<Scene>(generate_split(small_config(), Split::kTrain));
    } catch (const std::exception& e) {
      error_ = new std::string(e.what());
    }
  }
  static void TearDownTestSuite() {
    delete scenes_;
    delete error_;
    scenes_ = nullptr;
    error_ = nullptr;
  }
  // A generation failure fails every test of the suite (rather than skipping it).
  void SetUp() override { ASSERT_EQ(error_, nullptr) << "generation failed: " << *error_; }
  static std::vector<Scene>* scenes_;
  static std::string* error_;
};
std::vector<Scene>* GeneratedSuite::scenes_ = nullptr;
std::string* GeneratedSuite::error_ = nullptr;

TEST_F(GeneratedSuite, EveryScenarioTypeIsPresent) {
  std::vector<int> count(kNumScenarioTypes, 0);
  for (const Scene& s : *scenes_) ++count[static_cast<int>(s.type)];
  for (int t = 0; t < kNumScenarioTypes; ++t) EXPECT_EQ(count[t], 10) << scenario_type_name(static_cast<ScenarioType>(t));
}

TEST_F(GeneratedSuite, LogsHaveTheConfiguredShape) {
  const GeneratorConfig cfg = small_config();
  for (const Scene& s : *scenes_) {
    EXPECT_EQ(s.num_steps, 200);
    EXPECT_EQ(s.history_steps, 20);
    EXPECT_FLOAT_EQ(s.dt, 0.1f);
    ASSERT_FALSE(s.agents.empty());
    const Agent& ego = s.ego();
    EXPECT_EQ(ego.type, AgentType::kVehicle);
    for (int t = 0; t < s.num_steps; ++t) ASSERT_TRUE(ego.valid[t]) << "seed " << s.seed << " step " << t;
    const int near = agents_near_ego(s, s.history_steps, cfg.agent_radius);
    EXPECT_GE(near, cfg.min_agents) << "seed " << s.seed;
    EXPECT_LE(near, cfg.max_agents) << "seed " << s.seed;
    EXPECT_EQ(s.goal.x, ego.states.back().x);
    EXPECT_EQ(s.goal.y, ego.states.back().y);
  }
}

TEST_F(GeneratedSuite, NoAgentsOverlapAndExpertLogsAreCollisionFree) {
  for (const Scene& s : *scenes_) {
    const int n = static_cast<int>(s.agents.size());
    for (int t = 0; t < s.num_steps; ++t)
      for (int i = 0; i < n; ++i)
        for (int j = i + 1; j < n; ++j) {
          const Agent& a = s.agents[i];
          const Agent& b = s.agents[j];
          if (!a.valid[t] || !b.valid[t]) continue;
          const bool a_soft = a.type == AgentType::kPedestrian || a.type == AgentType::kStatic;
          const bool b_soft = b.type == AgentType::kPedestrian || b.type == AgentType::kStatic;
          if (a_soft && b_soft) continue;  // pedestrians may brush past each other and cones
          ASSERT_FALSE(boxes_overlap(a.box_at(t), b.box_at(t)))
              << "seed " << s.seed << " (" << scenario_type_name(s.type) << "): agents " << i << " and " << j
              << " at step " << t;
        }
  }
}

TEST_F(GeneratedSuite, MovingVehiclesAreOnLanes) {
  // Checked where each vehicle first comes within agent_radius of the ego:
  // the stored map covers the ego's surroundings, not where far traffic enters.
  const double radius = small_config().agent_radius;
  for (const Scene& s : *scenes_) {
    const Agent& ego = s.ego();
    for (size_t i = 1; i < s.agents.size(); ++i) {
      const Agent& a = s.agents[i];
      if (a.type != AgentType::kVehicle) continue;
      int first = 0;
      auto near = [&](int t) {
        return a.valid[t] && std::hypot(a.states[t].x - ego.states[t].x, a.states[t].y - ego.states[t].y) < radius;
      };
      while (first < s.num_steps && !near(first)) ++first;
      if (first == s.num_steps) continue;
      bool moves = false;
      for (int t = first; t < s.num_steps; ++t) moves = moves || (a.valid[t] && a.states[t].speed() > 0.1);
      if (!moves) continue;  // parked
      const Vec2 p(a.states[first].x, a.states[first].y);
      double best = 1e9;
      for (const Lane& lane : s.map.lanes)
        best = std::min(best, Polyline(to_vec2(lane.centerline)).project(p).distance - 0.5 * lane.width);
      EXPECT_LT(best, 0.5) << "seed " << s.seed << " vehicle " << i;
    }
  }
}

TEST_F(GeneratedSuite, ExpertStaysInDrivableAreaAndIsMostlyComfortable) {
  int comfortable = 0;
  for (const Scene& s : *scenes_) {
    EXPECT_TRUE(ego_in_drivable_area(s)) << "seed " << s.seed;
    comfortable += check_comfort_in_context(s.ego().states, s.dt, s.history_steps).comfortable();
  }
  EXPECT_GE(double(comfortable) / scenes_->size(), 0.95);
}

TEST_F(GeneratedSuite, RoutesAreConnectedLaneSequences) {
  for (const Scene& s : *scenes_) {
    ASSERT_FALSE(s.route.empty()) << "seed " << s.seed;
    for (size_t k = 0; k + 1 < s.route.size(); ++k) {
      const Lane& a = s.map.lanes.at(s.route[k]);
      const int next = s.route[k + 1];
      const bool linked = std::count(a.successors.begin(), a.successors.end(), next) || a.left == next || a.right == next;
      EXPECT_TRUE(linked) << "seed " << s.seed << " route step " << k;
    }
    for (const Lane& lane : s.map.lanes) {
      ASSERT_GE(lane.centerline.size(), 2u);
      EXPECT_EQ(lane.left_boundary.size(), lane.centerline.size());
      for (int32_t l : lane.successors) EXPECT_LT(l, static_cast<int32_t>(s.map.lanes.size()));
    }
  }
}

TEST_F(GeneratedSuite, MapsCarryTheRequiredElements) {
  int with_crosswalk = 0, with_lights = 0, with_connectors = 0, with_peds = 0, with_cyclists = 0,
      with_static = 0;
  std::set<float> limits;
  for (const Scene& s : *scenes_) {
    with_crosswalk += !s.map.crosswalks.empty();
    with_lights += !s.traffic_lights.empty();
    with_connectors += std::any_of(s.map.lanes.begin(), s.map.lanes.end(), [](const Lane& l) { return l.is_connector; });
    for (const Lane& l : s.map.lanes) limits.insert(l.speed_limit);
    for (const Agent& a : s.agents) {
      with_peds += a.type == AgentType::kPedestrian;
      with_cyclists += a.type == AgentType::kCyclist;
      with_static += a.type == AgentType::kStatic;
    }
    EXPECT_FALSE(s.map.drivable_area.empty());
  }
  EXPECT_GT(with_crosswalk, 30);
  EXPECT_GT(with_lights, 20);
  EXPECT_GT(with_connectors, 50);
  EXPECT_GT(with_peds, 50);
  EXPECT_GT(with_cyclists, 5);
  EXPECT_GT(with_static, 5);
  EXPECT_GE(limits.size(), 5u);
}

TEST(Generator, DeterministicBySeedWhateverTheThreadCount) {
  GeneratorConfig cfg = small_config();
  cfg.num_train = 12;
  cfg.threads = 1;
  const std::vector<Scene> a = generate_split(cfg, Split::kTrain);
  cfg.threads = 2;
  const std::vector<Scene> b = generate_split(cfg, Split::kTrain);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_TRUE(a[i] == b[i]) << i;
  cfg.seed = 12;
  const std::vector<Scene> c = generate_split(cfg, Split::kTrain);
  int same = 0;
  for (size_t i = 0; i < a.size(); ++i) same += a[i] == c[i];
  EXPECT_EQ(same, 0);
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

TEST(Generator, ByteIdenticalFilesForTheSameSeed) {
  GeneratorConfig cfg = small_config();
  cfg.num_train = 6;
  const std::string dir = ::testing::TempDir();
  const std::string p1 = dir + "/gen_a.h5", p2 = dir + "/gen_b.h5", p3 = dir + "/gen_c.h5";
  write_dataset(p1, generate_split(cfg, Split::kTrain));
  write_dataset(p2, generate_split(cfg, Split::kTrain));
  cfg.seed += 1;
  write_dataset(p3, generate_split(cfg, Split::kTrain));
  const std::string a = slurp(p1), b = slurp(p2), c = slurp(p3);
  EXPECT_GT(a.size(), 1000u);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  std::remove(p1.c_str());
  std::remove(p2.c_str());
  std::remove(p3.c_str());
}

TEST(Generator, SplitsAreDisjointBySeedAndTyped) {
  const GeneratorConfig cfg = small_config();
  std::set<uint64_t> seen;
  size_t total = 0;
  for (Split split : {Split::kTrain, Split::kVal14, Split::kTest14Random, Split::kTest14HardPool, Split::kInterplan}) {
    const int n = split_size(cfg, split);
    for (int i = 0; i < n; ++i) {
      seen.insert(scene_seed(cfg, split, i));
      const ScenarioType t = scene_type(cfg, split, i);
      EXPECT_EQ(is_long_tail(t), split == Split::kInterplan || (split == Split::kTrain && is_long_tail(t)));
    }
    total += n;
  }
  EXPECT_EQ(seen.size(), total);
  EXPECT_EQ(split_size(cfg, Split::kVal14), 14);
  EXPECT_EQ(split_size(cfg, Split::kInterplan), 13);
}

TEST(Generator, ConfigValidationNamesTheKey) {
  GeneratorConfig cfg;
  cfg.min_agents = 50;
  cfg.max_agents = 10;
  try {
    validate(cfg);
    FAIL() << "expected an error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("generate.min_agents"), std::string::npos);
  }
  cfg = GeneratorConfig{};
  cfg.splits = {"train", "tset14-random"};
  EXPECT_THROW(validate(cfg), std::invalid_argument);
  cfg = GeneratorConfig{};
  cfg.train_types = {"jaywalking"};
  EXPECT_THROW(validate(cfg), std::invalid_argument);
}

TEST(Generator, ImpossibleAgentCountsAreReportedNotLooped) {
  GeneratorConfig cfg;
  cfg.min_agents = 400;
  cfg.max_agents = 500;
  cfg.max_attempts = 2;
  try {
    generate_scene(cfg, Split::kTrain, ScenarioType::kFollowingLaneWithLead, 5);
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("seed 5"), std::string::npos) << what;
    EXPECT_NE(what.find("following_lane_with_lead"), std::string::npos) << what;
    EXPECT_NE(what.find("agent count 2"), std::string::npos) << what;
  }
}

}  // namespace
}  // namespace awm

namespace awm {
namespace {

// A hand-built scene whose ego drives a quarter circle (left) or straight.
Scene turning_scene(ScenarioType type, double turn) {
  Scene s;
  s.type = type;
  s.num_steps = 100;
  s.history_steps = 20;
  Agent ego;
  ego.states.resize(100);
  ego.valid.assign(100, 1);
  for (int t = 0; t < 100; ++t) {
    const double h = turn * std::min(1.0, std::max(0.0, (t - 20) / 60.0));
    ego.states[t] = {static_cast<float>(0.5 * t), 0.f, static_cast<float>(h), static_cast<float>(5 * std::cos(h)),
                     static_cast<float>(5 * std::sin(h))};
  }
  s.agents.push_back(ego);
  return s;
}

TEST(ScenarioChecks, TurnsAreLabelledByTheirDirection) {
  std::string why;
  EXPECT_TRUE(matches_scenario_type(turning_scene(ScenarioType::kStartingLeftTurn, kPi / 2), &why)) << why;
  EXPECT_FALSE(matches_scenario_type(turning_scene(ScenarioType::kStartingLeftTurn, 0.0), &why));
  EXPECT_NE(why.find("not left"), std::string::npos) << why;
  EXPECT_FALSE(matches_scenario_type(turning_scene(ScenarioType::kStartingLeftTurn, -kPi / 2)));
  EXPECT_TRUE(matches_scenario_type(turning_scene(ScenarioType::kStartingRightTurn, -kPi / 2)));
  // Always 5 m/s: never slower than 2 m/s, so no yielding and not low speed.
  EXPECT_FALSE(matches_scenario_type(turning_scene(ScenarioType::kMediumLeftYield, kPi / 2)));
  EXPECT_FALSE(matches_scenario_type(turning_scene(ScenarioType::kLowMagnitudeSpeed, 0.0)));
  EXPECT_FALSE(matches_scenario_type(turning_scene(ScenarioType::kHighMagnitudeSpeed, 0.0)));
  EXPECT_FALSE(matches_scenario_type(turning_scene(ScenarioType::kFollowingLaneWithLead, 0.0), &why));
  EXPECT_NE(why.find("lead"), std::string::npos) << why;
}

}  // namespace
}  // namespace awm
