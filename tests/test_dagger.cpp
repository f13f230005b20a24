// DAgger's data (train/dagger.h): branch scenes cut from a planner's run,
// the expert's drive from each branch point, and the relabelled scenes'
// ego targets scored only where the expert drove.
#include <gtest/gtest.h>

#include <cmath>

#include "models/model_inputs.h"
#include "planner/rule_planners.h"
#include "scenario/synthetic_scenes.h"
#include "tests/test_support.h"
#include "train/dagger.h"

namespace awm {
namespace {

// A log at 10 m/s along a straight route, and a run of it whose ego drove
// at 5 m/s from the history end for `valid_until` steps.
struct LogAndRun {
  Scene log, run;
};
LogAndRun log_and_run(int num_steps, int valid_until) {
  StraightRoad road;
  road.num_steps = num_steps;
  road.on_route = true;
  LogAndRun out;
  out.log = straight_road_scene(road);
  out.log.agents.push_back(straight_agent(20.0, 0.0, 10.0, num_steps));
  out.log.agents.push_back(straight_agent(200.0, 0.0, 0.0, num_steps));  // a parked vehicle far ahead
  out.run = out.log;
  Agent& ego = out.run.agents[0];
  const int h = out.log.history_steps;
  for (int k = h; k < num_steps; ++k) {
    ego.valid[k] = k < valid_until;
    ego.states[k] = {static_cast<float>(20.0 + 10.0 * 0.1 * h + 5.0 * 0.1 * (k - h)), 0.f, 0.f, 5.f, 0.f};
  }
  return out;
}

TEST(Dagger, BranchScenesTakeThePlannersStatesUpToEachBranchPoint) {
  const LogAndRun d = log_and_run(200, 200);
  const std::vector<Scene> b = branch_scenes(d.log, d.run, 20, 40);
  // t = 40, 60, ..., 140: t + 40 < 200.
  ASSERT_EQ(b.size(), 6u);
  for (size_t i = 0; i < b.size(); ++i) {
    const int t = 40 + 20 * static_cast<int>(i);
    EXPECT_EQ(b[i].history_steps, t);
    for (int k = 0; k < 200; ++k) {
      const AgentState& want = k >= 20 && k <= t ? d.run.agents[0].states[k] : d.log.agents[0].states[k];
      EXPECT_EQ(b[i].agents[0].states[k], want) << "branch " << t << " step " << k;
      EXPECT_EQ(b[i].agents[1].states[k], d.log.agents[1].states[k]);
    }
  }
  // A run that ends at step 170 (the closed loop's 15 s) has no branch past it.
  const LogAndRun short_run = log_and_run(200, 171);
  const std::vector<Scene> s = branch_scenes(short_run.log, short_run.run, 20, 5);
  ASSERT_EQ(s.size(), 7u);  // 40 .. 160; 180 is past the run
  EXPECT_EQ(s.back().history_steps, 160);
  EXPECT_TRUE(branch_scenes(d.log, d.run, 20, 180).empty());
}

TEST(Dagger, TheExpertDrivesOnFromEveryBranchPointInBranchOrder) {
  const LogAndRun d = log_and_run(121, 121);
  const std::vector<Scene> branches = branch_scenes(d.log, d.run, 20, 30);  // t = 40, 60, 80
  ASSERT_EQ(branches.size(), 3u);
  // Shuffled, so that grouping by horizon has to restore the order.
  const std::vector<Scene> shuffled = {branches[2], branches[0], branches[1]};
  ClosedLoopOptions o;
  std::vector<ScenarioResult> results;
  const std::vector<Scene> out =
      relabel_branches(shuffled, [] { return std::make_unique<IdmPlanner>(); }, o, 2, &results);
  ASSERT_EQ(out.size(), 3u);
  ASSERT_EQ(results.size(), 3u);
  for (size_t i = 0; i < out.size(); ++i) {
    const Scene& in = shuffled[i];
    const int t = in.history_steps;
    // Up to the branch point, the planner's states; after it, IDM's own
    // closed loop from there to the log's end.
    for (int k = 0; k <= t; ++k) EXPECT_EQ(out[i].agents[0].states[k], in.agents[0].states[k]) << t << " " << k;
    ClosedLoopOptions direct = o;
    direct.horizon_steps = in.num_steps - 1 - t;
    IdmPlanner idm;
    const ClosedLoopRun r = run_closed_loop(in, idm, direct);
    ASSERT_EQ(static_cast<int>(r.ego.size()), in.num_steps - t);
    for (int k = t; k < in.num_steps; ++k) EXPECT_EQ(out[i].agents[0].states[k], r.ego[k - t]) << t << " " << k;
    // IDM speeds up from the planner's 5 m/s towards the limit.
    EXPECT_GT(out[i].agents[0].states[in.num_steps - 1].vx, 6.f) << t;
  }
}

TEST(Dagger, OnlyTheBranchesTheExpertDroveSafelyAreKept) {
  // The expert's own failures are no targets: an at-fault collision (with a
  // vehicle: 0; with an object: 0.5) or leaving the drivable area drops a branch.
  std::vector<Scene> branches(5);
  std::vector<ScenarioResult> results(5);
  for (int i = 0; i < 5; ++i) branches[i].seed = 100 + i;
  results[1].metrics.no_at_fault_collisions = 0.0;
  results[2].metrics.no_at_fault_collisions = 0.5;
  results[3].metrics.drivable_area_compliance = 0.0;
  results[4].metrics.making_progress = 0.0;  // slow is not unsafe
  const std::vector<Scene> kept = safe_branches(branches, results);
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept[0].seed, 100u);
  EXPECT_EQ(kept[1].seed, 104u);
  results.pop_back();
  EXPECT_THROW(safe_branches(branches, results), std::invalid_argument);
}

TEST(Dagger, RelabelledScenesScoreTheEgoOnlyFromTheirHistoryEnd) {
  const std::vector<Scene> scenes = testing::generated_scenes(2, 7);
  const TokenVocabulary vocab = testing::fitted_vocabulary(scenes, 32);
  InputOptions io;
  io.max_agents = 6;
  io.max_polygons = 32;
  const TokenBatch plain = make_token_batch({&scenes[0], &scenes[1]}, vocab, io);
  TokenBatch b = make_token_batch({&scenes[0], &scenes[1]}, vocab, io);
  drop_ego_targets_before(&b, 1, 8);
  const auto want = plain.target.accessor<int64_t, 3>();
  const auto got = b.target.accessor<int64_t, 3>();
  int dropped = 0;
  for (int r = 0; r < 2; ++r)
    for (int n = 0; n < plain.target.size(1); ++n)
      for (int t = 0; t < plain.target.size(2); ++t) {
        const bool gone = r == 1 && n == 0 && t < 8;
        EXPECT_EQ(got[r][n][t], gone ? -1 : want[r][n][t]) << r << " " << n << " " << t;
        dropped += gone && want[r][n][t] >= 0;
      }
  EXPECT_GT(dropped, 0) << "the ego had targets there to drop";
}

}  // namespace
}  // namespace awm
