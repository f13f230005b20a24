// The common rollout interface at token resolution (DESIGN.md 4.3, paper
// Eq. 1 and App. B.1): policies emit motion tokens for the agents they
// control, the deterministic transition Gamma composes them onto the poses,
// and rollout() merges ego and world actions by control mask into a
// time-stacked record. Batched over [B rollouts, N agent slots]; the random
// numbers are common across branches (role tables) of the same sample.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <vector>

#include "scenario/map_index.h"
#include "rollout/motion_tokens.h"
#include "scenario/scene.h"

namespace awm {

/// Agent roles of the paper's role-conditioned world model.
enum class Role : uint8_t { kEgo = 0, kBackground = 1, kAttacker = 2 };

/// B rollouts over N agent slots: rollout b plays scene scenes[b] (agent i
/// of the scene in slot i; slots beyond its agents are padding) with the
/// role table roles[b * N + i]. Rollouts with the same (scene, sample) are
/// branches: they draw the same random numbers.
struct RolloutBatch {
  int B = 0;
  int N = 0;
  std::vector<const Scene*> scenes;  ///< [B]
  std::vector<int> sample;           ///< [B] sample index within a GRPO group
  std::vector<int> branch;           ///< [B] which role table of its (scene, sample) the rollout plays
  std::vector<Role> roles;           ///< [B * N]

  /// One rollout per (scene, sample, role table) in that order, N = the most
  /// agents of any scene; roles default to ego for agent 0, background else.
  static RolloutBatch make(const std::vector<const Scene*>& scenes, int samples,
                           const std::vector<std::vector<Role>>& role_tables = {});

  /// One rollout of a scene under one role table: Stage A's factual
  /// coalition and its counterfactuals, each scene its own.
  struct Branch {
    const Scene* scene = nullptr;
    int sample = 0;
    int branch = 0;
    std::vector<Role> roles;  ///< per scene agent; missing entries: ego for agent 0, bg else
  };
  /// The rollouts `branches` in their order, N = the most agents of any scene.
  static RolloutBatch from_branches(const std::vector<Branch>& branches);
};

/// Map indices owned by their user, one per distinct scene.
using MapIndexCache = std::map<const Scene*, std::unique_ptr<MapIndex>>;

/// [B] the map index of each rollout's scene: `given` when it holds one per
/// rollout (RolloutState::maps), else indices built into `own` (cleared
/// first: scene pointers may be reused between batches).
std::vector<const MapIndex*> map_indices(const RolloutBatch& batch, const std::vector<const MapIndex*>& given,
                                         MapIndexCache* own);

/// The state at token step t (scene step start + 5 t), [B * N] each.
struct RolloutState {
  const RolloutBatch* batch = nullptr;
  int token_step = 0;
  int scene_step = 0;
  std::vector<Pose2> pose;
  std::vector<Vec2> velocity;
  std::vector<uint8_t> alive;         ///< slot holds an agent valid at the start
  std::vector<AgentType> type;
  std::vector<int32_t> last_token;    ///< -1 before the first step
  /// [B] the scenes' map indices when the caller has them (rollout() does;
  /// empty otherwise): policies and the realism filter read these instead
  /// of indexing the maps again.
  std::vector<const MapIndex*> maps;

  /// Puts agent `a` at scene step `step` into `slot`: its type, and when it
  /// is valid there its pose and velocity, alive. Returns whether it is.
  bool place(size_t slot, const Agent& a, int step);
};

/// Uniform in [0, 1): a pure function of its arguments (common random numbers).
double crn_uniform(uint64_t seed, uint64_t scene_seed, int agent, int token_step, int sample);

/// Samples a token from `logits` [K]: greedy (argmax), or softmax at
/// `temperature` restricted to the top_k largest (top_k <= 0: all), by
/// inverse CDF at uniform u. Writes the log-probability under that
/// distribution.
int sample_token(const float* logits, int K, double temperature, int top_k, bool greedy, double u, double* log_prob);

/// sample_token under a feasibility predicate (TokenFeasibility): the
/// plain pick (at u) when it passes; else a draw at u_redraw from the same
/// distribution restricted to the tokens that pass (greedy: the most likely
/// of them); when none of the top_k passes, the most likely token of the
/// whole vocabulary that passes (a draw from the vocabulary's low-mass tail
/// moves agents erratically: docs/models.md, stop 37); when no token passes,
/// the plain pick. The log-probability written is the pick's under the
/// unfiltered distribution it was taken from (the top k, or the whole
/// vocabulary at that temperature).
int sample_feasible_token(const float* logits, int K, double temperature, int top_k, bool greedy, double u,
                          double u_redraw, const std::function<bool(int)>& feasible, double* log_prob);

/// A standing token moves its agent less than this in its 0.5 s.
constexpr double kStandingDisplacement = 0.1;
/// stands[k] = 1 for the standing tokens of `tokens` (end displacement
/// below kStandingDisplacement).
std::vector<uint8_t> standing_tokens(const std::vector<MotionToken>& tokens);

/// Greedy decoding that decides standing by the horizon's most likely event
/// (SamplingOptions::departure_horizon): the argmax of `logits` [K], unless
/// it is a standing token (stands[k]) and the chance of standing through
/// the next `horizon` token steps, p_stand^horizon (p_stand the softmax mass
/// of the standing tokens, taken as a constant per-step hazard), is below
/// 1/2: then the most likely moving token. Writes the log-probability of the
/// pick under the full softmax.
int departing_greedy_token(const float* logits, int K, const uint8_t* stands, int horizon, double* log_prob);

/// A policy emits tokens for the slots it controls.
class TokenPolicy {
 public:
  virtual ~TokenPolicy() = default;
  /// For every slot s with control[s]: tokens[s] (an index into the
  /// vocabulary of the slot's type) and log_probs[s].
  virtual void act(const RolloutState& state, const std::vector<uint8_t>& control, uint64_t seed,
                   std::vector<int32_t>* tokens, std::vector<float>* log_probs) = 0;
};

/// Replays the log: the token nearest to the logged pose 0.5 s ahead,
/// matched from the current (rolled-out) pose.
class LogReplayTokenPolicy : public TokenPolicy {
 public:
  explicit LogReplayTokenPolicy(const TokenVocabulary& vocab) : vocab_(vocab) {}
  void act(const RolloutState& state, const std::vector<uint8_t>& control, uint64_t seed,
           std::vector<int32_t>* tokens, std::vector<float>* log_probs) override;

