// WOSAC-style realism of generated trajectories (the Waymo Open Sim Agents
// Challenge's distribution matching, paper App. B.1): per vehicle and 0.1 s
// step, six features binned into histograms, compared with the logs' on the
// same scenes by the Jensen-Shannon divergence.
#pragma once

#include <array>
#include <functional>
#include <vector>

#include "scenario/map_index.h"
#include "scenario/scene.h"

namespace awm {

enum class RealismFeature : int {
  kSpeed = 0,         ///< m/s
  kAcceleration,      ///< change of speed over the last 0.5 s / 0.5 s, m/s^2
  kYawRate,           ///< change of heading over the last 0.5 s / 0.5 s, rad/s
  kNearestDistance,   ///< box-to-box distance to the nearest other agent, m (0: touching)
  kTimeToCollision,   ///< gap / closing speed to the nearest agent ahead in the vehicle's path, s (5: none)
  kLaneOffset,        ///< |lateral offset| from the best-matching lane centreline, m (5: no lane near)
};
constexpr int kNumRealismFeatures = 6;
const char* realism_feature_name(RealismFeature f);

/// Counts of a feature's values in equal bins over [lo, hi]; values outside
/// fall into the edge bins.
struct FeatureHistogram {
  double lo = 0.0, hi = 1.0;
  std::vector<double> counts;
  void add(double value, double weight = 1.0);
  double total() const;
};

/// One histogram per feature, with the bins every RealismHistograms shares.
struct RealismHistograms {
  std::array<FeatureHistogram, kNumRealismFeatures> features;
  RealismHistograms();
  void merge(const RealismHistograms& other);
};

/// Jensen-Shannon divergence of the normalised histograms, natural log: 0
/// for equal distributions, ln 2 for disjoint ones; 0 when either is empty.
double js_divergence(const FeatureHistogram& p, const FeatureHistogram& q);

/// Adds the features of vehicle `i` over steps 1..steps after the history
/// end: `state(j, k)` is agent j at step k (k = 0 the history end),
/// `present(j, k)` whether it is there. Acceleration and yaw rate start at
/// step 5. Every sample weighs `weight`.
void add_realism_features(const Scene& scene, const MapIndex& map, int i, int steps,
                          const std::function<AgentState(int, int)>& state,
                          const std::function<bool(int, int)>& present, double weight, RealismHistograms* out);

}  // namespace awm
