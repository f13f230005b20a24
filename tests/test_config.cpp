#include "core/config.h"

#include <cstdint>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace {

using awm::config::ConfigError;

struct Limits {
  double max_accel = 3.0;
  template <class V> void visit(V& v) { v("max_accel", max_accel, "acceleration bound (m/s^2)"); }
};

struct RunSection {
  std::string name = "quickstart";
  std::uint64_t seed = 7;
  bool deterministic = true;
  std::string mode = "nr";
  template <class V> void visit(V& v) {
    v("name", name, "run name");
    v("seed", seed, "base seed");
    v("deterministic", deterministic, "use deterministic kernels");
    v.choice("mode", mode, {"nr", "r", "awm"}, "role assignment");
  }
};

struct GenerateSection {
  int num_train = 3000;
  std::int64_t max_steps = 150;
  float dt = 0.1f;
  double min_speed = 0.0;
  std::vector<int> sizes = {1, 2};
  std::vector<double> weights = {0.5};
  std::vector<std::string> types = {};
  std::string output_dir = "data/quickstart";
  Limits limits;
  template <class V> void visit(V& v) {
    v("num_train", num_train, "number of training scenes");
    v("max_steps", max_steps, "steps per scene");
    v("dt", dt, "time step (s)");
    v("min_speed", min_speed, "minimum initial speed (m/s)");
    v("sizes", sizes, "agent counts");
    v("weights", weights, "sampling weights");
    v("types", types, "scenario types; empty means all");
    v("output_dir", output_dir, "where scenes are written");
    v("limits", limits, "dynamic limits");
  }
};

struct TestConfig {
  int verbosity = 1;
  RunSection run;
  GenerateSection generate;
  template <class V> void visit(V& v) {
    v("verbosity", verbosity, "log level");
    v("run", run, "run settings");
    v("generate", generate, "scenario generator");
  }
};

// The message of the ConfigError thrown by `f`, or "" if none is thrown.
std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

std::string overlay_error(const std::string& yaml) {
  return error_of([&] {
    TestConfig c;
    awm::config::overlay_yaml_string(c, yaml, "test.yaml");
  });
}

std::string override_error(const std::string& assignment) {
  return error_of([&] {
    TestConfig c;
    awm::config::apply_override(c, assignment);
  });
}

#define EXPECT_CONTAINS(haystack, needle)                                      \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos)             \
      << "expected '" << (needle) << "' in '" << (haystack) << "'"

std::string write_temp(const std::string& name, const std::string& text) {
  const std::string path = testing::TempDir() + "/" + name;
  std::ofstream(path) << text;
  return path;
}

TEST(Config, Defaults) {
  TestConfig c;
  EXPECT_EQ(c.generate.num_train, 3000);
  EXPECT_EQ(c.run.mode, "nr");
  EXPECT_TRUE(c.generate.types.empty());
  awm::config::overlay_yaml_string(c, "", "empty.yaml");  // an empty file changes nothing
  EXPECT_EQ(awm::config::to_yaml(c), awm::config::to_yaml(TestConfig{}));
}

TEST(Config, PartialOverlayKeepsOtherDefaults) {
  TestConfig c;
  awm::config::overlay_yaml_string(c, "generate:\n  num_train: 10\n  limits:\n    max_accel: 2.5\n",
                                   "test.yaml");
  EXPECT_EQ(c.generate.num_train, 10);
  EXPECT_EQ(c.generate.limits.max_accel, 2.5);
  EXPECT_EQ(c.generate.max_steps, 150);
  EXPECT_EQ(c.run.name, "quickstart");
}

TEST(Config, OverridesBeatFile) {
  TestConfig c;
  const std::string path = write_temp("override.yaml", "generate:\n  num_train: 10\nrun:\n  mode: r\n");
  awm::config::overlay_yaml_file(c, path);
  awm::config::apply_overrides(c, {"generate.num_train=20", "generate.limits.max_accel=1e-3",
                                   "run.seed=18446744073709551615", "run.deterministic=false"});
  EXPECT_EQ(c.generate.num_train, 20);
  EXPECT_EQ(c.run.mode, "r");
  EXPECT_EQ(c.generate.limits.max_accel, 1e-3);
  EXPECT_EQ(c.run.seed, UINT64_MAX);
  EXPECT_FALSE(c.run.deterministic);
}

