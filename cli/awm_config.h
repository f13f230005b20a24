// The resolved configuration of an `awm` job: one section per library.
#pragma once

#include <string>

#include "rollout/motion_tokens.h"
#include "rollout/scenario_generator.h"

namespace awm {

struct RunConfig {
  std::string name = "quickstart";
  std::string root = "runs";

  template <class V>
  void visit(V& v) {
    v("name", name, "run name; the run directory is <root>/<name>/");
    v("root", root, "directory holding run directories");
  }
};

struct AwmConfig {
  RunConfig run;
  GeneratorConfig generate;
  TokenizerConfig tokens;

  template <class V>
  void visit(V& v) {
    v("run", run, "run directory: resolved config, log, metrics");
    v("generate", generate, "synthetic scenario suite (awm generate)");
    v("tokens", tokens, "motion-token vocabulary (awm tokenize)");
  }
};

/// Embedded configs by name ("quickstart", "smoke", "paper"); nullptr if unknown.
const char* embedded_config(const std::string& name);

/// Defaults, then the YAML file (or `@name` for an embedded config; empty
/// means the embedded quickstart), then `--set` overrides.
AwmConfig load_config(const std::string& file, const std::vector<std::string>& overrides);

}  // namespace awm
