// Tensors for the token models from scenes (DESIGN.md 4.5): agents at
// token resolution from their tokenized logs, map polygons in their own
// frames. Plain loops over scene data here; the models see only tensors.
#pragma once

#include <vector>

#include "models/token_model.h"
#include "rollout/motion_tokens.h"
#include "rollout/scene.h"

namespace awm {

constexpr int kPolygonPoints = 10;  ///< K: points per map polygon (18 m of lane at 2 m spacing)

struct InputOptions {
  int max_agents = 32;   ///< N: the ego and the agents nearest to it at the history end
  int max_polygons = 256; ///< P: polygons nearest to the ego at the history end
};

/// Teacher-forcing batch: inputs over every token step of the scenes
/// (T = num_steps / 5) and the next-token targets.
struct TokenBatch {
  ModelInputs inputs;
  torch::Tensor target;  ///< [B, N, T] int64: token from step t to t + 1, -1 where none
  torch::Tensor is_ego;  ///< [B, N] bool: slot 0 of each scene
};

/// Tokenizes every moving agent of each scene (static objects become map
/// polygons) and lays the batch out; roles are ego for slot 0, bg else.
TokenBatch make_token_batch(const std::vector<const Scene*>& scenes, const TokenVocabulary& vocab,
                            const InputOptions& options = {});

/// The map half of the inputs for one scene (static objects at `step`):
/// [P, K, 2] points, [P, 3] poses, [P] type / speed / route / valid, P =
/// options.max_polygons.
void fill_map_inputs(const Scene& scene, int step, const InputOptions& options, int b, ModelInputs* inputs);

/// Empty inputs of the given sizes (zeros, nothing valid).
ModelInputs allocate_inputs(int B, int N, int T, int P);

}  // namespace awm
