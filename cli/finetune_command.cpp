#include "cli/commands.h"
#include "core/config.h"
#include "scenario/dataset.h"
#include "core/progress.h"
#include "cli/experiment.h"
#include "core/run_directory.h"

namespace awm {

int run_finetune(const AwmConfig& given, bool resume) {
  AwmConfig cfg = given;
  FinetuneConfig& fc = cfg.finetune;
  fc.planner = stage_input(cfg.run, "finetune.planner", fc.planner, "planner", "checkpoint.pt",
                           "awm pretrain --set pretrain.target=planner");
  fc.world_model = stage_input(cfg.run, "finetune.world_model", fc.world_model, "world", "checkpoint.pt", "awm pretrain");
  check_config([&] { validate(fc); });  // before the data is read
  const std::string train_file = suite_file(cfg, "train");
  const std::string val_file = suite_file(cfg, "val14");
  const TokenVocabulary vocab = load_vocabulary(data_file(cfg, "tokens", cfg.tokens.output));
  const DatasetReader train_reader(train_file), val_reader(val_file);
  const std::vector<Scene> train = train_reader.read_range(0, train_reader.size());
  const std::vector<Scene> val = val_reader.read_range(0, val_reader.size());
  RunDirectory run = open_stage(cfg, "grpo");
  Log::info("awm finetune: {} iterations of {} scenes x {} samples from {}; planner {}, world model {}", fc.iterations,
            fc.scenes_per_iteration, fc.group_size, train_file, fc.planner, fc.world_model);
  const ValidationOptions val_options = validation_options(cfg.eval);
  FinetuneResult r;
  try {
    r = run_finetuning(fc, cfg.model, vocab, train, val, val_options, run, resume);
  } catch (const std::invalid_argument& e) {
    throw config::ConfigError(e.what());
  }
  const GrpoStats& t = r.totals;
  const double total = t.seconds();
  Log::info("");
  Log::info("{:<40} {:>10}", "closed-loop validation (val14 " + fc.val_mode + ")", "score");
  if (r.initial_score >= 0) Log::info("{:<40} {:>10.2f}", "pretrained planner", r.initial_score);
  if (r.final_score >= 0) Log::info("{:<40} {:>10.2f}", "after " + std::to_string(r.iterations_done) + " iterations", r.final_score);
  Log::info("{:<40} {:>10.2f}", "best (iteration " + std::to_string(r.best_iteration) + ")", r.best_score);
  Log::info("");
  Log::info("last iteration: reward {:.3f} (comfort {:.3f}, ttc {:.3f}, speed {:.3f}, progress {:.3f}), collision {:.3f}, "
            "off-road {:.3f}, no progress {:.3f}, kl {:.4f}, clip {:.3f}, entropy {:.3f}",
            t.reward, t.comfort, t.ttc, t.speed_limit, t.progress, t.collision_rate, t.offroad_rate, t.no_progress_rate, t.kl,
            t.clip_fraction, t.entropy);
  if (total > 0)
    Log::info("throughput: {:.2f} rollouts (scene x sample) per second of GRPO work; rollout {:.0f}%, reward {:.0f}%, "
              "update {:.0f}% ({:.1f}s in all, validation excluded)",
              t.rollouts / total, 100 * t.rollout_s / total, 100 * t.reward_s / total, 100 * t.update_s / total, total);
  Log::info("checkpoints: {} (latest), {} (best)", r.checkpoint, r.best_checkpoint);
  return 0;
}

}  // namespace awm
