#include "scenario/signal_ahead.h"

#include <algorithm>
#include <cmath>

namespace awm {

SignalLocator::SignalLocator(const Scene& scene, double reach)
    : scene_(scene),
      index_(scene.map),
      has_signals_(!scene.traffic_lights.empty()),
      reach_(reach),
      light_of_lane_(scene.map.lanes.size(), -1),
      on_route_(scene.map.lanes.size(), 0) {
  for (size_t k = 0; k < scene.traffic_lights.size(); ++k) {
    const int lane = scene.traffic_lights[k].lane;
    if (lane >= 0 && lane < static_cast<int>(light_of_lane_.size())) light_of_lane_[lane] = static_cast<int>(k);
  }
  for (const int32_t l : scene.route)
    if (l >= 0 && l < static_cast<int>(on_route_.size())) on_route_[l] = 1;
  for (const Polyline& c : index_.centerlines())
    turn_.push_back(c.size() >= 2 ? std::abs(wrap_angle(c.segment_heading(int(c.size()) - 2) - c.segment_heading(0))) : 0.0);
}

int SignalLocator::next_lane(int lane, bool follow_route, bool signalised_only) const {
  int best = -1;
  for (const int32_t s : scene_.map.lanes[lane].successors) {
    if (s < 0 || s >= static_cast<int>(turn_.size())) continue;
    if (signalised_only && light_of_lane_[s] < 0) continue;
    if (follow_route && on_route_[s]) return s;
    if (best < 0 || turn_[s] < turn_[best]) best = s;
  }
  return best;
}

SignalAhead SignalLocator::at(const Pose2& pose, int step, bool follow_route) const {
  if (!has_signals_) return {};
  return signal_on(index_.locate(pose), step, follow_route);
}

LaneFrame SignalLocator::lane_at(const Pose2& pose, bool follow_route) const {
  return frame_on(index_.locate(pose), pose, follow_route);
}

std::pair<SignalAhead, LaneFrame> SignalLocator::read(const Pose2& pose, int step, bool follow_route) const {
  const LaneMatch m = index_.locate(pose);
  return {has_signals_ ? signal_on(m, step, follow_route) : SignalAhead{}, frame_on(m, pose, follow_route)};
}

SignalAhead SignalLocator::signal_on(const LaneMatch& m, int step, bool follow_route) const {
  if (m.lane < 0) return {};
  auto status_of = [&](int lane) {
    const std::vector<uint8_t>& status = scene_.traffic_lights[light_of_lane_[lane]].status;
    if (status.empty()) return 1 + static_cast<int>(TrafficLightStatus::kUnknown);
    return 1 + static_cast<int>(status[std::clamp<size_t>(step < 0 ? 0 : step, 0, status.size() - 1)]);
  };
  if (light_of_lane_[m.lane] >= 0) return m.s <= 1.0 ? SignalAhead{status_of(m.lane), 0.0} : SignalAhead{};
  int lane = m.lane;
  double distance = std::max(0.0, index_.centerlines()[lane].length() - m.s);
  for (int depth = 0; depth < 4 && distance <= reach_; ++depth) {
    const int signalised = next_lane(lane, follow_route, true);
    if (signalised >= 0) return {status_of(signalised), distance};
    lane = next_lane(lane, follow_route, false);
    if (lane < 0) break;
    distance += index_.centerlines()[lane].length();
  }
  return {};
}

double SignalLocator::heading_ahead(int lane, double s, double ahead, bool follow_route) const {
  double target = s + ahead;
  for (int depth = 0; depth < 4; ++depth) {
    const Polyline& c = index_.centerlines()[lane];
    const int next = target > c.length() ? next_lane(lane, follow_route, false) : -1;
    if (next < 0) return c.heading_at(target);
    target -= c.length();
    lane = next;
  }
  return index_.centerlines()[lane].heading_at(target);
}

LaneFrame SignalLocator::frame_on(const LaneMatch& m, const Pose2& pose, bool follow_route) const {
  if (m.lane < 0) return {};
  return {true, m.lateral, m.heading_error,
          wrap_angle(heading_ahead(m.lane, m.s, kLaneTurnNear, follow_route) - pose.heading),
          wrap_angle(heading_ahead(m.lane, m.s, kLaneTurnFar, follow_route) - pose.heading)};
}

}  // namespace awm
