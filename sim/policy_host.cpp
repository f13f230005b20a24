#include "sim/policy_host.h"

#include <stdexcept>

namespace awm {

PolicyHost::PolicyHost(const Scene& world, TokenPolicy& policy, const TokenVocabulary& vocab, uint64_t seed, int start)
    : policy_(policy),
      vocab_(vocab),
      seed_(seed),
      start_(start),
      batch_(RolloutBatch::make({&world}, 1)),
      last_token_(world.agents.size(), -1) {
  if (start % kStepsPerToken != 0)
    throw std::invalid_argument("policy-host mode needs history_steps to be a multiple of 5");
}

void PolicyHost::step(int t, Scene* world_scene) {
  Scene& world = *world_scene;
  if ((t - start_) % kStepsPerToken == 0) {
    // Tokens for every non-ego agent from the simulated world now.
    RolloutState rs;
    rs.batch = &batch_;
    rs.token_step = (t - start_) / kStepsPerToken;
    rs.scene_step = t;
    const size_t n = world.agents.size();
    rs.pose.resize(n);
    rs.velocity.resize(n);
    rs.alive.assign(n, 0);
    rs.type.resize(n);
    // The tokens the agents moved by last: what the hosted agents were given,
    // and for the planner-driven ego the token nearest to its last 0.5 s.
    const Agent& ego = world.agents[0];
    const int ego_type = token_type_index(ego.type);
    if (t > start_ && ego_type >= 0 && ego.valid[t] && ego.valid[t - kStepsPerToken])
      last_token_[0] = vocab_.nearest(ego_type, ego.states[t - kStepsPerToken].pose(), ego.states[t].pose());
    rs.last_token = last_token_;
    std::vector<uint8_t> control(n, 0);
    for (size_t i = 0; i < n; ++i)
      if (rs.place(i, world.agents[i], t)) control[i] = i > 0 && token_type_index(world.agents[i].type) >= 0;
    std::vector<int32_t> tokens(n, -1);
    std::vector<float> log_probs(n, 0.f);
    policy_.act(rs, control, seed_, &tokens, &log_probs);
    transition(vocab_, tokens, &rs, &substeps_);
    alive_ = rs.alive;
    for (size_t i = 1; i < n; ++i) last_token_[i] = control[i] ? tokens[i] : -1;
  }
  // Revealed one step at a time, so the planner never sees ahead.
  const int j = (t - start_) % kStepsPerToken;
  for (size_t i = 1; i < world.agents.size(); ++i) {
    world.agents[i].states[t + 1] = substeps_[i * kStepsPerToken + j];
    world.agents[i].valid[t + 1] = alive_[i];
  }
}

}  // namespace awm
