#include "models/benchmarks.h"

#include <torch/nn/functional/loss.h>
#include <torch/optim/adamw.h>

#include "core/stopwatch.h"
#include "models/flop_count.h"
#include "models/learned_policy.h"
#include "models/model_inputs.h"

namespace awm {

double sgemm_rate() {
  const torch::Tensor a = torch::randn({1024, 1024}), b = torch::randn({1024, 1024});
  torch::mm(a, b);
  const Stopwatch watch;
  int reps = 0;
  while (watch.seconds() < 1.0 || reps < 3) {
    torch::mm(a, b);
    ++reps;
  }
  return reps * 2.0 * 1024.0 * 1024.0 * 1024.0 / watch.seconds();
}

StepCosts measure_step_costs(const TokenModelOptions& o, int B, int N, int P) {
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
      const Stopwatch watch;
      model->step(in, &cache);
      const double s = watch.seconds();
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
  const Stopwatch watch;
  rollout(batch, vocab, planner, world, 16, 0);
  return watch.seconds();
}

TrainingStepCost measure_training_step(const TokenModelOptions& o, const std::vector<Scene>& scenes,
                                       const TokenVocabulary& vocab) {
  InputOptions io;
  io.max_agents = 24;
  io.max_polygons = 128;
  const TokenBatch batch = make_token_batch({&scenes.at(0), &scenes.at(1), &scenes.at(2), &scenes.at(3)}, vocab, io);
  torch::manual_seed(0);
  TokenModel model(o);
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
  const Stopwatch watch;
  const int reps = 3;
  for (int i = 0; i < reps; ++i) train_step();
  TrainingStepCost c;
  c.seconds = watch.seconds() / reps;
  const auto& in = batch.inputs;
  c.slots = in.agent_pose.size(1);
  c.steps = in.agent_pose.size(2);
  c.polygons = in.map_pose.size(1);
  c.flops = 3.0 * forward_flops(o, in.agent_pose.size(0), c.slots, c.steps, c.polygons);
  return c;
}

}  // namespace awm