TEST(Config, Lists) {
  TestConfig c;
  awm::config::overlay_yaml_string(c, "generate:\n  sizes: [3, 4, 5]\n  weights:\n    - 1\n    - 0.25\n",
                                   "test.yaml");
  EXPECT_EQ(c.generate.sizes, (std::vector<int>{3, 4, 5}));
  EXPECT_EQ(c.generate.weights, (std::vector<double>{1.0, 0.25}));
  awm::config::apply_override(c, "generate.types=[merge, cut_in]");
  EXPECT_EQ(c.generate.types, (std::vector<std::string>{"merge", "cut_in"}));
  awm::config::apply_override(c, "generate.types=[]");
  EXPECT_TRUE(c.generate.types.empty());
}

TEST(Config, EmptyOverrideGivesEmptyString) {
  TestConfig c;
  awm::config::apply_override(c, "generate.output_dir=");
  EXPECT_EQ(c.generate.output_dir, "");
  awm::config::apply_override(c, "run.name=a=b");  // only the first '=' splits
  EXPECT_EQ(c.run.name, "a=b");
}

TEST(Config, RoundTrip) {
  TestConfig c;
  c.verbosity = -3;
  c.run.name = "needs \"quotes\": yes # and\ttabs\n";
  c.run.seed = UINT64_MAX;
  c.run.mode = "awm";
  c.generate.num_train = INT32_MIN;
  c.generate.max_steps = INT64_MIN;
  c.generate.dt = 1.0f / 3.0f;
  c.generate.min_speed = 0.1;
  c.generate.weights = {1e-7, 0.1 + 0.2, 3.0, -1e300};
  c.generate.types = {"true", "null", "", "3", "plain_name", "a, b", "x\x01y", "\xc3\xa9"};
  c.generate.output_dir = "/tmp/out dir";
  c.generate.limits.max_accel = 1e-7;

  const std::string yaml = awm::config::to_yaml(c);
  TestConfig back;
  awm::config::overlay_yaml_string(back, yaml, "roundtrip.yaml");
  EXPECT_EQ(awm::config::to_yaml(back), yaml);
  EXPECT_EQ(back.run.name, c.run.name);
  EXPECT_EQ(back.run.seed, c.run.seed);
  EXPECT_EQ(back.verbosity, c.verbosity);
  EXPECT_EQ(back.generate.num_train, c.generate.num_train);
  EXPECT_EQ(back.generate.max_steps, c.generate.max_steps);
  EXPECT_EQ(back.generate.dt, c.generate.dt);
  EXPECT_EQ(back.generate.min_speed, 0.1);
  EXPECT_EQ(back.generate.weights, c.generate.weights);
  EXPECT_EQ(back.generate.types, c.generate.types);
  EXPECT_EQ(back.generate.output_dir, c.generate.output_dir);
  EXPECT_EQ(back.generate.limits.max_accel, 1e-7);
  EXPECT_EQ(back.run.mode, "awm");
}

TEST(Config, UnknownKeySuggestsNearest) {
  EXPECT_CONTAINS(overlay_error("generate:\n  num_trian: 5\n"),
                  "test.yaml: unknown key 'generate.num_trian' (did you mean 'generate.num_train'?)");
  EXPECT_CONTAINS(override_error("generate.num_trian=5"),
                  "--set: unknown key 'generate.num_trian' (did you mean 'generate.num_train'?)");
  EXPECT_CONTAINS(overlay_error("genrate:\n  num_train: 5\n"),
                  "unknown key 'genrate' (did you mean 'generate'?)");
  EXPECT_CONTAINS(override_error("generate.limits.max_acel=1"),
                  "unknown key 'generate.limits.max_acel' (did you mean 'generate.limits.max_accel'?)");
}

