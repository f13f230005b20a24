#include "rollout/token_feasibility.h"

#include <algorithm>
#include <sstream>
#include <stdexcept>

namespace awm {

namespace {

constexpr double kOutsideCap = 5.0;  // m: distances outside the drivable area are measured up to this
constexpr double kSubstepDt = 0.1;

bool overlap(const OrientedBox& a, const OrientedBox& b) {
  const double rr = a.radius() + b.radius();
  return (a.center - b.center).squared_norm() <= rr * rr && boxes_overlap(a, b);
}

}  // namespace

std::string filter_name(const FeasibilityOptions& o) {
  if (o.keep_on_road && o.avoid_contact) return "road + contact";
  return o.keep_on_road ? "road" : o.avoid_contact ? "contact" : "none";
}

void validate(const FeasibilityOptions& o, const std::string& section) {
  if (!(o.offroad_margin >= 0.0 && o.offroad_margin <= 5.0))
    throw std::invalid_argument(section + ".offroad_margin must be in [0, 5] m, got " +
                                (std::ostringstream() << o.offroad_margin).str());
}

void TokenFeasibility::begin_step(const RolloutState& state) {
  const RolloutBatch& rb = *state.batch;
  const bool given = state.maps.size() == size_t(rb.B);  // the rollout's own indices
  if (given || batch_ != state.batch || state.token_step == 0) {
    map_of_ = map_indices(rb, state.maps, &maps_);
    batch_ = given ? nullptr : state.batch;  // indexed here: kept while the batch lasts
  }
  state_ = &state;
  const size_t slots = size_t(rb.B) * rb.N;
  now_.assign(slots, {});
  forecast_.assign(slots, {});
  outside_now_.assign(slots, kNotYet);
  for (int b = 0; b < rb.B; ++b) {
    const Scene& scene = *rb.scenes[b];
    for (int n = 0; n < rb.N && n < static_cast<int>(scene.agents.size()); ++n) {
      const size_t s = size_t(b) * rb.N + n;
      if (!state.alive[s]) continue;
      const Agent& a = scene.agents[n];
      const Pose2& p = state.pose[s];
      now_[s] = {p.position(), p.heading, a.length, a.width};
      const bool moves = token_type_index(state.type[s]) >= 0;
      const Vec2 v = moves ? state.velocity[s] : Vec2{0.0, 0.0};
      for (int j = 0; j < kStepsPerToken; ++j)
        forecast_[s][j] = {p.position() + v * (kSubstepDt * (j + 1)), p.heading, a.length, a.width};
    }
  }
}

double TokenFeasibility::worst_corner_outside(const OrientedBox& box, const MapIndex& map) {
  Vec2 c[4];
  box.corners(c);
  double worst = 0.0;
  for (const Vec2& p : c) worst = std::max(worst, map.distance_outside_drivable(p, kOutsideCap));
  return worst;
}

TokenFeasibility::Forecast TokenFeasibility::token_forecast(size_t slot, int token) const {
  const int type = token_type_index(state_->type[slot]);
  const MotionToken& tok = vocab_.tokens[type].at(token);
  const Pose2& p = state_->pose[slot];
  const OrientedBox& now = now_[slot];
  Forecast f;
  for (int j = 0; j < kStepsPerToken; ++j) {
    const Pose2 q = p.compose(tok.poses[j]);
    f[j] = {q.position(), q.heading, now.length, now.width};
  }
  return f;
}

bool TokenFeasibility::feasible(size_t slot, int token, const FeasibilityOptions& options) const {
  if (!options.any() || token_type_index(state_->type[slot]) < 0) return true;
  const RolloutBatch& rb = *state_->batch;
  const int b = static_cast<int>(slot / rb.N);
  const Forecast f = token_forecast(slot, token);
  if (options.keep_on_road && state_->type[slot] == AgentType::kVehicle) {
    const MapIndex& map = *map_of_[b];
    if (outside_now_[slot] == kNotYet) outside_now_[slot] = worst_corner_outside(now_[slot], map);
    const double allowed = std::max(options.offroad_margin, outside_now_[slot]);
    for (const OrientedBox& box : f)
      if (worst_corner_outside(box, map) > allowed) return false;
  }
  if (options.avoid_contact) {
    const int agents = std::min<int>(rb.N, static_cast<int>(rb.scenes[b]->agents.size()));
    for (int j = 0; j < agents; ++j) {
      const size_t o = size_t(b) * rb.N + j;
      if (o == slot || !state_->alive[o] || overlap(now_[slot], now_[o])) continue;
      for (int k = 0; k < kStepsPerToken; ++k)
        if (overlap(f[k], forecast_[o][k])) return false;
    }
  }
  return true;
}

void TokenFeasibility::commit(size_t slot, int token) {
  if (token < 0 || token_type_index(state_->type[slot]) < 0) return;
  forecast_[slot] = token_forecast(slot, token);
}

}  // namespace awm
