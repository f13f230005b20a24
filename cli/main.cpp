// awm: the command-line entry point. Parses arguments, resolves the config
// (defaults < YAML < --set) and hands over to one command.
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "cli/commands.h"
#include "core/host_allocator.h"
#include "core/config.h"

namespace {

struct ConfigArgs {
  std::string file = "@quickstart";
  std::vector<std::string> overrides;
};

void add_config_options(CLI::App* cmd, ConfigArgs* args) {
  cmd->add_option("--config", args->file,
                  "YAML config file, or @quickstart / @smoke / @standard / @paper for an embedded one "
                  "(default: @quickstart)");
  cmd->add_option("--set", args->overrides, "override a key: --set generate.num_train=100")
      ->take_all()
      ->allow_extra_args(false);
}

}  // namespace

int main(int argc, char** argv) {
  awm::keep_freed_buffers_in_heap();
  CLI::App app{"AWM: self-play fine-tuning of motion planners against an adversarial world model"};
  app.require_subcommand(1);
  app.set_help_all_flag("--help-all", "help for every command");

  ConfigArgs config_args, generate_args, bench_args;
  bool docs = false;
  CLI::App* config_cmd = app.add_subcommand("config", "print the resolved config as YAML");
  add_config_options(config_cmd, &config_args);
  config_cmd->add_flag("--docs", docs, "print the Markdown reference of every key instead");

  CLI::App* generate_cmd = app.add_subcommand("generate", "generate the synthetic scenario suite (HDF5)");
  add_config_options(generate_cmd, &generate_args);

  ConfigArgs tokenize_args;
  CLI::App* tokenize_cmd = app.add_subcommand("tokenize", "build the motion-token vocabulary (k-disks)");
  add_config_options(tokenize_cmd, &tokenize_args);

  ConfigArgs eval_args;
  CLI::App* eval_cmd = app.add_subcommand("eval", "closed-loop evaluation of a planner (nuPlan-style score)");
  add_config_options(eval_cmd, &eval_args);

  ConfigArgs eval_world_args;
  CLI::App* eval_world_cmd = app.add_subcommand(
      "eval-world", "open-loop quality and realism of a world model (minADE / FDE, collision and off-road rates, JSD to the log)");
  add_config_options(eval_world_cmd, &eval_world_args);

  ConfigArgs select_args;
  CLI::App* select_cmd = app.add_subcommand("select-hard", "select test14-hard: the pool scenarios PDM-Closed scores worst on");
  add_config_options(select_cmd, &select_args);

  ConfigArgs pretrain_args;
  bool resume = false;
  CLI::App* pretrain_cmd = app.add_subcommand("pretrain", "next-token pretraining of the world model or the planner");
  add_config_options(pretrain_cmd, &pretrain_args);
  pretrain_cmd->add_flag("--resume", resume, "continue the stage from its checkpoint.pt in runs/<name>/<stage>/");

  ConfigArgs dagger_args;
  bool dagger_resume = false;
  CLI::App* dagger_cmd = app.add_subcommand(
      "dagger", "DAgger: the planner drives training scenes, a rule expert drives on from its states, the planner trains on both");
  add_config_options(dagger_cmd, &dagger_args);
  dagger_cmd->add_flag("--resume", dagger_resume, "continue the stage from what runs/<name>/dagger/ holds: its relabelled.h5, then its checkpoint.pt");

  ConfigArgs finetune_args;
  bool finetune_resume = false;
  CLI::App* finetune_cmd = app.add_subcommand("finetune", "GRPO fine-tuning of a pretrained planner against the world model");
  add_config_options(finetune_cmd, &finetune_args);
  finetune_cmd->add_flag("--resume", finetune_resume, "continue the stage from its checkpoint.pt in runs/<name>/<stage>/");

  ConfigArgs stage_a_args;
  bool stage_a_resume = false;
  CLI::App* stage_a_cmd =
      app.add_subcommand("stage-a", "Stage A: the adversarial world model and its coalition search against the reference planner");
  add_config_options(stage_a_cmd, &stage_a_args);
  stage_a_cmd->add_flag("--resume", stage_a_resume, "continue the stage from its checkpoint.pt in runs/<name>/stage-a/");
  ConfigArgs stage_b_args;
  bool stage_b_resume = false;
  CLI::App* stage_b_cmd =
      app.add_subcommand("stage-b", "Stage B: the regret-aware robust planner against the frozen AWM of Stage A");
  add_config_options(stage_b_cmd, &stage_b_args);
  stage_b_cmd->add_flag("--resume", stage_b_resume, "continue the stage from its checkpoint.pt in runs/<name>/stage-b/");

  ConfigArgs probe_args;
  CLI::App* probe_cmd = app.add_subcommand("probe", "the AWM's coalition search on a split against the reference planner");
  add_config_options(probe_cmd, &probe_args);

  std::string export_checkpoint, export_out;
  CLI::App* export_cmd = app.add_subcommand("export", "write a checkpoint as a TorchScript module");
  export_cmd->add_option("--checkpoint", export_checkpoint, "token-model checkpoint (awm pretrain)")->required();
  export_cmd->add_option("--out", export_out, "TorchScript file to write")->required();

  CLI::App* dataset_cmd = app.add_subcommand("dataset", "inspect scenario datasets");
  dataset_cmd->require_subcommand(1);
  std::string info_path;
  CLI::App* info_cmd = dataset_cmd->add_subcommand("info", "counts per split and type, agents, durations");
  info_cmd->add_option("file", info_path, "dataset file (.h5)")->required();

  int bench_scenes = 540;
  CLI::App* bench_cmd = app.add_subcommand("bench", "generation, dataset-read and token-transition throughput");
  add_config_options(bench_cmd, &bench_args);
  bench_cmd->add_option("--scenes", bench_scenes, "scenes to generate and read")->check(CLI::PositiveNumber);
  bool bench_models = false;
  bench_cmd->add_flag("--models", bench_models, "benchmark the token models instead (GEMM peak, rollout, planning latency)");

  CLI11_PARSE(app, argc, argv);

  try {
    if (*config_cmd) {
      const awm::AwmConfig cfg = awm::load_config(config_args.file, config_args.overrides);
      const awm::AwmConfig defaults;
      if (docs)
        std::fputs(awm::config::markdown_reference(awm::config::describe(defaults), "Configuration reference").c_str(),
                   stdout);
      else
        std::fputs(awm::config::to_yaml(cfg).c_str(), stdout);
      return 0;
    }
    if (*generate_cmd) return awm::run_generate(awm::load_config(generate_args.file, generate_args.overrides));
    if (*tokenize_cmd) return awm::run_tokenize(awm::load_config(tokenize_args.file, tokenize_args.overrides));
    if (*eval_cmd) return awm::run_eval(awm::load_config(eval_args.file, eval_args.overrides));
    if (*eval_world_cmd) return awm::run_eval_world(awm::load_config(eval_world_args.file, eval_world_args.overrides));
    if (*select_cmd) return awm::run_select_hard(awm::load_config(select_args.file, select_args.overrides));
    if (*pretrain_cmd) return awm::run_pretrain(awm::load_config(pretrain_args.file, pretrain_args.overrides), resume);
    if (*dagger_cmd) return awm::run_dagger(awm::load_config(dagger_args.file, dagger_args.overrides), dagger_resume);
    if (*finetune_cmd)
      return awm::run_finetune(awm::load_config(finetune_args.file, finetune_args.overrides), finetune_resume);
    if (*stage_a_cmd)
      return awm::run_stage_a(awm::load_config(stage_a_args.file, stage_a_args.overrides), stage_a_resume);
    if (*stage_b_cmd)
      return awm::run_stage_b(awm::load_config(stage_b_args.file, stage_b_args.overrides), stage_b_resume);
    if (*probe_cmd) return awm::run_probe(awm::load_config(probe_args.file, probe_args.overrides));
    if (*export_cmd) return awm::run_export(export_checkpoint, export_out);
    if (*info_cmd) return awm::run_dataset_info(info_path);
    if (*bench_cmd && bench_models) return awm::run_model_bench(awm::load_config(bench_args.file, bench_args.overrides));
    if (*bench_cmd) return awm::run_bench(awm::load_config(bench_args.file, bench_args.overrides), bench_scenes);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
