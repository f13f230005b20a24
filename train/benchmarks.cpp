#include "train/benchmarks.h"

#include "train/grpo_trainer.h"

namespace awm {

GrpoStats measure_grpo_iterations(const TokenModelOptions& o, const TokenVocabulary& vocab,
                                  const std::vector<const Scene*>& scenes, const FinetuneConfig& config,
                                  const InputOptions& inputs) {
  torch::manual_seed(0);
  GrpoTrainer trainer{TokenModel(o), TokenModel(o), TokenModel(o), vocab, config, inputs};
  trainer.iterate(scenes, 1);  // warm-up
  GrpoStats sum;
  for (int r = 0; r < 2; ++r) sum.add_work(trainer.iterate(scenes, 2 + r));
  return sum;
}

}  // namespace awm
