// The analytic FLOP count of a TokenModel forward pass, behind the "% of
// GEMM peak" figure of `awm bench --models`.
#pragma once

namespace awm {

struct TokenModelOptions;

/// Matrix-multiply FLOPs (2 per multiply-add) of one TokenModel::forward on
/// a batch of B scenes, N slots, T steps and P polygons: every GEMM the pass
/// runs, the linear layers and the attention products as implemented (keys
/// and values of each group scored densely, the relative-pose terms per
/// neighbour pair); norms, element-wise work and the neighbour search left
/// out. tests/test_flop_count.cpp checks it against the shapes of the
/// matrix products a forward pass actually dispatches. Training counts three
/// times this (forward, and backward for inputs and weights).
double forward_flops(const TokenModelOptions& options, double B, double N, double T, double P);

}  // namespace awm
