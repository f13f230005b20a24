// The shared network template of AWM (paper Eq. 1, App. B.1; DESIGN.md 4.5):
// one architecture for the benign world model pi_pred and the nominal
// planner, with separate parameters. MapEncoder embeds map polygons,
// InteractionBackbone runs stacked blocks of causal temporal attention,
// map->agent and agent<->agent attention with relative-pose encodings, and
// RoleEmbeddedDecoder adds the role embeddings and projects to per-type
// token logits.
#pragma once

#include <utility>
#include <vector>

#include <torch/nn/module.h>
#include <torch/nn/modules/container/modulelist.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/modules/embedding.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/modules/normalization.h>
#include <torch/nn/pimpl.h>

#include "rollout/motion_tokens.h"

namespace awm {

/// Sizes of the template. Reference (Plan-R1): hidden 128, 8 heads, 6 blocks.
struct TokenModelOptions {
  int hidden = 128;
  int heads = 8;
  int blocks = 6;
  int vocab_size = 1024;   ///< tokens per agent type
  int map_neighbours = 16; ///< polygons each agent step attends to (nearest, within map_radius)
  int agent_neighbours = 16;
  int temporal_window = 8; ///< own past steps each step attends to (itself included)
  double map_radius = 30.0;
  double agent_radius = 60.0;
  bool role_embeddings = true;
  /// false: the ego's temporal attention sees its current step only, not its
  /// past (PlanTF: an imitation planner that sees its own history copies it).
  bool ego_history = true;
  /// false: the ego is fed no motion token ("none" at every step), so its
  /// last 0.5 s motion is no cue; with ego_history false it sees its pose,
  /// speed and box now, and must read what to do next from the scene.
  bool ego_tokens = true;
  /// true: every agent step is also fed its lead (lead_agent_features): the
  /// gap to the nearest agent ahead in its path and how fast it closes.
  bool lead_input = true;
  /// true: every agent step is also fed its ModelInputs::agent_lane.
  bool lane_input = true;
  /// Not a parameter: the map selection the model was trained on
  /// (InputOptions::map_route_ahead), which every policy over it reads.
  double map_route_ahead = 0.0;
};

/// The tensors a TokenModel reads. Agents: [B, N] slots over T token steps
/// (0.5 s); map: [B, P] polygons of K points.
struct ModelInputs {
  torch::Tensor agent_pose;   ///< [B, N, T, 3] float: x, y, heading at each token step (global)
  torch::Tensor agent_speed;  ///< [B, N, T] float, m/s
  torch::Tensor agent_size;   ///< [B, N, 2] float: length, width
  torch::Tensor agent_type;   ///< [B, N] int64: 0 vehicle, 1 pedestrian, 2 cyclist (padding: 0)
  torch::Tensor agent_token;  ///< [B, N, T] int64: the token that ended at this step, -1 if none
  torch::Tensor agent_valid;  ///< [B, N, T] bool
  torch::Tensor agent_signal;           ///< [B, N, T] int64: SignalAhead::status (0 none, 1 + TrafficLightStatus; scenario/signal_ahead.h)
  torch::Tensor agent_signal_distance;  ///< [B, N, T] float: to that signal's stop line, m (0 if none)
  torch::Tensor agent_lane;   ///< [B, N, T, kLaneFeatures] float: lane_features(LaneFrame) (scenario/signal_ahead.h), zeros off lane
  torch::Tensor role;         ///< [B, N] int64: 0 ego, 1 bg, 2 atk
  torch::Tensor map_points;   ///< [B, P, K, 2] float: points in the polygon's own frame
  torch::Tensor map_pose;     ///< [B, P, 3] float: polygon frame (first point, direction)
  torch::Tensor map_type;     ///< [B, P] int64: 0 lane, 1 connector, 2 lane boundary, 3 crosswalk, 4 static object
  torch::Tensor map_speed;    ///< [B, P] float: speed limit, m/s (0 if none)
  torch::Tensor map_route;    ///< [B, P] int64: 1 on the ego route
  torch::Tensor map_valid;    ///< [B, P] bool

