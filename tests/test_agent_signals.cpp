#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "rollout/agent_signals.h"

namespace awm {
namespace {

// Two lanes along +x (lane 0 at y = 0, the ego's route; lane 1 at y = 3.5),
// the drivable area y in [-1.75, 5.25], and agents given by their positions
// at each state k of a 2-token record (k = 0 .. 10, 0.1 s apart).
struct Hand {
  Scene scene;
  RolloutBatch batch;
  RolloutRecord rec;
  std::vector<std::function<Vec2(int)>> paths;

  Hand() {
    scene.num_steps = 200;
    scene.history_steps = 20;
    for (const float y : {0.f, 3.5f}) {
      Lane lane;
      for (int x = -100; x <= 400; x += 2) lane.centerline.push_back({float(x), y});
      lane.left_boundary = lane.right_boundary = lane.centerline;
      scene.map.lanes.push_back(lane);
    }
    scene.map.drivable_area = {{{-100.f, -1.75f}, {400.f, -1.75f}, {400.f, 5.25f}, {-100.f, 5.25f}}};
    scene.route = {0};
  }
  void add(AgentType type, std::function<Vec2(int)> path) {
    Agent a;
    a.type = type;
    a.length = type == AgentType::kStatic ? 4.f : 4.5f;
    a.width = 2.f;
    a.states.assign(scene.num_steps, AgentState{});
    a.valid.assign(scene.num_steps, 1);
    const Vec2 p = path(0);
    for (int t = 0; t < scene.num_steps; ++t) a.states[t] = {float(p.x), float(p.y), 0.f, 0.f, 0.f};
    scene.agents.push_back(a);
    paths.push_back(std::move(path));
  }
  AgentSignals run() {
    batch = RolloutBatch::make({&scene}, 1);
    rec.B = 1;
    rec.N = batch.N;
    rec.T = 2;
    const int K = 11;
    rec.states.assign(size_t(rec.N) * K, AgentState{});
    rec.alive.assign(rec.N, 1);
    rec.present.assign(size_t(rec.N) * rec.T, 1);
    for (int i = 0; i < rec.N; ++i)
      for (int k = 0; k < K; ++k) {
        const Vec2 p = paths[i](k), q = paths[i](k + 1);
        const Vec2 v = (q - p) * 10.0;  // forward difference, m/s
        rec.states[size_t(i) * K + k] = {float(p.x), float(p.y), 0.f, float(v.x), float(v.y)};
      }
    return agent_signals(batch, rec);
  }
};

Vec2 straight(double x0, double y, double speed, int k) { return {x0 + speed * 0.1 * k, y}; }

TEST(AgentSignals, HandCases) {
  Hand h;
  h.add(AgentType::kVehicle, [](int k) { return straight(10, 0, 10, k); });     // 0 ego
  h.add(AgentType::kVehicle, [](int) { return Vec2(40, 0); });                  // 1 stopped ahead
  h.add(AgentType::kVehicle, [](int k) { return straight(10, 3.5, 10, k); });   // 2 alongside
  h.add(AgentType::kVehicle, [](int k) {                                        // 3 cuts in during token 0
    return k <= 5 ? Vec2(25 + 1.0 * k, 3.5 - 0.7 * k) : Vec2(30 + 1.0 * (k - 5), 0);
  });
  h.add(AgentType::kVehicle, [](int k) { return Vec2(100 + 0.5 * k * k / 10.0, 3.5); });  // 4 accelerates 10 m/s^2
  h.add(AgentType::kStatic, [](int) { return Vec2(60, 3.5); });                  // 5 static object
  h.add(AgentType::kVehicle, [](int) { return Vec2(61, 3.5); });                 // 6 parked in it
  h.add(AgentType::kVehicle, [](int k) { return straight(150, 6.5, 10, k); });  // 7 off the road
  h.add(AgentType::kVehicle, [](int) { return Vec2(23, 0); });                  // 8 hit in token 1
  const AgentSignals s = h.run();
  auto at = [&](const std::vector<float>& v, int i, int t) { return v[s.index(0, i, t)]; };
  // The ego at x = 15 after token 0, 10 m/s.
  EXPECT_EQ(s.valid[s.index(0, 0, 0)], 0);
  EXPECT_EQ(s.valid[s.index(0, 5, 0)], 0) << "static objects are no agents";
  EXPECT_NEAR(at(s.distance, 1, 0), 40 - 2.25 - 15 - 2.25, 1e-4);
  EXPECT_NEAR(at(s.cpa_time, 1, 0), 2.5, 1e-4);
  EXPECT_NEAR(at(s.cpa_distance, 1, 0), 0.0, 1e-6);
  EXPECT_NEAR(at(s.ttc, 1, 0), 2.1, 1e-4);  // the 20.5 m gap at 10 m/s, on the 0.1 s grid
  EXPECT_EQ(at(s.ttc_indicator, 1, 0), 0.f);
  EXPECT_EQ(at(s.blocking, 1, 0), 1.f);
  EXPECT_EQ(at(s.cut_in, 1, 0), 0.f) << "it was in the ego's lane ahead already";
  EXPECT_NEAR(at(s.distance, 2, 0), 1.5, 1e-4);
  EXPECT_NEAR(at(s.ttc, 2, 0), 4.0, 1e-4) << "parallel: never within the 3 s horizon";
  EXPECT_EQ(at(s.blocking, 2, 0), 0.f);
  EXPECT_EQ(at(s.cut_in, 3, 0), 1.f);
  EXPECT_EQ(at(s.cut_in, 3, 1), 0.f);
  EXPECT_NEAR(at(s.kinematic, 4, 1), 10.0 / 6.0 - 1.0, 1e-4);  // beyond 6 m/s^2, linearly
  EXPECT_EQ(at(s.kinematic, 1, 0), 0.f);
  EXPECT_EQ(at(s.static_contact, 6, 0), 1.f);
  EXPECT_EQ(at(s.static_contact, 2, 0), 0.f);
  EXPECT_EQ(at(s.offroad, 7, 0), 1.f);
  EXPECT_EQ(at(s.offroad, 2, 0), 0.f);
  // Agent 8 at x = 23: the ego's front passes its rear (20.75) at k = 9.
  EXPECT_EQ(at(s.collision, 8, 0), 0.f);
  EXPECT_EQ(at(s.collision, 8, 1), 1.f);
  EXPECT_EQ(at(s.ttc_indicator, 8, 0), 1.f);
  EXPECT_NEAR(at(s.ttc, 8, 0), 0.4, 1e-4);  // gap 23 - 2.25 - 15 - 2.25 = 3.5 m at 10 m/s
}

// Two rollouts of one scene whose logged agents stand still: agent 1 drives
// off at 10 m/s in rollout 0 and stands 3 m to the side in rollout 1; agent
// 2's log ends a step early; agent 3 is absent from rollout 1; agent 4
// leaves rollout 0 after the first token, its state held 100 m off.
TEST(TrackDeviation, MeasuresTheTracksAgainstTheLogAndEachOther) {
  Hand h;
  for (int i = 0; i < 5; ++i) h.add(AgentType::kVehicle, [i](int) { return Vec2(40.0 * i, 0); });
  h.scene.agents[2].valid[h.scene.history_steps + 10] = 0;
  const RolloutBatch batch = RolloutBatch::make({&h.scene}, 2);
  RolloutRecord rec;
  rec.B = 2, rec.N = batch.N, rec.T = 2;
  const int K = 11;
  rec.states.assign(size_t(rec.B) * rec.N * K, AgentState{});
  rec.alive.assign(size_t(rec.B) * rec.N, 1);
  rec.alive[1 * rec.N + 3] = 0;
  rec.present.assign(size_t(rec.B) * rec.N * rec.T, 1);
  rec.present[(0 * rec.N + 4) * rec.T + 1] = 0;
  for (int b = 0; b < 2; ++b)
    for (int i = 0; i < rec.N; ++i)
      for (int k = 0; k < K; ++k) {
        AgentState& s = rec.states[(size_t(b) * rec.N + i) * K + k];
        s.x = 40.f * i + (b == 0 ? float(k) : 0.f);
        s.y = b == 1 ? 3.f : 0.f;
        if (b == 0 && i == 4 && k > 5) s.x = 40.f * i + 100.f;
      }
  const TrackDeviation one = track_deviation(batch, rec, {0, 1}, {1});
  EXPECT_EQ(one.tracks, 2);
  EXPECT_NEAR(one.ade, 5.5 + 3.0, 1e-9);  // mean of 1 .. 10 m, and 3 m throughout
  EXPECT_NEAR(one.fde, 10.0 + 3.0, 1e-9);
  EXPECT_EQ(one.pairs, 1);
  EXPECT_NEAR(one.spread, std::hypot(10.0, 3.0), 1e-6);
  const TrackDeviation early = track_deviation(batch, rec, {0}, {2});
  EXPECT_NEAR(early.ade, 5.0, 1e-9);  // mean of 1 .. 9 m: the log's last step is invalid
  EXPECT_NEAR(early.fde, 9.0, 1e-9);
  EXPECT_EQ(early.pairs, 0);
  const TrackDeviation absent = track_deviation(batch, rec, {0, 1}, {3});
  EXPECT_EQ(absent.tracks, 1);
  EXPECT_EQ(absent.pairs, 0) << "one present rollout has no pair";
  const TrackDeviation gone = track_deviation(batch, rec, {0, 1}, {4});
  EXPECT_EQ(gone.tracks, 2);
  EXPECT_NEAR(gone.ade, 3.0 + 3.0, 1e-9) << "rollout 0: the mean of 1 .. 5 m while it was in the scene";
  EXPECT_NEAR(gone.fde, 5.0 + 3.0, 1e-9) << "rollout 0: its last step in the scene";
  EXPECT_EQ(gone.pairs, 0) << "no final state in rollout 0";
  TrackDeviation sum = one;
  sum += early;
  EXPECT_EQ(sum.tracks, 3);
  EXPECT_NEAR(sum.ade, 13.5, 1e-9);
}

}  // namespace
}  // namespace awm
