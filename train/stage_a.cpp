#include "train/stage_a.h"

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
#include "train/finetune.h"
#include "train/optimizer.h"
#include "train/stage_a_trainer.h"

namespace awm {

double poisson_upper_tail(long k, double lambda) {
  if (k <= 0) return 1.0;
  if (lambda <= 0.0) return 0.0;
  double below = 0.0;  // P(X < k), summed in log space (no underflow of e^-lambda)
  for (long i = 0; i < k; ++i) below += std::exp(-lambda + double(i) * std::log(lambda) - std::lgamma(double(i) + 1.0));
  return std::max(0.0, 1.0 - below);
}

bool passes_realism_gate(const StageAValidation& v, double untrained_rate, const StageAConfig& c) {
  if (!std::isfinite(v.tail_drop)) return false;
  double reference = v.kinematic_pred;
  if (c.realism_reference == "untrained") reference = std::max(reference, untrained_rate);
  const double allowed = c.realism_ratio * reference;
  if (v.kinematic_attacker <= allowed + 1e-9) return true;
  if (c.realism_alpha <= 0.0 || v.attacker_steps <= 0) return false;
  const long violations = std::lround(v.kinematic_attacker * double(v.attacker_steps));
  return poisson_upper_tail(violations, allowed * double(v.attacker_steps)) > c.realism_alpha;
}

std::vector<std::pair<std::string, double>> validation_metrics(const StageAValidation& v) {
  return {{"scenes", v.scenes},
          {"u_normal", v.u_normal},
          {"u_top1", v.u_top1},
          {"u_pair", v.u_pair},
          {"u_adversarial", v.u_adversarial},
          {"worst_adversarial", v.worst_adversarial},
          {"drop", v.drop},
          {"drop_ci95", v.drop_ci95},
          {"worst_drop", v.worst_drop},
          {"tail_drop", v.tail_drop},
          {"tail_cvar", v.tail_cvar},
          {"collision_normal", v.collision_normal},
          {"collision_adversarial", v.collision_adversarial},
          {"kinematic_pred", v.kinematic_pred},
          {"kinematic_attacker", v.kinematic_attacker},
          {"attacker_steps", static_cast<double>(v.attacker_steps)},
          {"offroad_attacker", v.offroad_attacker},
          {"attacked", v.attacked},
          {"attackers_per_scene", v.attackers_per_scene},
          {"pair_fraction", v.pair_fraction},
          {"pool_size", v.pool_size},
          {"runner_ups", v.runner_ups},
          {"p_pair", v.p_pair},
          {"pair_label", v.pair_label},
          {"calibration_gap", v.calibration_gap},
          {"gain_predicted", v.gain_predicted},
          {"gain_oracle", v.gain_oracle},
          {"attacker_ade", v.attacker_ade},
          {"attacker_fde", v.attacker_fde},
          {"attacker_diversity", v.attacker_diversity},
          {"attacker_ade_pred", v.attacker_ade_pred},
          {"attacker_fde_pred", v.attacker_fde_pred},
          {"attacker_diversity_pred", v.attacker_diversity_pred}};
}

std::string per_scene_csv(const StageAValidation& v) {
  std::ostringstream csv;
  csv << "seed,scenario_type,primary,partner,p_pair,u_normal,u_top1,u_pair,u_adversarial\n";
  for (const StageAValidation::SceneResult& e : v.per_scene)
    csv << e.seed << ',' << e.type << ',' << e.primary << ',' << e.partner << ',' << e.p_pair << ',' << e.u_normal << ','
        << e.u_top1 << ',' << e.u_pair << ',' << e.u_adversarial << '\n';
  return csv.str();
}

void validate(const StageAConfig& c) {
  auto fail = [](const std::string& what) { throw std::invalid_argument("stage_a." + what); };
  if (c.iterations < 0 || c.calibrator_iterations < 0)
    fail("iterations and stage_a.calibrator_iterations must be >= 0");
  if (c.iterations + c.calibrator_iterations < 1) fail("iterations + stage_a.calibrator_iterations must be >= 1");
  if (c.scenes_per_iteration < 1) fail("scenes_per_iteration must be >= 1, got " + std::to_string(c.scenes_per_iteration));
  if (c.samples < 1) fail("samples must be >= 1, got " + std::to_string(c.samples));
  if (c.selector_warmup < 0) fail("selector_warmup must be >= 0, got " + std::to_string(c.selector_warmup));
  if (!(c.temperature > 0.0)) fail("temperature must be > 0, got " + std::to_string(c.temperature));
  for (const auto& [key, value] : {std::pair<const char*, double>{"w_loo", c.w_loo}, {"w_team", c.w_team},
                                   {"realism_weight", c.realism_weight}, {"stab_weight", c.stab_weight},
                                   {"attacker_kl", c.attacker_kl}, {"lambda_pri", c.lambda_pri},
                                   {"lambda_pair", c.lambda_pair}})
    if (!(value >= 0.0) || !std::isfinite(value)) fail(std::string(key) + " must be finite and >= 0, got " + std::to_string(value));
  for (const auto& [key, value] : {std::pair<const char*, double>{"lr_host", c.lr_host}, {"lr_search", c.lr_search},
                                   {"lr_calibrator", c.lr_calibrator}, {"clip_norm", c.clip_norm}})
    if (!(value > 0.0) || !std::isfinite(value)) fail(std::string(key) + " must be finite and > 0, got " + std::to_string(value));
  if (c.search_hidden < 1 || c.search_hidden > 4096) fail("search_hidden must be in [1, 4096], got " + std::to_string(c.search_hidden));
  if (c.update_batch < 1) fail("update_batch must be >= 1, got " + std::to_string(c.update_batch));
  if (c.val_every < 1 || c.checkpoint_every < 1) fail("val_every and stage_a.checkpoint_every must be >= 1");
  if (c.val_scenes < 0) fail("val_scenes must be >= 0, got " + std::to_string(c.val_scenes));
  const CoalitionOptions& co = c.coalition;
  if (co.horizon_tokens < 1 || co.horizon_tokens > 16)
    fail("coalition.horizon_tokens must be in [1, 16], got " + std::to_string(co.horizon_tokens));
  if (co.pair_budget < 1) fail("coalition.pair_budget must be >= 1, got " + std::to_string(co.pair_budget));
  if (co.proposal.budget < 1) fail("coalition.proposal.budget must be >= 1, got " + std::to_string(co.proposal.budget));
  if (!(co.tau_risk > 0.0)) fail("coalition.tau_risk must be > 0, got " + std::to_string(co.tau_risk));
  const SectionChecks check("stage_a");
  check.at_least("top_k", c.top_k, 0);
  check.at_least("threads", c.threads, 0);
  check.positive("realism_ratio", c.realism_ratio);
  check.in_range("realism_alpha", c.realism_alpha, 0.0, 1.0);
}

StageAResult run_stage_a(const StageAConfig& c, const ModelConfig& m, const TokenVocabulary& vocab,
                         const std::vector<Scene>& train, const std::vector<Scene>& val, const RunDirectory& run,
                         bool resume, const std::string& config_yaml) {
  validate(c);
  if (train.empty()) throw std::invalid_argument("stage_a: the training split has no scenes");
  StageAResult result;
  result.checkpoint = run.file("checkpoint.pt");
  result.best_checkpoint = run.file("best.pt");
  result.awm_checkpoint = run.file("awm.pt");
  check_stage_files("stage_a", {{"world_model", c.world_model}, {"planner", c.planner}},
                    {result.checkpoint, result.best_checkpoint, result.awm_checkpoint});

  TokenModel awm = load_token_model(c.world_model);
  if (!awm->options().role_embeddings)
    throw std::invalid_argument("stage_a.world_model '" + c.world_model + "' has no role embeddings: Stage A needs the atk role");
  awm->init_attacker_from_background();
  TokenModel planner = load_token_model(c.planner);
  configure_torch_threads(c.threads, gemm_heavy(awm->options().hidden));
  // The attackers' log-probabilities are the AWM's: its own map.
  const InputOptions io = with_map_selection(input_options(m), awm->options().map_route_ahead);
  torch::manual_seed(derive_seed(c.seed, 0x5ea2c4ULL));  // the search modules' initialisation follows the seed
  StageATrainer trainer(awm, planner, vocab, c, io);
  const int total = c.iterations + c.calibrator_iterations;

  const std::string best_file = run.file("best.txt"), realism_file = run.file("realism_reference.txt");
  double best_tail = 0.0, untrained_rate = -1.0;
  int step = 0;
  if (resume) {
    step = static_cast<int>(load_checkpoint(result.checkpoint, awm));
    CheckpointExtras state = trainer.training_state();
    load_checkpoint_extras(result.checkpoint, &state);
    read_best_record(best_file, &result.best_iteration, &best_tail);
    int at = 0;
    if (!read_best_record(realism_file, &at, &untrained_rate) && c.realism_reference == "untrained")
      Log::info("{} is missing: best.pt's realism gate compares with pi_pred's greedy agents alone", realism_file);
    Log::info("resumed {} at step {} of {} (best tail drop {:.3f} at iteration {})", result.checkpoint, step, total,
              best_tail, result.best_iteration);
  }
  auto save = [&](const std::string& path, int done, bool with_optimizers) {
    CheckpointExtras state = trainer.training_state();
    if (!with_optimizers) state.optimizers.clear();
    save_checkpoint(path, awm, nullptr, done, &state);
  };

  std::vector<const Scene*> val_scenes;
  const size_t nv = std::min<size_t>(val.size(), static_cast<size_t>(c.val_scenes));
  std::vector<Scene> val_cut;
  val_cut.reserve(nv);
  for (size_t i = 0; i < nv; ++i) val_cut.push_back(with_nearest_agents(val[i * val.size() / nv], m.max_agents));
  for (const Scene& s : val_cut) val_scenes.push_back(&s);
  const uint64_t val_seed = derive_seed(c.seed, 0x5a1ULL);
  const bool learned = c.coalition.selector == "learned";
  auto validate_at = [&](int iteration, bool stage_one) {
    if (val_scenes.empty()) return StageAValidation{};
    const StageAValidation v = trainer.validate(val_scenes, val_seed, learned && iteration >= c.selector_warmup);
    Log::info("iteration {}: val14 utility normal {:.3f} adversarial {:.3f} (drop {:.3f} +- {:.3f}, tail {:.3f}); ego "
              "collisions {:.2f} -> {:.2f}; attacked {:.0f}%, pairs {:.0f}%; kinematic violations pi_pred {:.3f}, attackers {:.3f}",
              iteration, v.u_normal, v.u_adversarial, v.drop, v.drop_ci95, v.tail_drop, v.collision_normal, v.collision_adversarial,
              100 * v.attacked, 100 * v.pair_fraction, v.kinematic_pred, v.kinematic_attacker);
    auto metrics = validation_metrics(v);
    metrics.insert(metrics.begin(), {"iteration", double(iteration)});
    run.log_metrics("val", metrics);
    if (iteration == 0 && stage_one) {  // the untrained AWM: the realism gate's reference (Stage I's selection rule)
      untrained_rate = v.kinematic_attacker;
      write_best_record(realism_file, 0, untrained_rate);
    }
    if (stage_one && passes_realism_gate(v, untrained_rate, c) &&
        (result.best_iteration < 0 || v.tail_drop > best_tail)) {
      best_tail = v.tail_drop;
      result.best_iteration = iteration;
      result.best = v;
      save(result.best_checkpoint, iteration, false);
      write_best_record(best_file, iteration, v.tail_drop);
    }
    return v;
  };

  const Stopwatch watch;
  ProgressBar bar("stage-a", total, step);
  StageAStats cost;  // Stage I phase seconds summed over this process's iterations
  int timed = 0;
  if (!resume) result.initial = validate_at(0, true);
  for (; step < c.iterations; ++step) {
    const std::vector<Scene> scenes = iteration_scenes(train, c.seed, step, c.scenes_per_iteration, m.max_agents);
    std::vector<const Scene*> ptrs;
    for (const Scene& s : scenes) ptrs.push_back(&s);
    StageAStats st;
    try {
      st = trainer.iterate(ptrs, derive_seed(c.seed ^ 0x9e3779b97f4a7c15ULL, uint64_t(step)),
                           learned && step >= c.selector_warmup);
    } catch (const NonFiniteStep& e) {
      throw NonFiniteStep("stage_a iteration " + std::to_string(step + 1) + ": " + e.what() +
                          "; the last checkpoint is the last good one");
    }
    result.last = st;
    const int done = step + 1;
    run.log_metrics("train", {{"iteration", done}, {"attacked", double(st.attacked) / std::max(1, st.scenes)},
                              {"pool_size", st.pool_size}, {"runner_ups", st.runner_ups}, {"u_empty", st.u_empty},
                              {"u_single", st.u_single}, {"u_pair", st.u_pair}, {"credit", st.credit},
                              {"realism", st.realism}, {"policy_loss", st.policy_loss}, {"kl_background", st.kl_background},
                              {"kl_attacker", st.kl_attacker}, {"selector_loss", st.selector_loss},
                              {"ranker_loss", st.ranker_loss}, {"selector_hit", st.selector_hit},
                              {"rollouts", st.rollouts}, {"coalition_seconds", st.coalition_seconds},
                              {"rollout_seconds", st.rollout_seconds}, {"credit_seconds", st.credit_seconds},
                              {"update_seconds", st.update_seconds}, {"seconds", st.seconds}});
    for (auto [sum, x] : {std::pair{&cost.coalition_seconds, st.coalition_seconds},
                          {&cost.rollout_seconds, st.rollout_seconds}, {&cost.credit_seconds, st.credit_seconds},
                          {&cost.update_seconds, st.update_seconds}, {&cost.seconds, st.seconds}})
      *sum += x;
    ++timed;
    bar.update(done);
    if (done % c.val_every == 0 || done == c.iterations) result.final = validate_at(done, true);
    if (done % c.checkpoint_every == 0 || done == c.iterations) save(result.checkpoint, done, true);
  }
  result.iterations_done = std::min(step, c.iterations);
  if (timed > 0)
    Log::info("a Stage I iteration's cost (mean of {}): coalitions {:.2f} s, branch rollouts {:.2f} s, credit {:.2f} s, "
              "update {:.2f} s; {:.2f} s in all", timed, cost.coalition_seconds / timed, cost.rollout_seconds / timed,
              cost.credit_seconds / timed, cost.update_seconds / timed, cost.seconds / timed);

  // Stage II starts from Stage I's best host and search.
  if (step == c.iterations && result.best_iteration >= 0 && std::filesystem::exists(result.best_checkpoint)) {
    load_checkpoint(result.best_checkpoint, awm);
    CheckpointExtras modules = trainer.training_state();
    modules.optimizers.clear();
    load_checkpoint_extras(result.best_checkpoint, &modules);
  }
  const bool calibrated = c.coalition.coalition == "adaptive";
  if (!calibrated && c.calibrator_iterations > 0)
    Log::info("stage A: coalition {} never consults the calibrator; Stage II is skipped", c.coalition.coalition);
  for (; step < total; ++step) {
    const int k = step - c.iterations;
    if (calibrated) {
      const std::vector<Scene> scenes =
          iteration_scenes(train, c.seed ^ 0xca1ULL, k, c.scenes_per_iteration, m.max_agents);
      std::vector<const Scene*> ptrs;
      for (const Scene& s : scenes) ptrs.push_back(&s);
      const StageAStats st = trainer.calibrate(ptrs, derive_seed(c.seed ^ 0xca11b8a7eULL, uint64_t(k)));
      result.last.calibrator_loss = st.calibrator_loss;
      result.last.calibrator_label = st.calibrator_label;
      run.log_metrics("calibrate", {{"iteration", k + 1}, {"loss", st.calibrator_loss}, {"label", st.calibrator_label},
                                    {"rollouts", st.rollouts}, {"seconds", st.seconds}});
    }
    const int done = step + 1;
    bar.update(done);
    if ((k + 1) % c.checkpoint_every == 0 || done == total) save(result.checkpoint, done, true);
  }
  bar.finish();
  result.calibrator_iterations_done = std::max(0, step - c.iterations);
  result.final = validate_at(step, false);
  if (!result.final.per_scene.empty()) write_file_atomic(run.file("validation_scenes.csv"), per_scene_csv(result.final));
  save_awm_bundle(result.awm_checkpoint, awm, trainer.search(), c.search_hidden, config_yaml, step);
  result.seconds = watch.seconds();
  return result;
}

}  // namespace awm
