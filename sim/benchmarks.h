// `awm bench`: speed of the closed loop.
#pragma once

#include "sim/closed_loop.h"

namespace awm {

/// Simulated scenario-seconds per wall-second of closed-loop runs of
/// `planner` on `scene` in `mode` (one thread), repeated for at least a second.
double closed_loop_rate(const Scene& scene, Planner& planner, AgentMode mode);

}  // namespace awm
