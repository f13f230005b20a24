// One experiment, one directory: <run.root>/<run.name>/ holds a directory per
// stage (generate/, tokenize/, world/, planner/, grpo/, eval/, ...), and a
// stage reads its predecessors' outputs there unless told otherwise.
#pragma once

#include <string>

#include "cli/awm_config.h"
#include "core/config.h"
#include "core/run_directory.h"

namespace awm {

/// The experiment's stage directory, <root>/<name>/<stage>.
std::string stage_directory(const RunConfig& run, const std::string& stage);

/// Opens the stage directory of cfg.run (writes the resolved `cfg`).
inline RunDirectory open_stage(const AwmConfig& cfg, const std::string& stage) {
  return RunDirectory(cfg.run.root, cfg.run.name + "/" + stage, config::to_yaml(cfg));
}

/// An input of a stage: `value` when set, else `file` in the experiment's
/// `stage` directory. A missing default is a config::ConfigError naming
/// `key`, the path and `command`, the command that writes it.
std::string stage_input(const RunConfig& run, const std::string& key, const std::string& value,
                        const std::string& stage, const std::string& file, const std::string& command);

}  // namespace awm