  /// Every per-step agent field ([B, N, T, ...]), for code that slices or
  /// appends steps.
  std::vector<torch::Tensor*> step_fields() {
    return {&agent_pose, &agent_speed, &agent_token, &agent_valid, &agent_signal, &agent_signal_distance, &agent_lane};
  }
  /// Token steps [first, first + count) of the per-step fields; the others shared.
  ModelInputs narrow_steps(int64_t first, int64_t count) const;
  /// Rollouts [first, first + count) of every field (dimension 0).
  ModelInputs narrow_batch(int64_t first, int64_t count) const;
  /// The per-step fields of `later` appended after this one's steps.
  ModelInputs append_steps(const ModelInputs& later) const;
};

constexpr int kNumMapTypes = 5;
constexpr int kNumRoles = 3;

/// Relative pose of element j in element i's frame: [..., 5] = (dx, dy,
/// cos dtheta, sin dtheta, distance), lengths in units of 10 m, from poses
/// [..., 3] (broadcast).
torch::Tensor relative_pose_features(const torch::Tensor& pose_i, const torch::Tensor& pose_j);
constexpr int kPoseFeatures = 5;

/// Temporal pairs also carry their interval (QCNet, Plan-R1): `rel` [..., 5]
/// with -kTimeOffsetScale * steps_back appended ([..., 6]); steps_back [W]
/// counts token steps (0.5 s) from the query back to each key. Without it
/// the past steps of a standing agent look alike.
torch::Tensor with_time_offset(const torch::Tensor& rel, const torch::Tensor& steps_back);
constexpr double kTimeOffsetScale = 0.125;  ///< per token step: the interval in s / 4
constexpr int kTemporalFeatures = kPoseFeatures + 1;

/// The lead of each agent step, as IDM reads it: among the other agents
/// valid at the same step, those ahead (dx > 0 in the agent's frame) whose
/// box overlaps its straight path (|dy| < (w_i + w_j) / 2 + kLeadLateralMargin),
/// the one with the smallest bumper gap g = dx - (l_i + l_j) / 2 (at least
/// 0) within kLeadReach. [B, N, T, 3] = (1, g / 10, (v_i - v_j cos(h_j - h_i)) / 10)
/// with a lead, (0, kLeadReach / 10, 0) without (and at invalid steps).
/// The agents' attention sees the same poses, but a small model trained on
/// few scenes did not learn to brake for what is ahead of it (docs/models.md).
torch::Tensor lead_agent_features(const ModelInputs& in);
constexpr double kLeadReach = 40.0;          ///< m
constexpr double kLeadLateralMargin = 0.5;   ///< m
constexpr int kLeadFeatures = 3;
constexpr int kLaneFeatures = 5;  ///< on lane, lateral / 2 m, heading error, turn near, turn far (rad)

/// Whether RelativeAttention multiplies the per-pair terms ((U_k^T q).e_ij
/// and sum_j a_ij e_ij) of `rows` queries with `pairs` pairs each as one
/// broadcast multiply-sum (small calls, such as incremental steps, where a
/// batched matmul would pay one GEMM call per query) or with bmm (large
/// calls such as training passes, whose broadcast temporary would not fit
/// the caches).
inline bool pair_terms_broadcast(int64_t rows, int64_t pairs, int64_t hidden) {
  return rows * pairs * hidden <= (int64_t(1) << 20);
}

/// Multi-head attention of Q queries over K keys per group, where query i
/// attends to the keys index[g, i, :] and each pair carries its relative
/// pose: k_ij = W_k h_j + U_k e_ij, v_ij = W_v h_j + U_v e_ij, with e_ij [H]
/// the backbone's shared embedding of the pair's relative pose (one
/// embedding per kind of neighbour, projected by every attention's own U_k,
/// U_v, as QCNet does). k_ij and v_ij are never formed: q.k_ij = q.W_k h_j +
/// (U_k^T q).e_ij and sum_j a_ij v_ij = sum_j a_ij W_v h_j + U_v sum_j a_ij
/// e_ij, so a pair costs O(H) multiply-adds, not O(H^2).
class RelativeAttentionImpl : public torch::nn::Module {
 public:
  RelativeAttentionImpl(int hidden, int heads);
  /// query [G, Q, H], key [G, K, H], index [G, Q, Kn] int64, embedding
  /// [G, Q, Kn, H] (e_ij), mask [G, Q, Kn] bool (true: attend) -> [G, Q, H];
  /// rows without keys give out(0).
  torch::Tensor forward(const torch::Tensor& query, const torch::Tensor& key, const torch::Tensor& index,
                        const torch::Tensor& embedding, const torch::Tensor& mask);
  /// W_k key + b_k and W_v key + b_v of key [G, K, H], per head: [G, heads, K, d] each.
  std::pair<torch::Tensor, torch::Tensor> project_keys(const torch::Tensor& key);
  /// forward() on keys and values from project_keys (a KV cache).
  torch::Tensor attend(const torch::Tensor& query, const torch::Tensor& k, const torch::Tensor& v,
                       const torch::Tensor& index, const torch::Tensor& embedding, const torch::Tensor& mask);

