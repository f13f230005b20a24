// One function per `awm` command; each returns the process exit code.
#pragma once

#include <stdexcept>
#include <string>

#include "cli/awm_config.h"
#include "core/config.h"
#include "sim/closed_loop.h"
#include "train/validation_options.h"

namespace awm {

/// Runs `check` (a library's validate()), reporting its
/// std::invalid_argument as a config::ConfigError.
template <class Check>
void check_config(Check&& check) {
  try {
    check();
  } catch (const std::invalid_argument& e) {
    throw config::ConfigError(e.what());
  }
}

/// `awm generate`: every configured split to <output_dir>/<split>.h5.
int run_generate(const AwmConfig& cfg);
/// `awm tokenize`: k-disks vocabulary from the training split, with its
/// reconstruction error on the evaluation split.
int run_tokenize(const AwmConfig& cfg);
/// `awm eval`: closed-loop nuPlan-style scores of a planner on a split.
int run_eval(const AwmConfig& cfg);
/// The closed-loop protocol and metric switches of `eval` (tracking,
/// replanning, nuPlan-metric options); the agent mode is the caller's.
ClosedLoopOptions closed_loop_options(const EvalConfig& ec);
/// The closed-loop validation of `awm finetune` and `awm stage-b`: the
/// protocol and the learned planner's planning (plan length, candidates,
/// stopping check, batch) as `awm eval` runs it.
ValidationOptions validation_options(const EvalConfig& ec);
/// The learned planner's planning keys of `eval` (batch, plan length,
/// candidates, stopping check), for `awm eval` and the validations.
PlanningOptions planning_options(const EvalConfig& ec);
struct PlannerResources;
struct TokenVocabulary;
/// What a learned planner of the config needs (planner/planner_spec.h):
/// `vocab`, `world_model` inside its plans, the model's agent and polygon
/// caps and the eval section's planning keys, for `awm eval` and `awm dagger`.
PlannerResources learned_planner_resources(const AwmConfig& cfg, const TokenVocabulary& vocab,
                                           const std::string& world_model);
/// `awm eval-world`: open-loop figures and realism of a world model (every
/// agent generated for 8 s) next to constant velocity and the log.
int run_eval_world(const AwmConfig& cfg);
/// `awm select-hard`: writes <generate.output_dir>/test14-hard.h5.
int run_select_hard(const AwmConfig& cfg);
/// `awm pretrain [--resume]`: next-token pretraining of the world model or
/// the planner; checkpoints to <run>/checkpoint.pt.
int run_pretrain(const AwmConfig& cfg, bool resume);
/// `awm dagger [--resume]`: the experiment's planner drives training scenes,
/// the expert drives on from its states; the planner trained on logs and
/// relabelled branches, runs/<name>/dagger/checkpoint.pt.
int run_dagger(const AwmConfig& cfg, bool resume);
/// `awm finetune [--resume]`: GRPO fine-tuning of a pretrained planner
/// against the frozen world model; <run>/checkpoint.pt and <run>/best.pt.
int run_finetune(const AwmConfig& cfg, bool resume);
/// `awm stage-a [--resume]`: Stage A against the experiment's GRPO planner;
/// runs/<name>/stage-a/awm.pt (the AWM bundle), checkpoint.pt, best.pt.
int run_stage_a(const AwmConfig& cfg, bool resume);

/// `awm stage-b [--resume]`: Stage B, the robust planner against the
/// experiment's frozen AWM; runs/<name>/stage-b/best.pt, checkpoint.pt.
int run_stage_b(const AwmConfig& cfg, bool resume);
/// `awm probe`: the AWM's coalitions of a split's scenes; per-scene CSV and a
/// table per scenario type in runs/<name>/probe/.
int run_probe(const AwmConfig& cfg);
/// `awm export --checkpoint C --out F`: the TorchScript module of a checkpoint.
int run_export(const std::string& checkpoint, const std::string& out);
/// `awm dataset info FILE`.
int run_dataset_info(const std::string& path);
/// `awm bench`: generation and dataset-read throughput on `num_scenes` scenes.
int run_bench(const AwmConfig& cfg, int num_scenes);
/// `awm bench --models`: GEMM peak, incremental rollout throughput and KV
/// cache scaling, planning latency at the reference size.
int run_model_bench(const AwmConfig& cfg);

}  // namespace awm
