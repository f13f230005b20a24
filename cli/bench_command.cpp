#include "cli/commands.h"
#include "core/progress.h"
#include "models/benchmarks.h"
#include "models/model_config.h"
#include "models/model_inputs.h"
#include "models/threads.h"
#include "planner/rule_planners.h"
#include "rollout/benchmarks.h"
#include "scenario/benchmarks.h"
#include "scenario/synthetic_scenes.h"
#include "sim/benchmarks.h"
#include "train/benchmarks.h"

namespace awm {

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
    const StepCosts c = measure_step_costs(o, 16, 32, 128);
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
    // against the machine's GEMM peak: OpenBLAS on every core.
    const int threads = configure_torch_threads(0, true);
    const double peak_all = sgemm_rate();
    const TrainingStepCost c = measure_training_step(reference, scenes, vocab);
    Log::info("");
    Log::info("training at the reference size, {} OpenBLAS threads: 4 scenes x {} slots x {} steps, {} polygons", threads,
              c.slots, c.steps, c.polygons);
    Log::info("{:.2f} s per step, {:.1f} model GFLOP/s = {:.0f} % of the {:.1f} GFLOP/s GEMM peak (target >= 25 %)",
              c.seconds, c.flops / c.seconds / 1e9, 100.0 * c.flops / c.seconds / peak_all, peak_all / 1e9);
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
    FinetuneConfig fc = cfg.finetune;
    fc.group_size = 4;
    fc.horizon_tokens = 16;
    const InputOptions io = input_options(cfg.model);
    for (const auto& [name, o] : {std::pair<const char*, TokenModelOptions>{"config size", quick}, {"reference size", reference}}) {
      const int threads = configure_torch_threads(0, gemm_heavy(o.hidden));
      const TokenVocabulary& v = o.vocab_size == quick.vocab_size ? quick_vocab : vocab;
      const GrpoStats sum = measure_grpo_iterations(o, v, batch, fc, io);
      const double total = sum.seconds();
      Log::info("{:<32} {:>12.2f} {:>9.2f} {:>8.0f}% {:>8.0f}% {:>8.0f}%",
                fmt::format("{} ({} / {} / {}), {} thr", name, o.hidden, o.heads, o.blocks, threads), sum.rollouts / total,
                total / 2, 100 * sum.rollout_s / total, 100 * sum.reward_s / total, 100 * sum.update_s / total);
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
  Log::info("awm bench: {} scenes of the train mix", num_scenes);
  const SuiteThroughput s = measure_suite_throughput(cfg.generate, num_scenes);
  Log::info("");
  Log::info("{:<44} {:>12} {:>10}", "benchmark", "scenes/s", "target");
  Log::info("{:<44} {:>12.0f} {:>10}", "generate (1 thread)", num_scenes / s.generate_one_thread_s, "");
  Log::info("{:<44} {:>12.0f} {:>10}", fmt::format("generate ({} threads)", s.threads), num_scenes / s.generate_threads_s,
            ">= 300");
  Log::info("{:<44} {:>12.0f} {:>10}", "dataset write", num_scenes / s.write_s, "");
  Log::info("{:<44} {:>12.0f} {:>10}", "dataset read (blocks of 256, decoded)", s.decoded / s.read_s, ">= 10000");
  Log::info("{:<44} {:>12.0f} {:>10}", "dataset read (random single scenes)", s.random_reads / s.random_read_s, "");
  Log::info("file size: {:.1f} MB ({:.0f} kB per scene)", s.file_bytes / 1e6, s.file_bytes / 1e3 / num_scenes);
  Log::info("");
  Log::info("{:<44} {:>14} {:>12}", "token transition + ego checks (1 thread)", "agent-steps/s", "target");
  for (int agents : {20, 100})
    Log::info("{:<44} {:>14.3g} {:>12}", fmt::format("{} agents per scene, 16 scenes", agents), transition_rate(agents),
              ">= 2e6");
  Log::info("");
  Log::info("{:<44} {:>14} {:>12}", "closed loop, 15 s scenes (1 thread)", "x real time", "target");
  for (int agents : {20, 100}) {
    const Scene scene = platoon_road_scene(agents);
    for (const char* planner : {"idm", "pdm-closed"})
      for (const AgentMode mode : {AgentMode::kNonReactive, AgentMode::kReactive}) {
        const auto p = make_rule_planner(planner);
        Log::info("{:<44} {:>14.0f} {:>12}",
                  fmt::format("{} agents, {}, {}", agents, planner, mode == AgentMode::kReactive ? "R" : "NR"),
                  closed_loop_rate(scene, *p, mode), std::string(planner) == "idm" ? ">= 1000" : ">= 100");
      }
  }
  return 0;
}

}  // namespace awm
