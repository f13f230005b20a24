// Shared fixtures of the test binaries: generated scenes and a vocabulary
// fitted to them (deterministic for a given seed).
#pragma once

#include <vector>

#include "rollout/motion_tokens.h"
#include "scenario/scenario_generator.h"

namespace awm::testing {

/// `count` scenes of `split` (per type for the evaluation splits) from `seed`.
inline std::vector<Scene> generated_scenes(int count, uint64_t seed, Split split = Split::kTrain) {
  GeneratorConfig cfg;
  cfg.num_train = count;
  cfg.val14_per_type = count;
  cfg.seed = seed;
  cfg.threads = 2;
  return generate_split(cfg, split);
}

/// A k-disks vocabulary of `size` tokens per type fitted to `scenes`.
inline TokenVocabulary fitted_vocabulary(const std::vector<Scene>& scenes, int size) {
  KDisksOptions k;
  k.vocab_size = size;
  return build_vocabulary(scenes, k);
}

}  // namespace awm::testing
