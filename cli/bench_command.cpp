#include <chrono>
#include <filesystem>
#include <thread>

#include <unistd.h>

#include "cli/commands.h"
#include "planner/rule_planners.h"
#include "rollout/closed_loop.h"
#include "rollout/dataset.h"
#include "rollout/progress.h"
#include "rollout/token_rollout.h"

namespace awm {

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Every controlled agent drives token 1 (straight on).
class StraightOn : public TokenPolicy {
 public:
  void act(const RolloutState&, const std::vector<uint8_t>& control, uint64_t, std::vector<int32_t>* tokens,
           std::vector<float>* log_probs) override {
    for (size_t s = 0; s < control.size(); ++s)
      if (control[s]) {
        (*tokens)[s] = 1;
        (*log_probs)[s] = 0.f;
      }
  }
};

// Agent-steps (0.1 s) per second of the token transition plus the ego's
// collision and drivable-area checks, for `agents` agents per scene.
double transition_rate(int agents) {
  TokenVocabulary vocab;
  for (int t = 0; t < kNumTokenTypes; ++t) {
    MotionToken stay, go;
    for (int j = 0; j < kStepsPerToken; ++j) {
      stay.poses[j] = Pose2();
      go.poses[j] = Pose2(1.0 * (j + 1), 0.0, 0.0);
    }
    vocab.tokens[t] = {stay, go};
  }
  vocab.finalize();
  Scene scene;
  scene.num_steps = 200;
  scene.history_steps = 20;
  Lane lane;
  for (int x = -50; x <= 2000; x += 2) lane.centerline.push_back({float(x), 0.f});
  lane.left_boundary = lane.right_boundary = lane.centerline;
  scene.map.lanes = {lane};
  scene.map.drivable_area = {{{-50.f, -40.f}, {2000.f, -40.f}, {2000.f, 40.f}, {-50.f, 40.f}}};
  for (int i = 0; i < agents; ++i) {
    Agent a;
    a.states.assign(scene.num_steps, {float(12.0 * (i / 6)), float(-15.0 + 6.0 * (i % 6)), 0.f, 10.f, 0.f});
    a.valid.assign(scene.num_steps, 1);
    scene.agents.push_back(a);
  }
  const std::vector<const Scene*> scenes(16, &scene);
  const RolloutBatch batch = RolloutBatch::make(scenes, 1);
  StraightOn policy;
  const auto t0 = std::chrono::steady_clock::now();
  int reps = 0;
  while (seconds_since(t0) < 1.0 || reps == 0) {
    rollout(batch, vocab, policy, policy, 16, 0);
    ++reps;
  }
  return double(reps) * batch.B * agents * 16 * kStepsPerToken / seconds_since(t0);
}

// A 5-lane straight road in 50 m lane pieces (as generated maps are) with
// `agents` vehicles (the ego included) in platoons at 10 m/s, their logs
// straight on.
Scene crowded_road(int agents) {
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
    const float x0 = i == 0 ? 0.f : float(14.0 * (slot - agents / 10));
    Agent a;
    for (int t = 0; t < scene.num_steps; ++t)
      a.states.push_back({x0 + float(t - scene.history_steps), 3.5f * (lane - 2), 0.f, 10.f, 0.f});
    a.valid.assign(scene.num_steps, 1);
    scene.agents.push_back(a);
  }
  return scene;
}

// Simulated scenario-seconds per wall-second of one closed-loop run (one
// thread), repeated for at least a second.
double closed_loop_rate(const Scene& scene, const std::string& planner_name, AgentMode mode) {
  ClosedLoopOptions o;
  o.mode = mode;
  const auto planner = make_rule_planner(planner_name);
  const auto t0 = std::chrono::steady_clock::now();
  int runs = 0;
  while (seconds_since(t0) < 1.0 || runs == 0) {
    run_closed_loop(scene, *planner, o);
    ++runs;
  }
  return runs * o.horizon_steps * scene.dt / seconds_since(t0);
}

}  // namespace

