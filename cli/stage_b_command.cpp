#include "cli/commands.h"
#include "cli/experiment.h"
#include "core/config.h"
#include "core/progress.h"
#include "core/run_directory.h"
#include "scenario/dataset.h"

namespace awm {

int run_stage_b(const AwmConfig& given, bool resume) {
  AwmConfig cfg = given;
  StageBConfig& bc = cfg.stage_b;
  bc.planner = stage_input(cfg.run, "stage_b.planner", bc.planner, "grpo", "best.pt", "awm finetune");
  bc.awm = stage_input(cfg.run, "stage_b.awm", bc.awm, "stage-a", "awm.pt", "awm stage-a");
  bc.world_model = stage_input(cfg.run, "stage_b.world_model", bc.world_model, "world", "checkpoint.pt", "awm pretrain");
  check_config([&] { validate(bc); });
  if (bc.paradigm == "alternating" || bc.paradigm == "warmup_alternating") check_config([&] { validate(cfg.stage_a); });
  const std::string train_file = suite_file(cfg, "train"), val_file = suite_file(cfg, "val14");
  const TokenVocabulary vocab = load_vocabulary(data_file(cfg, "tokens", cfg.tokens.output));
  const DatasetReader train_reader(train_file), val_reader(val_file);
  const std::vector<Scene> train = train_reader.read_range(0, train_reader.size());
  const std::vector<Scene> val = val_reader.read_range(0, val_reader.size());
  RunDirectory run = open_stage(cfg, "stage-b");
  Log::info("awm stage-b: {} iterations of {} scenes x 3 branches x {} samples; objective {} (tau {}), retention {}, "
            "duals {}, paradigm {}; reference planner {}, AWM {}",
            bc.iterations, bc.scenes_per_iteration, bc.group_size, bc.objective, bc.tau, bc.retention ? "on" : "off",
            bc.duals ? "on" : "off", bc.paradigm, bc.planner, bc.awm);
  StageBResult r;
  try {
    r = run_stage_b(bc, cfg.stage_a, cfg.model, vocab, train, val, validation_options(cfg.eval), run, resume);
  } catch (const std::invalid_argument& e) {
    throw config::ConfigError(e.what());
  }
  Log::info("");
  Log::info("{:<36} {:>8} {:>8} {:>10} {:>10} {:>10} {:>10}", "val14", "NR", "R", "selection", "U normal", "U adv",
            "Tail-CVaR");
  auto row = [](const std::string& name, const StageBValidation& v) {
    Log::info("{:<36} {:>8.2f} {:>8.2f} {:>10.2f} {:>10.3f} {:>10.3f} {:>10.3f}", name, v.score_nr, v.score_r,
              v.selection, v.u_normal, v.u_adversarial, v.tail_cvar);
  };
  if (r.reference.scenes > 0) row("reference planner (the start)", r.reference);
  if (r.final.scenes > 0) row("after " + std::to_string(r.iterations_done) + " iterations", r.final);
  if (r.best.scenes > 0) row("best.pt (iteration " + std::to_string(r.best_iteration) + ")", r.best);
  const StageBStats& s = r.last;
  if (!s.multipliers.empty()) {
    std::string lambdas = fmt::format("progress {:.3f}", s.multipliers[0]);
    for (int m = 0; m < kNumSafetyCosts; ++m) lambdas += fmt::format(", {} {:.3f}", safety_cost_name(m), s.multipliers[1 + m]);
    Log::info("last iteration: regret top-1 {:.3f}, pair {:.3f} (CVaR weight of the pair {:.2f}); normal margin {:.3f} "
              "(penalty on in {:.0f}% of scenes); multipliers {}",
              s.regret_top1, s.regret_pair, s.w_pair, s.margin, 100 * s.margin_active, lambdas);
  }
  if (r.best_iteration < 0) {
    Log::info("no validation (stage_b.val_scenes = 0): no best.pt; {:.0f} s; checkpoint: {}", r.seconds, r.checkpoint);
  } else {
    Log::info("{:.0f} s; checkpoints: {} (latest), {} (best)", r.seconds, r.checkpoint, r.best_checkpoint);
  }
  return 0;
}

}  // namespace awm
