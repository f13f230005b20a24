#include "cli/experiment.h"

#include <filesystem>

#include "core/config.h"

namespace awm {

std::string stage_directory(const RunConfig& run, const std::string& stage) {
  return (std::filesystem::path(run.root) / run.name / stage).string();
}

std::string stage_input(const RunConfig& run, const std::string& key, const std::string& value,
                        const std::string& stage, const std::string& file, const std::string& command) {
  if (!value.empty()) return value;
  const std::string path = (std::filesystem::path(stage_directory(run, stage)) / file).string();
  if (!std::filesystem::exists(path))
    throw config::ConfigError(key + ": the experiment '" + run.name + "' has no " + stage + " stage yet (" + path +
                              "): run `" + command + " --set run.name=" + run.name + "` first, or set " + key);
  return path;
}

}  // namespace awm