int run_bench(const AwmConfig& cfg, int num_scenes) {
  GeneratorConfig g = cfg.generate;
  validate(g);
  g.num_train = num_scenes;  // the training mix covers every scenario type
  const int cores = static_cast<int>(std::thread::hardware_concurrency());
  Log::info("awm bench: {} scenes of the train mix, {} cores", num_scenes, cores);

  std::vector<Scene> scenes;
  double gen_seconds[2] = {0.0, 0.0};
  const int threads[2] = {1, g.threads > 0 ? g.threads : cores};
  for (int k = 0; k < 2; ++k) {
    g.threads = threads[k];
    const auto t0 = std::chrono::steady_clock::now();
    scenes = generate_split(g, Split::kTrain);
    gen_seconds[k] = seconds_since(t0);
  }

  const std::string file = (std::filesystem::temp_directory_path() /
                            ("awm_bench_" + std::to_string(getpid()) + ".h5")).string();
  auto t0 = std::chrono::steady_clock::now();
  write_dataset(file, scenes);
  const double write_seconds = seconds_since(t0);
  const auto bytes = std::filesystem::file_size(file);

  // Sequential decoding in blocks, and random access one scene at a time.
  const DatasetReader reader(file);
  const int repeats = 5;
  size_t decoded = 0;
  t0 = std::chrono::steady_clock::now();
  for (int r = 0; r < repeats; ++r)
    for (size_t b = 0; b < reader.size(); b += 256) decoded += reader.read_range(b, std::min(reader.size(), b + 256)).size();
  const double read_seconds = seconds_since(t0);
  size_t random_reads = 0;
  t0 = std::chrono::steady_clock::now();
  for (size_t i = 0; i < reader.size(); ++i) random_reads += reader.read((i * 7919) % reader.size()).agents.size() > 0;
  const double random_seconds = seconds_since(t0);
  std::filesystem::remove(file);

  Log::info("");
  Log::info("{:<44} {:>12} {:>10}", "benchmark", "scenes/s", "target");
  Log::info("{:<44} {:>12.0f} {:>10}", "generate (1 thread)", num_scenes / gen_seconds[0], "");
  Log::info("{:<44} {:>12.0f} {:>10}", fmt::format("generate ({} threads)", threads[1]),
            num_scenes / gen_seconds[1], ">= 300");
  Log::info("{:<44} {:>12.0f} {:>10}", "dataset write", num_scenes / write_seconds, "");
  Log::info("{:<44} {:>12.0f} {:>10}", "dataset read (blocks of 256, decoded)", decoded / read_seconds, ">= 10000");
  Log::info("{:<44} {:>12.0f} {:>10}", "dataset read (random single scenes)", random_reads / random_seconds, "");
  Log::info("file size: {:.1f} MB ({:.0f} kB per scene)", bytes / 1e6, bytes / 1e3 / num_scenes);
  Log::info("");
  Log::info("{:<44} {:>14} {:>12}", "token transition + ego checks (1 thread)", "agent-steps/s", "target");
  for (int agents : {20, 100})
    Log::info("{:<44} {:>14.3g} {:>12}", fmt::format("{} agents per scene, 16 scenes", agents), transition_rate(agents),
              ">= 2e6");
  Log::info("");
  Log::info("{:<44} {:>14} {:>12}", "closed loop, 15 s scenes (1 thread)", "x real time", "target");
  for (int agents : {20, 100}) {
    const Scene scene = crowded_road(agents);
    for (const char* planner : {"idm", "pdm-closed"})
      for (const AgentMode mode : {AgentMode::kNonReactive, AgentMode::kReactive})
        Log::info("{:<44} {:>14.0f} {:>12}",
                  fmt::format("{} agents, {}, {}", agents, planner, mode == AgentMode::kReactive ? "R" : "NR"),
                  closed_loop_rate(scene, planner, mode), std::string(planner) == "idm" ? ">= 1000" : ">= 100");
  }
  return 0;
}

}  // namespace awm
