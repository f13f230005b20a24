#include "models/export.h"

#include <filesystem>
#include <sstream>

#include <fmt/format.h>

#include "core/run_directory.h"

namespace awm {

namespace {

std::string attr(const std::string& name) {
  std::string s = "p_" + name;
  for (char& c : s)
    if (c == '.') c = '_';
  return s;
}
std::string P(const std::string& name) { return "self." + attr(name); }
// A TorchScript float literal.
std::string real(double v) {
  std::string s = fmt::format("{:.17g}", v);
  if (s.find_first_of(".en") == std::string::npos) s += ".0";
  return s;
}
std::string lin(const std::string& x, const std::string& m) {
  return fmt::format("torch.linear({}, {}, {})", x, P(m + ".weight"), P(m + ".bias"));
}
// The models' two-layer MLP: Sequential(Linear, ReLU, Linear).
std::string mlp2(const std::string& x, const std::string& m) {
  return fmt::format("self.mlp2({}, {}, {}, {}, {})", x, P(m + ".0.weight"), P(m + ".0.bias"), P(m + ".2.weight"),
                     P(m + ".2.bias"));
}
std::string ln(const std::string& x, const std::string& m, int hidden) {
  return fmt::format("torch.layer_norm({}, [{}], {}, {}, 1e-05, False)", x, hidden, P(m + ".weight"), P(m + ".bias"));
}
std::string emb(const std::string& m, const std::string& idx) {
  return fmt::format("torch.embedding({}, {}, -1, False, False)", P(m + ".weight"), idx);
}
std::string attn(const std::string& m, const std::string& q, const std::string& k, const std::string& index,
                 const std::string& rel, const std::string& mask) {
  std::string args;
  for (const char* l : {"q", "k", "v", "out"}) args += ", " + P(m + "." + l + ".weight") + ", " + P(m + "." + l + ".bias");
  args += ", " + P(m + ".rel_k.weight") + ", " + P(m + ".rel_v.weight");
  return fmt::format("self.attn({}, {}, {}, {}, {}{})", q, k, index, rel, mask, args);
}

// A backbone pair embedding: Sequential(Linear, ReLU, Linear, ReLU).
std::string pair_embedding(const std::string& rel, const std::string& m) {
  return "torch.relu(" + mlp2(rel, m) + ")";
}

const char* kHelpers = R"(
def mlp2(self, x, w0, b0, w1, b1):
    return torch.linear(torch.relu(torch.linear(x, w0, b0)), w1, b1)

def relpose(self, pi, pj):
    dx = pj.select(-1, 0) - pi.select(-1, 0)
    dy = pj.select(-1, 1) - pi.select(-1, 1)
    c = torch.cos(pi.select(-1, 2))
    s = torch.sin(pi.select(-1, 2))
    dh = pj.select(-1, 2) - pi.select(-1, 2)
    lx = (c * dx + s * dy) / 10.0
    ly = (c * dy - s * dx) / 10.0
    return torch.stack([lx, ly, torch.cos(dh), torch.sin(dh), torch.sqrt(lx * lx + ly * ly + 1e-12)], -1)

def nearest(self, qp, qv, kp, kv, count: int, radius: float, exclude_self: bool):
    G = qp.size(0)
    Q = qp.size(1)
    K = kp.size(1)
    n = min(count, K)
    d = torch.cdist(qp.narrow(-1, 0, 2).contiguous(), kp.narrow(-1, 0, 2).contiguous())
    usable = kv.unsqueeze(1).expand([G, Q, K])
    if exclude_self:
        usable = usable & ~(torch.eye(Q) > 0.5).unsqueeze(0)
    d = d.masked_fill(~usable, float('inf'))
    dist, idx = d.topk(n, -1, False, True)
    mask = (dist <= radius) & qv.unsqueeze(-1)
    kp2 = kp.gather(1, idx.reshape([G, Q * n, 1]).expand([G, Q * n, 3])).reshape([G, Q, n, 3])
    return idx, self.relpose(qp.unsqueeze(2), kp2), mask

def lead(self, agent_pose, agent_speed, agent_size, agent_valid, reach: float, margin: float):
    pose = agent_pose.permute([0, 2, 1, 3])
    valid = agent_valid.permute([0, 2, 1])
    speed = agent_speed.permute([0, 2, 1])
    N = pose.size(2)
    x = pose.select(-1, 0)
    y = pose.select(-1, 1)
    h = pose.select(-1, 2)
    c = torch.cos(h).unsqueeze(-1)
    s = torch.sin(h).unsqueeze(-1)
    dx = x.unsqueeze(2) - x.unsqueeze(3)
    dy = y.unsqueeze(2) - y.unsqueeze(3)
    ahead = c * dx + s * dy
    side = c * dy - s * dx
    length = agent_size.select(-1, 0).unsqueeze(1)
    width = agent_size.select(-1, 1).unsqueeze(1)
    gap = (ahead - (length.unsqueeze(3) + length.unsqueeze(2)) / 2).clamp_min(0.0)
    lane = (width.unsqueeze(3) + width.unsqueeze(2)) / 2 + margin
    candidate = valid.unsqueeze(3) & valid.unsqueeze(2) & (ahead > 0) & (side.abs() < lane) & (gap <= reach) & ~(torch.eye(N) > 0.5)
    nearest_gap, lead = gap.masked_fill(~candidate, reach + 1).min(-1)
    found = candidate.any(-1)
    lead_along = speed.gather(-1, lead) * torch.cos(h.gather(-1, lead) - h)
    f = found.to(pose.dtype)
    features = torch.stack([f, torch.where(found, nearest_gap, torch.full_like(nearest_gap, reach)) / 10.0, f * (speed - lead_along) / 10.0], -1)
    return features.permute([0, 2, 1, 3])
)";

}  // namespace

