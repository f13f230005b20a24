#include "train/optimizer.h"

#include <algorithm>
#include <cmath>
#include <unordered_set>

#include <fmt/format.h>
#include <torch/nn/modules/linear.h>

namespace awm {

std::unique_ptr<torch::optim::AdamW> make_adamw(torch::nn::Module& model, double lr, double weight_decay) {
  std::unordered_set<const void*> linear_weights;
  for (const auto& m : model.modules(/*include_self=*/true))
    if (const auto* linear = m->as<torch::nn::LinearImpl>()) linear_weights.insert(linear->weight.unsafeGetTensorImpl());
  std::vector<torch::Tensor> decay, no_decay;
  for (const torch::Tensor& p : model.parameters())
    (linear_weights.count(p.unsafeGetTensorImpl()) ? decay : no_decay).push_back(p);
  std::vector<torch::optim::OptimizerParamGroup> groups;
  groups.emplace_back(decay, std::make_unique<torch::optim::AdamWOptions>(
                                 torch::optim::AdamWOptions(lr).weight_decay(weight_decay)));
  groups.emplace_back(no_decay, std::make_unique<torch::optim::AdamWOptions>(torch::optim::AdamWOptions(lr).weight_decay(0.0)));
  return std::make_unique<torch::optim::AdamW>(std::move(groups), torch::optim::AdamWOptions(lr).weight_decay(weight_decay));
}

double warmup_cosine_lr(double lr, int step, int warmup, int total, double min_ratio) {
  if (step < warmup) return lr * (step + 1) / warmup;
  const double p = std::min(1.0, double(step - warmup) / std::max(1, total - warmup));
  return lr * (min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + std::cos(M_PI * p)));
}

void set_learning_rate(torch::optim::AdamW& optimizer, double lr) {
  for (auto& group : optimizer.param_groups()) static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
}

double iteration_lr(const std::string& schedule, double lr, int it, int iterations, double warmup_fraction,
                    double min_ratio) {
  if (schedule != "cosine") return lr;
  return warmup_cosine_lr(lr, it, static_cast<int>(std::lround(warmup_fraction * iterations)), iterations, min_ratio);
}

void clear_gradients(torch::optim::Optimizer& optimizer) {
  for (auto& group : optimizer.param_groups())
    for (auto& p : group.params())
      if (p.grad().defined()) p.mutable_grad() = torch::Tensor();
}

NonFiniteGuard::NonFiniteGuard(std::string stage, std::string policy)
    : stage_(std::move(stage)), policy_(std::move(policy)) {
  if (policy_ != "stop" && policy_ != "skip")
    throw std::invalid_argument(stage_ + ".nonfinite must be stop or skip, got '" + policy_ + "'");
}

bool NonFiniteGuard::admit(int step, double loss, double grad_norm, torch::optim::Optimizer& optimizer) {
  if (std::isfinite(loss) && std::isfinite(grad_norm)) return true;
  if (policy_ == "stop")
    throw NonFiniteStep(fmt::format(
        "{} step {}: the loss ({}) or the gradient norm ({}) is not finite; the update was not applied and the last "
        "checkpoint is the last good one (lower the learning rate, or --set {}.nonfinite=skip to drop such steps)",
        stage_, step, loss, grad_norm, stage_));
  clear_gradients(optimizer);
  ++skipped_;
  return false;
}

std::string NonFiniteGuard::summary(int steps) const {
  if (skipped_ == 0) return "";
  return fmt::format("{}: {} of {} steps skipped (non-finite loss or gradient)", stage_, skipped_, steps);
}

}  // namespace awm
