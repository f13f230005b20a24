#include <chrono>
#include <filesystem>
#include <thread>

#include <unistd.h>

#include "cli/commands.h"
#include <torch/nn/functional/loss.h>
#include <torch/optim/adamw.h>

#include "models/learned_policy.h"
#include "models/threads.h"
#include "planner/grpo_trainer.h"
#include "planner/rule_planners.h"
#include "rollout/scenario_generator.h"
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

// fp32 GEMM rate of this machine through torch (OpenBLAS), FLOP/s.
double sgemm_rate() {
  const torch::Tensor a = torch::randn({1024, 1024}), b = torch::randn({1024, 1024});
  torch::mm(a, b);
  const auto t0 = std::chrono::steady_clock::now();
  int reps = 0;
  while (seconds_since(t0) < 1.0 || reps < 3) {
    torch::mm(a, b);
    ++reps;
  }
  return reps * 2.0 * 1024.0 * 1024.0 * 1024.0 / seconds_since(t0);
}

// Seconds of one incremental step at token step `t` (averaged over `reps`
// fresh caches) for B scenes of N agents and P polygons.
struct StepCosts {
  double step2 = 0.0, step16 = 0.0, agent_tokens_per_second = 0.0;
};
StepCosts step_costs(const TokenModelOptions& o, int B, int N, int P) {
  torch::NoGradGuard no_grad;
  torch::manual_seed(0);
  TokenModel model(o);
  model->eval();
  ModelInputs in = allocate_inputs(B, N, 1, P);
  in.map_points.uniform_(-10, 10);
  in.map_pose.narrow(-1, 0, 2).uniform_(-60, 60);
  in.map_valid.fill_(true);
  in.agent_size.fill_(2.0);
  in.agent_valid.fill_(true);
  StepCosts c;
  double total = 0.0;
  int steps = 0;
  for (int rep = 0; rep < 2; ++rep) {
    StepCache cache = model->begin_steps(in, N);
    for (int t = 0; t < 16; ++t) {
      in.agent_pose.narrow(-1, 0, 2).uniform_(-50, 50);
      in.agent_token.random_(0, o.vocab_size);
      const auto t0 = std::chrono::steady_clock::now();
      model->step(in, &cache);
      const double s = seconds_since(t0);
      if (rep == 1 && t == 1) c.step2 = s;
      if (rep == 1 && t == 15) c.step16 = s;
      if (rep == 1) {
        total += s;
        ++steps;
      }
    }
  }
  c.agent_tokens_per_second = double(B) * N * steps / total;
  return c;
}

// One 16-token ego plan with the world model rolling out the other agents
// (two models of options `o`), for `count` copies of `scene` batched.
double plan_seconds(const TokenModelOptions& o, const Scene& scene, const TokenVocabulary& vocab, int count) {
  torch::manual_seed(0);
  InputOptions io;
  io.max_polygons = 100;
  SamplingOptions greedy;
  greedy.greedy = true;
  LearnedTokenPolicy planner(TokenModel(o), vocab, io, greedy), world(TokenModel(o), vocab, io, greedy);
  const std::vector<const Scene*> scenes(count, &scene);
  const RolloutBatch batch = RolloutBatch::make(scenes, 1);
  rollout(batch, vocab, planner, world, 16, 0);  // warm-up
  const auto t0 = std::chrono::steady_clock::now();
  rollout(batch, vocab, planner, world, 16, 0);
  return seconds_since(t0);
}