 private:
  int heads_;
  torch::nn::Linear q_{nullptr}, k_{nullptr}, v_{nullptr}, out_{nullptr};
  torch::nn::Linear rel_k_{nullptr}, rel_v_{nullptr};  ///< U_k, U_v: [H] -> [H], no bias
};
TORCH_MODULE(RelativeAttention);

/// Polygon embeddings [B, P, H]: a point MLP max-pooled over valid points,
/// plus type, speed-limit and route-membership embeddings.
class MapEncoderImpl : public torch::nn::Module {
 public:
  explicit MapEncoderImpl(int hidden);
  torch::Tensor forward(const ModelInputs& in);

 private:
  torch::nn::Sequential point_mlp_{nullptr}, speed_mlp_{nullptr};
  torch::nn::Embedding type_{nullptr}, route_{nullptr};
};
TORCH_MODULE(MapEncoder);

/// Neighbour tables of one batch, computed once and shared by all blocks.
/// The relative poses `*_rel` [..., 5] come from relative_pose_features.
struct Neighbourhoods {
  torch::Tensor temporal_index; ///< [B*N, T, W] int64: steps t, t - 1, ..., t - W + 1 (clamped)
  torch::Tensor temporal_rel;   ///< [B*N, T, W, 6]: relative pose and time offset
  torch::Tensor temporal_mask;  ///< [B*N, T, W] inside the window and valid
  torch::Tensor map_index;      ///< [B, N*T, Km] int64 polygon indices
  torch::Tensor map_rel;        ///< [B, N*T, Km, 5]
  torch::Tensor map_mask;       ///< [B, N*T, Km]
  torch::Tensor agent_index;    ///< [B*T, N, Ka] int64 agent slots
  torch::Tensor agent_rel;      ///< [B*T, N, Ka, 5]
  torch::Tensor agent_mask;     ///< [B*T, N, Ka]
};
/// The tables of the query steps [first_query, T) (all T by default), whose
/// temporal keys reach back over all T steps.
Neighbourhoods find_neighbourhoods(const ModelInputs& in, const TokenModelOptions& o, int64_t first_query = 0);

/// The shared relative-pose embeddings e_ij of a Neighbourhoods' pairs:
/// the `*_rel` tables with their last dimension embedded to H.
struct PairEmbeddings {
  torch::Tensor temporal, map, agents;
};

/// One block's KV cache: the temporal keys and values of each slot's last W
/// steps and the map keys and values, projected once.
struct BlockCache {
  torch::Tensor temporal_k, temporal_v;  ///< [B*N, heads, W, d], oldest first
  torch::Tensor map_k, map_v;            ///< [B, heads, P, d]
};

/// One interaction block: causal temporal self-attention over each agent's
/// own steps, map->agent cross-attention over the nearest polygons within
/// map_radius, agent<->agent attention over the nearest agents within
/// agent_radius at the same step, each pre-norm with a residual, then an MLP.
class InteractionBlockImpl : public torch::nn::Module {
 public:
  explicit InteractionBlockImpl(const TokenModelOptions& o);
  /// h [B, N, T, H], map_h [B, P, H] -> [B, N, Tq, H]: the outputs at the
  /// last Tq steps, Tq the query steps of `nb` (T unless it was made with
  /// a first_query).
  /// With a `cache` from begin_steps, also stores the temporal keys and
  /// values of the last W steps there, as forward_step would have.
  torch::Tensor forward(const torch::Tensor& h, const torch::Tensor& map_h, const Neighbourhoods& nb,
                        const PairEmbeddings& e, BlockCache* cache = nullptr);
  /// Only the cache part of forward(h, ..., cache): the temporal keys and
  /// values of the last W steps of h [B, N, T, H].
  void fill(const torch::Tensor& h, BlockCache* cache);
  /// The incremental-inference state of this block (see StepCache) for
  /// num_slots = B * N slots and a window of W steps over the encoded map.
  BlockCache begin_steps(const torch::Tensor& map_h, int64_t num_slots, int64_t W);
  /// One new step h [B, N, H]: appends the step's temporal key and value to
  /// `cache` (dropping the oldest) and attends over the last W steps, so
  /// each step costs the same whatever the history length. `nb` holds one
  /// step (T = 1) whose temporal keys are the W cached steps.
  torch::Tensor forward_step(const torch::Tensor& h, BlockCache* cache, const Neighbourhoods& nb,
                             const PairEmbeddings& e);

