// TorchScript export of a TokenModel (DESIGN.md 4.5): a scripted module with
// the same parameters and the same computation, mapping the ModelInputs
// tensors (docs/models.md) to token logits, loadable by torch::jit::load in
// C++ and by torch.jit.load in Python.
#pragma once

#include <string>

#include <torch/script.h>

#include "models/token_model.h"

namespace awm {

/// The TorchScript source of `options`' forward pass (for reading and tests).
std::string torchscript_source(const TokenModelOptions& options);

/// A scripted copy of `model`: forward(agent_pose, agent_speed, agent_size,
/// agent_type, agent_token, agent_valid, agent_signal,
/// agent_signal_distance, agent_lane, role, map_points, map_pose,
/// map_type, map_speed, map_route, map_valid) -> logits [B, N, T, V].
torch::jit::Module export_torchscript(TokenModel& model);

/// Writes export_torchscript(model) to `path` (atomically).
void save_torchscript(TokenModel& model, const std::string& path);

/// Runs a scripted module on `in`.
torch::Tensor run_torchscript(torch::jit::Module& module, const ModelInputs& in);

}  // namespace awm
