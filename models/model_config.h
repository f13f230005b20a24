// The network sizes of a token model as a config section (the `model:` keys),
// shared by the world model and the planner. No torch in this header.
#pragma once

namespace awm {

/// Network sizes (TokenModelOptions; the reference is Plan-R1's 128 / 8 / 6).
struct ModelConfig {
  int hidden = 128;
  int heads = 8;
  int blocks = 6;
  int max_agents = 32;
  int max_polygons = 256;
  int map_neighbours = 16;
  int agent_neighbours = 16;
  int temporal_window = 8;
  double map_radius = 30.0;
  double agent_radius = 60.0;
  bool ego_history = true;
  bool ego_tokens = true;
  bool lead_input = true;
  bool lane_input = true;
  double map_route_ahead = 0.0;

  template <class V>
  void visit(V& v) {
    v("hidden", hidden, "hidden size of every embedding and attention layer");
    v("heads", heads, "attention heads (hidden must be a multiple)");
    v("blocks", blocks, "interaction blocks (temporal + map + agent attention)");
    v("max_agents", max_agents, "agent slots per scene: the ego and its nearest agents");
    v("max_polygons", max_polygons, "map polygons per scene: the nearest to the ego");
    v("map_neighbours", map_neighbours, "polygons each agent step attends to");
    v("agent_neighbours", agent_neighbours, "agents each agent step attends to");
    v("temporal_window", temporal_window, "own past token steps each step attends to (itself included)");
    v("map_radius", map_radius, "map attention radius, m");
    v("agent_radius", agent_radius, "agent attention radius, m");
    v("ego_history", ego_history,
      "false: the ego (role 0) attends to its current step only, not its past token steps (PlanTF's remedy for a planner that copies its own history)");
    v("ego_tokens", ego_tokens,
      "false: the ego (role 0) is fed no motion token at any step (the token that brought it here is the strongest copy cue)");
    v("lead_input", lead_input,
      "every agent step is also fed the bumper gap to the nearest agent ahead in its path and the closing speed (models/token_model.h lead_agent_features)");
    v("lane_input", lane_input,
      "every agent step is also fed its place on its lane (lateral offset, heading error) and the lane's turn 10 m and 30 m ahead (scenario/signal_ahead.h LaneFrame)");
    v("map_route_ahead", map_route_ahead,
      "m: the max_polygons map polygons are the nearest to the ego and to its route this far ahead of it (the same in training and in the closed loop); 0: the nearest to the ego only. The checkpoint keeps it, and every policy reads its map so");
  }
};

/// Architecture limits, shared by the `model:` section's validation and the
/// checkpoint reader (meta entries beyond them are damage).
struct ModelLimits {
  static constexpr int kMaxHidden = 4096;
  static constexpr int kMaxHeads = 64;
  static constexpr int kMaxBlocks = 64;
  static constexpr int kMaxNeighbours = 1024;      ///< map_neighbours, agent_neighbours
  static constexpr int kMaxTemporalWindow = 1024;
  static constexpr double kMaxRadius = 1000.0;     ///< map_radius, agent_radius (m)
  static constexpr double kMaxRouteAhead = 5000.0; ///< map_route_ahead (m)
};

/// Throws std::invalid_argument naming the first `model.` key out of range
/// (ModelLimits; the same limits a checkpoint is read against).
void validate(const ModelConfig& model);

struct TokenModelOptions;
/// The TokenModel architecture `model` describes, over `vocab_size` tokens per type.
TokenModelOptions token_model_options(const ModelConfig& model, int vocab_size);

}  // namespace awm
