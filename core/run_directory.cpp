#include "core/run_directory.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <fmt/format.h>

#include "core/progress.h"

namespace awm {

namespace fs = std::filesystem;

void write_file_atomic(const std::string& path, const std::string& content) {
  if (path.empty()) throw std::runtime_error("cannot write a file with an empty path");
  const fs::path target(path);
  std::error_code ec;
  if (target.has_parent_path()) {
    fs::create_directories(target.parent_path(), ec);
    if (ec) throw std::runtime_error("cannot write '" + path + "': cannot create its directory: " + ec.message());
  }
  const std::string tmp = path + ".tmp." + std::to_string(getpid());
  auto fail = [&](const std::string& what, int err) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw std::runtime_error("cannot write '" + path + "': " + what + ": " + std::strerror(err) +
                             " (the previous file, if any, is untouched)");
  };
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail("cannot create " + tmp, errno);
  for (size_t done = 0; done < content.size();) {
    const ssize_t n = ::write(fd, content.data() + done, content.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int err = n < 0 ? errno : EIO;
      ::close(fd);
      fail(fmt::format("write failed after {} of {} bytes", done, content.size()), err);
    }
    done += static_cast<size_t>(n);
  }
  // Data on disk before the rename: a crash leaves the old file or the new
  // one, never a truncated one.
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    fail("fsync failed", err);
  }
  if (::close(fd) != 0) fail("close failed", errno);
  if (::rename(tmp.c_str(), path.c_str()) != 0) fail("rename failed", errno);
}

void check_stage_files(const std::string& section, const std::vector<std::pair<std::string, std::string>>& inputs,
                       const std::vector<std::string>& outputs) {
  for (const auto& [key, path] : inputs)
    if (path.empty()) throw std::invalid_argument(section + "." + key + " is empty: name a checkpoint");
  for (const auto& [key, path] : inputs)
    for (const std::string& out : outputs)
      if (std::filesystem::exists(path) && std::filesystem::exists(out) && std::filesystem::equivalent(path, out))
        throw std::invalid_argument(section + "." + key + " '" + path +
                                    "' is where this run writes its checkpoints: choose another run.name");
}

bool read_best_record(const std::string& path, int* iteration, double* value) {
  std::ifstream in(path);
  int it = 0;
  double v = 0.0;
  if (!(in >> it >> v)) return false;
  *iteration = it;
  *value = v;
  return true;
}

void write_best_record(const std::string& path, int iteration, double value) {
  write_file_atomic(path, fmt::format("{} {:.17g}\n", iteration, value));  // exact: a resumed run compares the same
}

RunDirectory::RunDirectory(const std::string& root, const std::string& name, const std::string& config_yaml)
    : path_((fs::path(root) / name).string()) {
  std::error_code ec;
  fs::create_directories(path_, ec);
  if (ec) throw std::runtime_error("cannot create run directory '" + path_ + "': " + ec.message());
  write_file_atomic(file("config.yaml"), config_yaml);
  Log::open_file(file("log.txt"));
}

RunDirectory::~RunDirectory() { Log::close_file(); }

namespace {

std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    if (static_cast<unsigned char>(c) < 0x20) {
      out += fmt::format("\\u{:04x}", static_cast<int>(c));
      continue;
    }
    out += c;
  }
  return out + "\"";
}

}  // namespace

void RunDirectory::log_metrics(const std::string& event,
                               const std::vector<std::pair<std::string, double>>& values,
                               const std::vector<std::pair<std::string, std::string>>& labels) const {
  std::string line = "{\"event\": " + json_string(event);
  for (const auto& [k, v] : labels) line += ", " + json_string(k) + ": " + json_string(v);
  for (const auto& [k, v] : values)
    line += ", " + json_string(k) + ": " + (std::isfinite(v) ? fmt::format("{}", v) : std::string("null"));
  line += "}\n";
  std::ofstream out(file("metrics.jsonl"), std::ios::app);
  out << line;
  if (!out) throw std::runtime_error("cannot append to '" + file("metrics.jsonl") + "'");
}

}  // namespace awm
