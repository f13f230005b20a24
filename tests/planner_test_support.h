// Shared fixtures of the training tests (pretraining, fine-tuning).
#pragma once

#include <vector>

#include "train/pretrain.h"
#include "tests/test_support.h"

namespace awm::testing {

/// Training scenes, a few val14 scenes and a vocabulary fitted to the training ones.
struct TrainingData {
  std::vector<Scene> train, val;
  TokenVocabulary vocab;
};

inline TrainingData training_data(int num_train, int num_val, uint64_t seed, int vocab_size) {
  TrainingData x;
  x.train = generated_scenes(num_train, seed);
  x.val = generated_scenes(1, seed, Split::kVal14);
  x.val.resize(num_val);
  x.vocab = fitted_vocabulary(x.train, vocab_size);
  return x;
}

/// A tiny token model: hidden 16, 2 heads, 1 block, 6 agents, 32 polygons.
inline ModelConfig tiny_model_config() {
  ModelConfig m;
  m.hidden = 16;
  m.heads = 2;
  m.blocks = 1;
  m.max_agents = 6;
  m.max_polygons = 32;
  return m;
}

}  // namespace awm::testing
