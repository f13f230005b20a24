// Shared fixtures of the token-model test binaries.
#pragma once

#include <string>
#include <vector>

#include "models/model_config.h"
#include "models/model_inputs.h"
#include "models/token_model.h"
#include "tests/test_support.h"

namespace awm::testing {

/// A small TokenModel architecture (the other options at their defaults).
inline TokenModelOptions small_options(int hidden, int heads, int blocks, int vocab_size) {
  TokenModelOptions o;
  o.hidden = hidden;
  o.heads = heads;
  o.blocks = blocks;
  o.vocab_size = vocab_size;
  return o;
}

/// Generated scenes, a vocabulary fitted to them and a training batch of
/// the first two.
struct TokenFixture {
  std::vector<Scene> scenes;
  TokenVocabulary vocab;
  TokenBatch batch;
};

inline TokenFixture token_fixture(int count, uint64_t seed, int vocab_size, int max_polygons) {
  TokenFixture x;
  x.scenes = generated_scenes(count, seed);
  x.vocab = fitted_vocabulary(x.scenes, vocab_size);
  InputOptions io;
  io.max_agents = 8;
  io.max_polygons = max_polygons;
  x.batch = make_token_batch({&x.scenes[0], &x.scenes[1]}, x.vocab, io);
  return x;
}

/// Random role-embedding rows (they start at zero for bg), so that roles matter.
inline void randomize_role_embeddings(TokenModel& model) {
  torch::NoGradGuard no_grad;
  for (auto& p : model->named_parameters())
    if (p.key().find("e_agent") != std::string::npos || p.key().find("e_dec") != std::string::npos) p.value().normal_();
}

/// A model of `config` (vocabulary 32) with random weights from `seed` and
/// random role rows.
inline TokenModel random_role_model(const ModelConfig& config, uint64_t seed) {
  torch::manual_seed(seed);
  TokenModel m(token_model_options(config, 32));
  randomize_role_embeddings(m);
  return m;
}

}  // namespace awm::testing
