#include "train/stage_b.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <torch/utils.h>

#include "core/config_checks.h"
#include "awm/awm_checkpoint.h"
#include "core/progress.h"
#include "core/random.h"
#include "core/run_directory.h"
#include "core/stopwatch.h"
#include "models/threads.h"
#include "train/closed_loop_validation.h"
#include "train/finetune.h"
#include "train/optimizer.h"
#include "train/stage_b_trainer.h"

namespace awm {

void validate(const StageBConfig& c) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("stage_b." + what); };
  if (c.iterations < 1 || c.scenes_per_iteration < 1 || c.epochs < 1)
    fail("iterations, stage_b.scenes_per_iteration and stage_b.epochs must be >= 1");
  if (c.group_size < 2) fail("group_size must be >= 2, got " + std::to_string(c.group_size) + " (a group of one has no advantage)");
  if (c.reference_samples < 1 || c.reference_samples > c.group_size)
    fail("reference_samples must be in [1, stage_b.group_size = " + std::to_string(c.group_size) + "], got " +
         std::to_string(c.reference_samples));
  if (c.horizon_tokens < 1 || c.horizon_tokens > 16) fail("horizon_tokens must be in [1, 16], got " + std::to_string(c.horizon_tokens));
  if (!(c.tau > 0.0 && c.tau <= 1.0)) fail("tau must be in (0, 1], got " + std::to_string(c.tau));
  for (const auto& [key, value] : {std::pair<const char*, double>{"temperature", c.temperature},
                                   {"attacker_temperature", c.attacker_temperature}, {"clip", c.clip},
                                   {"advantage_scale", c.advantage_scale}, {"lr", c.lr}, {"clip_norm", c.clip_norm},
                                   {"dual_lr", c.dual_lr}})
    if (!(value > 0.0) || !std::isfinite(value)) fail(std::string(key) + " must be finite and > 0, got " + std::to_string(value));
  for (const auto& [key, value] : {std::pair<const char*, double>{"robust_weight", c.robust_weight}, {"lambda_pg", c.lambda_pg},
                                   {"lambda_kl", c.lambda_kl}, {"lambda_margin", c.lambda_margin}, {"eps_norm", c.eps_norm},
                                   {"weight_decay", c.weight_decay}})
    if (!(value >= 0.0) || !std::isfinite(value)) fail(std::string(key) + " must be finite and >= 0, got " + std::to_string(value));
  if (!std::isfinite(c.alpha_r)) fail("alpha_r must be finite");
  if (c.kappa.size() != size_t(kNumSafetyCosts))
    fail("kappa must list " + std::to_string(kNumSafetyCosts) +
         " rates (collision, off-road, ttc, direction, speed, comfort), got " + std::to_string(c.kappa.size()));
  for (const double k : c.kappa)
    if (!(k >= 0.0 && k <= 1.0)) fail("kappa entries must be in [0, 1], got " + std::to_string(k));
  if (c.paradigm == "planner_only" && !c.retention)
    fail("paradigm planner_only trains on the normal branch only: it needs stage_b.retention true");
  if (c.alternating_warmup < 0) fail("alternating_warmup must be >= 0, got " + std::to_string(c.alternating_warmup));
  if (c.warmup_fraction < 0.0 || c.warmup_fraction > 1.0) fail("warmup_fraction must be in [0, 1], got " + std::to_string(c.warmup_fraction));
  if (c.min_lr_ratio < 0.0 || c.min_lr_ratio > 1.0) fail("min_lr_ratio must be in [0, 1], got " + std::to_string(c.min_lr_ratio));
  if (c.update_batch < 1) fail("update_batch must be >= 1, got " + std::to_string(c.update_batch));
  if (c.val_every < 1 || c.checkpoint_every < 1) fail("val_every and stage_b.checkpoint_every must be >= 1");
  if (c.val_scenes < 0 || c.val_samples < 1) fail("val_scenes must be >= 0 and stage_b.val_samples >= 1");
  const CoalitionOptions& co = c.coalition;
  if (co.horizon_tokens < 1 || co.horizon_tokens > 16)
    fail("coalition.horizon_tokens must be in [1, 16], got " + std::to_string(co.horizon_tokens));
  if (!(co.tau_risk > 0.0)) fail("coalition.tau_risk must be > 0, got " + std::to_string(co.tau_risk));
  if (!(co.admission >= 0.0 && co.admission <= 1.0)) fail("coalition.admission must be in [0, 1], got " + std::to_string(co.admission));
  const SectionChecks check("stage_b");
  check.at_least("top_k", c.top_k, 0);
  check.at_least("attacker_top_k", c.attacker_top_k, 0);
  check.at_least("threads", c.threads, 0);
}

