#include "awm/coalition_pipeline.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

#include <torch/types.h>

namespace awm {

namespace {

const AgentThreat* threat_of(const std::vector<AgentThreat>& threats, int slot) {
  for (const AgentThreat& t : threats)
    if (t.slot == slot) return &t;
  return nullptr;
}

int argmax(const std::vector<double>& v) { return static_cast<int>(std::max_element(v.begin(), v.end()) - v.begin()); }

std::vector<double> to_vector(const torch::Tensor& t) {
  const torch::Tensor d = t.detach().to(torch::kDouble).contiguous();
  return std::vector<double>(d.data_ptr<double>(), d.data_ptr<double>() + d.numel());
}

}  // namespace

std::vector<Role> coalition_roles(int num_agents, const std::vector<int>& attackers) {
  std::vector<Role> r(std::max(0, num_agents), Role::kBackground);
  if (num_agents > 0) r[0] = Role::kEgo;
  for (const int a : attackers)
    if (a > 0 && a < num_agents) r[a] = Role::kAttacker;
  return r;
}

std::vector<Role> Coalition::roles(int num_agents) const {
  std::vector<int> attackers{primary};
  if (pair_admitted) attackers.push_back(partner);
  return coalition_roles(num_agents, attackers);
}

torch::Tensor probe_features(TokenModel& model, const RolloutBatch& batch, const RolloutRecord& record,
                             const TokenVocabulary& vocab, const InputOptions& inputs) {
  torch::NoGradGuard no_grad;
  const RolloutInputs feed(batch, vocab, inputs);
  int H = 0;
  const ModelInputs in = feed.record(record, temporal_reach(model->options()), &H);
  const torch::Tensor h = model->forward_with_features(in).second.narrow(2, H, record.T);  // [B, N, T, Hd]
  const torch::Tensor valid = in.agent_valid.narrow(2, H, record.T).unsqueeze(-1).to(h.dtype());
  return (h * valid).sum(2) / valid.sum(2).clamp_min(1.0);
}

std::vector<Coalition> find_coalitions(const std::vector<const Scene*>& scenes, TokenModel& awm, TokenPolicy& planner,
                                       CoalitionSearch& search, const TokenVocabulary& vocab, const InputOptions& inputs,
                                       const CoalitionOptions& o, uint64_t seed) {
  if (o.selector != "learned" && o.selector != "heuristic")
    throw std::invalid_argument("coalition selector must be learned or heuristic, got '" + o.selector + "'");
  if (o.coalition != "adaptive" && o.coalition != "k1" && o.coalition != "k2")
    throw std::invalid_argument("coalition must be adaptive, k1 or k2, got '" + o.coalition + "'");
  torch::NoGradGuard no_grad;
  const int B = static_cast<int>(scenes.size()), T = o.horizon_tokens;
  std::vector<Coalition> out(B);
  SamplingOptions greedy;
  greedy.greedy = true;
  LearnedTokenPolicy world(awm, vocab, inputs, greedy);

  // 1-3: the background probe, its threats and the proposal pools.
  const RolloutBatch probe = RolloutBatch::make(scenes, 1);
  const RolloutRecord rec = rollout(probe, vocab, planner, world, T, seed);
  const AgentSignals signals = agent_signals(probe, rec, o.signals);
  const torch::Tensor h_probe = probe_features(awm, probe, rec, vocab, inputs);
  std::vector<std::vector<AgentThreat>> threats(B);
  for (int b = 0; b < B; ++b) {
    Coalition& c = out[b];
    threats[b] = agent_threats(signals, b, o.threat);
    c.pool = proposal_pool(threats[b], o.proposal, o.threat.gamma);
    if (c.pool.empty()) continue;
    // 4: the primary attacker and the runner-up pool.
    std::vector<int64_t> slots;
    for (const Proposal& p : c.pool) slots.push_back(p.slot);
    c.selector_input = selector_features(h_probe[b].index_select(0, torch::tensor(slots)), c.pool,
                                         std::vector<uint8_t>(c.pool.size(), 1), o.proposal.budget);
    if (o.selector == "learned") {
      c.selector_score = to_vector(search.selector->forward(c.selector_input));
    } else {
      for (const Proposal& p : c.pool) c.selector_score.push_back(p.q_bar);
    }
    const int best = argmax(c.selector_score);
    c.primary = c.pool[best].slot;
    if (o.coalition == "k1") continue;
    for (const int r : runner_up_pool(torch::tensor(c.selector_score), best, o.pair_budget)) c.runner_ups.push_back(r);
  }

  // 5: the conditional probe of every scene with runner-ups, i* as atk.
  std::vector<RolloutBatch::Branch> branches;
  std::vector<int> scene_of;
  for (int b = 0; b < B; ++b)
    if (!out[b].runner_ups.empty()) {
      branches.push_back({scenes[b], 0, 1, out[b].roles(static_cast<int>(scenes[b]->agents.size()))});
      scene_of.push_back(b);
    }
  if (branches.empty()) return out;
  const RolloutBatch cond = RolloutBatch::from_branches(branches);
  const RolloutRecord cond_rec = rollout(cond, vocab, planner, world, T, seed);
  const AgentSignals cond_signals = agent_signals(cond, cond_rec, o.signals);
  const torch::Tensor h_cond = probe_features(awm, cond, cond_rec, vocab, inputs);
  for (size_t k = 0; k < scene_of.size(); ++k) {
    Coalition& c = out[scene_of[k]];
    const std::vector<AgentThreat> cond_threats = agent_threats(cond_signals, static_cast<int>(k), o.threat);
    const int best = argmax(c.selector_score);
    const AgentThreat* primary = threat_of(cond_threats, c.primary);
    std::vector<int64_t> partner_slots;
    std::vector<float> q_bar, psi, a;
    for (const int r : c.runner_ups) {
      const Proposal& p = c.pool[r];
      partner_slots.push_back(p.slot);
      q_bar.push_back(float(p.q_bar));
      a.push_back(float(c.selector_score[r]));
      const AgentThreat* j = threat_of(cond_threats, p.slot);
      psi.push_back(j && primary ? float(residual_coverage(*j, {primary}, o.threat.gamma)) : (j ? float(j->q) : 0.f));
    }
    // 6: the pair ranker and the calibrator.
    c.pair_input =
        pair_features(h_cond[k][c.primary], c.pool[best].q_bar, c.selector_score[best],
                      h_cond[k].index_select(0, torch::tensor(partner_slots)), torch::tensor(q_bar), torch::tensor(psi),
                      torch::tensor(a));
    const torch::Tensor& phi = c.pair_input;
    const std::vector<double> g = to_vector(search.ranker->forward(phi));
    const int j = o.pair_ranker ? argmax(g) : 0;
    c.partner = c.pool[c.runner_ups[j]].slot;
    c.pair_gain = g[j];
    c.calibrator_input = calibrator_features(phi[j], g[j], c.selector_score[best], static_cast<int>(c.pool.size()),
                                             static_cast<int>(c.runner_ups.size()));
    if (o.coalition == "k2") {
      c.p_pair = 1.0;
    } else {
      c.p_pair = 1.0 / (1.0 + std::exp(-search.calibrator->forward(c.calibrator_input).item<double>() / o.tau_risk));
    }
    c.pair_admitted = c.p_pair >= o.admission;
  }
  return out;
}

}  // namespace awm
