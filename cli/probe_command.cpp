#include <filesystem>
#include <map>
#include <numeric>
#include <sstream>

#include "awm/awm_checkpoint.h"
#include "awm/coalition_pipeline.h"
#include "cli/commands.h"
#include "cli/experiment.h"
#include "core/progress.h"
#include "core/run_directory.h"
#include "models/checkpoint.h"
#include "models/threads.h"
#include "core/stopwatch.h"
#include "scenario/dataset.h"
#include "train/stage_a_trainer.h"

namespace awm {

namespace {

// The normal, top-1 and pair rollouts (sample 0, the evaluation's random
// numbers) of the probe.save_worst scenes with the largest utility drop, as
// a scene file, and the render command of each attack.
void save_worst_attacks(const AwmConfig& cfg, const StageAValidation& v, const std::vector<const Scene*>& scenes,
                        const AwmActors& actors, const RunDirectory& run) {
  const ProbeConfig& pc = cfg.probe;
  std::vector<int> order(v.per_scene.size());
  std::iota(order.begin(), order.end(), 0);
  auto drop = [&](int i) { return v.per_scene[i].u_normal - v.per_scene[i].u_adversarial; };
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return drop(a) > drop(b); });
  order.resize(std::min<size_t>(order.size(), static_cast<size_t>(pc.save_worst)));
  std::vector<const Scene*> chosen;
  std::vector<std::vector<std::vector<int>>> coalitions;
  for (const int i : order) {
    const StageAValidation::SceneResult& e = v.per_scene[i];
    if (e.primary < 0) continue;
    chosen.push_back(scenes[i]);
    coalitions.push_back({{}, {e.primary}});
    if (e.partner >= 0) coalitions.back().push_back({e.primary, e.partner});
  }
  if (chosen.empty()) return;
  AwmActors one = actors;
  one.config.samples = 1;
  const BranchRollouts br = one.roll(chosen, coalitions, pc.seed);
  std::vector<Scene> out;
  const std::string file = run.file("branches_" + pc.split + ".h5");
  Log::info("the {} scenes the AWM hurts most: {} (render: scripts/render.py FILE --scene N --step K --attackers SLOTS)",
            chosen.size(), file);
  const char* names[] = {"normal", "top-1", "pair"};
  for (size_t s = 0; s < chosen.size(); ++s)
    for (size_t c = 0; c < coalitions[s].size(); ++c) {
      const int b = br.index(static_cast<int>(s), static_cast<int>(c), 0);
      std::string slots;
      for (const int a : coalitions[s][c]) slots += (slots.empty() ? "" : ",") + std::to_string(a);
      Log::info("  --scene {:<3} seed {} {} {}, U {:.3f}{}", out.size(), chosen[s]->seed, scenario_type_name(chosen[s]->type),
                names[c], br.utility[b], slots.empty() ? "" : " --attackers " + slots);
      out.push_back(record_scene(br.batch, br.record, b));
    }
  write_dataset(file, out);
}