 private:
  const TokenVocabulary& vocab_;
};

/// Keeps the current velocity: the token nearest to constant-velocity motion.
class ConstantVelocityTokenPolicy : public TokenPolicy {
 public:
  explicit ConstantVelocityTokenPolicy(const TokenVocabulary& vocab) : vocab_(vocab) {}
  void act(const RolloutState& state, const std::vector<uint8_t>& control, uint64_t seed,
           std::vector<int32_t>* tokens, std::vector<float>* log_probs) override;

 private:
  const TokenVocabulary& vocab_;
};

/// IDM along the current lane (and its first successor): the leader is the
/// nearest rolled-out agent ahead within the lane corridor; the token is the
/// one nearest to the pose the IDM motion reaches in 0.5 s. Agents off every
/// lane keep their velocity.
class IdmTokenPolicy : public TokenPolicy {
 public:
  explicit IdmTokenPolicy(const TokenVocabulary& vocab) : vocab_(vocab) {}
  void act(const RolloutState& state, const std::vector<uint8_t>& control, uint64_t seed,
           std::vector<int32_t>* tokens, std::vector<float>* log_probs) override;

 private:
  const TokenVocabulary& vocab_;
};

/// Gamma: composes tokens [B*N] onto the poses (SE(2)), fills the 5 sub-steps
/// [B*N*5] and derives velocities from consecutive poses. Slots that are not
/// alive or hold token -1 stay put.
void transition(const TokenVocabulary& vocab, const std::vector<int32_t>& tokens, RolloutState* state,
                std::vector<AgentState>* substeps);

/// Time-stacked result of rollout().
struct RolloutRecord {
  int B = 0, N = 0, T = 0;             ///< T tokens, 5 T + 1 states
  std::vector<int> branch;             ///< [B] the batch's branch index of each rollout
  std::vector<AgentState> states;      ///< [B, N, 5T + 1]
  std::vector<int32_t> tokens;         ///< [B, N, T]
  std::vector<float> log_probs;        ///< [B, N, T]
  std::vector<uint8_t> alive;          ///< [B, N] present at the start
  std::vector<uint8_t> present;        ///< [B, N, T] still in the scene at the end of token t
  std::vector<float> ego_collision;    ///< [B, T] 1 when the ego box overlaps an agent during token t
  std::vector<float> ego_at_fault;     ///< [B, T] 1 when such a contact is the ego's fault (nuPlan's classification)
  std::vector<float> ego_offroad;      ///< [B, T] 1 when an ego corner leaves the drivable area (0.3 m)
  std::vector<float> ego_progress;     ///< [B, T] ego displacement along its heading, m

  const AgentState& state(int b, int i, int k) const { return states[(size_t(b) * N + i) * (5 * T + 1) + k]; }
  /// The ego's (slot 0) tokens, [B, T] (-1 where it had none).
  std::vector<int64_t> ego_tokens() const;
};

/// One rollout of a record: rollout `b` of `*record`.
struct RolloutPick {
  const RolloutRecord* record = nullptr;
  int b = 0;
};
/// The picked rollouts as one record of B = picks.size() rollouts over N
/// slots (all picks of one T): slot i of each pick in slot i, slots the pick
/// lacks padded (not alive, token -1). Throws std::invalid_argument when the
/// picks' T differ or a dropped slot (i >= N) holds an agent.
RolloutRecord gather_rollouts(const std::vector<RolloutPick>& picks, int N);

/// Rollout b of `record` as a scene (for scene files and scripts/render.py):
/// its scene's log up to the history end, then the rolled-out 10 Hz states
/// of every slot; the log ends with the rollout.
Scene record_scene(const RolloutBatch& batch, const RolloutRecord& record, int b);

/// Rolls B rollouts for T tokens from each scene's history end: the ego
/// policy controls the slots whose role is kEgo, the world policy the rest.
RolloutRecord rollout(const RolloutBatch& batch, const TokenVocabulary& vocab, TokenPolicy& ego_policy,
                      TokenPolicy& world_policy, int num_tokens, uint64_t seed);

}  // namespace awm
