#include "rollout/benchmarks.h"

#include "core/stopwatch.h"
#include "rollout/token_rollout.h"
#include "scenario/synthetic_scenes.h"

namespace awm {

namespace {

// Every controlled agent drives token 1 (straight on).
class StraightOn : public TokenPolicy {
 public:
  void act(const RolloutState&, const std::vector<uint8_t>& control, uint64_t, std::vector<int32_t>* tokens,
           std::vector<float>* log_probs) override {
    for (size_t s = 0; s < control.size(); ++s)
      if (control[s]) {
        (*tokens)[s] = 1;
        (*log_probs)[s] = 0.f;
      }
  }
};

}  // namespace

double transition_rate(int agents) {
  TokenVocabulary vocab;
  for (int t = 0; t < kNumTokenTypes; ++t) vocab.tokens[t] = {straight_token(0.0), straight_token(5.0)};
  vocab.finalize();
  StraightRoad road;
  road.x_begin = -50;
  road.x_end = 2000;
  road.drivable_half_width = 40.f;
  road.num_steps = 200;
  Scene scene = straight_road_scene(road);
  for (int i = 0; i < agents; ++i) {
    Agent a;
    a.states.assign(scene.num_steps, {float(12.0 * (i / 6)), float(-15.0 + 6.0 * (i % 6)), 0.f, 10.f, 0.f});
    a.valid.assign(scene.num_steps, 1);
    scene.agents.push_back(a);
  }
  const std::vector<const Scene*> scenes(16, &scene);
  const RolloutBatch batch = RolloutBatch::make(scenes, 1);
  StraightOn policy;
  const Stopwatch watch;
  int reps = 0;
  while (watch.seconds() < 1.0 || reps == 0) {
    rollout(batch, vocab, policy, policy, 16, 0);
    ++reps;
  }
  return double(reps) * batch.B * agents * 16 * kStepsPerToken / watch.seconds();
}

}  // namespace awm
