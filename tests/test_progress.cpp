#include <gtest/gtest.h>

#include "core/progress.h"

namespace awm {

TEST(ProgressRate, CountsOnlyTheStepsDoneSinceTheClockStarted) {
  // A fresh run: 50 of 200 steps in 10 s is 5 steps/s, 150 left take 30 s.
  ProgressRate fresh = progress_rate(50, 0, 200, 10.0);
  EXPECT_DOUBLE_EQ(fresh.per_second, 5.0);
  EXPECT_DOUBLE_EQ(fresh.eta_seconds, 30.0);
  // Resumed at step 800 of 1000: 30 steps in 30 s is 1 step/s (not 830 / 30),
  // and the 170 steps left take 170 s.
  ProgressRate resumed = progress_rate(830, 800, 1000, 30.0);
  EXPECT_DOUBLE_EQ(resumed.per_second, 1.0);
  EXPECT_DOUBLE_EQ(resumed.eta_seconds, 170.0);
}

TEST(ProgressRate, NoStepsYetOrNoTimeGivesNoRate) {
  EXPECT_DOUBLE_EQ(progress_rate(800, 800, 1000, 5.0).per_second, 0.0);
  EXPECT_DOUBLE_EQ(progress_rate(10, 0, 100, 0.0).per_second, 0.0);
  EXPECT_DOUBLE_EQ(progress_rate(10, 0, 100, 0.0).eta_seconds, 0.0);
}

TEST(ProgressRate, FinishedRunHasNoTimeLeft) {
  ProgressRate done = progress_rate(1000, 800, 1000, 100.0);
  EXPECT_DOUBLE_EQ(done.per_second, 2.0);
  EXPECT_DOUBLE_EQ(done.eta_seconds, 0.0);
}

TEST(FormatRate, StepsPerSecondOrSecondsPerStep) {
  EXPECT_EQ(format_rate(5.0), "5.0/s");
  EXPECT_EQ(format_rate(1.0), "1.0/s");
  EXPECT_EQ(format_rate(0.08), "12.5s/step");
  EXPECT_EQ(format_rate(0.0), "0.0/s");
}

TEST(FormatDuration, SecondsMinutesHours) {
  EXPECT_EQ(format_duration(12.34), "12.3s");
  EXPECT_EQ(format_duration(185.0), "3m05s");
  EXPECT_EQ(format_duration(3720.0), "1h02m");
}

}  // namespace awm
