// The run directory every `awm` job writes (DESIGN.md 1): the resolved
// config, a log file and metrics (JSON lines), under <root>/<name>/.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace awm {

/// Writes `content` to `path` via a temporary file and a rename, creating
/// parent directories; throws std::runtime_error naming the path on failure.
void write_file_atomic(const std::string& path, const std::string& content);

class RunDirectory {
 public:
  /// Creates <root>/<name>/, writes config.yaml and opens log.txt as the log sink.
  RunDirectory(const std::string& root, const std::string& name, const std::string& config_yaml);
  ~RunDirectory();
  RunDirectory(const RunDirectory&) = delete;
  RunDirectory& operator=(const RunDirectory&) = delete;

  const std::string& path() const { return path_; }
  std::string file(const std::string& name) const { return path_ + "/" + name; }
  /// Appends {"event": event, key: value, ...} as one line to metrics.jsonl.
  void log_metrics(const std::string& event,
                   const std::vector<std::pair<std::string, double>>& values,
                   const std::vector<std::pair<std::string, std::string>>& labels = {}) const;

 private:
  std::string path_;
};

}  // namespace awm
