// Open-loop quality of a world policy (paper App. B.1 validation): 8 s
// token rollouts of every agent from the history end, compared with the
// logs, and the realism of what it generates.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "rollout/token_rollout.h"
#include "sim/realism.h"

namespace awm {

/// Where a vehicle first leaves the drivable area: its centre near a lane
/// (within half its width + 2 m), near a lane connector, or near none.
enum class OffroadPlace : uint8_t { kNone = 0, kRoadEdge = 1, kJunction = 2, kAwayFromLanes = 3 };
const char* offroad_place_name(OffroadPlace p);

struct OpenLoopFigures {
  double min_ade = 0.0;         ///< m, mean over vehicles of the best sample's ADE over 8 s
  double min_fde = 0.0;         ///< m, the same at 8 s
  double collision_rate = 0.0;  ///< vehicles whose box meets another agent's at some step (mean over samples)
  double offroad_rate = 0.0;    ///< vehicles with a corner > 0.3 m outside the drivable area at some step
  /// collision_rate split by the type of the first agent hit (AgentType).
  std::array<double, kNumAgentTypes> collision_with = {};
  /// offroad_rate split by where the vehicle first left (OffroadPlace; [0] unused).
  std::array<double, 4> offroad_at = {};
  /// WOSAC-style feature histograms of the scored vehicles over 8 s (every
  /// sample weighs 1 / samples), to compare with the log's by js_divergence.
  RealismHistograms realism;
  int vehicles = 0;             ///< scored vehicles: moving (> 1 m/s) at the history end, valid for 8 s
  int samples = 0;
};

/// `policy` drives every agent for 16 tokens, `samples` rollouts per scene
/// (common random numbers by sample index, seed `seed`).
OpenLoopFigures evaluate_open_loop(TokenPolicy& policy, const TokenVocabulary& vocab,
                                   const std::vector<const Scene*>& scenes, int samples, uint64_t seed);

/// js_divergence of each realism feature between two sets of figures.
std::array<double, kNumRealismFeatures> realism_divergence(const OpenLoopFigures& a, const OpenLoopFigures& b);

/// The same rates of the logged vehicles themselves (minADE / minFDE 0):
/// what a realistic world model should reproduce.
OpenLoopFigures evaluate_logged_open_loop(const std::vector<const Scene*>& scenes);

/// A policy of the open-loop table, under `name` in the printed table and
/// `event` in the metrics.
struct OpenLoopPolicy {
  std::string name, event;
  TokenPolicy* policy = nullptr;
  int samples = 6;
};

/// What `awm pretrain` and `awm eval-world` report on the same scenes: each
/// policy's figures, constant velocity's, the log's own, the log replayed
/// through the vocabulary (the quantisation's floor), and the log's even
/// and odd scenes (whose realism divergence is the floor sampling gives).
struct OpenLoopTable {
  std::vector<std::pair<OpenLoopPolicy, OpenLoopFigures>> models;  ///< the policies, then constant velocity
  OpenLoopFigures logged, logged_tokens, logged_even, logged_odd;
};
OpenLoopTable open_loop_table(const std::vector<OpenLoopPolicy>& policies, const TokenVocabulary& vocab,
                              const std::vector<const Scene*>& scenes, uint64_t seed);
/// The table's rates and realism divergences as printed lines.
std::vector<std::string> open_loop_table_lines(const OpenLoopTable& table);
/// The table as metrics events: one per row (the policies' events,
/// constant_velocity, logged, logged_tokens) and one realism_<event> of
/// Jensen-Shannon divergences per model row, realism_log_halves last.
std::vector<std::pair<std::string, std::vector<std::pair<std::string, double>>>> open_loop_table_metrics(
    const OpenLoopTable& table);

}  // namespace awm
