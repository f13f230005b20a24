#include "train/pretrain.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <thread>

#include <torch/nn/functional/loss.h>
#include <torch/nn/utils/clip_grad.h>
#include <torch/optim/adamw.h>

#include "core/config_checks.h"
#include "losses/next_token_loss.h"
#include "models/checkpoint.h"
#include "models/learned_policy.h"
#include "models/model_inputs.h"
#include "models/threads.h"
#include "core/progress.h"
#include "core/random.h"
#include "core/run_directory.h"
#include "core/stopwatch.h"
#include "train/optimizer.h"

namespace awm {

namespace {

// Steps the loss is taken on: valid targets, and only the ego for the planner.
torch::Tensor scored(const TokenBatch& b, bool planner) {
  torch::Tensor m = (b.target >= 0) & b.inputs.agent_valid;
  if (planner) m = m & b.is_ego.unsqueeze(-1);
  return m;
}

std::vector<const Scene*> batch_scenes(const std::vector<Scene>& scenes, uint64_t seed, int step, int count) {
  Rng rng(derive_seed(seed, static_cast<uint64_t>(step)));
  std::vector<const Scene*> out;
  for (int i = 0; i < count; ++i) out.push_back(&scenes[rng.uniform_int(0, static_cast<int>(scenes.size()) - 1)]);
  return out;
}

PretrainValidation validate(TokenModel& model, const std::vector<TokenBatch>& batches, bool planner, double smoothing) {
  torch::NoGradGuard no_grad;
  model->eval();
  PretrainValidation v;
  double loss_sum = 0.0;
  int64_t rows = 0;
  for (const TokenBatch& b : batches) {
    const torch::Tensor mask = scored(b, planner);
    const int64_t n = mask.sum().item<int64_t>();
    if (n == 0) continue;
    const torch::Tensor logits = model->forward(b.inputs);
    loss_sum += next_token_loss(logits, b.target, mask, smoothing).item<double>() * n;
    rows += n;
    const torch::Tensor top5 = std::get<1>(logits.topk(5, -1));  // [B, N, T, 5]
    const torch::Tensor hit1 = top5.select(-1, 0) == b.target;
    const torch::Tensor hit5 = (top5 == b.target.unsqueeze(-1)).any(-1);
    const torch::Tensor type = b.inputs.agent_type.unsqueeze(-1).expand_as(mask);
    for (int ty = 0; ty < kNumTokenTypes; ++ty) {
      const torch::Tensor m = mask & (type == ty);
      v.counted[ty] += m.sum().item<int64_t>();
      v.top1[ty] += (hit1 & m).sum().item<int64_t>();
      v.top5[ty] += (hit5 & m).sum().item<int64_t>();
    }
  }
  model->train();
  v.loss = rows > 0 ? loss_sum / rows : 0.0;
  for (int ty = 0; ty < kNumTokenTypes; ++ty)
    if (v.counted[ty] > 0) {
      v.top1[ty] /= v.counted[ty];
      v.top5[ty] /= v.counted[ty];
    }
  return v;
}

}  // namespace

void drop_ego_state(ModelInputs* in, double p, uint64_t seed, int step) {
  if (p <= 0.0) return;
  const int64_t B = in->agent_token.size(0);
  for (int64_t b = 0; b < B; ++b) {
    Rng rng(derive_seed(derive_seed(seed ^ 0x5eedd0d0ULL, static_cast<uint64_t>(step)), static_cast<uint64_t>(b)));
    if (!rng.bernoulli(p)) continue;
    in->agent_token[b][0].fill_(-1);
    in->agent_speed[b][0].fill_(0.0);
  }
}

void validate(const PretrainConfig& c, const ModelConfig& m) {
  const SectionChecks check("pretrain");
  check.positive("lr", c.lr);
  check.at_least("weight_decay", c.weight_decay, 0.0);
  check.at_least("warmup_steps", c.warmup_steps, 0);
  check.in_range("min_lr_ratio", c.min_lr_ratio, 0.0, 1.0);
  check.positive("clip_norm", c.clip_norm);
  check.in_range("label_smoothing", c.label_smoothing, 0.0, 0.99);
  check.at_least("val_scenes", c.val_scenes, 0);
  check.at_least("open_loop_scenes", c.open_loop_scenes, 0);
  check.at_least("threads", c.threads, 0);
  validate(m);
  if (c.steps < 1) throw std::invalid_argument("pretrain.steps must be >= 1, got " + std::to_string(c.steps));
  if (c.batch_scenes < 1) throw std::invalid_argument("pretrain.batch_scenes must be >= 1");
  if (c.token_noise_top_k < 0)
    throw std::invalid_argument("pretrain.token_noise_top_k must be >= 0, got " + std::to_string(c.token_noise_top_k));
  if (c.open_loop_top_k < 0)
    throw std::invalid_argument("pretrain.open_loop_top_k must be >= 0, got " + std::to_string(c.open_loop_top_k));
  if (c.ego_state_dropout < 0.0 || c.ego_state_dropout > 1.0)
    throw std::invalid_argument("pretrain.ego_state_dropout must be in [0, 1], got " + std::to_string(c.ego_state_dropout));
  check.at_least("departure_weight", c.departure_weight, 1.0);
  check.positive("departure_accel", c.departure_accel);
  if (c.val_every < 1 || c.checkpoint_every < 1)
    throw std::invalid_argument("pretrain.val_every and pretrain.checkpoint_every must be >= 1");
}

PretrainResult run_pretraining(const PretrainConfig& c, const ModelConfig& m, const TokenVocabulary& vocab,
                               const std::vector<Scene>& train, const std::vector<Scene>& val, const RunDirectory& run,
                               bool resume, const RelabelledMix& mix) {
  validate(c, m);
  if (train.empty()) throw std::invalid_argument("pretrain: the training split has no scenes");
  configure_torch_threads(c.threads, gemm_heavy(m.hidden));
  const bool planner = c.target == "planner";
  const int relabelled = mix.scenes && !mix.scenes->empty() && mix.share > 0.0
                             ? std::clamp(static_cast<int>(std::lround(mix.share * c.batch_scenes)), 1, c.batch_scenes)
                             : 0;
  if (relabelled > 0 && !planner) throw std::invalid_argument("pretrain: relabelled scenes train the planner only");
  int vocab_size = 0;
  for (const auto& t : vocab.tokens) vocab_size = std::max<int>(vocab_size, static_cast<int>(t.size()));
  torch::manual_seed(c.seed);
  TokenModel model(token_model_options(m, vocab_size));
  const std::unique_ptr<torch::optim::AdamW> adamw = make_adamw(*model, c.lr, c.weight_decay);
  torch::optim::AdamW& optimizer = *adamw;
  const std::string checkpoint = run.file("checkpoint.pt");
  // The map a model reads is part of what it learned: a resumed run goes on
  // with the selection its weights were trained on, or says why not (an
  // initialisation may start from another).
  if (resume) {
    const double trained = read_checkpoint_options(checkpoint).map_route_ahead;
    if (trained != m.map_route_ahead)
      throw std::invalid_argument(fmt::format(
          "pretrain: '{}' was trained with model.map_route_ahead = {}, the config says {}: resume with --set model.map_route_ahead={}",
          checkpoint, trained, m.map_route_ahead, trained));
  }
  int step = 0;
  if (resume) {
    step = static_cast<int>(load_checkpoint(checkpoint, model, &optimizer));
    Log::info("resumed {} at step {}", checkpoint, step);
  } else if (planner && !c.init.empty()) {
    load_checkpoint(c.init, model);
    Log::info("planner initialised from {}", c.init);
  }

  InputOptions io = input_options(m);
  io.map_along_ego_path = c.map_along_ego_path;
  std::vector<TokenBatch> val_batches;
  for (size_t i = 0; i < std::min<size_t>(val.size(), c.val_scenes); i += c.batch_scenes) {
    std::vector<const Scene*> chunk;
    for (size_t j = i; j < std::min<size_t>({val.size(), size_t(c.val_scenes), i + c.batch_scenes}); ++j) chunk.push_back(&val[j]);
    val_batches.push_back(make_token_batch(chunk, vocab, io));
  }

  const torch::Tensor speeds = token_speeds(vocab);
  PretrainResult result;
  const Stopwatch watch;
  ProgressBar bar(std::string("pretrain ") + c.target, c.steps, step);
  model->train();
  NonFiniteGuard guard("pretrain", c.nonfinite);
  if (val_batches.empty())
    Log::info("no validation: pretrain.val_scenes is {} and the validation split has {} scenes", c.val_scenes, val.size());
  auto report = [&](int done) {
    if (val_batches.empty()) return;
    result.validation = validate(model, val_batches, planner, c.label_smoothing);
    const PretrainValidation& v = result.validation;
    Log::info("step {}: val loss {:.3f}, top-1 / top-5: vehicle {:.3f} / {:.3f}, pedestrian {:.3f} / {:.3f}, cyclist {:.3f} / {:.3f}",
              done, v.loss, v.top1[0], v.top5[0], v.top1[1], v.top5[1], v.top1[2], v.top5[2]);
    run.log_metrics("val", {{"step", done}, {"loss", v.loss}, {"top1_vehicle", v.top1[0]}, {"top5_vehicle", v.top5[0]},
                            {"top1_pedestrian", v.top1[1]}, {"top5_pedestrian", v.top5[1]},
                            {"top1_cyclist", v.top1[2]}, {"top5_cyclist", v.top5[2]}});
  };
  for (; step < c.steps; ++step) {
    // Rollout of the data, loss, update: one teacher-forced pass per batch.
    InputOptions noised = io;
    noised.token_noise = {c.token_noise_top_k, derive_seed(derive_seed(c.seed, 0x70CE), static_cast<uint64_t>(step))};
    std::vector<const Scene*> scenes = batch_scenes(train, c.seed, step, c.batch_scenes - relabelled);
    if (relabelled > 0)
      for (const Scene* s : batch_scenes(*mix.scenes, derive_seed(c.seed, 0xDA66E7ULL), step, relabelled)) scenes.push_back(s);
    TokenBatch batch = make_token_batch(scenes, vocab, noised);
    for (int b = c.batch_scenes - relabelled; b < c.batch_scenes; ++b)
      drop_ego_targets_before(&batch, b, scenes[b]->history_steps / kStepsPerToken);
    const torch::Tensor mask = scored(batch, planner);
    const torch::Tensor weights =
        c.departure_weight != 1.0 ? departure_weights(batch.inputs.agent_token, batch.target, batch.inputs.agent_type, speeds,
                                                   c.departure_accel * kTokenSeconds, c.departure_weight) : torch::Tensor();
    if (planner) drop_ego_state(&batch.inputs, c.ego_state_dropout, c.seed, step);
    if (mask.sum().item<int64_t>() == 0) continue;
    const double lr = warmup_cosine_lr(c.lr, step, c.warmup_steps, c.steps, c.min_lr_ratio);
    set_learning_rate(optimizer, lr);
    const torch::Tensor loss = next_token_loss(model->forward(batch.inputs), batch.target, mask, c.label_smoothing, weights);
    clear_gradients(optimizer);
    loss.backward();
    const double grad_norm = torch::nn::utils::clip_grad_norm_(model->parameters(), c.clip_norm);
    const double loss_value = loss.item<double>();
    const int done = step + 1;
    const bool admitted = guard.admit(done, loss_value, grad_norm, optimizer);
    if (admitted) {
      optimizer.step();
      result.final_loss = loss_value;
      run.log_metrics("train", {{"step", done}, {"loss", result.final_loss}, {"lr", lr}, {"grad_norm", grad_norm}});
    } else {
      run.log_metrics("skipped", {{"step", done}, {"loss", loss_value}, {"grad_norm", grad_norm}});
    }
    bar.update(done);
    if (done % c.checkpoint_every == 0 || done == c.steps) save_checkpoint(checkpoint, model, &optimizer, done);
    if (admitted && (done % c.val_every == 0 || done == c.steps)) report(done);
  }
  bar.finish();
  result.skipped_steps = guard.skipped();
  if (guard.skipped() > 0) Log::info("{}", guard.summary(c.steps));
  if (result.validation.counted[0] + result.validation.counted[1] + result.validation.counted[2] == 0 && !val_batches.empty())
    report(step);
  if (!planner && c.open_loop_scenes > 0 && !val.empty()) {
    std::vector<const Scene*> scenes;
    for (size_t i = 0; i < std::min<size_t>(val.size(), c.open_loop_scenes); ++i) scenes.push_back(&val[i]);
    LearnedTokenPolicy world(model, vocab, io);
    SamplingOptions top_k;
    top_k.top_k = c.open_loop_top_k;
    LearnedTokenPolicy world_k(model, vocab, io, top_k);
    std::vector<OpenLoopPolicy> policies = {{"world model, 6 samples", "open_loop", &world, 6}};
    if (c.open_loop_top_k > 0)
      policies.push_back({fmt::format("world model, top-{} x 6", c.open_loop_top_k), "open_loop_top_k", &world_k, 6});
    result.open_loop = open_loop_table(policies, vocab, scenes, c.seed);
    model->train();
    for (const auto& [event, fields] : open_loop_table_metrics(result.open_loop)) run.log_metrics(event, fields);
  }
  result.steps_done = step;
  result.seconds = watch.seconds();
  result.checkpoint = checkpoint;
  return result;
}

}  // namespace awm
