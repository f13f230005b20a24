// The optimiser and learning-rate schedule both training stages share, as
// Plan-R1 configures them: AdamW with weight decay on the weights of linear
// layers only, and a linear warm-up followed by a cosine decay.
#pragma once

#include <string>

#include <memory>

#include <torch/nn/module.h>
#include <torch/optim/adamw.h>

namespace awm {

/// AdamW over `model`'s parameters in two groups: the weights of every
/// torch::nn::Linear with `weight_decay`, everything else (biases, layer
/// norms, embeddings) without.
std::unique_ptr<torch::optim::AdamW> make_adamw(torch::nn::Module& model, double lr, double weight_decay);

/// Linear warm-up to `lr` over `warmup` steps, then cosine decay to
/// min_ratio * lr at step `total`: lr * (step + 1) / warmup before, then
/// lr (m + (1 - m) (1 + cos(pi p)) / 2) with p = (step - warmup) / (total - warmup).
double warmup_cosine_lr(double lr, int step, int warmup, int total, double min_ratio);

/// The learning rate of fine-tuning iteration `it` of `iterations` (GRPO,
/// Stage B): warmup_cosine_lr with a warm-up of `warmup_fraction` of the
/// iterations when `schedule` is "cosine", else `lr`.
double iteration_lr(const std::string& schedule, double lr, int it, int iterations, double warmup_fraction,
                    double min_ratio);

/// Sets every parameter group's learning rate.
void set_learning_rate(torch::optim::AdamW& optimizer, double lr);

}  // namespace awm