// The planner's utility under the AWM's normal, top-1 and pair branches of
// every scene (Stage A's validation figures), a table and a per-scene CSV.
void report_branch_utilities(const AwmConfig& cfg, const std::vector<Scene>& scenes, const AwmBundle& awm,
                             const TokenModel& planner, const TokenVocabulary& vocab, const InputOptions& io,
                             const RunDirectory& run) {
  const ProbeConfig& pc = cfg.probe;
  StageAConfig sc = cfg.stage_a;
  sc.coalition = pc.coalition;
  sc.samples = pc.samples;
  const AwmActors actors{awm.host, planner, vocab, sc, io, awm.search.get()};
  std::vector<const Scene*> ptrs;
  for (const Scene& s : scenes) ptrs.push_back(&s);
  const Stopwatch watch;
  const StageAValidation v = actors.evaluate(ptrs, pc.seed, pc.coalition.selector == "learned", pc.batch_scenes);
  Log::info("");
  Log::info("the reference planner's utility U over {} scenes x {} samples ({:.0f} s):", v.scenes, pc.samples, watch.seconds());
  Log::info("  normal (every agent bg)   {:>8.3f}", v.u_normal);
  Log::info("  top-1 (attacked scenes)   {:>8.3f}", v.u_top1);
  Log::info("  pair (scenes with j^)     {:>8.3f}", v.u_pair);
  Log::info("  adversarial (1-p) U_top1 + p U_pair {:>8.3f}; Tail-CVaR (mean of the worst 20 % of scenes) {:.3f}",
            v.u_adversarial, v.tail_cvar);
  Log::info("  drop {:.3f} +- {:.3f} (95 % CI over scenes), worst {:.3f}, tail (worst 20 %) {:.3f}", v.drop, v.drop_ci95,
            v.worst_drop, v.tail_drop);
  Log::info("  ego collisions {:.3f} -> {:.3f}; kinematic violations pi_pred {:.4f}, attackers {:.4f}; attackers off-road {:.3f}",
            v.collision_normal, v.collision_adversarial, v.kinematic_pred, v.kinematic_attacker, v.offroad_attacker);
  Log::info("  pairs {:.1f}%, p_s {:.3f} vs label {:.3f} (calibration gap {:.3f}), |P_s| {:.2f}, |R_s| {:.2f}",
            100 * v.pair_fraction, v.p_pair, v.pair_label, v.calibration_gap, v.pool_size, v.runner_ups);
  Log::info("  worst scene U_adversarial {:.3f}; attackers per scene {:.2f}; pair gain predicted {:.3f}, oracle {:.3f}",
            v.worst_adversarial, v.attackers_per_scene, v.gain_predicted, v.gain_oracle);
  Log::info("  attackers against their logs: ADE {:.2f} m, FDE {:.2f} m, diversity {:.2f} m "
            "(the same agents under pi_pred: {:.2f} / {:.2f} / {:.2f})",
            v.attacker_ade, v.attacker_fde, v.attacker_diversity, v.attacker_ade_pred, v.attacker_fde_pred,
            v.attacker_diversity_pred);
  write_file_atomic(run.file("branches_" + pc.split + ".csv"), per_scene_csv(v));
  auto metrics = validation_metrics(v);
  metrics.push_back({"samples", double(pc.samples)});
  run.log_metrics("branches", metrics);
  Log::info("per-scene utilities: {}", run.file("branches_" + pc.split + ".csv"));
  if (pc.save_worst > 0) save_worst_attacks(cfg, v, ptrs, actors, run);
}

}  // namespace

int run_probe(const AwmConfig& given) {
  AwmConfig cfg = given;
  ProbeConfig& pc = cfg.probe;
  const CoalitionOptions& co = pc.coalition;
  if (pc.max_scenes < 0) throw config::ConfigError("probe.max_scenes must be >= 0, got " + std::to_string(pc.max_scenes));
  if (pc.batch_scenes < 1) throw config::ConfigError("probe.batch_scenes must be >= 1, got " + std::to_string(pc.batch_scenes));
  if (pc.samples < 0) throw config::ConfigError("probe.samples must be >= 0, got " + std::to_string(pc.samples));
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
  const std::string file = suite_file(cfg, pc.split);
  const TokenVocabulary vocab = load_vocabulary(data_file(cfg, "tokens", cfg.tokens.output));
  const DatasetReader reader(file);
  const size_t n = pc.max_scenes > 0 ? std::min<size_t>(reader.size(), pc.max_scenes) : reader.size();
  std::vector<Scene> scenes = reader.read_range(0, n);
  for (Scene& s : scenes) s = with_nearest_agents(std::move(s), cfg.model.max_agents);
  AwmBundle awm;
  if (bundle) {
    awm = load_awm_bundle(pc.world_model);
  } else {
    awm.host = load_token_model(pc.world_model);
    if (awm.host->options().role_embeddings) awm.host->init_attacker_from_background();  // an untrained AWM is pi_pred
    awm.search = std::make_unique<CoalitionSearch>(awm.host->options().hidden, 16);  // the heuristic modes never consult it
  }
  TokenModel world = awm.host;
  world->eval();
  const InputOptions io = input_options(cfg.model);
  TokenModel planner_model = load_token_model(pc.planner);
  planner_model->eval();
  SamplingOptions greedy;
  greedy.greedy = true;
  LearnedTokenPolicy planner(planner_model, vocab, planner_view(io), greedy);
  CoalitionSearch& search = *awm.search;
  configure_torch_threads(pc.threads);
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
    const std::vector<Coalition> found = find_coalitions(chunk, world, planner, search, vocab, io, co, pc.seed);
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
  if (pc.samples > 0) report_branch_utilities(cfg, scenes, awm, planner_model, vocab, io, run);
  return 0;
}

}  // namespace awm
