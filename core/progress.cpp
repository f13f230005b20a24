#include "core/progress.h"

#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <mutex>

namespace awm {

namespace {
std::mutex g_log_mutex;
std::ofstream g_log_file;
std::string g_log_path;
}  // namespace

void Log::open_file(const std::string& path) {
  std::lock_guard<std::mutex> lock(g_log_mutex);
  if (g_log_file.is_open()) g_log_file.close();
  g_log_file.open(path, std::ios::app);
  g_log_path = path;
}

void Log::close_file() {
  std::lock_guard<std::mutex> lock(g_log_mutex);
  if (g_log_file.is_open()) g_log_file.close();
}

void Log::line(const std::string& text) {
  std::lock_guard<std::mutex> lock(g_log_mutex);
  std::fwrite(text.data(), 1, text.size(), stdout);
  std::fputc('\n', stdout);
  std::fflush(stdout);
  if (!g_log_file.is_open()) return;
  g_log_file << text << '\n' << std::flush;
  if (!g_log_file) {
    // stdout still has every line; say once that the copy stops here.
    std::fprintf(stderr, "warning: cannot append to the log '%s' (disk full?); the log continues on stdout only\n",
                 g_log_path.c_str());
    g_log_file.close();
  }
}

std::string format_duration(double s) {
  if (s < 60.0) return fmt::format("{:.1f}s", s);
  const long t = static_cast<long>(s + 0.5);
  if (t < 3600) return fmt::format("{}m{:02d}s", t / 60, static_cast<int>(t % 60));
  return fmt::format("{}h{:02d}m", t / 3600, static_cast<int>((t % 3600) / 60));
}

ProgressRate progress_rate(long done, long resumed_at, long total, double elapsed) {
  ProgressRate r;
  const long since = done - std::min(resumed_at, done);
  if (elapsed <= 0.0 || since <= 0) return r;
  r.per_second = since / elapsed;
  r.eta_seconds = std::max(0L, total - done) / r.per_second;
  return r;
}

std::string format_rate(double per_second) {
  if (per_second >= 1.0 || per_second <= 0.0) return fmt::format("{:.1f}/s", per_second);
  return fmt::format("{:.1f}s/step", 1.0 / per_second);
}

ProgressBar::ProgressBar(std::string label, long total, long resumed_at)
    : label_(std::move(label)),
      total_(std::max(1L, total)),
      resumed_at_(std::clamp(resumed_at, 0L, std::max(1L, total))),
      tty_(isatty(STDOUT_FILENO)),
      last_done_(resumed_at_) {
  start_ = last_print_ = std::chrono::steady_clock::now();
}

ProgressBar::~ProgressBar() {
  if (!finished_) finish();
}

double ProgressBar::elapsed_seconds() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

void ProgressBar::update(long done) {
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_print_).count();
  // Redraw at most 10x per second on a terminal; elsewhere every 10 % or 10 s.
  const bool step = tty_ ? since > 0.1
                         : (done * 10 / total_ != last_done_ * 10 / total_) || since > 10.0;
  if (!step || done >= total_) return;
  last_print_ = now;
  last_done_ = done;
  render(done, false);
}

void ProgressBar::finish() {
  finished_ = true;
  render(total_, true);
}

void ProgressBar::render(long done, bool final_line) {
  const double elapsed = elapsed_seconds();
  const ProgressRate r = progress_rate(done, resumed_at_, total_, elapsed);
  const double eta = r.eta_seconds;
  const std::string rate = format_rate(r.per_second);
  std::string text;
  if (tty_) {
    const int width = 30;
    const int filled = static_cast<int>(width * done / total_);
    text = fmt::format("\r{} [{}{}] {}/{} {} {} {}", label_, std::string(filled, '#'),
                       std::string(width - filled, '.'), done, total_, rate,
                       final_line ? "in" : "ETA", format_duration(final_line ? elapsed : eta));
    std::fwrite(text.data(), 1, text.size(), stdout);
    if (final_line) std::fputc('\n', stdout);
    std::fflush(stdout);
  } else {
    Log::info("{} {}/{} ({:.0f}%) {} {} {}", label_, done, total_, 100.0 * done / total_, rate,
              final_line ? "done in" : "ETA", format_duration(final_line ? elapsed : eta));
  }
}

}  // namespace awm