// Matrix-multiply FLOPs of one TokenModel forward pass on a batch of B
// scenes, N slots, T steps and P polygons (the linear layers and the
// attention products; norms and element-wise work left out). Training
// counts three times this (forward, and backward for inputs and weights).
double forward_flops(const TokenModelOptions& o, double B, double N, double T, double P) {
  const double H = o.hidden, V = o.vocab_size, W = std::min<double>(o.temporal_window, T);
  const double steps = B * N * T, polygons = B * P;
  const double lin = 2.0 * H * H;                      // one H x H linear, per row
  const double embed = 2.0 * 5 * H + lin;              // shared pair embedding, per pair (once)
  const double pair = 4.0 * H + 4.0 * o.heads * H;     // q.k, a.v and the factorised U_k, U_v terms, per pair
  double f = polygons * kPolygonPoints * (2.0 * 2 * H + lin) + polygons * (2.0 * H + lin);  // map encoder
  f += steps * (2.0 * 3 * H + lin);                                                        // motion MLP
  const double attention_pairs = W + std::min<double>(o.map_neighbours, P) + std::min<double>(o.agent_neighbours, N);
  f += steps * attention_pairs * embed;
  f += o.blocks * (steps * 3 * 4 * lin                   // q, out, U_k^T q and U_v of the three attentions
                   + steps * 2 * 2 * lin                  // k, v of the agent steps (temporal, agents)
                   + polygons * 2 * lin                   // k, v of the polygons
                   + steps * attention_pairs * pair
                   + steps * 2 * (2.0 * H * 4 * H));      // block MLP
  f += steps * (lin + kNumTokenTypes * 2.0 * H * V);      // decoder
  return f;
}

}  // namespace

