#include "scenario/comfort.h"

#include <algorithm>
#include <cmath>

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

}  // namespace

std::vector<double> savgol(const std::vector<double>& x, int window, int order, int deriv, double dt) {
  const int n = static_cast<int>(x.size());
  std::vector<double> out(n, 0.0);
  window = std::min(window, n);
  if (window <= order || n == 0) return out;
  const double scale = std::pow(dt, -deriv);
  // Interior samples are evaluated at their own position in the window (for an
  // even window that is one sample left of the centre), so there is no shift.
  const int half_lo = (window - 1) / 2;
  const std::vector<double> mid = savgol_weights(window, order, deriv, half_lo);
  for (int i = 0; i < n; ++i) {
    int start = i - half_lo;
    const bool edge = start < 0 || start + window > n;
    start = std::clamp(start, 0, n - window);
    const std::vector<double> w = edge ? savgol_weights(window, order, deriv, i - start) : mid;
    double acc = 0.0;
    for (int j = 0; j < window; ++j) acc += w[j] * x[start + j];
    out[i] = acc * scale;
  }
  return out;
}

ComfortSignals comfort_signals(const std::vector<AgentState>& states, double dt) {
  const int n = static_cast<int>(states.size());
  std::vector<double> vx(n), vy(n), heading(n);
  for (int i = 0; i < n; ++i) {
    vx[i] = states[i].vx;
    vy[i] = states[i].vy;
    heading[i] = states[i].heading;
  }
  for (int i = 1; i < n; ++i) heading[i] = heading[i - 1] + wrap_angle(heading[i] - heading[i - 1]);
  const std::vector<double> ax = savgol(vx, 8, 2, 1, dt);
  const std::vector<double> ay = savgol(vy, 8, 2, 1, dt);
  ComfortSignals s;
  s.lon_accel.resize(n);
  s.lat_accel.resize(n);
  std::vector<double> mag(n);
  for (int i = 0; i < n; ++i) {
    const double c = std::cos(heading[i]), sn = std::sin(heading[i]);
    s.lon_accel[i] = ax[i] * c + ay[i] * sn;
    s.lat_accel[i] = -ax[i] * sn + ay[i] * c;
    mag[i] = std::hypot(ax[i], ay[i]);
  }
  s.jerk = savgol(mag, 15, 2, 1, dt);
  s.lon_jerk = savgol(s.lon_accel, 15, 2, 1, dt);
  s.yaw_rate = savgol(heading, 5, 2, 1, dt);
  s.yaw_accel = savgol(heading, 5, 3, 2, dt);
  return s;
}

namespace {

// Bounds (strict, as nuplan-devkit) on samples [begin, end) of `s`.
ComfortResult within_bounds(const ComfortSignals& s, size_t begin, size_t end, const ComfortBounds& b) {
  auto all_within = [&](const std::vector<double>& v, double lo, double hi) {
    return std::all_of(v.begin() + begin, v.begin() + end, [&](double x) { return x > lo && x < hi; });
  };
  ComfortResult r;
  r.lon_accel = all_within(s.lon_accel, b.min_lon_accel, b.max_lon_accel);
  r.lat_accel = all_within(s.lat_accel, -b.max_abs_lat_accel, b.max_abs_lat_accel);
  r.jerk = all_within(s.jerk, -b.max_abs_jerk, b.max_abs_jerk);
  r.lon_jerk = all_within(s.lon_jerk, -b.max_abs_lon_jerk, b.max_abs_lon_jerk);
  r.yaw_rate = all_within(s.yaw_rate, -b.max_abs_yaw_rate, b.max_abs_yaw_rate);
  r.yaw_accel = all_within(s.yaw_accel, -b.max_abs_yaw_accel, b.max_abs_yaw_accel);
  return r;
}

}  // namespace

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
