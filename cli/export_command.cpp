#include <filesystem>

#include "awm/awm_checkpoint.h"
#include "cli/commands.h"
#include "models/checkpoint.h"
#include "models/export.h"
#include "core/progress.h"

namespace awm {

int run_export(const std::string& checkpoint, const std::string& out) {
  std::error_code ec;
  if (out.empty()) throw config::ConfigError("export --out is empty: name the TorchScript file to write");
  if (std::filesystem::exists(out, ec) && std::filesystem::equivalent(checkpoint, out, ec))
    throw config::ConfigError("export --out '" + out + "' is the checkpoint being exported: choose another file");
  TokenModel model(read_checkpoint_options(checkpoint));
  const int64_t step = load_checkpoint(checkpoint, model);
  model->eval();
  save_torchscript(model, out);
  const TokenModelOptions& o = model->options();
  Log::info("exported {} (step {}; hidden {}, {} heads, {} blocks, vocab {}) to {}", checkpoint, step, o.hidden,
            o.heads, o.blocks, o.vocab_size, out);
  if (is_awm_bundle(checkpoint))
    Log::info("an AWM bundle: its host pi_awm is exported; the role input (0 ego, 1 bg, 2 atk) says who attacks "
              "(the selector, ranker and calibrator stay in the bundle)");
  Log::info("inputs and outputs: docs/models.md; load with torch::jit::load (C++) or torch.jit.load (Python)");
  return 0;
}

}  // namespace awm
