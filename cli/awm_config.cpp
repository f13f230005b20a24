#include "cli/awm_config.h"

#include "embedded_configs.h"
#include "core/config.h"

namespace awm {

const char* embedded_config(const std::string& name) {
  if (name == "quickstart") return embedded::kQuickstart;
  if (name == "smoke") return embedded::kSmoke;
  if (name == "standard") return embedded::kStandard;
  if (name == "paper") return embedded::kPaper;
  return nullptr;
}

std::string data_file(const AwmConfig& cfg, const std::string& name, const std::string& explicit_path) {
  return explicit_path.empty() ? cfg.generate.output_dir + "/" + name + ".h5" : explicit_path;
}

AwmConfig load_config(const std::string& file, const std::vector<std::string>& overrides) {
  AwmConfig cfg;
  if (file.empty() || file[0] == '@') {
    const std::string name = file.empty() ? "quickstart" : file.substr(1);
    const char* text = embedded_config(name);
    if (!text)
      throw config::ConfigError("unknown embedded config '" + file +
                                "' (valid: @quickstart, @smoke, @standard, @paper)");
    config::overlay_yaml_string(cfg, text, "embedded config '" + name + "'");
  } else {
    config::overlay_yaml_file(cfg, file);
  }
  config::apply_overrides(cfg, overrides);
  return cfg;
}

}  // namespace awm
