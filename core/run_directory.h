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

/// The inputs of a training stage against what it writes: throws
/// std::invalid_argument naming `<section>.<key>` when an input path is
/// empty, or when it is one of `outputs` (an existing file the run would
/// overwrite).
void check_stage_files(const std::string& section, const std::vector<std::pair<std::string, std::string>>& inputs,
                       const std::vector<std::string>& outputs);

/// A run's best validation so far, "<iteration> <value>" in `path` (best.txt):
/// false, leaving the outputs untouched, when there is none.
bool read_best_record(const std::string& path, int* iteration, double* value);
void write_best_record(const std::string& path, int iteration, double value);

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
