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

}  // namespace
}  // namespace awm
