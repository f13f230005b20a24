#include "sim/benchmarks.h"

#include "core/stopwatch.h"

namespace awm {

double closed_loop_rate(const Scene& scene, Planner& planner, AgentMode mode) {
  ClosedLoopOptions o;
  o.mode = mode;
  const Stopwatch watch;
  int runs = 0;
  while (watch.seconds() < 1.0 || runs == 0) {
    run_closed_loop(scene, planner, o);
    ++runs;
  }
  return runs * o.horizon_steps * scene.dt / watch.seconds();
}

}  // namespace awm
