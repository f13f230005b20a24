// Tensors for the token models from scenes (DESIGN.md 4.5): agents at
// token resolution from their tokenized logs, map polygons in their own
// frames. Plain loops over scene data here; the models see only tensors.
#pragma once

#include <array>
#include <map>
#include <memory>
#include <vector>

#include "models/model_config.h"
#include "models/token_model.h"
#include "rollout/motion_tokens.h"
#include "scenario/scene.h"
#include "scenario/signal_ahead.h"
#include "rollout/token_rollout.h"

namespace awm {

constexpr double kSignalReach = 60.0;  ///< m: signals further ahead are not an input
constexpr int kPolygonPoints = 10;  ///< K: points per map polygon (18 m of lane at 2 m spacing)

struct InputOptions {
  int max_agents = 32;   ///< N: the ego and the agents nearest to it at the history end
  int max_polygons = 256; ///< P: polygons nearest to the ego at the history end
  /// Training batches: the polygons nearest to the ego's whole logged path
  /// (every token step from the history end on) instead of to its position
  /// at the history end, so that its later steps still see the road.
  bool map_along_ego_path = false;
  /// > 0: the polygons nearest to the ego and to points of its route up to
  /// this many metres ahead of it (ModelConfig::map_route_ahead), at every
  /// step the map is read: training and closed loop alike, no log future.
  double map_route_ahead = 0.0;
  /// The role table as this policy sees it: false (the planner's view) maps
  /// every attacker to bg, so only the world model knows who attacks.
  bool sees_attackers = true;
  /// Training batches: tokenisation noise (TokenNoise); make_token_batch
  /// gives every slot its own stream of `token_noise.seed`.
  TokenNoise token_noise;
};

/// The model's agent and polygon budget from its config section.
inline InputOptions input_options(const ModelConfig& m) {
  InputOptions io;
  io.max_agents = m.max_agents;
  io.max_polygons = m.max_polygons;
  io.map_route_ahead = m.map_route_ahead;
  return io;
}

/// The planner's view of the inputs `io`: attackers look like bg.
inline InputOptions planner_view(InputOptions io) {
  io.sees_attackers = false;
  return io;
}

/// Teacher-forcing batch: inputs over every token step of the scenes
/// (T = num_steps / 5) and the next-token targets.
struct TokenBatch {
  ModelInputs inputs;
  torch::Tensor target;  ///< [B, N, T] int64: token from step t to t + 1, -1 where none
  torch::Tensor is_ego;  ///< [B, N] bool: slot 0 of each scene
};

/// Tokenizes every moving agent of each scene (static objects become map
/// polygons) and lays the batch out; roles are ego for slot 0, bg else.
TokenBatch make_token_batch(const std::vector<const Scene*>& scenes, const TokenVocabulary& vocab,
                            const InputOptions& options = {});

/// Row b of `batch` holds an expert-relabelled scene (awm dagger): the ego's
/// targets before token step `token_step` (its history end, where the
/// expert took over) are the planner's own motion and become -1, unscored.
void drop_ego_targets_before(TokenBatch* batch, int b, int token_step);

/// The map half of the inputs for one scene (static objects at `step`):
/// [P, K, 2] points, [P, 3] poses, [P] type / speed / route / valid, P =
/// options.max_polygons, the polygons nearest to the ego at `step` and, with
/// options.map_route_ahead > 0, to route_anchors of its pose there, or, with
/// `path_end` > step, to the nearest of its logged positions at token steps
/// from `step` to `path_end`.
void fill_map_inputs(const Scene& scene, int step, const InputOptions& options, int b, ModelInputs* inputs,
                     int path_end = -1);

/// Points every kRouteAnchorSpacing m along the centrelines of the scene's
/// route lanes (in route order), from the route point nearest to `from` up
/// to `ahead` metres on; empty without a route.
std::vector<Vec2> route_anchors(const Scene& scene, const Vec2& from, double ahead);
constexpr double kRouteAnchorSpacing = 5.0;

/// ModelInputs::agent_lane of one step: (1, lateral / 2 m, heading error,
/// turn near, turn far), zeros off lane.
std::array<float, kLaneFeatures> lane_features(const LaneFrame& lane);

/// Mean speed of every token (end displacement / 0.5 s), m/s:
/// [kNumTokenTypes, largest vocabulary] float, 0 past a type's size.
torch::Tensor token_speeds(const TokenVocabulary& vocab);

/// Empty inputs of the given sizes (zeros, nothing valid, every role bg).
ModelInputs allocate_inputs(int B, int N, int T, int P);

/// Writes the agent fields of allocated inputs, slot by slot: the one
/// layout every builder (training batches, rollout policies) uses.
class AgentFieldWriter {
 public:
  explicit AgentFieldWriter(ModelInputs* in);
  /// Slot (b, n) holds `agent` (its box and token type; static: type 0) with `role`.
  void slot(int b, int n, const Agent& agent, Role role);
  void role(int b, int n, Role role);
  /// Step t of slot (b, n) is valid, at `pose` with `speed`, reached by
  /// `token` (-1: none), facing `signal`, on `lane`.
  void step(int b, int n, int t, const Pose2& pose, double speed, int64_t token, const SignalAhead& signal,
            const LaneFrame& lane);
  /// Token steps [first, end) of `agent`'s tokenized log at indices 0, 1, ...
  /// (steps where the log is invalid stay invalid), the signals from
  /// `signals` (the route's when `ego`).
  void logged_steps(int b, int n, const Agent& agent, const TokenizedAgent& log, int first, int end,
                    const SignalLocator& signals, bool ego);

