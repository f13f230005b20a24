#include <gtest/gtest.h>

#include <ATen/record_function.h>

#include <map>
#include <string>

#include "models/flop_count.h"
#include "models/model_inputs.h"
#include "models/token_model.h"
#include "tests/model_test_support.h"

namespace awm {
namespace {

// Matrix-product FLOPs (2 per multiply-add) of every GEMM kernel dispatched
// on this thread while a MatmulCounter lives, read from the operands' shapes.
thread_local double g_flops = 0.0;
thread_local std::map<std::string, int>* g_calls = nullptr;

std::unique_ptr<at::ObserverContext> count_matmul(const at::RecordFunction& fn) {
  const std::string name = fn.name();
  const auto in = fn.inputs();
  auto dims = [&](size_t i) { return in[i].toTensor().sizes(); };
  double f = 0.0;
  if (name == "aten::mm") {
    f = 2.0 * dims(0)[0] * dims(0)[1] * dims(1)[1];
  } else if (name == "aten::addmm") {
    f = 2.0 * dims(1)[0] * dims(1)[1] * dims(2)[1];
  } else if (name == "aten::bmm") {
    f = 2.0 * dims(0)[0] * dims(0)[1] * dims(0)[2] * dims(1)[2];
  } else if (name == "aten::baddbmm") {
    f = 2.0 * dims(1)[0] * dims(1)[1] * dims(1)[2] * dims(2)[2];
  } else if (name == "aten::mv" || name == "aten::dot" || name == "aten::addmv" || name == "aten::addbmm") {
    ADD_FAILURE() << name << " is not counted";
  } else {
    return nullptr;
  }
  g_flops += f;
  if (g_calls) ++(*g_calls)[name];
  return nullptr;
}

class MatmulCounter {
 public:
  explicit MatmulCounter(std::map<std::string, int>* calls) {
    g_flops = 0.0;
    g_calls = calls;
    handle_ = at::addThreadLocalCallback(at::RecordFunctionCallback(count_matmul).needsInputs(true));
  }
  ~MatmulCounter() {
    at::removeCallback(handle_);
    g_calls = nullptr;
  }
  double flops() const { return g_flops; }

 private:
  at::CallbackHandle handle_;
};

// Random inputs of B scenes, N agents, T steps, P polygons; small enough that
// torch::cdist of the neighbour search stays off the GEMM path (<= 25 rows).
ModelInputs random_inputs(int64_t B, int64_t N, int64_t T, int64_t P, int vocab) {
  torch::manual_seed(3);
  ModelInputs in = allocate_inputs(B, N, T, P);
  in.agent_pose.uniform_(-20, 20);
  in.agent_speed.uniform_(0, 10);
  in.agent_size.fill_(2.0);
  in.agent_token.random_(-1, vocab);
  in.agent_valid.fill_(true);
  in.map_points.uniform_(-10, 10);
  in.map_pose.uniform_(-20, 20);
  in.map_valid.fill_(true);
  return in;
}

double counted_forward_flops(const TokenModelOptions& o, const ModelInputs& in, std::map<std::string, int>* calls) {
  torch::NoGradGuard no_grad;
  TokenModel model(o);
  model->eval();
  const MatmulCounter counter(calls);
  model->forward(in);
  return counter.flops();
}

TEST(FlopCount, EqualsTheMatrixProductsOfAForwardPass) {
  TokenModelOptions o = testing::small_options(16, 4, 2, 12);
  o.temporal_window = 3;
  o.map_neighbours = 4;
  o.agent_neighbours = 2;
  // T > W (windowed temporal pairs), fewer polygons than map_neighbours
  // would allow and more agents than agent_neighbours, and the reverse.
  for (const auto& [B, N, T, P] : {std::array<int64_t, 4>{2, 3, 6, 10}, std::array<int64_t, 4>{1, 4, 2, 3}}) {
    std::map<std::string, int> calls;
    const double counted = counted_forward_flops(o, random_inputs(B, N, T, P, o.vocab_size), &calls);
    EXPECT_GT(calls["aten::bmm"], 0);
    EXPECT_GT(calls["aten::addmm"] + calls["aten::mm"], 0);
    EXPECT_DOUBLE_EQ(forward_flops(o, B, N, T, P), counted) << "B " << B << " N " << N << " T " << T << " P " << P;
  }
}

TEST(FlopCount, ScalesWithBlocksAsOneBlockCountedByHand) {
  // One block of hidden H on one scene with one agent, one step, one
  // polygon, window 1: every attention has one key and one pair, so a
  // block costs 3 attentions x (4 H x H projections of the query side) +
  // 2 x 2 key/value projections of the step + 2 of the polygon + 3 x 2 x 2 H
  // for q.k and a.v over the key + the MLP (2 x 2 H x 4H), in FLOPs (2 per
  // MAC). The relative-pose terms of so small a call are elementwise
  // (pair_terms_broadcast), not matrix products.
  TokenModelOptions o = testing::small_options(8, 2, 1, 5);
  const double H = 8, lin = 2 * H * H;
  ASSERT_TRUE(pair_terms_broadcast(1, 1, 8));
  const double block = 3 * 4 * lin + 2 * 2 * lin + 2 * lin + 3 * (4 * H) + 2 * (2 * H * 4 * H);
  o.blocks = 1;
  const double one = forward_flops(o, 1, 1, 1, 1);
  o.blocks = 3;
  EXPECT_DOUBLE_EQ(forward_flops(o, 1, 1, 1, 1) - one, 2 * block);
}

}  // namespace
}  // namespace awm
