#include "sim/realism.h"

#include <algorithm>
#include <cmath>

namespace awm {

namespace {

constexpr double kTtcCap = 5.0, kOffsetCap = 5.0, kDistanceCap = 30.0;
constexpr int kLookback = 5;  // 0.5 s at 10 Hz

FeatureHistogram bins(double lo, double hi, int n) {
  FeatureHistogram h;
  h.lo = lo;
  h.hi = hi;
  h.counts.assign(n, 0.0);
  return h;
}

}  // namespace

const char* realism_feature_name(RealismFeature f) {
  switch (f) {
    case RealismFeature::kSpeed: return "speed";
    case RealismFeature::kAcceleration: return "accel";
    case RealismFeature::kYawRate: return "yaw_rate";
    case RealismFeature::kNearestDistance: return "nearest";
    case RealismFeature::kTimeToCollision: return "ttc";
    case RealismFeature::kLaneOffset: return "lane_offset";
  }
  return "invalid";
}

void FeatureHistogram::add(double value, double weight) {
  if (!std::isfinite(value) || counts.empty()) return;
  const int n = static_cast<int>(counts.size());
  const int k = std::clamp(static_cast<int>(std::floor((value - lo) / (hi - lo) * n)), 0, n - 1);
  counts[k] += weight;
}

double FeatureHistogram::total() const {
  double t = 0.0;
  for (double c : counts) t += c;
  return t;
}

RealismHistograms::RealismHistograms()
    : features{bins(0.0, 40.0, 40), bins(-8.0, 8.0, 32), bins(-1.0, 1.0, 40),
               bins(0.0, kDistanceCap, 30), bins(0.0, kTtcCap, 20), bins(0.0, kOffsetCap, 20)} {}

void RealismHistograms::merge(const RealismHistograms& o) {
  for (int f = 0; f < kNumRealismFeatures; ++f)
    for (size_t k = 0; k < features[f].counts.size(); ++k) features[f].counts[k] += o.features[f].counts[k];
}

double js_divergence(const FeatureHistogram& p, const FeatureHistogram& q) {
  const double tp = p.total(), tq = q.total();
  if (tp <= 0.0 || tq <= 0.0 || p.counts.size() != q.counts.size()) return 0.0;
  double d = 0.0;
  for (size_t k = 0; k < p.counts.size(); ++k) {
    const double a = p.counts[k] / tp, b = q.counts[k] / tq, m = 0.5 * (a + b);
    if (a > 0.0) d += 0.5 * a * std::log(a / m);
    if (b > 0.0) d += 0.5 * b * std::log(b / m);
  }
  return d;
}

void add_realism_features(const Scene& scene, const MapIndex& map, int i, int steps,
                          const std::function<AgentState(int, int)>& state,
                          const std::function<bool(int, int)>& present, double weight, RealismHistograms* out) {
  auto& F = out->features;
  const Agent& a = scene.agents[i];
  const int n = static_cast<int>(scene.agents.size());
  for (int k = 1; k <= steps; ++k) {
    if (!present(i, k)) continue;
    const AgentState s = state(i, k);
    const double v = s.speed();
    F[int(RealismFeature::kSpeed)].add(v, weight);
    if (k >= kLookback && present(i, k - kLookback)) {
      const AgentState before = state(i, k - kLookback);
      const double dt = kLookback * scene.dt;
      F[int(RealismFeature::kAcceleration)].add((v - before.speed()) / dt, weight);
      F[int(RealismFeature::kYawRate)].add(wrap_angle(s.heading - before.heading) / dt, weight);
    }
    const Pose2 pose = s.pose();
    const OrientedBox box{{s.x, s.y}, s.heading, a.length, a.width};
    double nearest = kDistanceCap, ttc = kTtcCap;
    for (int j = 0; j < n; ++j) {
      if (j == i || !present(j, k)) continue;
      const AgentState o = state(j, k);
      const Agent& other = scene.agents[j];
      const OrientedBox ob{{o.x, o.y}, o.heading, other.length, other.width};
      const double centres = (box.center - ob.center).norm();
      if (centres - box.radius() - ob.radius() < nearest) nearest = std::min(nearest, box_distance(box, ob));
      // In the path ahead: centre in front, laterally within the two half widths.
      const Vec2 rel = pose.inverse_transform(ob.center);
      if (rel.x <= 0.0 || std::abs(rel.y) > 0.5 * (a.width + other.width)) continue;
      const double closing = v - Vec2(o.vx, o.vy).dot(unit_from_angle(s.heading));
      const double gap = std::max(0.0, rel.x - 0.5 * (a.length + other.length));
      if (closing > 1e-6) ttc = std::min(ttc, gap / closing);
    }
    F[int(RealismFeature::kNearestDistance)].add(nearest, weight);
    F[int(RealismFeature::kTimeToCollision)].add(ttc, weight);
    const LaneMatch m = map.locate(pose);
    F[int(RealismFeature::kLaneOffset)].add(m.lane >= 0 ? std::abs(m.lateral) : kOffsetCap, weight);
  }
}

}  // namespace awm