TEST(Config, UnknownKeyFarFromEverythingListsValidKeys) {
  EXPECT_CONTAINS(overlay_error("run:\n  completely_different: 1\n"),
                  "unknown key 'run.completely_different' (valid keys in 'run': name, seed, "
                  "deterministic, mode)");
  EXPECT_CONTAINS(override_error("zzzzzzzz=1"),
                  "unknown key 'zzzzzzzz' (valid top-level keys: verbosity, run, generate)");
}

TEST(Config, DuplicateKey) {
  EXPECT_CONTAINS(overlay_error("verbosity: 1\nverbosity: 2\n"), "test.yaml: duplicate key 'verbosity'");
}

TEST(Config, WrongTypes) {
  EXPECT_CONTAINS(overlay_error("generate:\n  num_train: abc\n"),
                  "test.yaml: key 'generate.num_train' has value 'abc', expected int");
  EXPECT_CONTAINS(override_error("generate.num_train=3.5"),
                  "--set: key 'generate.num_train' has value '3.5', expected int");
  EXPECT_CONTAINS(override_error("generate.num_train=3000000000"), "expected int");
  EXPECT_CONTAINS(override_error("run.seed=-1"), "key 'run.seed' has value '-1', expected uint64");
  EXPECT_CONTAINS(override_error("run.deterministic=yes"),
                  "key 'run.deterministic' has value 'yes', expected bool");
  EXPECT_CONTAINS(override_error("run.deterministic=1"), "expected bool");
  EXPECT_CONTAINS(override_error("generate.min_speed=fast"), "has value 'fast', expected finite float");
  EXPECT_CONTAINS(override_error("generate.min_speed=1e999"), "expected finite float");
  // No key means anything by NaN or an infinity.
  for (const char* v : {"nan", ".nan", "inf", ".inf", "-.inf", "-inf"})
    EXPECT_CONTAINS(override_error(std::string("generate.min_speed=") + v),
                    std::string("key 'generate.min_speed' has value '") + v + "', expected finite float");
  EXPECT_CONTAINS(override_error("generate.weights=[1.5, .nan]"), "expected list of finite float");
  EXPECT_CONTAINS(override_error("generate.sizes=[1, x]"),
                  "key 'generate.sizes' has value '[1, x]', expected list of int");
  EXPECT_CONTAINS(override_error("generate.sizes=4"), "expected list of int");
  EXPECT_CONTAINS(overlay_error("generate:\n  num_train:\n    a: 1\n"),
                  "key 'generate.num_train' has value '{a: 1}', expected int");
  EXPECT_CONTAINS(override_error("generate=5"),
                  "key 'generate' has value '5', expected a section (map)");
  EXPECT_CONTAINS(override_error("run.name=[a]"), "expected string");
  EXPECT_CONTAINS(overlay_error("generate:\n  num_train:\n"),
                  "key 'generate.num_train' has no value, expected int");
  EXPECT_CONTAINS(overlay_error("- a\n- b\n"), "test.yaml: the top level must be a map");
}

TEST(Config, NullSectionIsEmpty) {
  TestConfig c;
  awm::config::overlay_yaml_string(c, "generate:\n  # everything commented out\nrun:\n", "test.yaml");
  EXPECT_EQ(c.generate.num_train, 3000);
}

TEST(Config, InvalidChoice) {
  EXPECT_CONTAINS(overlay_error("run:\n  mode: x\n"),
                  "test.yaml: key 'run.mode' has value 'x', expected one of: nr, r, awm");
  TestConfig c;
  awm::config::apply_override(c, "run.mode=awm");
  EXPECT_EQ(c.run.mode, "awm");
}

TEST(Config, MissingFileNamesPath) {
  TestConfig c;
  const std::string path = testing::TempDir() + "/does_not_exist.yaml";
  EXPECT_EQ(error_of([&] { awm::config::overlay_yaml_file(c, path); }),
            "config file '" + path + "' not found");
  EXPECT_CONTAINS(error_of([&] { awm::config::overlay_yaml_file(c, testing::TempDir()); }),
                  "is a directory");
}

