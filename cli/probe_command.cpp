#include <filesystem>
#include <map>
#include <sstream>

#include "awm/awm_checkpoint.h"
#include "awm/coalition_pipeline.h"
#include "cli/commands.h"
#include "cli/experiment.h"
#include "core/progress.h"
#include "core/run_directory.h"
#include "models/checkpoint.h"
#include "models/threads.h"
#include "planner/planner_spec.h"
#include "scenario/dataset.h"

namespace awm {

int run_probe(const AwmConfig& given) {
  AwmConfig cfg = given;
  ProbeConfig& pc = cfg.probe;
  const CoalitionOptions& co = pc.coalition;
  if (pc.max_scenes < 0) throw config::ConfigError("probe.max_scenes must be >= 0, got " + std::to_string(pc.max_scenes));
  if (pc.batch_scenes < 1) throw config::ConfigError("probe.batch_scenes must be >= 1, got " + std::to_string(pc.batch_scenes));
  const bool has_awm = pc.world_model.empty() && std::filesystem::exists(stage_directory(cfg.run, "stage-a") + "/awm.pt");
  pc.world_model = has_awm ? stage_directory(cfg.run, "stage-a") + "/awm.pt"
                           : stage_input(cfg.run, "probe.world_model", pc.world_model, "world", "checkpoint.pt", "awm pretrain");
  const bool bundle = is_awm_bundle(pc.world_model);
  if (!bundle && (co.selector == "learned" || co.pair_ranker || co.coalition == "adaptive"))
    throw config::ConfigError(
        "probe.coalition: the learned selector, pair ranker and calibrator need a trained coalition search, and '" +
        pc.world_model + "' is a bare world model; run awm stage-a (it writes stage-a/awm.pt) or probe with selector "
        "heuristic, pair_ranker false and coalition k1 or k2");
  pc.planner = stage_input(cfg.run, "probe.planner", pc.planner, "grpo", "best.pt", "awm finetune");
  const std::string file = data_file(cfg, pc.split, "");
  const TokenVocabulary vocab = load_vocabulary(data_file(cfg, "tokens", cfg.tokens.output));
  const DatasetReader reader(file);
  const size_t n = pc.max_scenes > 0 ? std::min<size_t>(reader.size(), pc.max_scenes) : reader.size();
  const std::vector<Scene> scenes = reader.read_range(0, n);
  AwmBundle awm;
  if (bundle) {
    awm = load_awm_bundle(pc.world_model);
  } else {
    awm.host = TokenModel(read_checkpoint_options(pc.world_model));
    load_checkpoint(pc.world_model, awm.host);
    awm.search = std::make_unique<CoalitionSearch>(awm.host->options().hidden, 16);  // the heuristic modes never consult it
  }
  TokenModel world = awm.host;
  world->eval();
  const InputOptions io = input_options(cfg.model);
  const std::unique_ptr<TokenPolicy> planner = load_token_policy("ckpt:" + pc.planner, vocab, planner_view(io));
  CoalitionSearch& search = *awm.search;
  configure_torch_threads(0);
  RunDirectory run = open_stage(cfg, "probe");
  Log::info("awm probe: coalitions of {} scenes of {} (world model {}, reference planner {}), selector {}, coalition {}",
            n, file, pc.world_model, pc.planner, co.selector, co.coalition);
  std::ostringstream csv;
  csv << "seed,scenario_type,pool,primary,primary_q,primary_qbar,runner_ups,partner,pair\n";
  struct Tally { int scenes = 0, attacked = 0, pairs = 0; double pool = 0, runner_ups = 0; };
  std::map<std::string, Tally> by_type;
  Tally all;
  ProgressBar bar("probe", static_cast<long>(n));
  for (size_t first = 0; first < n; first += pc.batch_scenes) {
    std::vector<const Scene*> chunk;
    for (size_t i = first; i < std::min(n, first + pc.batch_scenes); ++i) chunk.push_back(&scenes[i]);
    const std::vector<Coalition> found = find_coalitions(chunk, world, *planner, search, vocab, io, co, pc.seed);
    for (size_t k = 0; k < chunk.size(); ++k) {
      const Coalition& c = found[k];
      const std::string type = scenario_type_name(chunk[k]->type);
      const bool attacked = c.primary >= 0;
      csv << chunk[k]->seed << ',' << type << ',' << c.pool.size() << ',' << c.primary << ','
          << (attacked ? c.pool[0].q : 0.0) << ',' << (attacked ? c.pool[0].q_bar : 0.0) << ',' << c.runner_ups.size()
          << ',' << c.partner << ',' << (c.pair_admitted ? 1 : 0) << '\n';
      for (Tally* t : {&by_type[type], &all}) {
        ++t->scenes;
        t->attacked += attacked;
        t->pairs += c.pair_admitted;
        t->pool += double(c.pool.size());
        t->runner_ups += double(c.runner_ups.size());
      }
    }
    bar.update(static_cast<long>(std::min(n, first + pc.batch_scenes)));
  }
  bar.finish();
  write_file_atomic(run.file("coalitions_" + pc.split + ".csv"), csv.str());
  Log::info("");
  Log::info("{:<56} {:>6} {:>9} {:>7} {:>7} {:>7}", "scenario type", "n", "attacked", "|P_s|", "|R_s|", "pairs");
  auto row = [](const std::string& name, const Tally& t) {
    Log::info("{:<56} {:>6} {:>8.1f}% {:>7.2f} {:>7.2f} {:>6.1f}%", name, t.scenes, 100.0 * t.attacked / std::max(1, t.scenes),
              t.pool / std::max(1, t.scenes), t.runner_ups / std::max(1, t.scenes), 100.0 * t.pairs / std::max(1, t.scenes));
  };
  for (const auto& [type, t] : by_type) row(type, t);
  row("all", all);
  run.log_metrics("probe", {{"scenes", double(all.scenes)}, {"attacked", double(all.attacked) / std::max(1, all.scenes)},
                            {"pool_size", all.pool / std::max(1, all.scenes)},
                            {"runner_ups", all.runner_ups / std::max(1, all.scenes)},
                            {"pairs", double(all.pairs) / std::max(1, all.scenes)}});
  Log::info("per-scene coalitions: {}", run.file("coalitions_" + pc.split + ".csv"));
  return 0;
}

}  // namespace awm
