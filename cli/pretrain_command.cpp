#include "cli/commands.h"
#include "core/config.h"
#include "scenario/dataset.h"
#include "core/progress.h"
#include "cli/experiment.h"
#include "core/run_directory.h"

namespace awm {

int run_pretrain(const AwmConfig& given, bool resume) {
  AwmConfig cfg = given;
  PretrainConfig& pc = cfg.pretrain;
  // A new planner starts from the experiment's world model unless told otherwise.
  if (pc.target == "planner" && !resume)
    pc.init = pc.init == "none" ? "" : stage_input(cfg.run, "pretrain.init", pc.init, "world", "checkpoint.pt", "awm pretrain");
  check_config([&] { validate(pc, cfg.model); });  // before the data is read
  const std::string train_file = suite_file(cfg, "train");
  const std::string val_file = suite_file(cfg, "val14");
  const std::string vocab_file = data_file(cfg, "tokens", cfg.tokens.output);
  const TokenVocabulary vocab = load_vocabulary(vocab_file);
  const DatasetReader train_reader(train_file), val_reader(val_file);
  const std::vector<Scene> train = train_reader.read_range(0, train_reader.size());
  const std::vector<Scene> val = val_reader.read_range(0, val_reader.size());
  RunDirectory run = open_stage(cfg, pc.target);
  Log::info("awm pretrain: {} model, {} steps of {} scenes from {} ({} scenes); hidden {}, {} heads, {} blocks",
            pc.target, pc.steps, pc.batch_scenes, train_file, train.size(), cfg.model.hidden, cfg.model.heads,
            cfg.model.blocks);
  const PretrainResult r = run_pretraining(pc, cfg.model, vocab, train, val, run, resume);
  Log::info("");
  const PretrainValidation& v = r.validation;
  if (v.counted[0] + v.counted[1] + v.counted[2] == 0) {
    Log::info("no validation; {} steps in {:.1f}s", r.steps_done, r.seconds);
  } else {
    Log::info("{:<28} {:>10} {:>10}", "validation (val14)", "top-1", "top-5");
    const char* names[] = {"vehicle", "pedestrian", "cyclist"};
    for (int t = 0; t < 3; ++t)
      if (v.counted[t] > 0) Log::info("{:<28} {:>10.3f} {:>10.3f}", names[t], v.top1[t], v.top5[t]);
    Log::info("val loss {:.3f}, {} steps in {:.1f}s", v.loss, r.steps_done, r.seconds);
  }
  if (r.open_loop.vehicles > 0) {
    // Rates per generated vehicle; collisions split by the first agent hit,
    // off-road by where the vehicle first left the drivable area.
    Log::info("");
    Log::info("{:<28} {:>7} {:>7} | {:>7} {:>7} {:>7} {:>7} {:>7} | {:>7} {:>7} {:>7} {:>7}", "open loop, 8 s (val14)",
              "minADE", "minFDE", "collide", "vehicle", "ped", "cyclist", "object", "offroad", "edge", "junct", "away");
    // The sampled models, each a row of both tables; the top-k rollouts only when run.
    std::vector<std::pair<std::string, const OpenLoopFigures*>> models = {{"world model, 6 samples", &r.open_loop}};
    if (r.open_loop_top_k.vehicles > 0)
      models.push_back({fmt::format("world model, top-{} x 6", pc.open_loop_top_k), &r.open_loop_top_k});
    models.push_back({"constant velocity", &r.constant_velocity});
    std::vector<std::pair<std::string, const OpenLoopFigures*>> rows = models;
    rows.push_back({"log", &r.logged});
    rows.push_back({"log, replayed as tokens", &r.logged_tokens});
    for (const auto& [name, f] : rows)
      Log::info("{:<28} {:>7.2f} {:>7.2f} | {:>7.3f} {:>7.3f} {:>7.3f} {:>7.3f} {:>7.3f} | {:>7.3f} {:>7.3f} {:>7.3f} {:>7.3f}",
                name, f->min_ade, f->min_fde, f->collision_rate, f->collision_with[0], f->collision_with[1],
                f->collision_with[2], f->collision_with[3], f->offroad_rate, f->offroad_at[1], f->offroad_at[2],
                f->offroad_at[3]);
    Log::info("({} vehicles moving at the history end)", r.open_loop.vehicles);
    // WOSAC-style distribution match against the log on the same scenes.
    Log::info("");
    Log::info("{:<28} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}", "realism: JSD to the log", "speed", "accel", "yaw_rate",
              "nearest", "ttc", "lane_off");
    std::vector<std::pair<std::string, std::array<double, kNumRealismFeatures>>> divergences;
    for (const auto& [name, f] : models) divergences.push_back({name, realism_divergence(*f, r.logged)});
    divergences.push_back({"log, even vs odd scenes", realism_divergence(r.logged_even, r.logged_odd)});
    for (const auto& [name, d] : divergences)
      Log::info("{:<28} {:>8.4f} {:>8.4f} {:>8.4f} {:>8.4f} {:>8.4f} {:>8.4f}", name, d[0], d[1], d[2], d[3], d[4], d[5]);
    Log::info("(Jensen-Shannon divergence of per-step feature histograms, 0 = same distribution, ln 2 = disjoint)");
  }
  Log::info("checkpoint: {}", r.checkpoint);
  return 0;
}

}  // namespace awm