std::string torchscript_source(const TokenModelOptions& o) {
  const int H = o.hidden;
  std::string src = kHelpers;
  src += fmt::format(R"(
def attn(self, query, key, index, emb, mask, qw, qb, kw, kb, vw, vb, ow, ob, ukw, uvw):
    G = query.size(0)
    Q = query.size(1)
    H = query.size(2)
    K = key.size(1)
    Kn = index.size(2)
    h = {heads}
    d = H // h
    k = torch.linear(key, kw, kb).view([G, K, h, d]).transpose(1, 2)
    v = torch.linear(key, vw, vb).view([G, K, h, d]).transpose(1, 2)
    q = torch.linear(query, qw, qb) / (float(d) ** 0.5)
    e = emb.reshape([G * Q, Kn, H])
    idx = index.unsqueeze(1).expand([G, h, Q, Kn])
    key_scores = torch.matmul(q.view([G, Q, h, d]).transpose(1, 2), k.transpose(-1, -2)).gather(-1, idx)
    q_rel = torch.bmm(q.view([G * Q, h, d]).transpose(0, 1), ukw.view([h, d, H]))
    scores = key_scores.transpose(1, 2) + torch.bmm(q_rel.transpose(0, 1), e.transpose(1, 2)).view([G, Q, h, Kn])
    m = mask.unsqueeze(2)
    a = torch.softmax(scores.masked_fill(~m, -1e30), -1) * m.to(scores.dtype)
    dense = torch.zeros([G, h, Q, K], dtype=a.dtype).scatter_add(-1, idx, a.transpose(1, 2))
    e_sum = torch.bmm(a.view([G * Q, h, Kn]), e)
    v_rel = torch.bmm(e_sum.transpose(0, 1), uvw.view([h, d, H]).transpose(1, 2))
    o = torch.matmul(dense, v).transpose(1, 2) + v_rel.view([h, G, Q, d]).permute([1, 2, 0, 3])
    return torch.linear(o.reshape([G, Q, H]), ow, ob)
)",
                     fmt::arg("heads", o.heads));
  for (int i = 0; i < o.blocks; ++i) {
    const std::string b = fmt::format("backbone.blocks.{}", i);
    src += fmt::format(R"(
def block{i}(self, h, map_h, tindex, te, tmask, mi, me, mm, ai, ae, am):
    B = h.size(0)
    N = h.size(1)
    T = h.size(2)
    x = h.reshape([B * N, T, {H}])
    y = {n1}
    x = x + {temporal}
    x = x.reshape([B, N * T, {H}])
    y = {n2}
    x = x + {map}
    x = x.reshape([B, N, T, {H}]).permute([0, 2, 1, 3]).reshape([B * T, N, {H}])
    y = {n3}
    x = x + {agents}
    x = x.reshape([B, T, N, {H}]).permute([0, 2, 1, 3])
    return x + {mlp}
)",
                       fmt::arg("i", i), fmt::arg("H", H), fmt::arg("n1", ln("x", b + ".n1", H)),
                       fmt::arg("temporal", attn(b + ".temporal", "y", "y", "tindex", "te", "tmask")),
                       fmt::arg("n2", ln("x", b + ".n2", H)),
                       fmt::arg("map", attn(b + ".map", "y", ln("map_h", b + ".nm", H), "mi", "me", "mm")),
                       fmt::arg("n3", ln("x", b + ".n3", H)),
                       fmt::arg("agents", attn(b + ".agents", "y", "y", "ai", "ae", "am")),
                       fmt::arg("mlp", mlp2(ln("x", b + ".n4", H), b + ".mlp")));
  }
  std::string blocks;
  for (int i = 0; i < o.blocks; ++i)
    blocks += fmt::format("    h = self.block{}(h, map_h, tindex, te, tmask, mi, me, mm, ai, ae, am)\n", i);
  src += fmt::format(R"(
def forward(self, agent_pose, agent_speed, agent_size, agent_type, agent_token, agent_valid, agent_signal, agent_signal_distance, agent_lane, role, map_points, map_pose, map_type, map_speed, map_route, map_valid):
    pts = {point_mlp}
    poly = torch.max(pts, 2)[0]
    poly = poly + {map_type} + {map_route} + {speed_mlp}
    map_h = poly * map_valid.unsqueeze(-1).to(poly.dtype)
    B = agent_pose.size(0)
    N = agent_pose.size(1)
    T = agent_pose.size(2)
    pose = agent_pose.reshape([B * N, T, 3])
    valid = agent_valid.reshape([B * N, T])
    W = min({window}, T)
    steps = torch.arange(T).unsqueeze(1) - torch.arange(W).unsqueeze(0)
    inside = steps >= 0
    tindex = steps.clamp_min(0).unsqueeze(0).expand([B * N, T, W]).contiguous()
    key_pose = pose.gather(1, tindex.reshape([B * N, T * W, 1]).expand([B * N, T * W, 3])).reshape([B * N, T, W, 3])
    key_valid = valid.gather(1, tindex.reshape([B * N, T * W])).reshape([B * N, T, W])
    back = torch.arange(W).to(pose.dtype) * -{time_scale}
    trel = torch.cat([self.relpose(pose.unsqueeze(2), key_pose), back.view([1, 1, W, 1]).expand([B * N, T, W, 1])], -1)
    tmask = inside.unsqueeze(0) & key_valid & valid.unsqueeze(2)
{ego_mask}    mi, mr, mm = self.nearest(agent_pose.reshape([B, N * T, 3]), agent_valid.reshape([B, N * T]), map_pose, map_valid, {km}, {rm}, False)
    sp = agent_pose.permute([0, 2, 1, 3]).reshape([B * T, N, 3])
    sv = agent_valid.permute([0, 2, 1]).reshape([B * T, N])
    ai, ar, am = self.nearest(sp, sv, sp, sv, {ka}, {ra}, True)
    te = {te}
    me = {me}
    ae = {ae}
    token = agent_token.clamp_min(-1)
{ego_tokens}    ids = agent_type.unsqueeze(2) * {v1} + token + 1
    motion = torch.stack([agent_speed / 10.0, (agent_size.select(-1, 0) / 5.0).unsqueeze(2).expand_as(agent_speed), (agent_size.select(-1, 1) / 5.0).unsqueeze(2).expand_as(agent_speed), agent_signal_distance / 10.0], -1)
{lead}{lane}    h = {token_emb} + {motion_mlp} + {type_emb}.unsqueeze(2) + {signal_emb}
{role_in}{blocks}{role_out}    l = torch.relu({d1})
    heads = torch.stack([{h0}, {h1}, {h2}], 0)
    idx = agent_type.view([1, B, N, 1, 1]).expand([1, B, N, T, heads.size(-1)])
    return heads.gather(0, idx).squeeze(0)
)",
                     fmt::arg("point_mlp", mlp2("map_points / 10.0", "map_encoder.point_mlp")),
                     fmt::arg("map_type", emb("map_encoder.type", "map_type")),
                     fmt::arg("map_route", emb("map_encoder.route", "map_route")),
                     fmt::arg("speed_mlp", mlp2("(map_speed / 10.0).unsqueeze(-1)", "map_encoder.speed_mlp")),
                     fmt::arg("window", o.temporal_window), fmt::arg("km", o.map_neighbours),
                     fmt::arg("ego_tokens", o.ego_tokens ? "" : "    token = token.masked_fill((role == 0).unsqueeze(2).expand_as(token), -1)\n"),
                     fmt::arg("ego_mask", o.ego_history ? "" : "    tmask = tmask & ~((role == 0).reshape([B * N, 1, 1]) & (torch.arange(W) > 0).view([1, 1, W]))\n"),
                     fmt::arg("time_scale", real(kTimeOffsetScale)),
                     fmt::arg("lead", o.lead_input ? fmt::format("    motion = torch.cat([motion, self.lead(agent_pose, agent_speed, agent_size, agent_valid, {}, {})], -1)\n",
                                                                 real(kLeadReach), real(kLeadLateralMargin))
                                                   : std::string()),
                     fmt::arg("lane", o.lane_input ? "    motion = torch.cat([motion, agent_lane], -1)\n" : ""),
                     fmt::arg("rm", real(o.map_radius)), fmt::arg("ka", o.agent_neighbours),
                     fmt::arg("ra", real(o.agent_radius)), fmt::arg("v1", o.vocab_size + 1),
                     fmt::arg("te", pair_embedding("trel", "backbone.rel_temporal")),
                     fmt::arg("me", pair_embedding("mr", "backbone.rel_map")),
                     fmt::arg("ae", pair_embedding("ar", "backbone.rel_agents")),
                     fmt::arg("token_emb", emb("token_embedding", "ids")),
                     fmt::arg("motion_mlp", mlp2("motion", "motion_mlp")),
                     fmt::arg("type_emb", emb("type_embedding", "agent_type")),
                     fmt::arg("signal_emb", emb("signal_embedding", "agent_signal")),
                     fmt::arg("role_in", o.role_embeddings ? "    h = h + " + emb("decoder.e_agent", "role") + ".unsqueeze(2)\n" : ""),
                     fmt::arg("blocks", blocks),
                     fmt::arg("role_out", o.role_embeddings ? "    h = h + " + emb("decoder.e_dec", "role") + ".unsqueeze(2)\n" : ""),
                     fmt::arg("d1", lin(ln("h", "decoder.d.0", H), "decoder.d.1")),
                     fmt::arg("h0", lin("l", "decoder.heads.0")), fmt::arg("h1", lin("l", "decoder.heads.1")),
                     fmt::arg("h2", lin("l", "decoder.heads.2")));
  // Not part of the network: the map selection its inputs must be made with.
  src += "\ndef map_route_ahead(self) -> float:\n    return " + real(o.map_route_ahead) + "\n";
  return src;
}

torch::jit::Module export_torchscript(TokenModel& model) {
  torch::jit::Module m("AwmTokenModel");
  for (const auto& p : model->named_parameters()) m.register_parameter(attr(p.key()), p.value().detach().clone(), false);
  m.define(torchscript_source(model->options()));
  m.eval();
  return m;
}

void save_torchscript(TokenModel& model, const std::string& path) {
  torch::jit::Module m = export_torchscript(model);
  // In memory first: an I/O error is reported with the path and leaves any
  // previous file untouched (torch's file writer can throw from a destructor).
  std::ostringstream stream;
  m.save(stream);
  write_file_atomic(path, std::move(stream).str());
}

torch::Tensor run_torchscript(torch::jit::Module& module, const ModelInputs& in) {
  return module
      .forward({in.agent_pose, in.agent_speed, in.agent_size, in.agent_type, in.agent_token, in.agent_valid,
                in.agent_signal, in.agent_signal_distance, in.agent_lane, in.role,
                in.map_points, in.map_pose, in.map_type, in.map_speed, in.map_route, in.map_valid})
      .toTensor();
}

}  // namespace awm
