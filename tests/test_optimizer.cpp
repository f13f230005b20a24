// Plan-R1's optimiser set-up: which parameters decay, and the warm-up +
// cosine schedule at hand-computed steps.
#include <gtest/gtest.h>

#include <cmath>

#include <torch/torch.h>

#include "train/optimizer.h"

namespace awm {
namespace {

struct NetImpl : torch::nn::Module {
  NetImpl() {
    fc = register_module("fc", torch::nn::Linear(3, 4));
    norm = register_module("norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({4})));
    emb = register_module("emb", torch::nn::Embedding(5, 4));
    scale = register_parameter("scale", torch::ones({4}));
  }
  torch::nn::Linear fc{nullptr};
  torch::nn::LayerNorm norm{nullptr};
  torch::nn::Embedding emb{nullptr};
  torch::Tensor scale;
};
TORCH_MODULE(Net);

TEST(Optimizer, OnlyLinearWeightsDecay) {
  Net net;
  // lr 0.1 and weight decay 0.5, so that the decay (a factor 0.95) stands
  // far outside allclose's tolerance.
  const auto adamw = make_adamw(*net, 0.1, 0.5);
  const auto& groups = adamw->param_groups();
  ASSERT_EQ(groups.size(), 2u);
  ASSERT_EQ(groups[0].params().size(), 1u);
  EXPECT_TRUE(groups[0].params()[0].is_same(net->fc->weight));
  EXPECT_DOUBLE_EQ(static_cast<const torch::optim::AdamWOptions&>(groups[0].options()).weight_decay(), 0.5);
  // fc bias, norm weight and bias, the embedding, the free parameter.
  EXPECT_EQ(groups[1].params().size(), 5u);
  EXPECT_DOUBLE_EQ(static_cast<const torch::optim::AdamWOptions&>(groups[1].options()).weight_decay(), 0.0);
  // A step with zero gradients: only the decayed weight shrinks, by lr * wd.
  for (auto& p : net->parameters()) p.mutable_grad() = torch::zeros_like(p);
  const torch::Tensor w = net->fc->weight.detach().clone(), b = net->fc->bias.detach().clone();
  const torch::Tensor e = net->emb->weight.detach().clone();
  adamw->step();
  EXPECT_TRUE(torch::allclose(net->fc->weight, w * (1.0 - 0.1 * 0.5)));
  EXPECT_FALSE(torch::allclose(net->fc->weight, w));
  EXPECT_TRUE(torch::equal(net->fc->bias, b));
  EXPECT_TRUE(torch::equal(net->emb->weight, e));
  set_learning_rate(*adamw, 0.5);
  for (const auto& g : adamw->param_groups())
    EXPECT_DOUBLE_EQ(static_cast<const torch::optim::AdamWOptions&>(g.options()).lr(), 0.5);
}

TEST(Optimizer, WarmupThenCosine) {
  // 4 warm-up steps of 20: 1/4, 2/4, 3/4, 4/4 of lr, then cosine to 10 %.
  EXPECT_DOUBLE_EQ(warmup_cosine_lr(2.0, 0, 4, 20, 0.1), 0.5);
  EXPECT_DOUBLE_EQ(warmup_cosine_lr(2.0, 3, 4, 20, 0.1), 2.0);
  EXPECT_DOUBLE_EQ(warmup_cosine_lr(2.0, 4, 4, 20, 0.1), 2.0);
  EXPECT_NEAR(warmup_cosine_lr(2.0, 12, 4, 20, 0.1), 2.0 * (0.1 + 0.9 * 0.5), 1e-12);  // half way: cos(pi / 2) = 0
  EXPECT_NEAR(warmup_cosine_lr(2.0, 20, 4, 20, 0.1), 0.2, 1e-12);
  EXPECT_NEAR(warmup_cosine_lr(2.0, 99, 4, 20, 0.1), 0.2, 1e-12);  // clamped past the end
  EXPECT_DOUBLE_EQ(warmup_cosine_lr(2.0, 0, 0, 20, 0.0), 2.0);      // no warm-up
}

// A parameter the loss does not reach after clear_gradients is left alone by
// AdamW (value and moments), as after a resume, where no parameter has a
// gradient yet; with zero_grad()'s zero tensors it would decay and step.
TEST(Optimizer, ClearedGradientsLeaveUnreachedParametersAlone) {
  torch::Tensor a = torch::ones({2}).requires_grad_(true), b = torch::ones({2}).requires_grad_(true);
  torch::optim::AdamW opt({a, b}, torch::optim::AdamWOptions(0.1).weight_decay(0.5));
  clear_gradients(opt);
  (a.sum() + b.sum()).backward();
  opt.step();  // both reached: both have state, both moved
  const torch::Tensor b_after_first = b.detach().clone();
  clear_gradients(opt);
  EXPECT_FALSE(b.grad().defined());
  a.sum().backward();  // only a reached
  opt.step();
  EXPECT_TRUE(b.detach().equal(b_after_first));
  const auto& state = static_cast<const torch::optim::AdamWParamState&>(
      *opt.state().at(c10::guts::to_string(b.unsafeGetTensorImpl())));
  EXPECT_EQ(state.step(), 1);
  // The same two steps with zero_grad() move b a second time.
  torch::Tensor c = torch::ones({2}).requires_grad_(true);
  torch::optim::AdamW zeroing({c}, torch::optim::AdamWOptions(0.1).weight_decay(0.5));
  c.sum().backward();
  zeroing.step();
  const torch::Tensor c_after_first = c.detach().clone();
  zeroing.zero_grad();
  zeroing.step();
  EXPECT_FALSE(c.detach().equal(c_after_first));
}

}  // namespace
}  // namespace awm