StageBResult run_stage_b(const StageBConfig& c, const StageAConfig& awm_training, const ModelConfig& m,
                         const TokenVocabulary& vocab, const std::vector<Scene>& train, const std::vector<Scene>& val,
                         const ValidationOptions& val_options, const RunDirectory& run, bool resume) {
  validate(c);
  if (train.empty()) throw std::invalid_argument("stage_b: the training split has no scenes");
  StageBResult result;
  result.checkpoint = run.file("checkpoint.pt");
  result.best_checkpoint = run.file("best.pt");
  check_stage_files("stage_b", {{"planner", c.planner}, {"awm", c.awm}, {"world_model", c.world_model}},
                    {result.checkpoint, result.best_checkpoint});

  TokenModel planner = load_token_model(c.planner);
  TokenModel reference = clone_model(planner);
  AwmBundle bundle = load_awm_bundle(c.awm);
  TokenModel world = load_token_model(c.world_model);
  for (const auto& t : vocab.tokens)
    if (static_cast<int>(t.size()) > planner->options().vocab_size)
      throw std::invalid_argument("stage_b: the vocabulary has more tokens per type than the planner's heads (" +
                                  std::to_string(planner->options().vocab_size) + ")");
  const int threads = configure_torch_threads(c.threads, gemm_heavy(planner->options().hidden));
  // The planner's log-probabilities are recomputed on its own map.
  const InputOptions io = with_map_selection(input_options(m), planner->options().map_route_ahead);

  // The alternating paradigms move the AWM with Stage A's trainer against a
  // snapshot of the planner; the decoupled one keeps the bundle frozen.
  const bool alternating = c.paradigm == "alternating" || c.paradigm == "warmup_alternating";
  std::unique_ptr<StageATrainer> awm_trainer;
  TokenModel snapshot{nullptr};
  CoalitionSearch* search = bundle.search.get();
  if (alternating) {
    snapshot = clone_model(planner);
    StageAConfig ac = awm_training;
    ac.coalition = c.coalition;
    ac.temperature = c.attacker_temperature;
    ac.top_k = c.attacker_top_k;
    ac.utility = c.utility;
    awm_trainer = std::make_unique<StageATrainer>(bundle.host, snapshot, vocab, ac, io);
    CheckpointExtras modules = search_extras(awm_trainer->search());
    load_checkpoint_extras(c.awm, &modules);
    search = &awm_trainer->search();
  }
  StageBTrainer trainer(planner, reference, bundle.host, search, vocab, c, io);
  auto awm_moves = [&](int it) { return c.paradigm == "alternating" || (c.paradigm == "warmup_alternating" && it < c.alternating_warmup); };
  auto state = [&] {
    CheckpointExtras e = trainer.training_state();
    if (alternating) {
      CheckpointExtras a = awm_trainer->training_state();
      e.modules.insert(e.modules.end(), a.modules.begin(), a.modules.end());
      e.modules.push_back({"awm_host", bundle.host.get()});
      for (auto& o : a.optimizers) e.optimizers.push_back({"awm_" + o.first, o.second});
    }
    return e;
  };

  const std::string best_file = run.file("best.txt");
  int it = 0;
  if (resume) {
    it = static_cast<int>(load_checkpoint(result.checkpoint, planner));
    CheckpointExtras e = state();
    load_checkpoint_extras(result.checkpoint, &e);
    read_best_record(best_file, &result.best_iteration, &result.best.selection);
    Log::info("resumed {} at iteration {} (best selection score {:.2f} at {})", result.checkpoint, it,
              result.best.selection, result.best_iteration);
  }
  trainer.set_awm_fixed(!awm_moves(it));

  std::vector<const Scene*> val_scenes, val_cut_ptrs;
  const size_t nv = std::min<size_t>(val.size(), static_cast<size_t>(c.val_scenes));
  std::vector<Scene> val_cut;
  val_cut.reserve(nv);
  for (size_t i = 0; i < nv; ++i) {
    val_scenes.push_back(&val[i * val.size() / nv]);
    val_cut.push_back(with_nearest_agents(val[i * val.size() / nv], m.max_agents));
  }
  for (const Scene& s : val_cut) val_cut_ptrs.push_back(&s);
  const uint64_t val_seed = derive_seed(c.seed, 0x5b1ULL);
  // validation.csv: one row per validation, rewritten after each (a resumed run keeps the earlier rows).
  const std::string csv_file = run.file("validation.csv");
  std::ostringstream csv;
  if (resume && std::filesystem::exists(csv_file)) {
    csv << std::ifstream(csv_file).rdbuf();
  } else {
    csv << "iteration,score_nr,score_r,selection,progress_nr,u_normal,u_adversarial,tail_cvar,collision_adversarial\n";
  }
  double validation_seconds = 0.0;
  auto validate_at = [&](int iteration) {
    StageBValidation v;
    if (val_scenes.empty()) return v;
    const Stopwatch validating;
    TokenModel snap = clone_model(planner);
    ValidationOptions vo = val_options;
    vo.loop.mode = agent_mode_from_name("nr");
    const SplitSummary nr = closed_loop_validation(snap, world, vocab, io, val_scenes, vo, threads, "stage-b");
    vo.loop.mode = agent_mode_from_name("r");
    const SplitSummary r = closed_loop_validation(snap, world, vocab, io, val_scenes, vo, threads, "stage-b");
    configure_torch_threads(c.threads, gemm_heavy(planner->options().hidden));
    v = robust_validation(snap, bundle.host, *search, vocab, c, io, val_cut_ptrs, val_seed);
    v.score_nr = nr.score;
    v.score_r = r.score;
    v.selection = 0.5 * (nr.score + r.score);
    v.progress_nr = nr.progress;
    Log::info("iteration {}: val14 closed loop NR {:.2f} R {:.2f} (selection {:.2f}); under the AWM: U normal {:.3f}, "
              "adversarial {:.3f}, Tail-CVaR {:.3f}, ego collisions {:.2f}",
              iteration, v.score_nr, v.score_r, v.selection, v.u_normal, v.u_adversarial, v.tail_cvar,
              v.collision_adversarial);
    run.log_metrics("val", {{"iteration", iteration}, {"score_nr", v.score_nr}, {"score_r", v.score_r},
                            {"selection", v.selection}, {"progress_nr", v.progress_nr}, {"u_normal", v.u_normal},
                            {"u_adversarial", v.u_adversarial}, {"tail_cvar", v.tail_cvar},
                            {"collision_adversarial", v.collision_adversarial}});
    csv << iteration << ',' << v.score_nr << ',' << v.score_r << ',' << v.selection << ',' << v.progress_nr << ','
        << v.u_normal << ',' << v.u_adversarial << ',' << v.tail_cvar << ',' << v.collision_adversarial << '\n';
    write_file_atomic(csv_file, csv.str());
    if (v.selection > result.best.selection) {
      result.best = v;
      result.best_iteration = iteration;
      save_checkpoint(result.best_checkpoint, snap, nullptr, iteration);
      write_best_record(best_file, iteration, v.selection);
    }
    validation_seconds += validating.seconds();
    return v;
  };

  const Stopwatch watch;
  if (!resume || result.best_iteration < 0) result.reference = validate_at(it);
  ProgressBar bar("stage-b", c.iterations, it);
  StageBStats cost;  // phase seconds summed over this process's iterations
  int timed = 0;
  for (; it < c.iterations; ++it) {
    const std::vector<Scene> scenes = iteration_scenes(train, c.seed, it, c.scenes_per_iteration, m.max_agents);
    std::vector<const Scene*> ptrs;
    for (const Scene& s : scenes) ptrs.push_back(&s);
    const uint64_t seed = derive_seed(c.seed ^ 0x5b5b5b5bULL, static_cast<uint64_t>(it));
    double awm_seconds = 0.0;
    if (awm_moves(it)) {
      const Stopwatch w;
      copy_model_state(planner, snapshot);
      awm_trainer->iterate(ptrs, derive_seed(seed, 0xa1ULL), c.coalition.selector == "learned");
      awm_seconds = w.seconds();
    }
    trainer.set_awm_fixed(!awm_moves(it));
    const double lr = iteration_lr(c.lr_schedule, c.lr, it, c.iterations, c.warmup_fraction, c.min_lr_ratio);
    set_learning_rate(trainer.optimizer(), lr);
    StageBStats st;
    try {
      st = trainer.iterate(ptrs, seed);
    } catch (const NonFiniteStep& e) {
      throw NonFiniteStep("stage_b iteration " + std::to_string(it + 1) + ": " + e.what() +
                          "; the last checkpoint is the last good one");
    }
    st.awm_seconds = awm_seconds;
    result.last = st;
    const int done = it + 1;
    std::vector<std::pair<std::string, double>> metrics = {
        {"iteration", done}, {"lr", lr}, {"attacked", double(st.attacked) / st.scenes},
        {"paired", double(st.paired) / st.scenes}, {"j_normal", st.j_normal}, {"j_top1", st.j_top1},
        {"j_pair", st.j_pair}, {"regret_top1", st.regret_top1}, {"regret_pair", st.regret_pair},
        {"margin", st.margin}, {"margin_active", st.margin_active}, {"penalty", st.penalty}, {"w_pair", st.w_pair},
        {"loss", st.loss}, {"robust_loss", st.robust_loss}, {"normal_loss", st.normal_loss}, {"kl", st.kl},
        {"grad_norm", st.grad_norm}, {"clip_fraction", st.clip_fraction}, {"dual_objective", st.dual_objective},
        {"rollouts", st.rollouts}, {"awm_seconds", st.awm_seconds}, {"coalition_seconds", st.coalition_seconds},
        {"rollout_seconds", st.rollout_seconds}, {"reward_seconds", st.reward_seconds},
        {"advantage_seconds", st.advantage_seconds}, {"update_seconds", st.update_seconds},
        {"dual_seconds", st.dual_seconds}, {"seconds", st.seconds}};
    for (auto [sum, x] : {std::pair{&cost.awm_seconds, st.awm_seconds}, {&cost.coalition_seconds, st.coalition_seconds},
                          {&cost.rollout_seconds, st.rollout_seconds}, {&cost.reward_seconds, st.reward_seconds},
                          {&cost.advantage_seconds, st.advantage_seconds}, {&cost.update_seconds, st.update_seconds},
                          {&cost.dual_seconds, st.dual_seconds}, {&cost.seconds, st.seconds}})
      *sum += x;
    ++timed;
    metrics.push_back({"lambda_progress", st.multipliers[0]});
    for (int k = 0; k < kNumSafetyCosts; ++k) {
      metrics.push_back({std::string("lambda_") + safety_cost_name(k), st.multipliers[1 + k]});
      metrics.push_back({std::string("violation_") + safety_cost_name(k), st.violation[k]});
      if (!st.reference_violation.empty())
        metrics.push_back({std::string("reference_violation_") + safety_cost_name(k), st.reference_violation[k]});
    }
    run.log_metrics("train", metrics);
    bar.update(done);
    // Validation (and best.pt) before the checkpoint, the commit point: a
    // kill between them resumes before this iteration and validates it again.
    if (done % c.val_every == 0 || done == c.iterations) result.final = validate_at(done);
    if (done % c.checkpoint_every == 0 || done == c.iterations) {
      CheckpointExtras e = state();
      save_checkpoint(result.checkpoint, planner, nullptr, done, &e);
    }
  }
  bar.finish();
  if (timed > 0) {
    const double n = timed;
    Log::info("an iteration's cost (mean of {}): coalitions {:.2f} s, rollouts {:.2f} s, reward {:.2f} s, advantages "
              "{:.2f} s, update {:.2f} s, duals {:.2f} s, AWM update {:.2f} s; {:.2f} s in all; validations {:.0f} s in all",
              timed, cost.coalition_seconds / n, cost.rollout_seconds / n, cost.reward_seconds / n,
              cost.advantage_seconds / n, cost.update_seconds / n, cost.dual_seconds / n,
              (cost.awm_seconds) / n, (cost.seconds + cost.awm_seconds) / n, validation_seconds);
  }
  result.iterations_done = it;
  result.seconds = watch.seconds();
  return result;
}

}  // namespace awm
