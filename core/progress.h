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
  /// `total` steps labelled `label`; `force_plain` disables the redrawn bar.
  ProgressBar(std::string label, long total, bool force_plain = false);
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
  bool tty_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_, last_print_;
  long last_done_ = 0;
};

/// "1h02m", "3m05s", "12.3s".
std::string format_duration(double seconds);

}  // namespace awm
