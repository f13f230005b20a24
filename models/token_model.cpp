#include "models/token_model.h"

#include <cmath>
#include <stdexcept>
#include <tuple>

#include <torch/nn/functional/activation.h>
#include <torch/nn/modules/activation.h>

#include "rollout/token_rollout.h"
#include "scenario/signal_ahead.h"

namespace awm {

namespace F = torch::nn::functional;

namespace {

torch::nn::Sequential mlp(int in, int hidden, int out) {
  return torch::nn::Sequential(torch::nn::Linear(in, hidden), torch::nn::ReLU(), torch::nn::Linear(hidden, out));
}

// The `count` nearest of `key_pose` [G, K, 3] to each of `query_pose`
// [G, Q, 3] among valid keys within `radius` (never the query itself when
// `exclude_self`): index [G, Q, count], rel [G, Q, count, 5], mask.
void nearest(const torch::Tensor& query_pose, const torch::Tensor& query_valid, const torch::Tensor& key_pose,
             const torch::Tensor& key_valid, int count, double radius, bool exclude_self, torch::Tensor* index,
             torch::Tensor* rel, torch::Tensor* mask) {
  const auto G = query_pose.size(0), Q = query_pose.size(1), K = key_pose.size(1);
  const int n = static_cast<int>(std::min<int64_t>(count, K));
  torch::Tensor d = torch::cdist(query_pose.narrow(-1, 0, 2).contiguous(), key_pose.narrow(-1, 0, 2).contiguous());
  torch::Tensor usable = key_valid.unsqueeze(1).expand({G, Q, K});
  if (exclude_self) usable = usable & ~torch::eye(Q, torch::dtype(torch::kBool)).unsqueeze(0);
  d = d.masked_fill(~usable, std::numeric_limits<float>::infinity());
  auto [dist, idx] = d.topk(n, /*dim=*/-1, /*largest=*/false, /*sorted=*/true);
  *index = idx;
  *mask = (dist <= radius) & query_valid.unsqueeze(-1);
  const torch::Tensor kp = key_pose.gather(1, idx.reshape({G, Q * n, 1}).expand({G, Q * n, 3})).reshape({G, Q, n, 3});
  *rel = relative_pose_features(query_pose.unsqueeze(2), kp);
}

}  // namespace

ModelInputs ModelInputs::narrow_steps(int64_t first, int64_t count) const {
  ModelInputs out = *this;
  for (torch::Tensor* t : out.step_fields()) *t = t->narrow(2, first, count);
  return out;
}

ModelInputs ModelInputs::narrow_batch(int64_t first, int64_t count) const {
  ModelInputs out = *this;
  for (torch::Tensor* t : {&out.agent_pose, &out.agent_speed, &out.agent_size, &out.agent_type, &out.agent_token,
                           &out.agent_valid, &out.agent_signal, &out.agent_signal_distance, &out.agent_lane, &out.role, &out.map_points,
                           &out.map_pose, &out.map_type, &out.map_speed, &out.map_route, &out.map_valid})
    *t = t->narrow(0, first, count);
  return out;
}

ModelInputs ModelInputs::append_steps(const ModelInputs& later) const {
  ModelInputs out = *this, next = later;
  const std::vector<torch::Tensor*> mine = out.step_fields(), theirs = next.step_fields();
  for (size_t i = 0; i < mine.size(); ++i) *mine[i] = torch::cat({*mine[i], *theirs[i]}, 2);
  return out;
}

torch::Tensor with_time_offset(const torch::Tensor& rel, const torch::Tensor& steps_back) {
  std::vector<int64_t> shape = rel.sizes().vec();
  shape.back() = 1;
  return torch::cat({rel, (steps_back.to(rel.dtype()) * -kTimeOffsetScale).unsqueeze(-1).expand(shape)}, -1);
}

torch::Tensor lead_agent_features(const ModelInputs& in) {
  const torch::Tensor pose = in.agent_pose.permute({0, 2, 1, 3});  // [B, T, N, 3]
  const torch::Tensor valid = in.agent_valid.permute({0, 2, 1});   // [B, T, N]
  const torch::Tensor speed = in.agent_speed.permute({0, 2, 1});
  const auto N = pose.size(2);
  const torch::Tensor x = pose.select(-1, 0), y = pose.select(-1, 1), h = pose.select(-1, 2);
  const torch::Tensor c = torch::cos(h).unsqueeze(-1), s = torch::sin(h).unsqueeze(-1);  // i along dim 2
  const torch::Tensor dx = x.unsqueeze(2) - x.unsqueeze(3), dy = y.unsqueeze(2) - y.unsqueeze(3);  // [B, T, i, j]
  const torch::Tensor ahead = c * dx + s * dy, side = c * dy - s * dx;
  const torch::Tensor length = in.agent_size.select(-1, 0).unsqueeze(1), width = in.agent_size.select(-1, 1).unsqueeze(1);
  const torch::Tensor gap = (ahead - (length.unsqueeze(3) + length.unsqueeze(2)) / 2).clamp_min(0.0);
  const torch::Tensor lane = (width.unsqueeze(3) + width.unsqueeze(2)) / 2 + kLeadLateralMargin;
  const torch::Tensor candidate = valid.unsqueeze(3) & valid.unsqueeze(2) & (ahead > 0) & (side.abs() < lane) &
                                  (gap <= kLeadReach) & ~torch::eye(N, torch::dtype(torch::kBool));
  const auto [nearest_gap, lead] = gap.masked_fill(~candidate, kLeadReach + 1).min(-1);  // [B, T, N]
  const torch::Tensor found = candidate.any(-1);
  const torch::Tensor lead_along = speed.gather(-1, lead) * torch::cos(h.gather(-1, lead) - h);
  const torch::Tensor f = found.to(torch::kFloat32);
  const torch::Tensor features = torch::stack(
      {f, torch::where(found, nearest_gap, torch::full_like(nearest_gap, kLeadReach)) / 10.0,
       f * (speed - lead_along) / 10.0}, -1);
  return features.permute({0, 2, 1, 3});
}

torch::Tensor relative_pose_features(const torch::Tensor& pose_i, const torch::Tensor& pose_j) {
  const torch::Tensor dx = pose_j.select(-1, 0) - pose_i.select(-1, 0);
  const torch::Tensor dy = pose_j.select(-1, 1) - pose_i.select(-1, 1);
  const torch::Tensor c = torch::cos(pose_i.select(-1, 2)), s = torch::sin(pose_i.select(-1, 2));
  const torch::Tensor dh = pose_j.select(-1, 2) - pose_i.select(-1, 2);
  const torch::Tensor lx = (c * dx + s * dy) / 10.0, ly = (c * dy - s * dx) / 10.0;
  return torch::stack({lx, ly, torch::cos(dh), torch::sin(dh), torch::sqrt(lx * lx + ly * ly + 1e-12)}, -1);
}

RelativeAttentionImpl::RelativeAttentionImpl(int hidden, int heads) : heads_(heads) {
  TORCH_CHECK(hidden % heads == 0, "hidden size ", hidden, " is not a multiple of the ", heads, " heads");
  q_ = register_module("q", torch::nn::Linear(hidden, hidden));
  k_ = register_module("k", torch::nn::Linear(hidden, hidden));
  v_ = register_module("v", torch::nn::Linear(hidden, hidden));
  out_ = register_module("out", torch::nn::Linear(hidden, hidden));
  rel_k_ = register_module("rel_k", torch::nn::Linear(torch::nn::LinearOptions(hidden, hidden).bias(false)));
  rel_v_ = register_module("rel_v", torch::nn::Linear(torch::nn::LinearOptions(hidden, hidden).bias(false)));
}

std::pair<torch::Tensor, torch::Tensor> RelativeAttentionImpl::project_keys(const torch::Tensor& key) {
  const auto G = key.size(0), K = key.size(1), H = key.size(2);
  return {k_(key).view({G, K, heads_, H / heads_}).transpose(1, 2), v_(key).view({G, K, heads_, H / heads_}).transpose(1, 2)};
}

torch::Tensor RelativeAttentionImpl::forward(const torch::Tensor& query, const torch::Tensor& key,
                                             const torch::Tensor& index, const torch::Tensor& embedding,
                                             const torch::Tensor& mask) {
  const auto [k, v] = project_keys(key);
  return attend(query, k, v, index, embedding, mask);
}

torch::Tensor RelativeAttentionImpl::attend(const torch::Tensor& query, const torch::Tensor& k, const torch::Tensor& v,
                                            const torch::Tensor& index, const torch::Tensor& embedding,
                                            const torch::Tensor& mask) {
  const auto G = query.size(0), Q = query.size(1), H = query.size(2), K = k.size(2), Kn = index.size(2);
  const int64_t h = heads_, d = H / h;
  const torch::Tensor q = q_(query) / std::sqrt(double(d));  // [G, Q, H]
  const torch::Tensor e = embedding.reshape({G * Q, Kn, H});
  const torch::Tensor idx = index.unsqueeze(1).expand({G, h, Q, Kn});
  // Scores [G, Q, h, Kn]: q.W_k h_j over all keys, picked at the index, plus (U_k^T q).e_ij.
  const torch::Tensor key_scores = torch::matmul(q.view({G, Q, h, d}).transpose(1, 2), k.transpose(-1, -2)).gather(-1, idx);
  const torch::Tensor q_rel = torch::bmm(q.view({G * Q, h, d}).transpose(0, 1), rel_k_->weight.view({h, d, H}));  // [h, GQ, H]
  const bool broadcast = pair_terms_broadcast(G * Q, Kn, H);
  const torch::Tensor q_rel_t = q_rel.transpose(0, 1);  // [GQ, h, H]
  const torch::Tensor rel_scores = broadcast ? (q_rel_t.unsqueeze(2) * e.unsqueeze(1)).sum(-1)
                                             : torch::bmm(q_rel_t, e.transpose(1, 2));  // [GQ, h, Kn]
  torch::Tensor scores = key_scores.transpose(1, 2) + rel_scores.view({G, Q, h, Kn});
  const torch::Tensor m = mask.unsqueeze(2);
  const torch::Tensor a = torch::softmax(scores.masked_fill(~m, -1e30), -1) * m.to(scores.dtype());
  // sum_j a_ij W_v h_j through the weights scattered over all keys, plus U_v sum_j a_ij e_ij.
  const torch::Tensor dense = torch::zeros({G, h, Q, K}, a.options()).scatter_add(-1, idx, a.transpose(1, 2));
  const torch::Tensor a_gq = a.view({G * Q, h, Kn});
  const torch::Tensor e_sum = broadcast ? (a_gq.unsqueeze(-1) * e.unsqueeze(1)).sum(2) : torch::bmm(a_gq, e);  // [GQ, h, H]
  const torch::Tensor v_rel = torch::bmm(e_sum.transpose(0, 1), rel_v_->weight.view({h, d, H}).transpose(1, 2));  // [h, GQ, d]
  const torch::Tensor o = torch::matmul(dense, v).transpose(1, 2) + v_rel.view({h, G, Q, d}).permute({1, 2, 0, 3});
  return out_(o.reshape({G, Q, H}));
}

MapEncoderImpl::MapEncoderImpl(int hidden) {
  point_mlp_ = register_module("point_mlp", mlp(2, hidden, hidden));
  speed_mlp_ = register_module("speed_mlp", mlp(1, hidden, hidden));
  type_ = register_module("type", torch::nn::Embedding(kNumMapTypes, hidden));
  route_ = register_module("route", torch::nn::Embedding(2, hidden));
}

torch::Tensor MapEncoderImpl::forward(const ModelInputs& in) {
  // Short polygons repeat their last point, which leaves the max unchanged.
  const torch::Tensor pts = point_mlp_->forward(in.map_points / 10.0);  // [B, P, K, H]
  torch::Tensor poly = std::get<0>(pts.max(2));
  poly = poly + type_(in.map_type) + route_(in.map_route) + speed_mlp_->forward((in.map_speed / 10.0).unsqueeze(-1));
  return poly * in.map_valid.unsqueeze(-1).to(poly.dtype());
}

InteractionBlockImpl::InteractionBlockImpl(const TokenModelOptions& o) {
  temporal_ = register_module("temporal", RelativeAttention(o.hidden, o.heads));
  map_ = register_module("map", RelativeAttention(o.hidden, o.heads));
  agents_ = register_module("agents", RelativeAttention(o.hidden, o.heads));
  n1_ = register_module("n1", torch::nn::LayerNorm(torch::nn::LayerNormOptions({o.hidden})));
  n2_ = register_module("n2", torch::nn::LayerNorm(torch::nn::LayerNormOptions({o.hidden})));
  n3_ = register_module("n3", torch::nn::LayerNorm(torch::nn::LayerNormOptions({o.hidden})));
  n4_ = register_module("n4", torch::nn::LayerNorm(torch::nn::LayerNormOptions({o.hidden})));
  nm_ = register_module("nm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({o.hidden})));
  mlp_ = register_module("mlp", mlp(o.hidden, 4 * o.hidden, o.hidden));
}

torch::Tensor InteractionBlockImpl::forward(const torch::Tensor& h, const torch::Tensor& map_h, const Neighbourhoods& nb,
                                            const PairEmbeddings& e, BlockCache* cache) {
  const auto B = h.size(0), N = h.size(1), T = h.size(2), H = h.size(3), Tq = nb.temporal_index.size(1);
  torch::Tensor x = h.reshape({B * N, T, H});
  torch::Tensor y = n1_(x);
  const auto [k, v] = temporal_->project_keys(y);  // [B*N, heads, T, d]
  if (cache) store_temporal_keys(k, v, cache);
  if (Tq < T) {  // queries at the last Tq steps only, over the keys of all T
    x = x.narrow(1, T - Tq, Tq);
    y = y.narrow(1, T - Tq, Tq);
  }
  x = x + temporal_->attend(y, k, v, nb.temporal_index, e.temporal, nb.temporal_mask);
  x = x.reshape({B, N * Tq, H});
  y = n2_(x);
  x = x + map_(y, nm_(map_h), nb.map_index, e.map, nb.map_mask);
  x = x.reshape({B, N, Tq, H}).permute({0, 2, 1, 3}).reshape({B * Tq, N, H});
  y = n3_(x);
  x = x + agents_(y, y, nb.agent_index, e.agents, nb.agent_mask);
  x = x.reshape({B, Tq, N, H}).permute({0, 2, 1, 3});
  return x + mlp_->forward(n4_(x));
}

void InteractionBlockImpl::store_temporal_keys(const torch::Tensor& k, const torch::Tensor& v, BlockCache* cache) {
  // The last W steps' keys and values, zeros before the first step (as
  // begin_steps leaves them), oldest first.
  const int64_t T = k.size(2), W = cache->temporal_k.size(2), kept = std::min(W, T);
  cache->temporal_k = torch::cat({cache->temporal_k.narrow(2, kept, W - kept), k.narrow(2, T - kept, kept)}, 2);
  cache->temporal_v = torch::cat({cache->temporal_v.narrow(2, kept, W - kept), v.narrow(2, T - kept, kept)}, 2);
}

void InteractionBlockImpl::fill(const torch::Tensor& h, BlockCache* cache) {
  const auto B = h.size(0), N = h.size(1), T = h.size(2), H = h.size(3);
  const int64_t kept = std::min(cache->temporal_k.size(2), T);
  const auto [k, v] = temporal_->project_keys(n1_(h.reshape({B * N, T, H}).narrow(1, T - kept, kept)));
  store_temporal_keys(k, v, cache);
}

BlockCache InteractionBlockImpl::begin_steps(const torch::Tensor& map_h, int64_t num_slots, int64_t W) {
  BlockCache c;
  std::tie(c.map_k, c.map_v) = map_->project_keys(nm_(map_h));
  const torch::Tensor none = torch::zeros({num_slots, c.map_k.size(1), W, c.map_k.size(3)});
  c.temporal_k = none;
  c.temporal_v = none;
  return c;
}

torch::Tensor InteractionBlockImpl::forward_step(const torch::Tensor& h, BlockCache* c, const Neighbourhoods& nb,
                                                 const PairEmbeddings& e) {
  const auto B = h.size(0), N = h.size(1), H = h.size(2), W = c->temporal_k.size(2);
  torch::Tensor x = h.reshape({B * N, 1, H});
  torch::Tensor y = n1_(x);
  const auto [k, v] = temporal_->project_keys(y);
  c->temporal_k = torch::cat({c->temporal_k.narrow(2, 1, W - 1), k}, 2);
  c->temporal_v = torch::cat({c->temporal_v.narrow(2, 1, W - 1), v}, 2);
  x = x + temporal_->attend(y, c->temporal_k, c->temporal_v, nb.temporal_index, e.temporal, nb.temporal_mask);
  x = x.reshape({B, N, H});
  y = n2_(x);
  x = x + map_->attend(y, c->map_k, c->map_v, nb.map_index, e.map, nb.map_mask);
  y = n3_(x);
  x = x + agents_(y, y, nb.agent_index, e.agents, nb.agent_mask);
  return x + mlp_->forward(n4_(x));
}

Neighbourhoods find_neighbourhoods(const ModelInputs& in, const TokenModelOptions& o, int64_t first_query) {
  const auto B = in.agent_pose.size(0), N = in.agent_pose.size(1), T = in.agent_pose.size(2);
  TORCH_CHECK(first_query >= 0 && first_query <= T, "find_neighbourhoods: first query step ", first_query,
              " outside the ", T, " steps");
  const int64_t Tq = T - first_query;
  Neighbourhoods nb;
  const torch::Tensor pose = in.agent_pose.reshape({B * N, T, 3});
  const torch::Tensor valid = in.agent_valid.reshape({B * N, T});
  const torch::Tensor query_pose = pose.narrow(1, first_query, Tq), query_valid = valid.narrow(1, first_query, Tq);
  const int64_t W = std::min<int64_t>(o.temporal_window, T);
  const torch::Tensor steps =
      torch::arange(first_query, T, torch::kInt64).unsqueeze(1) - torch::arange(W, torch::kInt64).unsqueeze(0);
  const torch::Tensor inside = steps >= 0;  // [Tq, W]
  nb.temporal_index = steps.clamp_min(0).unsqueeze(0).expand({B * N, Tq, W}).contiguous();
  const torch::Tensor key_pose = pose.gather(1, nb.temporal_index.reshape({B * N, Tq * W, 1}).expand({B * N, Tq * W, 3}))
                                     .reshape({B * N, Tq, W, 3});
  const torch::Tensor key_valid = valid.gather(1, nb.temporal_index.reshape({B * N, Tq * W})).reshape({B * N, Tq, W});
  nb.temporal_rel = with_time_offset(relative_pose_features(query_pose.unsqueeze(2), key_pose), torch::arange(W, torch::kInt64));
  nb.temporal_mask = inside.unsqueeze(0) & key_valid & query_valid.unsqueeze(2);
  if (!o.ego_history)  // the ego's keys w > 0 steps back
    nb.temporal_mask &= ~((in.role == static_cast<int64_t>(Role::kEgo)).reshape({B * N, 1, 1}) &
                          (torch::arange(W, torch::kInt64) > 0).view({1, 1, W}));
  const torch::Tensor agent_pose = in.agent_pose.narrow(2, first_query, Tq);
  const torch::Tensor agent_valid = in.agent_valid.narrow(2, first_query, Tq);
  nearest(agent_pose.reshape({B, N * Tq, 3}), agent_valid.reshape({B, N * Tq}), in.map_pose, in.map_valid,
          o.map_neighbours, o.map_radius, false, &nb.map_index, &nb.map_rel, &nb.map_mask);
  const torch::Tensor step_pose = agent_pose.permute({0, 2, 1, 3}).reshape({B * Tq, N, 3});
  const torch::Tensor step_valid = agent_valid.permute({0, 2, 1}).reshape({B * Tq, N});
  nearest(step_pose, step_valid, step_pose, step_valid, o.agent_neighbours, o.agent_radius, true, &nb.agent_index,
          &nb.agent_rel, &nb.agent_mask);
  return nb;
}

InteractionBackboneImpl::InteractionBackboneImpl(const TokenModelOptions& o) {
  blocks_ = register_module("blocks", torch::nn::ModuleList());
  for (int i = 0; i < o.blocks; ++i) blocks_->push_back(InteractionBlock(o));
  auto embedding = [&](int features) {
    torch::nn::Sequential e = mlp(features, o.hidden, o.hidden);
    e->push_back(torch::nn::ReLU());
    return e;
  };
  rel_temporal_ = register_module("rel_temporal", embedding(kTemporalFeatures));
  rel_map_ = register_module("rel_map", embedding(kPoseFeatures));
  rel_agents_ = register_module("rel_agents", embedding(kPoseFeatures));
}

PairEmbeddings InteractionBackboneImpl::embed_pairs(const Neighbourhoods& nb) {
  return {rel_temporal_->forward(nb.temporal_rel), rel_map_->forward(nb.map_rel), rel_agents_->forward(nb.agent_rel)};
}

torch::Tensor InteractionBackboneImpl::forward(torch::Tensor h, const torch::Tensor& map_h, const Neighbourhoods& nb) {
  const PairEmbeddings e = embed_pairs(nb);
  for (const auto& block : *blocks_) h = block->as<InteractionBlock>()->forward(h, map_h, nb, e);
  return h;
}

RoleEmbeddedDecoderImpl::RoleEmbeddedDecoderImpl(const TokenModelOptions& o) : use_roles_(o.role_embeddings) {
  if (use_roles_) {
    e_agent_ = register_module("e_agent", torch::nn::Embedding(kNumRoles, o.hidden));
    e_dec_ = register_module("e_dec", torch::nn::Embedding(kNumRoles, o.hidden));
    torch::NoGradGuard no_grad;
    const int bg = static_cast<int>(Role::kBackground);
    e_agent_->weight[bg].zero_();
    e_dec_->weight[bg].zero_();
  }
  d_ = register_module("d", torch::nn::Sequential(torch::nn::LayerNorm(torch::nn::LayerNormOptions({o.hidden})),
                                                   torch::nn::Linear(o.hidden, o.hidden), torch::nn::ReLU()));
  heads_ = register_module("heads", torch::nn::ModuleList());
  for (int t = 0; t < kNumTokenTypes; ++t) heads_->push_back(torch::nn::Linear(o.hidden, o.vocab_size));
}

void RoleEmbeddedDecoderImpl::copy_background_to_attacker() {
  torch::NoGradGuard no_grad;
  const int bg = static_cast<int>(Role::kBackground), atk = static_cast<int>(Role::kAttacker);
  e_agent_->weight[atk].copy_(e_agent_->weight[bg]);
  e_dec_->weight[atk].copy_(e_dec_->weight[bg]);
}

torch::Tensor RoleEmbeddedDecoderImpl::embed_agent(const torch::Tensor& h, const torch::Tensor& role) {
  return use_roles_ ? h + e_agent_(role).unsqueeze(2) : h;
}

torch::Tensor RoleEmbeddedDecoderImpl::decode(const torch::Tensor& k, const torch::Tensor& role,
                                              const torch::Tensor& type) {
  const torch::Tensor l = d_->forward(use_roles_ ? k + e_dec_(role).unsqueeze(2) : k);
  std::vector<torch::Tensor> per_type;
  for (const auto& head : *heads_) per_type.push_back(head->as<torch::nn::Linear>()->forward(l));
  const torch::Tensor all = torch::stack(per_type, 0);  // [3, B, N, T, V]
  const auto V = all.size(-1);
  const torch::Tensor idx = type.view({1, type.size(0), type.size(1), 1, 1}).expand({1, k.size(0), k.size(1), k.size(2), V});
  return all.gather(0, idx).squeeze(0);
}

TokenModelImpl::TokenModelImpl(const TokenModelOptions& o) : options_(o) {
  TORCH_CHECK(o.hidden > 0 && o.heads > 0 && o.blocks > 0 && o.vocab_size > 0, "model sizes must be positive");
  map_encoder_ = register_module("map_encoder", MapEncoder(o.hidden));
  token_embedding_ = register_module("token_embedding", torch::nn::Embedding(kNumTokenTypes * (o.vocab_size + 1), o.hidden));
  type_embedding_ = register_module("type_embedding", torch::nn::Embedding(kNumTokenTypes, o.hidden));
  signal_embedding_ = register_module("signal_embedding", torch::nn::Embedding(kNumSignalStates, o.hidden));
  motion_mlp_ = register_module("motion_mlp", mlp(4 + (o.lead_input ? kLeadFeatures : 0) + (o.lane_input ? kLaneFeatures : 0), o.hidden, o.hidden));
  backbone_ = register_module("backbone", InteractionBackbone(o));
  decoder_ = register_module("decoder", RoleEmbeddedDecoder(o));
}

torch::Tensor TokenModelImpl::embed_steps(const ModelInputs& in) {
  // Token ids per type: type * (V + 1) + token + 1, where 0 is "no token yet".
  const torch::Tensor type = in.agent_type.unsqueeze(2);
  torch::Tensor token = in.agent_token.clamp_min(-1);
  if (!options_.ego_tokens)
    token = token.masked_fill((in.role == static_cast<int64_t>(Role::kEgo)).unsqueeze(2).expand_as(token), -1);
  const torch::Tensor ids = type * (options_.vocab_size + 1) + token + 1;
  torch::Tensor motion = torch::stack(
      {in.agent_speed / 10.0, (in.agent_size.select(-1, 0) / 5.0).unsqueeze(2).expand_as(in.agent_speed),
       (in.agent_size.select(-1, 1) / 5.0).unsqueeze(2).expand_as(in.agent_speed), in.agent_signal_distance / 10.0},
      -1);
  if (options_.lead_input) motion = torch::cat({motion, lead_agent_features(in)}, -1);
  if (options_.lane_input) motion = torch::cat({motion, in.agent_lane}, -1);
  const torch::Tensor h = token_embedding_(ids) + motion_mlp_->forward(motion) +
                          type_embedding_(in.agent_type).unsqueeze(2) + signal_embedding_(in.agent_signal);
  return decoder_->embed_agent(h, in.role);
}

torch::Tensor TokenModelImpl::forward(const ModelInputs& in) { return forward_with_features(in).first; }

std::pair<torch::Tensor, torch::Tensor> TokenModelImpl::forward_with_features(const ModelInputs& in) {
  const torch::Tensor map_h = map_encoder_(in);
  const Neighbourhoods nb = find_neighbourhoods(in, options_);
  const torch::Tensor h = backbone_(embed_steps(in), map_h, nb);
  return {decoder_->decode(h, in.role, in.agent_type), h};
}

std::vector<torch::Tensor> TokenModelImpl::train_attacker_rows_only() {
  if (!options_.role_embeddings) throw std::logic_error("train_attacker_rows_only: the model has no role embeddings");
  for (auto& p : parameters()) p.set_requires_grad(false);
  const int atk = static_cast<int>(Role::kAttacker);
  std::vector<torch::Tensor> tables = decoder_->role_tables();
  for (torch::Tensor& t : tables) {
    t.set_requires_grad(true);
    t.register_hook([atk](torch::Tensor g) {
      torch::Tensor only = torch::zeros_like(g);
      only[atk] = g[atk];
      return only;
    });
  }
  return tables;
}

void TokenModelImpl::init_attacker_from_background() {
  if (!options_.role_embeddings) throw std::logic_error("init_attacker_from_background: the model has no role embeddings");
  decoder_->copy_background_to_attacker();
}

StepCache TokenModelImpl::begin_steps(const ModelInputs& in, int64_t num_slots) {
  return begin_steps(in, num_slots, map_encoder_(in));
}

StepCache TokenModelImpl::begin_steps(const ModelInputs& in, int64_t num_slots, const torch::Tensor& map_h) {
  StepCache c;
  c.map_pose = in.map_pose;
  c.map_valid = in.map_valid;
  const int64_t BN = in.map_pose.size(0) * num_slots, W = options_.temporal_window;
  for (int64_t i = 0; i < backbone_->size(); ++i) c.blocks.push_back(backbone_->block(i)->begin_steps(map_h, BN, W));
  c.pose = torch::zeros({BN, W, 3});
  c.valid = torch::zeros({BN, W}, torch::kBool);
  return c;
}

StepCache TokenModelImpl::prefill(const ModelInputs& in) {
  const auto B = in.agent_pose.size(0), N = in.agent_pose.size(1), T = in.agent_pose.size(2);
  const torch::Tensor map_h = map_encoder_(in);
  StepCache c = begin_steps(in, N, map_h);
  if (T == 0) return c;
  const int64_t W = c.pose.size(1), kept = std::min(W, T);
  // Only what the steps after the history read: the cached keys of each
  // block's last W inputs, which for block i + 1 are block i's outputs at
  // those steps, each attending over the temporal_window - 1 steps before
  // it. The last block computes no outputs at all.
  const int64_t L = backbone_->size(), reach = options_.temporal_window - 1;
  std::vector<int64_t> inputs(L), outputs(L, 0);
  for (int64_t i = L - 1; i >= 0; --i) {
    if (i + 1 < L) outputs[i] = inputs[i + 1];
    inputs[i] = std::min(T, std::max(W, outputs[i] > 0 ? outputs[i] + reach : 0));
  }
  torch::Tensor h = embed_steps(in.narrow_steps(T - inputs[0], inputs[0]));  // [B, N, inputs[0], H]
  for (int64_t i = 0; i < L; ++i) {
    InteractionBlock block = backbone_->block(i);
    if (outputs[i] == 0) {
      block->fill(h, &c.blocks[i]);
      continue;
    }
    const ModelInputs window = in.narrow_steps(T - inputs[i], inputs[i]);
    const Neighbourhoods nb = find_neighbourhoods(window, options_, inputs[i] - outputs[i]);
    h = block->forward(h, map_h, nb, backbone_->embed_pairs(nb), &c.blocks[i]);
  }
  c.pose = torch::cat({c.pose.narrow(1, kept, W - kept), in.agent_pose.reshape({B * N, T, 3}).narrow(1, T - kept, kept)}, 1);
  c.valid = torch::cat({c.valid.narrow(1, kept, W - kept), in.agent_valid.reshape({B * N, T}).narrow(1, T - kept, kept)}, 1);
  c.steps = T;
  return c;
}

torch::Tensor TokenModelImpl::step(const ModelInputs& in, StepCache* c) {
  TORCH_CHECK(in.agent_pose.size(2) == 1, "TokenModel::step takes one step at a time, got T = ", in.agent_pose.size(2));
  const auto B = in.agent_pose.size(0), N = in.agent_pose.size(1), W = c->pose.size(1);
  const torch::Tensor pose = in.agent_pose.reshape({B * N, 1, 3});
  const torch::Tensor valid = in.agent_valid.reshape({B * N, 1});
  c->pose = torch::cat({c->pose.narrow(1, 1, W - 1), pose}, 1);
  c->valid = torch::cat({c->valid.narrow(1, 1, W - 1), valid}, 1);
  Neighbourhoods nb;
  nb.temporal_index = torch::arange(W, torch::kInt64).view({1, 1, W}).expand({B * N, 1, W});
  // Cache slot w holds the step W - 1 - w steps back.
  nb.temporal_rel = with_time_offset(relative_pose_features(pose.unsqueeze(2), c->pose.unsqueeze(1)),  // [BN, 1, W, 6]
                                     torch::arange(W - 1, -1, -1, torch::kInt64));
  nb.temporal_mask = (c->valid & valid).unsqueeze(1);
  if (!options_.ego_history)  // the ego keeps the newest slot only
    nb.temporal_mask &= ~((in.role == static_cast<int64_t>(Role::kEgo)).reshape({B * N, 1, 1}) &
                          (torch::arange(W, torch::kInt64) < W - 1).view({1, 1, W}));
  const torch::Tensor now = in.agent_pose.reshape({B, N, 3});
  const torch::Tensor alive = in.agent_valid.reshape({B, N});
  nearest(now, alive, c->map_pose, c->map_valid, options_.map_neighbours, options_.map_radius, false, &nb.map_index,
          &nb.map_rel, &nb.map_mask);
  nearest(now, alive, now, alive, options_.agent_neighbours, options_.agent_radius, true, &nb.agent_index,
          &nb.agent_rel, &nb.agent_mask);
  const PairEmbeddings e = backbone_->embed_pairs(nb);
  torch::Tensor h = embed_steps(in).reshape({B, N, options_.hidden});
  for (int64_t i = 0; i < backbone_->size(); ++i) h = backbone_->block(i)->forward_step(h, &c->blocks[i], nb, e);
  ++c->steps;
  return decoder_->decode(h.unsqueeze(2), in.role, in.agent_type).squeeze(2);
}

}  // namespace awm