 private:
  void store_temporal_keys(const torch::Tensor& k, const torch::Tensor& v, BlockCache* cache);
  RelativeAttention temporal_{nullptr}, map_{nullptr}, agents_{nullptr};
  torch::nn::LayerNorm n1_{nullptr}, n2_{nullptr}, n3_{nullptr}, n4_{nullptr}, nm_{nullptr};
  torch::nn::Sequential mlp_{nullptr};
};
TORCH_MODULE(InteractionBlock);

class InteractionBackboneImpl : public torch::nn::Module {
 public:
  explicit InteractionBackboneImpl(const TokenModelOptions& o);
  /// h [B, N, T, H] agent-step features -> [B, N, T, H].
  torch::Tensor forward(torch::Tensor h, const torch::Tensor& map_h, const Neighbourhoods& nb);
  /// e_ij of every pair in `nb`: one MLP (5 -> H -> H, ReLU after each
  /// layer) per kind of neighbour, shared by all blocks.
  PairEmbeddings embed_pairs(const Neighbourhoods& nb);
  int64_t size() const { return static_cast<int64_t>(blocks_->size()); }
  InteractionBlock block(int64_t i) const { return InteractionBlock(blocks_->ptr<InteractionBlockImpl>(i)); }

 private:
  torch::nn::ModuleList blocks_{nullptr};
  torch::nn::Sequential rel_temporal_{nullptr}, rel_map_{nullptr}, rel_agents_{nullptr};
};
TORCH_MODULE(InteractionBackbone);

/// Role conditioning (paper App. B.1): h~ = h + E_agent(rho) before the
/// interaction blocks, l = D(k + E_dec(rho)) before the per-type token
/// projection. The bg rows start at zero, so an all-bg table reproduces the
/// role-free model exactly.
class RoleEmbeddedDecoderImpl : public torch::nn::Module {
 public:
  explicit RoleEmbeddedDecoderImpl(const TokenModelOptions& o);
  torch::Tensor embed_agent(const torch::Tensor& h, const torch::Tensor& role);  ///< [B, N, T, H]
  /// k [B, N, T, H], role [B, N], type [B, N] -> logits [B, N, T, V] over
  /// each slot's own type vocabulary.
  torch::Tensor decode(const torch::Tensor& k, const torch::Tensor& role, const torch::Tensor& type);
  /// The atk rows of E_agent and E_dec become copies of the bg rows (Stage
  /// A's start: an all-atk AWM then equals pi_pred).
  void copy_background_to_attacker();
  /// The two role tables, for Stage A's attacker-only training.
  std::vector<torch::Tensor> role_tables() { return {e_agent_->weight, e_dec_->weight}; }

