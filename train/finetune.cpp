#include "train/finetune.h"

#include <algorithm>
#include <cmath>

#include <filesystem>
#include <fstream>
#include <limits>

#include <fmt/format.h>

#include "core/config_checks.h"
#include "models/checkpoint.h"
#include "models/threads.h"
#include "train/closed_loop_validation.h"
#include "train/grpo_trainer.h"
#include "train/optimizer.h"
#include "train/pretrain.h"
#include "core/progress.h"
#include "core/random.h"
#include "core/run_directory.h"
#include "core/stopwatch.h"

namespace awm {

std::vector<Scene> iteration_scenes(const std::vector<Scene>& train, uint64_t seed, int it, int count, int max_agents,
                                    const std::vector<int>& focus, double focus_share) {
  Rng rng(derive_seed(seed, static_cast<uint64_t>(it)));
  const int from_focus = focus.empty() ? 0 : static_cast<int>(std::lround(focus_share * count));
  std::vector<Scene> out;
  for (int i = 0; i < count; ++i) {
    const int k = i < from_focus ? focus[rng.uniform_int(0, static_cast<int>(focus.size()) - 1)]
                                 : rng.uniform_int(0, static_cast<int>(train.size()) - 1);
    out.push_back(with_nearest_agents(train[k], max_agents));
  }
  return out;
}

std::string validated_checkpoint(const RunDirectory& run, int iteration) {
  return run.file(fmt::format("iteration_{:04d}.pt", iteration));
}

std::vector<int> scenes_of_types(const std::vector<Scene>& train, const std::vector<std::string>& types,
                                 const std::string& key) {
  std::vector<int> out;
  for (const std::string& name : types) {
    ScenarioType type;
    try {
      type = scenario_type_from_name(name);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(key + ": " + e.what());
    }
    const size_t before = out.size();
    for (size_t i = 0; i < train.size(); ++i)
      if (train[i].type == type) out.push_back(static_cast<int>(i));
    if (out.size() == before)
      throw std::invalid_argument(key + ": the training split has no scene of type '" + name + "'");
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

void validate(const FinetuneConfig& c) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("finetune." + what); };
  if (c.iterations < 1 || c.scenes_per_iteration < 1 || c.epochs < 1)
    fail("iterations, finetune.scenes_per_iteration and finetune.epochs must be >= 1");
  if (c.group_size < 2) fail("group_size must be >= 2, got " + std::to_string(c.group_size) + " (a group of one has no advantage)");
  if (c.val_every < 1 || c.checkpoint_every < 1) fail("val_every and finetune.checkpoint_every must be >= 1");
  if (c.horizon_tokens < 1 || c.horizon_tokens > 16)
    fail("horizon_tokens must be in [1, 16], got " + std::to_string(c.horizon_tokens));
  if (c.temperature <= 0.0 || c.advantage_scale <= 0.0 || c.clip <= 0.0)
    fail("temperature, finetune.advantage_scale and finetune.clip must be > 0");
  if (c.warmup_fraction < 0.0 || c.warmup_fraction > 1.0)
    fail("warmup_fraction must be in [0, 1], got " + std::to_string(c.warmup_fraction));
  if (c.min_lr_ratio < 0.0 || c.min_lr_ratio > 1.0) fail("min_lr_ratio must be in [0, 1], got " + std::to_string(c.min_lr_ratio));
  if (c.weight_decay < 0.0) fail("weight_decay must be >= 0, got " + std::to_string(c.weight_decay));
  if (!(c.focus_share >= 0.0 && c.focus_share <= 1.0))
    fail("focus_share must be in [0, 1], got " + std::to_string(c.focus_share));
  for (const std::string& t : c.focus_types) {
    try {
      scenario_type_from_name(t);
    } catch (const std::invalid_argument& e) {
      fail(std::string("focus_types: ") + e.what());
    }
  }
  validate(c.reward, "finetune.reward");
  const SectionChecks check("finetune");
  check.positive("lr", c.lr);
  check.positive("clip_norm", c.clip_norm);
  check.at_least("kl_beta", c.kl_beta, 0.0);
  check.at_least("top_k", c.top_k, 0);
  check.in_range("greedy_samples", c.greedy_samples, 0, c.group_size - 1);
  check.at_least("val_scenes", c.val_scenes, 0);
  check.at_least("decisions", c.decisions, 1);
  check.at_least("threads", c.threads, 0);
}

FinetuneResult run_finetuning(const FinetuneConfig& c, const ModelConfig& m, const TokenVocabulary& vocab,
                              const std::vector<Scene>& train, const std::vector<Scene>& val,
                              const ValidationOptions& val_options, const RunDirectory& run, bool resume) {
  validate(c);
  if (train.empty()) throw std::invalid_argument("finetune: the training split has no scenes");
  FinetuneResult result;
  result.checkpoint = run.file("checkpoint.pt");
  result.best_checkpoint = run.file("best.pt");
  check_stage_files("finetune", {{"planner", c.planner}, {"world_model", c.world_model}},
                    {result.checkpoint, result.best_checkpoint});
  TokenModel planner = load_token_model(c.planner);
  TokenModel reference = clone_model(planner);  // the frozen KL anchor
  TokenModel world = load_token_model(c.world_model);
  for (const auto& t : vocab.tokens)
    if (static_cast<int>(t.size()) > planner->options().vocab_size || static_cast<int>(t.size()) > world->options().vocab_size)
      throw std::invalid_argument("finetune: the vocabulary has more tokens per type than the checkpoints' heads (" +
                                  std::to_string(planner->options().vocab_size) + ")");
  const int threads = configure_torch_threads(c.threads, gemm_heavy(planner->options().hidden));
  // Log-probabilities are recomputed on the planner's inputs: its own map.
  const InputOptions io = with_map_selection(input_options(m), planner->options().map_route_ahead);
  ValidationOptions vo = val_options;
  vo.loop.mode = agent_mode_from_name(c.val_mode);
  GrpoTrainer trainer(planner, reference, world, vocab, c, io, vo);
  const std::vector<int> focus = scenes_of_types(train, c.focus_types, "finetune.focus_types");
  if (!focus.empty())
    Log::info("finetune: {:.0f} % of each iteration's scenes from {} training scenes of the focus types", 100.0 * c.focus_share,
              focus.size());

  const std::string best_file = run.file("best.txt");
  int it = 0;
  if (resume) {
    it = static_cast<int>(load_checkpoint(result.checkpoint, planner, &trainer.optimizer()));
    read_best_record(best_file, &result.best_iteration, &result.best_score);
    Log::info("resumed {} at iteration {} (best validation {:.2f} at {})", result.checkpoint, it, result.best_score,
              result.best_iteration);
  }

  std::vector<const Scene*> val_scenes;
  const size_t nv = std::min<size_t>(val.size(), std::max(0, c.val_scenes));
  for (size_t i = 0; i < nv; ++i) val_scenes.push_back(&val[i * val.size() / nv]);
  // Closed-loop validation of a snapshot, scenes in parallel (one torch
  // thread each); the best snapshot is kept.
  auto closed_loop_score = [&](int iteration) {
    if (val_scenes.empty()) return -1.0;
    TokenModel snapshot = clone_model(planner);
    const SplitSummary s = closed_loop_validation(snapshot, world, vocab, io, val_scenes, vo, threads, "finetuned");
    configure_torch_threads(c.threads, gemm_heavy(planner->options().hidden));
    Log::info("iteration {}: val14 {} closed-loop score {:.2f} ({} scenes; progress {:.2f}, no collision {:.2f}, drivable {:.2f})",
              iteration, c.val_mode, s.score, s.scenarios, s.progress, s.no_at_fault_collisions,
              s.drivable_area_compliance);
    run.log_metrics("val", {{"iteration", iteration}, {"score", s.score}, {"progress", s.progress},
                            {"no_at_fault_collisions", s.no_at_fault_collisions},
                            {"drivable_area_compliance", s.drivable_area_compliance}, {"ttc", s.ttc},
                            {"comfort", s.comfort}});
    if (c.keep_validated) save_checkpoint(validated_checkpoint(run, iteration), snapshot, nullptr, iteration);
    if (s.score > result.best_score) {
      result.best_score = s.score;
      result.best_iteration = iteration;
      save_checkpoint(result.best_checkpoint, snapshot, nullptr, iteration);
      write_best_record(best_file, iteration, s.score);
    }
    return s.score;
  };

  const Stopwatch watch;
  if (!resume || result.best_iteration < 0) result.initial_score = closed_loop_score(it);
  ProgressBar bar("finetune", c.iterations, it);
  for (; it < c.iterations; ++it) {
    // Closed-loop rollouts keep every agent: the planner picks its own nearest.
    const int agents = c.rollouts == "closed_loop" ? std::numeric_limits<int>::max() : m.max_agents;
    const std::vector<Scene> scenes = iteration_scenes(train, c.seed, it, c.scenes_per_iteration, agents, focus, c.focus_share);
    std::vector<const Scene*> ptrs;
    for (const Scene& s : scenes) ptrs.push_back(&s);
    const double lr = iteration_lr(c.lr_schedule, c.lr, it, c.iterations, c.warmup_fraction, c.min_lr_ratio);
    set_learning_rate(trainer.optimizer(), lr);
    const GrpoStats st =
        trainer.iterate(ptrs, derive_seed(c.seed ^ 0x9e3779b97f4a7c15ULL, static_cast<uint64_t>(it)), it + 1);
    const int done = it + 1;
    GrpoStats sum = st;
    sum.add_work(result.totals);
    result.totals = sum;
    run.log_metrics("train", {{"iteration", done}, {"lr", lr}, {"reward", st.reward}, {"comfort", st.comfort}, {"ttc", st.ttc},
                              {"speed_limit", st.speed_limit}, {"progress", st.progress},
                              {"collision_rate", st.collision_rate}, {"offroad_rate", st.offroad_rate},
                              {"no_progress_rate", st.no_progress_rate}, {"counted_steps", st.counted_steps}, {"loss", st.loss}, {"surrogate", st.surrogate},
                              {"kl", st.kl}, {"clip_fraction", st.clip_fraction}, {"entropy", st.entropy},
                              {"grad_norm", st.grad_norm}, {"rollout_s", st.rollout_s}, {"reward_s", st.reward_s},
                              {"update_s", st.update_s}, {"skipped_updates", double(st.skipped_updates)}});
    bar.update(done);
    // Validation (and best.pt) before the checkpoint, the commit point: a
    // kill between them resumes before this iteration and validates it again.
    if (done % c.val_every == 0 || done == c.iterations) result.final_score = closed_loop_score(done);
    if (done % c.checkpoint_every == 0 || done == c.iterations)
      save_checkpoint(result.checkpoint, planner, &trainer.optimizer(), done);
  }
  bar.finish();
  if (result.totals.skipped_updates > 0)
    Log::info("finetune: {} updates skipped (non-finite loss or gradient)", result.totals.skipped_updates);
  result.iterations_done = it;
  result.seconds = watch.seconds();
  return result;
}

}  // namespace awm