TEST(Config, MalformedYamlNamesFile) {
  TestConfig c;
  const std::string path = write_temp("bad.yaml", "generate:\n  num_train: [1, 2\n");
  const std::string msg = error_of([&] { awm::config::overlay_yaml_file(c, path); });
  EXPECT_CONTAINS(msg, path + ":");
  EXPECT_CONTAINS(msg, "malformed YAML");
  EXPECT_CONTAINS(override_error("generate.sizes=[1,"), "--set: cannot parse the value of 'generate.sizes'");
}

TEST(Config, OneRegularFileOfOneDocument) {
  TestConfig c;
  const std::string two = write_temp("two.yaml", "generate:\n  num_train: 1\n---\ngenerate:\n  num_train: 2\n");
  EXPECT_CONTAINS(error_of([&] { awm::config::overlay_yaml_file(c, two); }),
                  two + ": holds 2 YAML documents (separated by '---'); a config is one document");
  EXPECT_CONTAINS(error_of([&] { awm::config::overlay_yaml_file(c, "/dev/zero"); }),
                  "config file '/dev/zero' is not a regular file");
  const std::string big = write_temp("big.yaml", "# " + std::string(size_t(1) << 21, 'x') + "\n");
  EXPECT_CONTAINS(error_of([&] { awm::config::overlay_yaml_file(c, big); }), "a config is at most 1048576 bytes");
  const std::string empty = write_temp("empty.yaml", "");
  awm::config::overlay_yaml_file(c, empty);  // an empty file is an empty overlay
  EXPECT_EQ(c.generate.num_train, TestConfig().generate.num_train);
}

TEST(Config, OverrideWithoutEquals) {
  EXPECT_EQ(override_error("generate.num_train"),
            "override 'generate.num_train' must look like key=value");
  EXPECT_CONTAINS(override_error("=3"), "must look like key=value");
  EXPECT_CONTAINS(override_error("generate..num_train=3"), "must look like key=value");
}

TEST(Config, DescribeListsEveryLeaf) {
  TestConfig c;
  c.generate.num_train = 42;
  const auto keys = awm::config::describe(c);
  std::vector<std::string> names;
  for (const auto& k : keys) names.push_back(k.key);
  EXPECT_EQ(names, (std::vector<std::string>{
                       "verbosity", "run.name", "run.seed", "run.deterministic", "run.mode",
                       "generate.num_train", "generate.max_steps", "generate.dt",
                       "generate.min_speed", "generate.sizes", "generate.weights", "generate.types",
                       "generate.output_dir", "generate.limits.max_accel"}));
  EXPECT_EQ(keys[5].type, "int");
  EXPECT_EQ(keys[5].default_value, "42");
  EXPECT_EQ(keys[5].doc, "number of training scenes");
  EXPECT_EQ(keys[4].type, "one of: nr, r, awm");
  EXPECT_EQ(keys[4].default_value, "nr");
  EXPECT_EQ(keys[2].type, "uint64");
  EXPECT_EQ(keys[3].default_value, "true");
  EXPECT_EQ(keys[8].type, "finite float");
  EXPECT_EQ(keys[8].default_value, "0.0");
  EXPECT_EQ(keys[10].type, "list of finite float");
  EXPECT_EQ(keys[10].default_value, "[0.5]");
  EXPECT_EQ(keys[11].type, "list of string");
  EXPECT_EQ(keys[11].default_value, "[]");
}

TEST(Config, MarkdownReference) {
  const auto keys = awm::config::describe(TestConfig{});
  const std::string md = awm::config::markdown_reference(keys, "Configuration reference");
  EXPECT_EQ(md.rfind("# Configuration reference\n", 0), 0u);
  EXPECT_CONTAINS(md, "## `run`");
  EXPECT_CONTAINS(md, "## `generate`");
  EXPECT_CONTAINS(md, "| `generate.num_train` | int | `3000` | number of training scenes |");
  for (const auto& k : keys) EXPECT_CONTAINS(md, "| `" + k.key + "` |");
  EXPECT_LT(md.find("`verbosity`"), md.find("## `run`"));
}

}  // namespace
