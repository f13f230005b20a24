#include "models/flop_count.h"

#include <algorithm>

#include "models/model_inputs.h"
#include "models/token_model.h"

namespace awm {

double forward_flops(const TokenModelOptions& o, double B, double N, double T, double P) {
  const double H = o.hidden, V = o.vocab_size, W = std::min<double>(o.temporal_window, T);
  const double steps = B * N * T, polygons = B * P;
  const double lin = 2.0 * H * H;  // one H x H linear, per row
  // Neighbour pairs of every agent step: its temporal window, nearest polygons, nearest agents.
  const double pairs = W + std::min<double>(o.map_neighbours, P) + std::min<double>(o.agent_neighbours, N);
  // Keys each agent step's scores and values run over densely: the agent's
  // T steps, the scene's P polygons, the N agents of its step.
  const double dense_keys = T + P + N;
  // The per-pair products are GEMMs only where the attention runs them
  // through bmm (pair_terms_broadcast); small calls multiply elementwise.
  double pair_gemm_flops = 0.0;
  for (double k : {W, std::min<double>(o.map_neighbours, P), std::min<double>(o.agent_neighbours, N)})
    if (!pair_terms_broadcast(static_cast<int64_t>(steps), static_cast<int64_t>(k), o.hidden))
      pair_gemm_flops += steps * k * 4.0 * o.heads * H;
  double f = polygons * kPolygonPoints * (2.0 * 2 * H + lin) + polygons * (2.0 * H + lin);  // map encoder
  const int motion_inputs = 4 + (o.lead_input ? kLeadFeatures : 0) + (o.lane_input ? kLaneFeatures : 0);
  f += steps * (2.0 * motion_inputs * H + lin);                                            // motion MLP
  // Shared pair embeddings (6 -> H -> H for the temporal pairs with their
  // time offset, 5 -> H -> H for the others), once per pass.
  f += steps * (W * (2.0 * kTemporalFeatures * H + lin) + (pairs - W) * (2.0 * kPoseFeatures * H + lin));
  f += o.blocks * (steps * 3 * 4 * lin                 // q, out, U_k^T q and U_v of the three attentions
                   + steps * 2 * 2 * lin                // k, v of the agent steps (temporal, agents)
                   + polygons * 2 * lin                 // k, v of the polygons
                   + steps * dense_keys * 4.0 * H       // q.W_k h_j and a.W_v h_j over every key
                   + pair_gemm_flops                    // (U_k^T q).e_ij and sum_j a_ij e_ij per pair and head
                   + steps * 2 * (2.0 * H * 4 * H));    // block MLP
  f += steps * (lin + kNumTokenTypes * 2.0 * H * V);    // decoder
  return f;
}

}  // namespace awm
