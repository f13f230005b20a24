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
    // scipy's even window: interior outputs (4 <= i < 26 for 8 of 30) are
    // evaluated at the window centre, half a sample after i; the edge fits
    // at their own sample.
    const double at = i >= 4 && i < 26 ? t + 0.5 * dt : t;
    EXPECT_NEAR(d1[i], 6.0 * at - 1.0, 1e-8) << i;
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
  // nuPlan's kinematic bicycle records no lateral acceleration: that bound
  // holds unless the kinematic one is asked for.
  EXPECT_TRUE(c.lat_accel);
  ComfortBounds lateral;
  lateral.check_lat_accel = true;
  EXPECT_FALSE(check_comfort(circle, 0.1, 0, -1, lateral).lat_accel);
  EXPECT_TRUE(c.lon_accel);
  EXPECT_TRUE(c.yaw_accel);
  const ComfortSignals sig = comfort_signals(circle, 0.1);
  EXPECT_NEAR(sig.yaw_rate[30], 1.2, 1e-3);
  EXPECT_NEAR(sig.lat_accel[30], 14.4, 0.5);  // the filter attenuates a little
}

// Recorded accelerations [n]: 0 before sample `at`, `a` from it on.
EgoDynamics step(int n, int at, double a) {
  EgoDynamics d;
  d.accel.assign(n, 0.0);
  d.yaw_rate.assign(n, 0.0);
  for (int i = at; i < n; ++i) d.accel[i] = a;
  return d;
}

TEST(Comfort, NuplansFilterOvershootsAnAccelerationStep) {
  // The window-8 quadratic evaluated at the window centre (+-0.5 .. +-3.5
  // samples) weighs the samples (388.5 - 42 x^2) / 1344:
  // -3/32, 3/32, 7/32, 9/32, 9/32, 7/32, 3/32, -3/32. Output 22 fits samples
  // 19 .. 26, one before a step at 20 to a, so it reads a (1 + 3/32).
  const int n = 60;
  const std::vector<AgentState> states(n);
  const ComfortSignals sig = comfort_signals(states, step(n, 20, -3.8), 0.1);
  EXPECT_DOUBLE_EQ(sig.lon_accel[22], -3.8 * 35.0 / 32.0);  // -4.15625 < -4.05
  EXPECT_DOUBLE_EQ(sig.lon_accel[23], -3.8);
  EXPECT_DOUBLE_EQ(sig.lon_accel[16], -3.8 * -3.0 / 32.0);  // only sample 20 in window 13 .. 20
  EXPECT_FALSE(check_comfort(states, step(n, 20, -3.8), 0.1).lon_accel);
  EXPECT_TRUE(check_comfort(states, step(n, 20, -3.6), 0.1).lon_accel);  // -3.9375
}

TEST(Comfort, CentreAccelerationAddsNuplansRearAxleShift) {
  // Constant yaw rate w: the centre's x acceleration is a + d w^2.
  const int n = 30;
  std::vector<AgentState> states(n);
  EgoDynamics d = step(n, 0, 1.0);
  d.yaw_rate.assign(n, 0.5);
  const ComfortSignals sig = comfort_signals(states, d, 0.1);
  for (int i = 0; i < n; ++i) EXPECT_NEAR(sig.lon_accel[i], 1.0 + kRearAxleToCenter * 0.25, 1e-8) << i;
}

TEST(Comfort, FewerThanFourSamplesAreNotComfortable) {
  // nuplan-devkit's filters raise on them; a metric that cannot be computed passes nothing.
  for (int n = 1; n <= 3; ++n) {
    const ComfortResult r = check_comfort(std::vector<AgentState>(n), step(n, 0, 0.0), 0.1);
    EXPECT_FALSE(r.enough_samples) << n;
    EXPECT_FALSE(r.comfortable()) << n;
  }
  EXPECT_TRUE(check_comfort(std::vector<AgentState>(4), step(4, 0, 0.0), 0.1).comfortable());
}

TEST(Comfort, DynamicsFromStatesAreBackwardDifferences) {
  std::vector<AgentState> s = straight(5, 0.1, [](double t) { return 10.0 * t + t * t; });  // a = 2
  const AgentState before{-1.f, 0.f, 0.f, 9.0f, 0.f};
  const EgoDynamics d = dynamics_from_states(s, 0.1, &before);
  EXPECT_NEAR(d.accel[0], (10.0 - 9.0) / 0.1, 1e-4);
  for (int i = 1; i < 5; ++i) EXPECT_NEAR(d.accel[i], 2.0, 1e-3) << i;
  EXPECT_DOUBLE_EQ(dynamics_from_states(s, 0.1).accel[0], dynamics_from_states(s, 0.1).accel[1]);
}

}  // namespace
}  // namespace awm
