#include "cli/awm_config.h"

#include "embedded_configs.h"
#include "core/config.h"
#include "core/config_checks.h"
#include "scenario/suite_manifest.h"

namespace awm {

const char* embedded_config(const std::string& name) {
  if (name == "quickstart") return embedded::kQuickstart;
  if (name == "smoke") return embedded::kSmoke;
  if (name == "standard") return embedded::kStandard;
  if (name == "paper") return embedded::kPaper;
  return nullptr;
}

std::string data_file(const AwmConfig& cfg, const std::string& name, const std::string& explicit_path) {
  if (explicit_path.empty() && cfg.generate.output_dir.empty())
    throw config::ConfigError("generate.output_dir is empty: name the directory of the scenario suite");
  return explicit_path.empty() ? cfg.generate.output_dir + "/" + name + ".h5" : explicit_path;
}

void validate(const AwmConfig& cfg) {
  try {
    SectionChecks("run").non_empty("name", cfg.run.name, "the experiment");
    SectionChecks("run").non_empty("root", cfg.run.root, "the directory of run directories");
    validate(cfg.generate);
    cfg.tokens.validate();
    const SectionChecks eval("eval");
    eval.at_least("max_scenes", cfg.eval.max_scenes, 0);
    eval.at_least("per_type", cfg.eval.per_type, 0);
    eval.in_range("replan_interval", cfg.eval.replan_interval, 1, 1000);
    eval.at_least("threads", cfg.eval.threads, 0);
    eval.in_range("batch_scenes", cfg.eval.batch_scenes, 1, 4096);
    eval.in_range("candidates", cfg.eval.candidates, 1, 256);
    eval.in_range("plan_tokens", cfg.eval.plan_tokens, 1, 64);
    if ((cfg.eval.candidates > 1 || cfg.eval.stopping_check) && cfg.eval.plan_tokens < 8)
      throw config::ConfigError("eval.plan_tokens: " + std::to_string(cfg.eval.plan_tokens) +
                                " tokens are shorter than the 4 s (8 tokens) that eval.candidates > 1 and "
                                "eval.stopping_check score");
    eval.at_least("candidate_top_k", cfg.eval.candidate_top_k, 0);
    eval.positive("candidate_temperature", cfg.eval.candidate_temperature);
    eval.in_range("departure_horizon", cfg.eval.departure_horizon, 0, 64);
    eval.at_least("accel_time_constant", cfg.eval.accel_time_constant, 0.0);
    eval.in_range("plan_smoothing", cfg.eval.plan_smoothing, 0.0, 1000.0);
    validate(cfg.eval.host_filter, "eval.host_filter");
    validate(cfg.eval.plan_filter, "eval.plan_filter");
    validate(cfg.eval.world_filter, "eval.world_filter");
    const SectionChecks world("eval_world");
    world.at_least("scenes", cfg.eval_world.scenes, 0);
    world.in_range("samples", cfg.eval_world.samples, 1, 64);
    world.at_least("top_k", cfg.eval_world.top_k, 0);
    world.positive("temperature", cfg.eval_world.temperature);
    validate(cfg.eval_world.filter, "eval_world.filter");
    SectionChecks("select_hard").at_least("per_type", cfg.select_hard.per_type, 1);
    validate(cfg.model);
    validate(cfg.pretrain, cfg.model);
    validate(cfg.dagger);
    validate(cfg.finetune);
    const SectionChecks probe("probe");
    probe.at_least("max_scenes", cfg.probe.max_scenes, 0);
    probe.in_range("batch_scenes", cfg.probe.batch_scenes, 1, 4096);
    probe.at_least("samples", cfg.probe.samples, 0);
    probe.at_least("save_worst", cfg.probe.save_worst, 0);
    probe.at_least("threads", cfg.probe.threads, 0);
    validate(cfg.stage_a);
    validate(cfg.stage_b);
  } catch (const std::invalid_argument& e) {
    throw config::ConfigError(e.what());
  }
}

std::string suite_file(const AwmConfig& cfg, const std::string& split, const std::string& explicit_path) {
  const std::string path = data_file(cfg, split, explicit_path);
  if (explicit_path.empty()) check_suite_file(cfg.generate.output_dir, split + ".h5");
  return path;
}

AwmConfig load_config(const std::string& file, const std::vector<std::string>& overrides) {
  AwmConfig cfg;
  if (file.empty())
    throw config::ConfigError("--config is empty: name a YAML file or an embedded config (@quickstart, @smoke, "
                              "@standard, @paper)");
  if (file[0] == '@') {
    const std::string name = file.substr(1);
    const char* text = embedded_config(name);
    if (!text)
      throw config::ConfigError("unknown embedded config '" + file +
                                "' (valid: @quickstart, @smoke, @standard, @paper)");
    config::overlay_yaml_string(cfg, text, "embedded config '" + name + "'");
  } else {
    config::overlay_yaml_file(cfg, file);
  }
  config::apply_overrides(cfg, overrides);
  try {
    validate(cfg);
  } catch (const config::ConfigError& e) {
    const std::string source = file[0] == '@' ? "embedded config '" + file.substr(1) + "'" : "config '" + file + "'";
    throw config::ConfigError(source + (overrides.empty() ? "" : " with --set overrides") + ": " + e.what());
  }
  return cfg;
}

}  // namespace awm
