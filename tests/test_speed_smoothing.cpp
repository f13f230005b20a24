#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <vector>

#include "core/geometry.h"
#include "planner/speed_smoothing.h"

namespace awm {
namespace {

constexpr double kDt = 0.1;

/// The objective of smooth_speeds written out from its definition: v
/// extended by v_-1, v_0, then sum (v_k - target_k)^2 + w sum j_k^2.
double objective(const std::vector<double>& v, const std::vector<double>& target, double v0, double a0, double w) {
  std::vector<double> ext = {v0 - a0 * kDt, v0};
  ext.insert(ext.end(), v.begin(), v.end());
  double f = 0.0;
  for (size_t k = 0; k < v.size(); ++k) {
    const size_t e = k + 2;  // ext index of v_{k+1}
    const double jerk = (ext[e] - 2.0 * ext[e - 1] + ext[e - 2]) / (kDt * kDt);
    f += (v[k] - target[k]) * (v[k] - target[k]) + w * jerk * jerk;
  }
  return f;
}

AgentState state(double x, double y, double heading, double speed) {
  return {float(x), float(y), float(heading), float(speed * std::cos(heading)), float(speed * std::sin(heading))};
}

TEST(SpeedSmoothing, OneStepHasTheClosedForm) {
  // N = 1: (v1 - t)^2 + mu (v1 - 2 v0 + v_-1)^2 with mu = w / dt^4 and
  // v_-1 = v0 - a0 dt, so v1 = (t + mu (v0 + a0 dt)) / (1 + mu).
  const std::vector<double> v = smooth_speeds({12.0}, 10.0, 0.0, kDt, 1e-4);  // mu = 1
  ASSERT_EQ(v.size(), 1u);
  EXPECT_NEAR(v[0], 11.0, 1e-12);
  EXPECT_NEAR(smooth_speeds({12.0}, 10.0, 5.0, kDt, 1e-4)[0], 11.25, 1e-12);
}

TEST(SpeedSmoothing, SpeedsMinimiseTheObjective) {
  // A plan that jumps from 8 to 11 m/s after 1 s and to 6 m/s after 2.5 s,
  // the ego now at 9 m/s braking at 1 m/s^2.
  std::vector<double> target;
  for (int k = 1; k <= 40; ++k) target.push_back(k <= 10 ? 8.0 : k <= 25 ? 11.0 : 6.0);
  const double v0 = 9.0, a0 = -1.0;
  for (double w : {1e-3, 1e-1, 1.0}) {
    const std::vector<double> best = smooth_speeds(target, v0, a0, kDt, w);
    ASSERT_EQ(best.size(), target.size());
    const double f = objective(best, target, v0, a0, w);
    EXPECT_LT(f, objective(target, target, v0, a0, w));
    // A quadratic at its minimum: central differences vanish, and a step
    // either way along any coordinate raises it.
    for (size_t k = 0; k < best.size(); ++k) {
      std::vector<double> up = best, down = best;
      const double h = 1e-3;
      up[k] += h;
      down[k] -= h;
      const double fu = objective(up, target, v0, a0, w), fd = objective(down, target, v0, a0, w);
      EXPECT_NEAR((fu - fd) / (2 * h), 0.0, 1e-6 * (1.0 + f)) << "w " << w << " k " << k;
      EXPECT_GT(fu, f);
      EXPECT_GT(fd, f);
    }
  }
}

TEST(SpeedSmoothing, ZeroWeightAndAConsistentPlanAreKept) {
  std::vector<AgentState> plan;
  for (int k = 1; k <= 20; ++k) plan.push_back(state(10.0 * k * kDt, 0.0, 0.0, 10.0));
  const AgentState start = state(0.0, 0.0, 0.0, 10.0);
  const std::vector<AgentState> same = smooth_speed_along_path(start, plan, 3.0, 2.0, kDt, 0.0);
  for (size_t k = 0; k < plan.size(); ++k) {
    EXPECT_EQ(same[k].x, plan[k].x);
    EXPECT_EQ(same[k].vx, plan[k].vx);
  }
  // At constant speed from the ego's own speed and no acceleration the
  // jerk is zero already: the least squares keep the plan.
  const std::vector<AgentState> kept = smooth_speed_along_path(start, plan, 10.0, 0.0, kDt, 1.0);
  for (size_t k = 0; k < plan.size(); ++k) {
    EXPECT_NEAR(kept[k].x, plan[k].x, 1e-4) << k;
    EXPECT_NEAR(kept[k].y, 0.0, 1e-6) << k;
    EXPECT_NEAR(kept[k].vx, 10.0, 1e-3) << k;
  }
}

TEST(SpeedSmoothing, StatesStayOnThePlansPathAndStartFromTheEgosSpeed) {
  // A left curve of radius 30 m at 12 m/s, the ego at 9 m/s: the re-timed
  // states lie on the plan's polyline, their speeds are backward
  // differences, and the first step accelerates far less than the plan's
  // jump from 9 to 12 m/s in 0.1 s (30 m/s^2).
  const double radius = 30.0, v = 12.0;
  std::vector<AgentState> plan;
  std::vector<Vec2> line = {{0.0, 0.0}};
  for (int k = 1; k <= 40; ++k) {
    const double a = v * k * kDt / radius;
    plan.push_back(state(radius * std::sin(a), radius * (1.0 - std::cos(a)), a, v));
    line.push_back({plan.back().x, plan.back().y});
  }
  const Polyline path(line);
  const AgentState start = state(0.0, 0.0, 0.0, 9.0);
  const std::vector<AgentState> out = smooth_speed_along_path(start, plan, 9.0, 0.0, kDt, 1.0);
  ASSERT_EQ(out.size(), plan.size());
  double prev_x = 0.0, prev_y = 0.0, prev_v = 9.0, largest_jump = 0.0;
  for (size_t k = 0; k < out.size(); ++k) {
    const Vec2 p(out[k].x, out[k].y);
    if (path.project(p).s < path.length() - 1e-3) {
      EXPECT_LT(std::abs(path.project(p).lateral), 1e-3) << k;
    }
    const double step = std::hypot(out[k].x - prev_x, out[k].y - prev_y);
    EXPECT_NEAR(out[k].speed(), step / kDt, 1e-2) << k;  // a chord, not the arc: within 1 cm/s here
    largest_jump = std::max(largest_jump, std::abs(out[k].speed() - prev_v));
    prev_x = out[k].x;
    prev_y = out[k].y;
    prev_v = out[k].speed();
  }
  EXPECT_LT(std::abs(out[0].speed() - 9.0) / kDt, 3.0);
  EXPECT_LT(largest_jump, 0.3);  // 3 m/s^2 at most over any 0.1 s
  EXPECT_GT(out.back().heading, 0.5);  // the heading turns with the path
  EXPECT_NEAR(out.back().heading, plan.back().heading, 0.3);
}

TEST(SpeedSmoothing, TheEgoNeverReverses) {
  // A standing plan, the ego braking hard at 0.5 m/s: the least squares
  // would undershoot behind the start; the states stop instead.
  std::vector<AgentState> plan(20, state(0.0, 0.0, 0.0, 0.0));
  const std::vector<AgentState> out = smooth_speed_along_path(state(0.0, 0.0, 0.0, 0.5), plan, 0.5, -3.0, kDt, 1.0);
  double prev = 0.0;
  for (size_t k = 0; k < out.size(); ++k) {
    EXPECT_GE(out[k].x, prev - 1e-6) << k;
    EXPECT_GE(out[k].vx, -1e-6) << k;
    prev = out[k].x;
  }
}

TEST(SpeedSmoothing, ABadWeightOrStepIsNamed) {
  EXPECT_THROW(smooth_speeds({1.0}, 1.0, 0.0, kDt, -1.0), std::invalid_argument);
  EXPECT_THROW(smooth_speeds({1.0}, 1.0, 0.0, kDt, std::nan("")), std::invalid_argument);
  try {
    smooth_speeds({1.0}, 1.0, 0.0, 0.0, 1.0);
    FAIL() << "dt 0 must be refused";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("dt"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace awm