int run_model_bench(const AwmConfig& cfg) {
  configure_torch_threads(1);
  Log::info("awm bench --models: one thread (torch and OpenBLAS)");
  const double peak = sgemm_rate();
  Log::info("fp32 GEMM (1024^3, torch::mm): {:.1f} GFLOP/s", peak / 1e9);
  const TokenModelOptions quick = token_model_options(cfg.model, cfg.tokens.vocab_size);
  TokenModelOptions reference;  // Plan-R1: 128 / 8 / 6, vocab 1024
  Log::info("");
  Log::info("{:<44} {:>16} {:>10} {:>10} {:>12}", "incremental rollout, 16 scenes x 32 agents", "agent-tokens/s",
            "step 2", "step 16", "16 / 2");
  for (const auto& [name, o] : {std::pair<const char*, TokenModelOptions>{"config size", quick}, {"reference size", reference}}) {
    const StepCosts c = step_costs(o, 16, 32, 128);
    Log::info("{:<44} {:>16.0f} {:>9.1f}ms {:>9.1f}ms {:>12.2f}",
              fmt::format("{} ({} / {} / {})", name, o.hidden, o.heads, o.blocks), c.agent_tokens_per_second,
              1e3 * c.step2, 1e3 * c.step16, c.step16 / c.step2);
  }
  // A generated scene with about 30 agents.
  GeneratorConfig g = cfg.generate;
  g.num_train = 60;
  g.threads = 1;
  std::vector<Scene> scenes = generate_split(g, Split::kTrain);
  const Scene* pick = &scenes[0];
  for (const Scene& s : scenes)
    if (std::abs(int(s.agents.size()) - 30) < std::abs(int(pick->agents.size()) - 30)) pick = &s;
  Scene scene = *pick;
  KDisksOptions k;
  k.vocab_size = reference.vocab_size;
  const TokenVocabulary vocab = build_vocabulary(scenes, k);
  {
    // Training throughput at the reference size on a quickstart-like batch,
    // against the GEMM rate at the same thread count.
    // The machine's GEMM peak: OpenBLAS on every core.
    const int threads = configure_torch_threads(0, true);
    const double peak_all = sgemm_rate();
    InputOptions io;
    io.max_agents = 24;
    io.max_polygons = 128;
    const TokenBatch batch = make_token_batch({&scenes[0], &scenes[1], &scenes[2], &scenes[3]}, vocab, io);
    torch::manual_seed(0);
    TokenModel model(reference);
    torch::optim::AdamW opt(model->parameters(), torch::optim::AdamWOptions(1e-4));
    const torch::Tensor target = batch.target.reshape({-1});
    auto train_step = [&] {
      const torch::Tensor logits = model->forward(batch.inputs);
      const torch::Tensor loss = torch::nn::functional::cross_entropy(
          logits.reshape({target.size(0), -1}), target, torch::nn::functional::CrossEntropyFuncOptions().ignore_index(-1));
      opt.zero_grad();
      loss.backward();
      opt.step();
    };
    train_step();
    const auto t0 = std::chrono::steady_clock::now();
    const int reps = 3;
    for (int i = 0; i < reps; ++i) train_step();
    const double seconds = seconds_since(t0) / reps;
    const auto& in = batch.inputs;
    const double flops = 3.0 * forward_flops(reference, in.agent_pose.size(0), in.agent_pose.size(1),
                                             in.agent_pose.size(2), in.map_pose.size(1));
    Log::info("");
    Log::info("training at the reference size, {} OpenBLAS threads: 4 scenes x {} slots x {} steps, {} polygons", threads,
              in.agent_pose.size(1), in.agent_pose.size(2), in.map_pose.size(1));
    Log::info("{:.2f} s per step, {:.1f} model GFLOP/s = {:.0f} % of the {:.1f} GFLOP/s GEMM peak (target >= 25 %)",
              seconds, flops / seconds / 1e9, 100.0 * flops / seconds / peak_all, peak_all / 1e9);
    configure_torch_threads(1);
  }
  {
    // GRPO iterations (awm finetune): 4 scenes x 4 samples over 16 tokens,
    // random-initialised planner, reference and world model, every core.
    Log::info("");
    Log::info("{:<32} {:>12} {:>9} {:>9} {:>9} {:>9}", "GRPO iteration, 4 scenes x G 4", "rollouts/s", "s/iter",
              "rollout", "reward", "update");
    std::vector<Scene> trimmed;
    for (int i = 0; i < 4; ++i) trimmed.push_back(with_nearest_agents(scenes[i], cfg.model.max_agents));
    std::vector<const Scene*> batch;
    for (const Scene& s : trimmed) batch.push_back(&s);
    k.vocab_size = quick.vocab_size;
    const TokenVocabulary quick_vocab = build_vocabulary(scenes, k);
    for (const auto& [name, o] : {std::pair<const char*, TokenModelOptions>{"config size", quick}, {"reference size", reference}}) {
      const int threads = configure_torch_threads(0, gemm_heavy(o.hidden));
      FinetuneConfig fc = cfg.finetune;
      fc.group_size = 4;
      fc.horizon_tokens = 16;
      InputOptions io;
      io.max_agents = cfg.model.max_agents;
      io.max_polygons = cfg.model.max_polygons;
      torch::manual_seed(0);
      const TokenVocabulary& v = o.vocab_size == quick.vocab_size ? quick_vocab : vocab;
      GrpoTrainer trainer{TokenModel(o), TokenModel(o), TokenModel(o), v, fc, io};
      trainer.iterate(batch, 1);  // warm-up
      GrpoStats sum;
      const int reps = 2;
      for (int r = 0; r < reps; ++r) sum.add_work(trainer.iterate(batch, 2 + r));
      const double total = sum.seconds();
      Log::info("{:<32} {:>12.2f} {:>9.2f} {:>8.0f}% {:>8.0f}% {:>8.0f}%",
                fmt::format("{} ({} / {} / {}), {} thr", name, o.hidden, o.heads, o.blocks, threads), sum.rollouts / total,
                total / reps, 100 * sum.rollout_s / total, 100 * sum.reward_s / total, 100 * sum.update_s / total);
    }
    Log::info("(update = reference pass + {} epochs of forward and backward over the rolled-out sequences)",
              cfg.finetune.epochs);
    configure_torch_threads(1);
  }
  Log::info("");
  Log::info("planning latency at the reference size: one scene of {} agents, <= 100 polygons, 16-token ego plan",
            scene.agents.size());
  Log::info("with the world model rolling out the others (greedy, history fed), target <= 0.12 s");
  const double one = plan_seconds(reference, scene, vocab, 1);
  const double batched = plan_seconds(reference, scene, vocab, 16);
  Log::info("{:<44} {:>10.3f} s", "1 scene", one);
  Log::info("{:<44} {:>10.3f} s per scene ({:.2f} s for 16)", "16 scenes batched", batched / 16, batched);
  return 0;
}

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
