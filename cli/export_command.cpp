#include "cli/commands.h"
#include "models/checkpoint.h"
#include "models/export.h"
#include "core/progress.h"

namespace awm {

int run_export(const std::string& checkpoint, const std::string& out) {
  TokenModel model(read_checkpoint_options(checkpoint));
  const int64_t step = load_checkpoint(checkpoint, model);
  model->eval();
  save_torchscript(model, out);
  const TokenModelOptions& o = model->options();
  Log::info("exported {} (step {}; hidden {}, {} heads, {} blocks, vocab {}) to {}", checkpoint, step, o.hidden,
            o.heads, o.blocks, o.vocab_size, out);
  Log::info("inputs and outputs: docs/models.md; load with torch::jit::load (C++) or torch.jit.load (Python)");
  return 0;
}

}  // namespace awm