 private:
  at::TensorAccessor<float, 4> pose_;
  at::TensorAccessor<float, 3> speed_, size_;
  at::TensorAccessor<int64_t, 2> type_, role_;
  at::TensorAccessor<int64_t, 3> token_, signal_;
  at::TensorAccessor<float, 3> signal_distance_;
  at::TensorAccessor<float, 4> lane_;
  at::TensorAccessor<bool, 3> valid_;
};

/// The inputs token-model policies feed for the rollouts of one batch, and
/// the same inputs rebuilt from a finished rollout for training on it: the
/// map at the rollout start, each slot's logged history (every scene
/// tokenized once, however many rollouts play it) and the rolled-out steps.
/// At the first rolled-out step each slot carries the logged token that
/// ended there, as in the teacher-forced logs.
class RolloutInputs {
 public:
  RolloutInputs(const RolloutBatch& batch, const TokenVocabulary& vocab, const InputOptions& options);
  /// Map fields [B, P, ...] at `scene_step` (agent fields T = 1, empty).
  ModelInputs map(int scene_step) const;
  /// Logged token steps [first, end) of every slot, [B, N, end - first].
  ModelInputs history(int first, int end) const;
  /// The T = 1 agent fields of the rollout state (token step s.token_step).
  ModelInputs state(const RolloutState& s) const;
  /// Map, the logged steps within `reach` token steps of the rollout start
  /// and the record's T rolled-out steps, [B, N, H + T]: a causal forward
  /// pass gives at step H + t the logits the policy sampled token t from.
  /// Returns H through `history_steps`.
  ModelInputs record(const RolloutRecord& record, int reach, int* history_steps) const;

 private:
  const std::vector<TokenizedAgent>& logs(int b) const;
  const SignalLocator& signals(int b) const;
  /// The logged token that ended at the rollout start (-1: none).
  int32_t entry_token(int b, int n) const;
  /// Box, type and role of every slot.
  void write_slots(AgentFieldWriter* writer) const;
  /// write_slots, then logged token steps [first, end) at indices 0, 1, ...
  void write_history(int first, int end, AgentFieldWriter* writer) const;
  void fill_map(int scene_step, ModelInputs* in) const;

  const RolloutBatch& batch_;
  const TokenVocabulary& vocab_;
  InputOptions options_;
  mutable std::map<const Scene*, std::vector<TokenizedAgent>> logs_;
  mutable std::map<const Scene*, std::unique_ptr<SignalLocator>> signals_;
};

}  // namespace awm
