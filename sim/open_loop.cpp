#include "sim/open_loop.h"

#include <algorithm>
#include <cmath>

#include "scenario/map_index.h"

namespace awm {

OpenLoopFigures evaluate_open_loop(TokenPolicy& policy, const TokenVocabulary& vocab,
                                   const std::vector<const Scene*>& scenes, int samples, uint64_t seed) {
  constexpr int kTokens = 16, kSteps = kTokens * kStepsPerToken;
  OpenLoopFigures f;
  f.samples = samples;
  double ade = 0.0, fde = 0.0, collisions = 0.0, offroad = 0.0;
  for (const Scene* scene : scenes) {
    const RolloutBatch batch = RolloutBatch::make({scene}, samples);
    const RolloutRecord r = rollout(batch, vocab, policy, policy, kTokens, seed);
    const MapIndex map(scene->map);
    const int h = scene->history_steps;
    for (int i = 0; i < static_cast<int>(scene->agents.size()); ++i) {
      const Agent& a = scene->agents[i];
      if (a.type != AgentType::kVehicle || h + kSteps >= scene->num_steps || !a.valid[h] || !a.valid[h + kSteps] ||
          a.states[h].speed() < 1.0)
        continue;
      double best_ade = 1e18, best_fde = 1e18;
      for (int b = 0; b < r.B; ++b) {
        double sum = 0.0;
        int n = 0;
        bool hit = false, off = false;
        for (int k = 1; k <= kSteps; ++k) {
          const AgentState& s = r.state(b, i, k);
          if (a.valid[h + k]) {
            sum += std::hypot(double(s.x) - a.states[h + k].x, double(s.y) - a.states[h + k].y);
            ++n;
          }
          const OrientedBox box{{s.x, s.y}, s.heading, a.length, a.width};
          Vec2 c[4];
          box.corners(c);
          for (const Vec2& p : c) off = off || map.distance_outside_drivable(p) > 0.3;
          for (int j = 0; j < r.N && !hit; ++j) {
            if (j == i || j >= static_cast<int>(scene->agents.size()) || !r.alive[size_t(b) * r.N + j]) continue;
            const AgentState& o = r.state(b, j, k);
            const Agent& other = scene->agents[j];
            const OrientedBox ob{{o.x, o.y}, o.heading, other.length, other.width};
            const double rr = box.radius() + ob.radius();
            hit = (box.center - ob.center).squared_norm() <= rr * rr && boxes_overlap(box, ob);
          }
        }
        const AgentState& last = r.state(b, i, kSteps);
        best_ade = std::min(best_ade, sum / std::max(1, n));
        best_fde = std::min(best_fde, std::hypot(double(last.x) - a.states[h + kSteps].x, double(last.y) - a.states[h + kSteps].y));
        collisions += hit ? 1.0 / r.B : 0.0;
        offroad += off ? 1.0 / r.B : 0.0;
      }
      ade += best_ade;
      fde += best_fde;
      ++f.vehicles;
    }
  }
  if (f.vehicles > 0) {
    f.min_ade = ade / f.vehicles;
    f.min_fde = fde / f.vehicles;
    f.collision_rate = collisions / f.vehicles;
    f.offroad_rate = offroad / f.vehicles;
  }
  return f;
}

}  // namespace awm
