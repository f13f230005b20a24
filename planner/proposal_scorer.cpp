#include "planner/proposal_scorer.h"

#include <algorithm>
#include <cmath>

#include "scenario/comfort.h"
#include "sim/nuplan_metrics.h"

namespace awm {

namespace {

// Constant-speed forecasts of the other agents: along their lane (and its
// first successor) when they drive on one in its direction, else straight
// at constant velocity. Straight-line extrapolation on curved roads would
// sweep oncoming traffic into the ego's lane.
class Forecasts {
 public:
  /// Agents that cannot come within `reach` metres plus their own travel
  /// over `horizon` seconds of `ego` are left out (relevant() is false).
  /// With `braking`, an agent whose speed fell by more than 0.5 m/s^2 over
  /// the last 0.5 s is forecast braking on at that rate to a stop.
  Forecasts(const Scene& world, const MapIndex& map, int now, const Vec2& ego, double reach, double horizon,
            bool braking)
      : world_(world), now_(now) {
    paths_.resize(world.agents.size());
    relevant_.assign(world.agents.size(), 0);
    decel_.assign(world.agents.size(), 0.0);
    const int back = std::min(now, 5);
    for (size_t j = 1; j < world.agents.size(); ++j) {
      const Agent& a = world.agents[j];
      if (!a.valid[now]) continue;
      const AgentState& s = a.states[now];
      if (braking && back > 0 && a.valid[now - back]) {
        const double accel = (s.speed() - a.states[now - back].speed()) / (back * world.dt);
        if (accel < -0.5) decel_[j] = -accel;
      }
      const double r = reach + s.speed() * horizon + 0.5 * std::hypot(a.length, a.width);
      relevant_[j] = (Vec2(s.x, s.y) - ego).squared_norm() <= r * r;
      if (!relevant_[j] || a.type == AgentType::kPedestrian || s.speed() < 0.5) continue;
      const LaneMatch m = map.locate(a.states[now].pose(), 0.0);
      if (m.lane < 0 || std::abs(m.heading_error) > 0.5) continue;
      Polyline path = map.path_ahead({a.states[now].x, a.states[now].y}, m);
      if (path.size() >= 2) paths_[j] = std::move(path);
    }
  }
  /// Boxes at tau = k * step for k = 1 .. count, computed once and shared by
  /// every proposal: boxes()[j][k - 1].
  void precompute(double step, int count) {
    step_ = step;
    boxes_.assign(world_.agents.size(), {});
    for (size_t j = 1; j < world_.agents.size(); ++j) {
      if (!relevant_[j]) continue;
      boxes_[j].reserve(count);
      for (int k = 1; k <= count; ++k) boxes_[j].push_back(at(j, k * step));
    }
  }
  /// The precomputed box nearest to tau.
  const OrientedBox& cached(size_t j, double tau) const {
    const int k = std::clamp(static_cast<int>(std::lround(tau / step_)), 1, static_cast<int>(boxes_[j].size()));
    return boxes_[j][k - 1];
  }
  OrientedBox at(size_t j, double tau) const {
    const Agent& a = world_.agents[j];
    const AgentState& s = a.states[now_];
    const Polyline& path = paths_[j];
    const double v = s.speed(), b = decel_[j];
    const double d = b > 0.0 ? (tau < v / b ? v * tau - 0.5 * b * tau * tau : 0.5 * v * v / b) : v * tau;
    if (path.size() >= 2 && d < path.length()) {
      const Pose2 p = path.pose_at(d);
      return {p.position(), p.heading, a.length, a.width};
    }
    const double f = v > 0.0 ? d / v : 0.0;  // the distance along the velocity
    return {{s.x + s.vx * f, s.y + s.vy * f}, s.heading, a.length, a.width};
  }

  bool relevant(size_t j) const { return relevant_[j]; }