 private:
  bool use_roles_;
  torch::nn::Embedding e_agent_{nullptr}, e_dec_{nullptr};
  torch::nn::Sequential d_{nullptr};
  torch::nn::ModuleList heads_{nullptr};
};
TORCH_MODULE(RoleEmbeddedDecoder);

/// Incremental-inference state over a batch (a KV cache for attention with
/// relative poses): the map's poses and validity, those of each slot's last
/// W steps and, per block, the cached keys and values.
struct StepCache {
  torch::Tensor map_pose, map_valid;   ///< [B, P, 3], [B, P]
  std::vector<BlockCache> blocks;
  torch::Tensor pose;                  ///< [B*N, W, 3]
  torch::Tensor valid;                 ///< [B*N, W]
  int64_t steps = 0;
};

/// Next-token predictor over all agent steps in one causal pass: logits
/// [B, N, T, V] where step t predicts the token from t to t + 1.
class TokenModelImpl : public torch::nn::Module {
 public:
  explicit TokenModelImpl(const TokenModelOptions& o);
  torch::Tensor forward(const ModelInputs& in);
  /// forward() and the final-layer agent features [B, N, T, H] the logits
  /// are decoded from (before E_dec): what the AWM's selector and pair
  /// ranker read.
  std::pair<torch::Tensor, torch::Tensor> forward_with_features(const ModelInputs& in);
  /// Stage A's initialisation (paper Sec. 3.2): atk = bg in both role
  /// embeddings. Throws without role embeddings.
  void init_attacker_from_background();
  /// Freezes every parameter but the atk rows of E_agent and E_dec (a
  /// gradient hook zeroes the other rows) and returns the two tables to
  /// optimise: an all-bg scene then behaves as pi_pred at every point of
  /// Stage A's training.
  std::vector<torch::Tensor> train_attacker_rows_only();
  const TokenModelOptions& options() const { return options_; }

  /// Starts incremental inference on the map half of `in` for B x N slots.
  StepCache begin_steps(const ModelInputs& in, int64_t num_slots);
  /// The next step of every slot: `in` holds the agent fields with T = 1
  /// (map fields unused); returns logits [B, N, V], equal to forward() on
  /// the whole history at that step.
  torch::Tensor step(const ModelInputs& in, StepCache* cache);
  /// begin_steps on the map half of `in`, then its T agent steps in one
  /// causal pass (the prefill of a rollout): the cache step() would hold
  /// after stepping through them, up to float rounding. It computes only
  /// what that cache holds: block i's outputs at the steps block i + 1
  /// caches, none for the last block (with 2 blocks and a window of 8 over
  /// 14 steps, 8 of the 28 block-steps of the full pass).
  StepCache prefill(const ModelInputs& in);

 private:
  torch::Tensor embed_steps(const ModelInputs& in);
  StepCache begin_steps(const ModelInputs& in, int64_t num_slots, const torch::Tensor& map_h);
  TokenModelOptions options_;
  MapEncoder map_encoder_{nullptr};
  torch::nn::Embedding token_embedding_{nullptr}, type_embedding_{nullptr}, signal_embedding_{nullptr};
  torch::nn::Sequential motion_mlp_{nullptr};
  InteractionBackbone backbone_{nullptr};
  RoleEmbeddedDecoder decoder_{nullptr};
};
TORCH_MODULE(TokenModel);

/// How many token steps back a step's logits can depend on: blocks x
/// (temporal_window - 1).
inline int temporal_reach(const TokenModelOptions& o) { return o.blocks * (o.temporal_window - 1); }

}  // namespace awm
