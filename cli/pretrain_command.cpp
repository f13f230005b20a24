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
  if (!r.open_loop.models.empty()) {
    Log::info("");
    for (const std::string& line : open_loop_table_lines(r.open_loop)) Log::info("{}", line);
  }
  Log::info("checkpoint: {}", r.checkpoint);
  return 0;
}

}  // namespace awm
