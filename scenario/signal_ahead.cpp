#include "scenario/signal_ahead.h"

#include <algorithm>
#include <cmath>

namespace awm {

SignalLocator::SignalLocator(const Scene& scene, double reach)
    : scene_(scene), index_(scene.map), reach_(reach), light_of_lane_(scene.map.lanes.size(), -1),
      on_route_(scene.map.lanes.size(), 0) {
  for (size_t k = 0; k < scene.traffic_lights.size(); ++k) {
    const int lane = scene.traffic_lights[k].lane;
    if (lane >= 0 && lane < static_cast<int>(light_of_lane_.size())) light_of_lane_[lane] = static_cast<int>(k);
  }
  for (const int32_t l : scene.route)
    if (l >= 0 && l < static_cast<int>(on_route_.size())) on_route_[l] = 1;
  for (const Lane& lane : scene.map.lanes) {
    const auto& c = lane.centerline;
    double len = 0.0;
    for (size_t i = 1; i < c.size(); ++i) len += std::hypot(c[i].x - c[i - 1].x, c[i].y - c[i - 1].y);
    length_.push_back(len);
    double turn = 0.0;
    if (c.size() >= 2) {
      const double first = std::atan2(c[1].y - c[0].y, c[1].x - c[0].x);
      const size_t n = c.size();
      const double last = std::atan2(c[n - 1].y - c[n - 2].y, c[n - 1].x - c[n - 2].x);
      turn = std::abs(wrap_angle(last - first));
    }
    turn_.push_back(turn);
  }
}

int SignalLocator::next_lane(int lane, bool follow_route, bool signalised_only) const {
  int best = -1;
  for (const int32_t s : scene_.map.lanes[lane].successors) {
    if (s < 0 || s >= static_cast<int>(length_.size())) continue;
    if (signalised_only && light_of_lane_[s] < 0) continue;
    if (follow_route && on_route_[s]) return s;
    if (best < 0 || turn_[s] < turn_[best]) best = s;
  }
  return best;
}

SignalAhead SignalLocator::at(const Pose2& pose, int step, bool follow_route) const {
  if (scene_.traffic_lights.empty()) return {};
  const LaneMatch m = index_.locate(pose);
  if (m.lane < 0) return {};
  auto status_of = [&](int lane) {
    const std::vector<uint8_t>& status = scene_.traffic_lights[light_of_lane_[lane]].status;
    if (status.empty()) return 1 + static_cast<int>(TrafficLightStatus::kUnknown);
    return 1 + static_cast<int>(status[std::clamp<size_t>(step < 0 ? 0 : step, 0, status.size() - 1)]);
  };
  if (light_of_lane_[m.lane] >= 0) return m.s <= 1.0 ? SignalAhead{status_of(m.lane), 0.0} : SignalAhead{};
  int lane = m.lane;
  double distance = std::max(0.0, length_[lane] - m.s);
  for (int depth = 0; depth < 4 && distance <= reach_; ++depth) {
    const int signalised = next_lane(lane, follow_route, true);
    if (signalised >= 0) return {status_of(signalised), distance};
    lane = next_lane(lane, follow_route, false);
    if (lane < 0) break;
    distance += length_[lane];
  }
  return {};
}

}  // namespace awm
