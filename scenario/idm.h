// The Intelligent Driver Model (Treiber, Hennecke and Helbing 2000), shared
// by the scenario generator, the reactive closed-loop agents and the
// rule-based planners.
#pragma once

#include <algorithm>
#include <cmath>

namespace awm {

/// IDM acceleration (m/s^2, not clamped) at speed v with desired speed v0,
/// bumper gap `gap` to a leader moving at v_lead (gap >= 1e8: free road).
/// accel a, comfortable deceleration b, minimum gap s0, time headway T;
/// exponent 4.
inline double idm_acceleration(double v, double v0, double gap, double v_lead, double a, double b, double s0,
                               double T) {
  const double r = v / std::max(v0, 0.1);
  double acc = a * (1.0 - r * r * r * r);
  if (gap < 1e8) {
    const double s_star = s0 + std::max(0.0, v * T + v * (v - v_lead) / (2.0 * std::sqrt(a * b)));
    const double q = s_star / std::max(gap, 0.1);
    acc -= a * q * q;
  }
  return acc;
}

}  // namespace awm
