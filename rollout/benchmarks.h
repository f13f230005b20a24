// `awm bench`: throughput of the token transition.
#pragma once

namespace awm {

/// Agent-steps (0.1 s) per second of 16-token rollouts of 16 scenes with
/// `agents` agents each driving straight on (one thread): the transition
/// Gamma plus the ego's collision and drivable-area checks, timed for at
/// least a second.
double transition_rate(int agents);

}  // namespace awm
