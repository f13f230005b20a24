#include "planner/speed_smoothing.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/geometry.h"

namespace awm {
namespace {

// Solves A x = b in place for a symmetric positive definite A (row-major n x n).
void cholesky_solve(std::vector<double>& a, std::vector<double>& b, size_t n) {
  for (size_t j = 0; j < n; ++j) {
    double d = a[j * n + j];
    for (size_t k = 0; k < j; ++k) d -= a[j * n + k] * a[j * n + k];
    if (!(d > 0.0)) throw std::logic_error("smooth_speeds: normal equations not positive definite");
    const double l = std::sqrt(d);
    a[j * n + j] = l;
    for (size_t i = j + 1; i < n; ++i) {
      double v = a[i * n + j];
      for (size_t k = 0; k < j; ++k) v -= a[i * n + k] * a[j * n + k];
      a[i * n + j] = v / l;
    }
  }
  for (size_t i = 0; i < n; ++i) {
    for (size_t k = 0; k < i; ++k) b[i] -= a[i * n + k] * b[k];
    b[i] /= a[i * n + i];
  }
  for (size_t i = n; i-- > 0;) {
    for (size_t k = i + 1; k < n; ++k) b[i] -= a[k * n + i] * b[k];
    b[i] /= a[i * n + i];
  }
}

}  // namespace

std::vector<double> smooth_speeds(const std::vector<double>& target, double speed_now, double accel_now, double dt,
                                  double jerk_weight) {
  if (!(dt > 0.0)) throw std::invalid_argument("smooth_speeds: dt must be > 0, got " + std::to_string(dt));
  if (!(jerk_weight >= 0.0) || !std::isfinite(jerk_weight))
    throw std::invalid_argument("smooth_speeds: jerk weight must be finite and >= 0, got " + std::to_string(jerk_weight));
  const size_t n = target.size();
  if (n == 0 || jerk_weight == 0.0) return target;
  // Unknown i is v_{i+1}; the second difference of row i reaches v_{i-1}.
  const double known[2] = {speed_now, speed_now - accel_now * dt};  // v_0, v_-1
  const double coef[3] = {1.0, -2.0, 1.0};
  const double mu = jerk_weight / std::pow(dt, 4);
  std::vector<double> a(n * n, 0.0), rhs(target);
  for (size_t i = 0; i < n; ++i) a[i * n + i] = 1.0;
  for (size_t row = 0; row < n; ++row) {
    // j_row dt^2 = sum_m coef[m] v_{row+1-m}: unknown columns and a constant.
    double c = 0.0;
    int cols[3];
    for (int m = 0; m < 3; ++m) {
      cols[m] = static_cast<int>(row) - m;  // unknown index of v_{row+1-m}
      if (cols[m] < 0) c += coef[m] * known[-cols[m] - 1];
    }
    for (int p = 0; p < 3; ++p) {
      if (cols[p] < 0) continue;
      rhs[cols[p]] -= mu * coef[p] * c;
      for (int q = 0; q < 3; ++q)
        if (cols[q] >= 0) a[size_t(cols[p]) * n + size_t(cols[q])] += mu * coef[p] * coef[q];
    }
  }
  cholesky_solve(a, rhs, n);
  return rhs;
}

std::vector<AgentState> smooth_speed_along_path(const AgentState& start, const std::vector<AgentState>& plan,
                                                double speed_now, double accel_now, double dt, double jerk_weight) {
  if (plan.empty() || jerk_weight == 0.0) return plan;
  const size_t n = plan.size();
  std::vector<const AgentState*> vertex = {&start};
  for (const AgentState& s : plan) vertex.push_back(&s);
  std::vector<double> arc(n + 1, 0.0);
  for (size_t i = 1; i <= n; ++i)
    arc[i] = arc[i - 1] + std::hypot(vertex[i]->x - vertex[i - 1]->x, vertex[i]->y - vertex[i - 1]->y);
  std::vector<double> target(n);
  for (size_t k = 0; k < n; ++k) target[k] = (arc[k + 1] - arc[k]) / dt;
  const std::vector<double> v = smooth_speeds(target, speed_now, accel_now, dt, jerk_weight);
  std::vector<double> s(n);
  double reached = 0.0;
  for (size_t k = 0; k < n; ++k) s[k] = reached += std::max(0.0, v[k]) * dt;
  std::vector<AgentState> out(n);
  size_t seg = 0;  // s is non-decreasing, so the segment only moves forward
  double before = 0.0;
  for (size_t k = 0; k < n; ++k) {
    double x, y, h;
    if (s[k] >= arc[n]) {
      const AgentState& last = *vertex[n];
      const double beyond = s[k] - arc[n];
      x = last.x + beyond * std::cos(last.heading);
      y = last.y + beyond * std::sin(last.heading);
      h = last.heading;
    } else {
      while (seg + 1 < n && arc[seg + 1] <= s[k]) ++seg;
      const AgentState& a = *vertex[seg];
      const AgentState& b = *vertex[seg + 1];
      const double len = arc[seg + 1] - arc[seg];
      const double f = len > 0.0 ? (s[k] - arc[seg]) / len : 0.0;
      x = a.x + f * (b.x - a.x);
      y = a.y + f * (b.y - a.y);
      h = a.heading + f * wrap_angle(b.heading - a.heading);
    }
    const double speed = (s[k] - before) / dt;
    before = s[k];
    out[k] = {float(x), float(y), float(wrap_angle(h)), float(speed * std::cos(h)), float(speed * std::sin(h))};
  }
  return out;
}

}  // namespace awm
