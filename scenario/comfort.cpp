#include "scenario/comfort.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>

namespace awm {

namespace {

// Weights w such that sum_j w[j] * x[j] is the `deriv`-th derivative, at
// position `at` (in samples, relative to the window start), of the
// least-squares polynomial of `order` through the `window` samples.
std::vector<double> savgol_weights(int window, int order, int deriv, double at) {
  const int m = order + 1;
  // powers[j][k] = (j - at)^k
  std::vector<double> powers(window * m);
  for (int j = 0; j < window; ++j) {
    double p = 1.0;
    for (int k = 0; k < m; ++k, p *= (j - at)) powers[j * m + k] = p;
  }
  // Normal equations: (A^T A) c = A^T x with A[j][k] = (j - at)^k.
  std::vector<double> ata(m * m, 0.0);
  for (int j = 0; j < window; ++j)
    for (int r = 0; r < m; ++r)
      for (int c = 0; c < m; ++c) ata[r * m + c] += powers[j * m + r] * powers[j * m + c];
  // Invert A^T A by Gauss-Jordan (m <= 4).
  std::vector<double> inv(m * m, 0.0);
  for (int i = 0; i < m; ++i) inv[i * m + i] = 1.0;
  for (int col = 0; col < m; ++col) {
    int piv = col;
    for (int r = col + 1; r < m; ++r)
      if (std::abs(ata[r * m + col]) > std::abs(ata[piv * m + col])) piv = r;
    for (int c = 0; c < m; ++c) {
      std::swap(ata[col * m + c], ata[piv * m + c]);
      std::swap(inv[col * m + c], inv[piv * m + c]);
    }
    const double d = ata[col * m + col];
    for (int c = 0; c < m; ++c) {
      ata[col * m + c] /= d;
      inv[col * m + c] /= d;
    }
    for (int r = 0; r < m; ++r) {
      if (r == col) continue;
      const double f = ata[r * m + col];
      for (int c = 0; c < m; ++c) {
        ata[r * m + c] -= f * ata[col * m + c];
        inv[r * m + c] -= f * inv[col * m + c];
      }
    }
  }
  // Polynomial centred at `at`: the deriv-th derivative at `at` is deriv! * c[deriv].
  double fact = 1.0;
  for (int k = 2; k <= deriv; ++k) fact *= k;
  std::vector<double> w(window, 0.0);
  if (deriv > order) return w;
  for (int j = 0; j < window; ++j) {
    double acc = 0.0;
    for (int c = 0; c < m; ++c) acc += inv[deriv * m + c] * powers[j * m + c];
    w[j] = fact * acc;
  }
  return w;
}

// savgol_weights, computed once per thread for each (window, order, deriv,
// position): the filters of every trajectory share a handful of them.
const std::vector<double>& cached_savgol_weights(int window, int order, int deriv, double at) {
  thread_local std::map<std::array<int, 4>, std::vector<double>> cache;
  const std::array<int, 4> key = {window, order, deriv, static_cast<int>(std::lround(2.0 * at))};
  auto it = cache.find(key);
  if (it == cache.end()) it = cache.emplace(key, savgol_weights(window, order, deriv, at)).first;
  return it->second;
}

}  // namespace

std::vector<double> savgol(const std::vector<double>& x, int window, int order, int deriv, double dt) {
  const int n = static_cast<int>(x.size());
  std::vector<double> out(n, 0.0);
  window = std::min(window, n);
  if (window <= order || n == 0) return out;
  const double scale = std::pow(dt, -deriv);
  const int half = window / 2;
  // Interior: the window i - (w-1)/2 .. i + w/2, evaluated at its centre.
  const std::vector<double>& mid = cached_savgol_weights(window, order, deriv, 0.5 * (window - 1));
  for (int i = 0; i < n; ++i) {
    const bool edge = i < half || i >= n - half;
    const int start = edge ? (i < half ? 0 : n - window) : i - (window - 1) / 2;
    const std::vector<double>& w = edge ? cached_savgol_weights(window, order, deriv, i - start) : mid;
    double acc = 0.0;
    for (int j = 0; j < window; ++j) acc += w[j] * x[start + j];
    out[i] = acc * scale;
  }
  return out;
}

EgoDynamics dynamics_from_states(const std::vector<AgentState>& states, double dt, const AgentState* before) {
  const int n = static_cast<int>(states.size());
  EgoDynamics d;
  d.accel.assign(n, 0.0);
  d.yaw_rate.assign(n, 0.0);
  for (int i = 1; i < n; ++i) {
    d.accel[i] = (states[i].speed() - states[i - 1].speed()) / dt;
    d.yaw_rate[i] = wrap_angle(double(states[i].heading) - states[i - 1].heading) / dt;
  }
  if (n > 0 && before) {
    d.accel[0] = (states[0].speed() - before->speed()) / dt;
    d.yaw_rate[0] = wrap_angle(double(states[0].heading) - before->heading) / dt;
  } else if (n > 1) {
    d.accel[0] = d.accel[1];
    d.yaw_rate[0] = d.yaw_rate[1];
  }
  return d;
}

namespace {

// scipy's deriv-0 filter of nuPlan's accelerations: window 8, order 2, then
// rounded to 8 decimals (np.round).
std::vector<double> filtered_acceleration(const std::vector<double>& a, double dt) {
  std::vector<double> f = savgol(a, 8, 2, 0, dt);
  for (double& v : f) v = std::nearbyint(v * 1e8) / 1e8;
  return f;
}

}  // namespace

ComfortSignals comfort_signals(const std::vector<AgentState>& states, const EgoDynamics& dyn, double dt) {
  const int n = static_cast<int>(states.size());
  std::vector<double> heading(n), centre_accel(n), magnitude(n), lateral(n);
  for (int i = 0; i < n; ++i) {
    heading[i] = states[i].heading;
    if (i > 0) heading[i] = heading[i - 1] + wrap_angle(heading[i] - heading[i - 1]);
    // DynamicCarState.build_from_rear_axle: the centre's x acceleration adds
    // d w^2 + d dw/dt to the rear axle's (nuplan-devkit's formula).
    const double w = dyn.yaw_rate[i];
    const double dw = i > 0 ? (w - dyn.yaw_rate[i - 1]) / dt : (n > 1 ? (dyn.yaw_rate[1] - w) / dt : 0.0);
    centre_accel[i] = dyn.accel[i] + kRearAxleToCenter * (w * w + dw);
    magnitude[i] = std::abs(dyn.accel[i]);
    lateral[i] = states[i].speed() * w;
  }
  ComfortSignals s;
  s.lon_accel = filtered_acceleration(centre_accel, dt);
  s.lat_accel = filtered_acceleration(lateral, dt);
  s.jerk = savgol(filtered_acceleration(magnitude, dt), 15, 2, 1, dt);
  s.lon_jerk = savgol(s.lon_accel, 15, 2, 1, dt);
  s.yaw_rate = savgol(heading, 5, 2, 1, dt);
  s.yaw_accel = savgol(heading, 5, 3, 2, dt);
  return s;
}

ComfortSignals comfort_signals(const std::vector<AgentState>& states, double dt) {
  return comfort_signals(states, dynamics_from_states(states, dt), dt);
}

namespace {

// Bounds (strict, as nuplan-devkit) on samples [begin, end) of `s`.
ComfortResult within_bounds(const ComfortSignals& s, size_t begin, size_t end, const ComfortBounds& b) {
  auto all_within = [&](const std::vector<double>& v, double lo, double hi) {
    return std::all_of(v.begin() + begin, v.begin() + end, [&](double x) { return x > lo && x < hi; });
  };
  ComfortResult r;
  r.enough_samples = s.lon_accel.size() >= static_cast<size_t>(kMinComfortSamples);
  r.lon_accel = all_within(s.lon_accel, b.min_lon_accel, b.max_lon_accel);
  r.lat_accel = !b.check_lat_accel || all_within(s.lat_accel, -b.max_abs_lat_accel, b.max_abs_lat_accel);
  r.jerk = all_within(s.jerk, -b.max_abs_jerk, b.max_abs_jerk);
  r.lon_jerk = all_within(s.lon_jerk, -b.max_abs_lon_jerk, b.max_abs_lon_jerk);
  r.yaw_rate = all_within(s.yaw_rate, -b.max_abs_yaw_rate, b.max_abs_yaw_rate);
  r.yaw_accel = all_within(s.yaw_accel, -b.max_abs_yaw_accel, b.max_abs_yaw_accel);
  return r;
}

}  // namespace

ComfortResult check_comfort(const std::vector<AgentState>& states, const EgoDynamics& dynamics, double dt,
                            const ComfortBounds& b) {
  return within_bounds(comfort_signals(states, dynamics, dt), 0, states.size(), b);
}

ComfortResult check_comfort(const std::vector<AgentState>& states, double dt, int begin, int end,
                            const ComfortBounds& b) {
  if (end < 0) end = static_cast<int>(states.size());
  const std::vector<AgentState> part(states.begin() + begin, states.begin() + end);
  return within_bounds(comfort_signals(part, dt), 0, part.size(), b);
}

ComfortResult check_comfort_in_context(const std::vector<AgentState>& states, double dt, int begin,
                                       int end, const ComfortBounds& b) {
  if (end < 0) end = static_cast<int>(states.size());
  return within_bounds(comfort_signals(states, dt), begin, end, b);
}

}  // namespace awm