 private:
  const Scene& world_;
  int now_;
  std::vector<uint8_t> relevant_;
  std::vector<Polyline> paths_;
  std::vector<double> decel_;  ///< m/s^2 (> 0) of the agents forecast braking, else 0
  double step_ = 0.05;
  std::vector<std::vector<OrientedBox>> boxes_;
};

}  // namespace

std::vector<ProposalScore> score_proposals(const PlannerInput& in, const std::vector<PlannedTrajectory>& proposals,
                                           const std::vector<double>& progress, int steps, int stop_steps,
                                           bool braking_forecasts) {
  const Agent& ego = in.world.ego();
  const AgentState& e = ego.states[in.now];
  const double dt = in.world.dt;
  std::vector<ProposalScore> scores(proposals.size());
  if (proposals.empty()) return scores;
  const MapIndex& map = in.map;
  // Every proposal step and its TTC look-ahead (+0.95 s) on a 0.05 s grid,
  // for the agents that can come near any proposal in that time.
  const double ego_radius = 0.5 * std::hypot(ego.length, ego.width);
  const size_t checked = static_cast<size_t>(steps) + static_cast<size_t>(std::max(0, stop_steps));
  size_t n_steps = 0;
  double reach = 0.0;
  for (const PlannedTrajectory& p : proposals) {
    n_steps = std::max(n_steps, std::min(p.states.size(), checked));
    for (size_t k = 0; k < p.states.size() && k < checked; ++k) {
      const AgentState& s = p.states[k];
      reach = std::max(reach, (Vec2(s.x, s.y) - Vec2(e.x, e.y)).norm() + s.speed() * 0.95);
    }
  }
  const double horizon = n_steps * dt + 1.0;
  reach += ego_radius + 1.0;
  Forecasts forecasts(in.world, map, in.now, {e.x, e.y}, reach, horizon, braking_forecasts);
  forecasts.precompute(0.05, static_cast<int>(std::lround(horizon / 0.05)));
  // Per step, the agents whose forecast box can meet any proposal's ego box
  // (a circle around all of them) at that time, and those whose box can meet
  // a 0.95 s constant-velocity look-ahead of one: the proposals check only
  // these, in index order.
  std::vector<std::vector<int>> near(n_steps), near_ahead(n_steps);
  for (size_t k = 0; k < n_steps; ++k) {
    const double tau = (k + 1) * dt;
    for (int ahead = 0; ahead < 2; ++ahead) {
      if (ahead && tau > 3.0) continue;
      auto centre_of = [&](const AgentState& a) {
        return ahead ? Vec2(a.x, a.y) + Vec2(a.vx, a.vy) * 0.95 : Vec2(a.x, a.y);
      };
      Box2 box;
      for (const PlannedTrajectory& p : proposals)
        if (k < p.states.size()) box.add(centre_of(p.states[k]));
      const Vec2 mid = (box.lo + box.hi) * 0.5;
      const double r = 0.5 * (box.hi - box.lo).norm() + ego_radius;
      for (size_t j = 1; j < in.world.agents.size(); ++j) {
        if (!forecasts.relevant(j)) continue;
        const OrientedBox& ab = forecasts.cached(j, ahead ? tau + 0.95 : tau);
        const double reach_j = r + ab.radius();
        if ((ab.center - mid).squared_norm() <= reach_j * reach_j)
          (ahead ? near_ahead : near)[k].push_back(static_cast<int>(j));
      }
    }
  }
  // The last second of the ego's own motion, put in front of each proposal
  // for comfort, so that a proposal that jerks away from it loses.
  std::vector<AgentState> past;
  for (int t = std::max(0, in.now - 10); t <= in.now; ++t)
    if (ego.valid[t]) past.push_back(ego.states[t]);
  double best_progress = 0.0;
  std::vector<uint8_t> met(in.world.agents.size());  // agents a proposal has touched
  for (size_t p = 0; p < proposals.size(); ++p) {
    ProposalScore& sc = scores[p];
    const auto& st = proposals[p].states;
    const int all = static_cast<int>(std::min(st.size(), n_steps));
    const int n = std::min(all, steps);
    std::fill(met.begin(), met.end(), 0);
    for (int k = 0; k < all && sc.multiplier > 0.0; ++k) {
      const double tau = (k + 1) * dt;
      const OrientedBox eb{{st[k].x, st[k].y}, st[k].heading, ego.length, ego.width};
      Vec2 c[4];
      eb.corners(c);
      if (k < n)
        for (const Vec2& q : c)
          if (map.distance_outside_drivable(q) > 0.3) {
            sc.multiplier = 0.0;
            sc.first_infraction = std::min(sc.first_infraction, tau);
          }
      for (int j : near[k]) {
        const Agent& a = in.world.agents[j];
        if (met[j]) continue;
        const OrientedBox& ab = forecasts.cached(j, tau);
        const double r = eb.radius() + ab.radius();
        if ((eb.center - ab.center).squared_norm() > r * r) continue;
        if (boxes_overlap(eb, ab)) {
          // Only contacts the ego would be at fault for, as nuPlan judges
          // them, at the first contact with each agent: a forecast that
          // runs into the ego from behind and on through it stays the
          // follower's fault.
          met[j] = 1;
          bool at_fault = false;
          classify_collision(map, eb, st[k].speed(), ab, a.type, a.states[in.now].speed(), kCollisionStoppedSpeed,
                             &at_fault);
          if (!at_fault) continue;
          sc.multiplier = 0.0;
          sc.first_infraction = std::min(sc.first_infraction, tau);
        }
      }
      // TTC: the same check one second ahead at constant velocity.
      if (sc.ttc > 0.0 && tau <= 3.0) {
        const Vec2 forward = unit_from_angle(eb.heading);
        for (int j : near_ahead[k]) {
          OrientedBox ef = eb;
          ef.center += Vec2(st[k].vx, st[k].vy) * 0.95;
          const OrientedBox& af = forecasts.cached(j, tau + 0.95);
          if ((af.center - eb.center).dot(forward) < 0.0) continue;  // behind the ego
          const double r = ef.radius() + af.radius();
          if ((ef.center - af.center).squared_norm() <= r * r && boxes_overlap(ef, af)) {
            sc.ttc = 0.0;
            break;
          }
        }
      }
    }
    // Driving direction: metres driven on lanes that all run against the
    // ego's heading, 0.5 from 2 m, 0 from 6 m (nuPlan's thresholds); every
    // second state, the metres since the last one checked.
    double wrong_way = 0.0;
    for (int k = 1; k < n && sc.multiplier > 0.0; k += 2) {
      const LaneMatch m = map.locate(st[k].pose(), 0.0);
      if (m.lane < 0 || std::abs(m.heading_error) <= 0.5 * kPi) continue;
      const AgentState& before = k > 1 ? st[k - 2] : e;
      wrong_way += (Vec2(st[k].x, st[k].y) - Vec2(before.x, before.y)).norm();
      if (wrong_way >= 6.0) sc.first_infraction = std::min(sc.first_infraction, (k + 1) * dt);
    }
    sc.direction = wrong_way < 2.0 ? 1.0 : wrong_way < 6.0 ? 0.5 : 0.0;
    sc.multiplier *= sc.direction;
    sc.progress = progress[p];
    std::vector<AgentState> with_past = past;
    with_past.insert(with_past.end(), st.begin(), st.begin() + n);
    sc.comfort =
        check_comfort_in_context(with_past, dt, std::max(0, static_cast<int>(past.size()) - 1)).comfortable() ? 1.0 : 0.0;
    if (sc.multiplier > 0.0) best_progress = std::max(best_progress, sc.progress);
  }
  for (ProposalScore& sc : scores) {
    const double pr = best_progress > 1e-6 ? std::max(0.0, sc.progress) / best_progress : 1.0;
    sc.score = sc.multiplier * (5.0 * pr + 5.0 * sc.ttc + 2.0 * sc.comfort) / 12.0;
  }
  return scores;
}

int best_proposal(const std::vector<ProposalScore>& scores) {
  int best = 0;
  for (int p = 1; p < static_cast<int>(scores.size()); ++p)
    if (scores[p].score > scores[best].score + 1e-9) best = p;
  if (scores[best].score <= 0.0)
    for (int p = 0; p < static_cast<int>(scores.size()); ++p)
      if (scores[p].first_infraction > scores[best].first_infraction) best = p;
  return best;
}

PlannedTrajectory emergency_brake(const RoutePath& path, double s, double lateral, double v0, int steps, double dt,
                                  double decel0) {
  PlannedTrajectory out;
  out.dt = dt;
  double v = v0, a = -std::clamp(decel0, 0.0, 4.0);
  for (int k = 0; k < steps; ++k) {
    a = std::max(-4.0, a - 8.0 * dt);
    const double v_new = std::max(0.0, v + a * dt);
    s += 0.5 * (v + v_new) * dt;
    v = v_new;
    const Pose2 pose = path.line().pose_at(s, lateral);
    out.states.push_back({float(pose.x), float(pose.y), float(pose.heading), float(v * std::cos(pose.heading)),
                          float(v * std::sin(pose.heading))});
  }
  return out;
}

}  // namespace awm
