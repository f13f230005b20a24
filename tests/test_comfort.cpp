#include <gtest/gtest.h>

#include <cmath>

#include "scenario/comfort.h"

namespace awm {
namespace {

std::vector<AgentState> straight(int n, double dt, const std::function<double(double)>& x_of_t) {
  std::vector<AgentState> s(n);
  for (int i = 0; i < n; ++i) {
    const double t = i * dt;
    const double v = (x_of_t(t + 1e-4) - x_of_t(t - 1e-4)) / 2e-4;
    s[i] = {static_cast<float>(x_of_t(t)), 0.f, 0.f, static_cast<float>(v), 0.f};
  }
  return s;
}

TEST(SavitzkyGolay, ExactOnPolynomialsIncludingEdges) {
  const double dt = 0.1;
  std::vector<double> quad(30), cubic(30);
  for (int i = 0; i < 30; ++i) {
    const double t = i * dt;
    quad[i] = 3.0 * t * t - t + 2.0;
    cubic[i] = t * t * t;
  }
  const std::vector<double> d1 = savgol(quad, 8, 2, 1, dt);  // even window, as nuPlan's 8
  const std::vector<double> d1_odd = savgol(quad, 5, 2, 1, dt);
  const std::vector<double> d2 = savgol(cubic, 15, 3, 2, dt);
  const std::vector<double> smooth = savgol(quad, 7, 2, 0, dt);
  for (int i = 0; i < 30; ++i) {
    const double t = i * dt;
    EXPECT_NEAR(d1[i], 6.0 * t - 1.0, 1e-8) << i;
    EXPECT_NEAR(d1_odd[i], 6.0 * t - 1.0, 1e-8) << i;
    EXPECT_NEAR(d2[i], 6.0 * t, 1e-7) << i;
    EXPECT_NEAR(smooth[i], quad[i], 1e-9) << i;
  }
}

TEST(SavitzkyGolay, ShortInputs) {
  EXPECT_EQ(savgol({}, 5, 2, 1, 0.1).size(), 0u);
  // Fewer samples than the window: the window shrinks to the input.
  const std::vector<double> d = savgol({0.0, 1.0, 2.0, 3.0}, 15, 2, 1, 1.0);
  for (double v : d) EXPECT_NEAR(v, 1.0, 1e-10);
  // Too few samples for the polynomial order: zeros, never garbage.
  for (double v : savgol({1.0, 2.0}, 5, 2, 1, 1.0)) EXPECT_EQ(v, 0.0);
}

TEST(Comfort, ConstantSpeedIsComfortable) {
  const auto s = straight(150, 0.1, [](double t) { return 10.0 * t; });
  EXPECT_TRUE(check_comfort(s, 0.1).comfortable());
  const ComfortSignals sig = comfort_signals(s, 0.1);
  for (double a : sig.lon_accel) EXPECT_NEAR(a, 0.0, 1e-3);
}

TEST(Comfort, HardBrakingBreaksOnlyTheLongitudinalBound) {
  // -5 m/s^2 from 20 m/s for 3 s (stays moving): below the -4.05 bound.
  const auto s = straight(30, 0.1, [](double t) { return 20.0 * t - 2.5 * t * t; });
  const ComfortResult r = check_comfort(s, 0.1);
  EXPECT_FALSE(r.lon_accel);
  EXPECT_TRUE(r.lat_accel);
  EXPECT_TRUE(r.yaw_rate);
  EXPECT_TRUE(r.lon_jerk);  // constant deceleration has no jerk
  EXPECT_FALSE(r.comfortable());
  // -4.0 m/s^2 is within the (strict) bound.
  EXPECT_TRUE(check_comfort(straight(30, 0.1, [](double t) { return 20.0 * t - 2.0 * t * t; }), 0.1).lon_accel);
}

TEST(Comfort, InContextIgnoresTheWindowStartEdge) {
  // Constant speed, then braking at -2 m/s^2 from step 20 on: judged from
  // step 22, the stand-alone check sees the braking onset at its filter edge,
  // the in-context one filters across it.
  auto x_of_t = [](double t) { return t < 2.0 ? 15.0 * t : 30.0 + 15.0 * (t - 2.0) - (t - 2.0) * (t - 2.0); };
  const auto s = straight(60, 0.1, x_of_t);
  const ComfortSignals full = comfort_signals(s, 0.1);
  EXPECT_GT(std::abs(full.lon_jerk[20]), 1.0);  // the onset is a real jerk
  EXPECT_TRUE(check_comfort_in_context(s, 0.1, 30).comfortable());
  EXPECT_TRUE(check_comfort(s, 0.1, 30).comfortable());
  // Out-of-bounds samples before `begin` do not count in context.
  const auto hard = straight(60, 0.1, [](double t) { return t < 1.0 ? 20.0 * t - 2.5 * t * t : 17.5 + 15.0 * (t - 1.0); });
  EXPECT_FALSE(check_comfort_in_context(hard, 0.1, 0).lon_accel);
  EXPECT_TRUE(check_comfort_in_context(hard, 0.1, 25).lon_accel);
}

TEST(Comfort, JerkAndYawRateBounds) {
  // Jerk of 6 m/s^3: x = t^3 (v = 3t^2, a = 6t, jerk 6) breaks the lon-jerk bound 4.13.
  const auto jerky = straight(30, 0.1, [](double t) { return 5.0 * t + t * t * t / 1.0; });
  const ComfortResult r = check_comfort(jerky, 0.1);
  EXPECT_FALSE(r.lon_jerk);
  EXPECT_TRUE(r.jerk);  // 6 < 8.37
  // A circle of radius 10 m at 12 m/s: yaw rate 1.2 rad/s > 0.95, lateral 14.4 m/s^2 > 4.89.
  std::vector<AgentState> circle(60);
  for (int i = 0; i < 60; ++i) {
    const double t = i * 0.1, w = 1.2, th = w * t;
    circle[i] = {static_cast<float>(10 * std::sin(th)), static_cast<float>(10 - 10 * std::cos(th)),
                 static_cast<float>(wrap_angle(th)), static_cast<float>(12 * std::cos(th)),
                 static_cast<float>(12 * std::sin(th))};
  }
  const ComfortResult c = check_comfort(circle, 0.1);
  EXPECT_FALSE(c.yaw_rate);
  EXPECT_FALSE(c.lat_accel);
  EXPECT_TRUE(c.lon_accel);
  EXPECT_TRUE(c.yaw_accel);
  const ComfortSignals sig = comfort_signals(circle, 0.1);
  EXPECT_NEAR(sig.yaw_rate[30], 1.2, 1e-3);
  EXPECT_NEAR(sig.lat_accel[30], 14.4, 0.5);  // the filter attenuates a little
}

}  // namespace
}  // namespace awm
