#include "cli/commands.h"
#include <fmt/format.h>

#include "cli/experiment.h"
#include "core/config.h"
#include "core/progress.h"
#include "core/run_directory.h"
#include "scenario/dataset.h"

namespace awm {

int run_stage_a(const AwmConfig& given, bool resume) {
  AwmConfig cfg = given;
  StageAConfig& sc = cfg.stage_a;
  sc.world_model = stage_input(cfg.run, "stage_a.world_model", sc.world_model, "world", "checkpoint.pt", "awm pretrain");
  sc.planner = stage_input(cfg.run, "stage_a.planner", sc.planner, "grpo", "best.pt", "awm finetune");
  check_config([&] { validate(sc); });
  const std::string train_file = suite_file(cfg, "train"), val_file = suite_file(cfg, "val14");
  const TokenVocabulary vocab = load_vocabulary(data_file(cfg, "tokens", cfg.tokens.output));
  const DatasetReader train_reader(train_file), val_reader(val_file);
  const std::vector<Scene> train = train_reader.read_range(0, train_reader.size());
  const std::vector<Scene> val = val_reader.read_range(0, val_reader.size());
  RunDirectory run = open_stage(cfg, "stage-a");
  Log::info("awm stage-a: {} Stage I iterations of {} scenes x {} samples, {} calibrator iterations; pi_pred {}, "
            "reference planner {}; credit {}, selector {}, coalition {}",
            sc.iterations, sc.scenes_per_iteration, sc.samples, sc.calibrator_iterations, sc.world_model, sc.planner,
            sc.credit, sc.coalition.selector, sc.coalition.coalition);
  StageAResult r;
  try {
    r = run_stage_a(sc, cfg.model, vocab, train, val, run, resume, config::to_yaml(cfg));
  } catch (const std::invalid_argument& e) {
    throw config::ConfigError(e.what());
  }
  Log::info("");
  Log::info("{:<34} {:>9} {:>9} {:>15} {:>8} {:>8} {:>9} {:>9} {:>7}", "val14 vs the reference planner", "U normal",
            "U adv", "drop (95% CI)", "worst", "tail", "ego col", "kin atk", "pairs");
  auto row = [](const std::string& name, const StageAValidation& v) {
    Log::info("{:<34} {:>9.3f} {:>9.3f} {:>7.3f} +-{:>5.3f} {:>8.3f} {:>8.3f} {:>9.3f} {:>9.3f} {:>6.0f}%", name, v.u_normal,
              v.u_adversarial, v.drop, v.drop_ci95, v.worst_drop, v.tail_drop, v.collision_adversarial,
              v.kinematic_attacker, 100 * v.pair_fraction);
  };
  if (r.initial.scenes > 0) row("pi_awm at the start (= pi_pred)", r.initial);
  if (r.best.scenes > 0) row("best of Stage I (iteration " + std::to_string(r.best_iteration) + ")", r.best);
  if (r.final.scenes > 0) row("final (after the calibrator)", r.final);
  if (r.final.scenes > 0)
    Log::info("final: pi_pred's agents violate the kinematic bounds at {:.3f} of their steps, the attackers at {:.3f}; "
              "pair admission predicted {:.3f}, label {:.3f} (calibration gap {:.3f}); |P_s| {:.2f}, |R_s| {:.2f}",
              r.final.kinematic_pred, r.final.kinematic_attacker, r.final.p_pair, r.final.pair_label,
              r.final.calibration_gap, r.final.pool_size, r.final.runner_ups);
  Log::info("{:.0f} s; the AWM bundle: {} (checkpoints {}, {})", r.seconds, r.awm_checkpoint, r.checkpoint,
            r.best_iteration >= 0 ? r.best_checkpoint
                                  : fmt::format("no best.pt: no validation's attackers stayed within {}x the {} reference's "
                                                "kinematic violations (Poisson test at {})", sc.realism_ratio, sc.realism_reference,
                                                sc.realism_alpha));
  return 0;
}

}  // namespace awm
