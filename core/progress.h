// Console output for long jobs: a logger that mirrors lines to the run's log
// file, and a progress bar with rate and ETA (a redrawn bar on a terminal,
// plain periodic lines otherwise, e.g. in CI logs).
#pragma once

#include <chrono>
#include <cstdio>
#include <string>

#include <fmt/core.h>

namespace awm {

/// Process-wide log sink: stdout plus, once opened, a log file.
class Log {
 public:
  static void open_file(const std::string& path);
  static void close_file();
  static void line(const std::string& text);
  template <class... Args>
  static void info(fmt::format_string<Args...> f, Args&&... args) {
    line(fmt::format(f, std::forward<Args>(args)...));
  }
};

class ProgressBar {
 public:
  /// `total` steps labelled `label`, of which `resumed_at` were done before
  /// this process started (a resumed run): rate and ETA count only the
  /// steps done since.
  ProgressBar(std::string label, long total, long resumed_at = 0);
  ~ProgressBar();
  /// Reports that `done` of `total` steps have finished.
  void update(long done);
  /// Final line with the overall rate; called by the destructor if needed.
  void finish();
  double elapsed_seconds() const;

 private:
  void render(long done, bool final_line);
  std::string label_;
  long total_;
  long resumed_at_;
  bool tty_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_, last_print_;
  long last_done_ = 0;
};

/// Steps per second and seconds left when `done` of `total` steps are done,
/// `resumed_at` of them before the clock started `elapsed` seconds ago.
struct ProgressRate {
  double per_second = 0.0;
  double eta_seconds = 0.0;
};
ProgressRate progress_rate(long done, long resumed_at, long total, double elapsed);

/// "5.0/s", or below one step a second "12.5s/step" (an iteration of GRPO or
/// Stage A takes tens of seconds: "0.0/s" said nothing).
std::string format_rate(double per_second);

/// "1h02m", "3m05s", "12.3s".
std::string format_duration(double seconds);

}  // namespace awm
