// A realism filter on sampled motion tokens (docs/models.md, stop 37): a
// token that takes a vehicle off the road, or into another agent's box, is
// drawn again from the rest of the policy's distribution. The world model's
// sampler applies it (SamplingOptions::feasibility); it is a property of the
// sampler, not of the network, and is off unless a config turns it on.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "rollout/token_rollout.h"

namespace awm {

struct FeasibilityOptions {
  /// Vehicles: reject a token whose box at a sub-step has a corner more than
  /// offroad_margin outside the drivable area, unless the vehicle is that
  /// far out already and the token does not take it further.
  bool keep_on_road = false;
  /// Reject a token whose box at a sub-step meets another agent's forecast
  /// box there (agents in contact at the step's start are not checked
  /// together).
  bool avoid_contact = false;
  double offroad_margin = 0.3;  ///< m, as the open-loop and nuPlan drivable-area checks
  bool any() const { return keep_on_road || avoid_contact; }

  template <class V>
  void visit(V& v) {
    v("keep_on_road", keep_on_road,
      "vehicles: redraw a token whose box (at any 0.1 s sub-step) has a corner more than offroad_margin outside the "
      "drivable area, unless it is that far out already and goes no further");
    v("avoid_contact", avoid_contact,
      "redraw a token whose box meets another agent's forecast box (constant velocity, or the token already "
      "drawn for it this step)");
    v("offroad_margin", offroad_margin, "metres outside the drivable area keep_on_road tolerates (0.3: as the metrics)");
  }
};

/// "road", "contact", "road + contact" or "none": the checks that are on.
std::string filter_name(const FeasibilityOptions& o);
/// Throws std::invalid_argument naming `<section>.offroad_margin` when out
/// of range.
void validate(const FeasibilityOptions& o, const std::string& section);

/// The checks of one token step of a rollout batch. Every slot is forecast
/// over the step's 0.5 s at constant velocity (standing, for agents without
/// tokens) until its own token is committed; from then on, its token's
/// poses. Slots decided earlier in a step are thus seen as they will move.
class TokenFeasibility {
 public:
  explicit TokenFeasibility(const TokenVocabulary& vocab) : vocab_(vocab) {}
  /// Starts step state.token_step of state.batch: forecasts every slot; maps
  /// from state.maps, or indexed here when the batch is new and the state
  /// has none.
  void begin_step(const RolloutState& state);
  /// Whether token `token` (of the slot's type vocabulary) passes the
  /// checks `options` asks for.
  bool feasible(size_t slot, int token, const FeasibilityOptions& options) const;
  /// The slot's token is decided: others are checked against its poses.
  void commit(size_t slot, int token);

 private:
  using Forecast = std::array<OrientedBox, kStepsPerToken>;  ///< boxes at the step's 5 sub-steps
  Forecast token_forecast(size_t slot, int token) const;
  static double worst_corner_outside(const OrientedBox& box, const MapIndex& map);

  const TokenVocabulary& vocab_;
  const RolloutState* state_ = nullptr;
  const RolloutBatch* batch_ = nullptr;
  MapIndexCache maps_;
  std::vector<const MapIndex*> map_of_;   ///< [B]
  std::vector<OrientedBox> now_;          ///< [B * N] boxes at the step's start
  std::vector<Forecast> forecast_;        ///< [B * N]
  /// [B * N] vehicles' worst corner distance outside the drivable area
  /// (capped) at the step's start, computed when keep_on_road first asks.
  mutable std::vector<double> outside_now_;
  static constexpr double kNotYet = -1.0;
};

}  // namespace awm
