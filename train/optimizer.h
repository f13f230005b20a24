// The optimiser and learning-rate schedule both training stages share, as
// Plan-R1 configures them: AdamW with weight decay on the weights of linear
// layers only, and a linear warm-up followed by a cosine decay.
#pragma once

#include <string>

#include <memory>
#include <stdexcept>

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

/// Sets every parameter's gradient to none (torch 1.13's zero_grad() keeps
/// zero tensors). A parameter the next loss does not reach then has no
/// gradient and Adam(W) leaves it and its moments alone, whether or not it
/// had a gradient before: a resumed run, whose parameters start without
/// gradients, steps exactly as an uninterrupted one.
void clear_gradients(torch::optim::Optimizer& optimizer);

/// The guard of a training step against a non-finite loss or gradient norm
/// (checked after backward and clipping, before the optimiser step). Policy
/// "stop": throws NonFiniteStep naming the stage, the step and the values,
/// before the step touches the parameters, so the last checkpoint written
/// is the last good one. Policy "skip": the caller drops the update (its
/// gradients are zeroed here) and the guard counts it.
class NonFiniteStep : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class NonFiniteGuard {
 public:
  NonFiniteGuard(std::string stage, std::string policy);
  /// True when the update may be applied; false (policy skip) when it must be dropped.
  bool admit(int step, double loss, double grad_norm, torch::optim::Optimizer& optimizer);
  int skipped() const { return skipped_; }
  /// "stage: N of M steps skipped (non-finite loss or gradient)" or "".
  std::string summary(int steps) const;

 private:
  std::string stage_, policy_;
  int skipped_ = 0;
};

/// Sets every parameter group's learning rate.
void set_learning_rate(torch::optim::AdamW& optimizer, double lr);

}  // namespace awm
