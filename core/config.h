// Typed configuration: plain structs with defaults, overlaid by YAML files and
// `--set key=value` overrides, dumped back to YAML and documented from code.
//
// A config struct lists its fields once, in a `visit` method:
//
//   struct GenerateConfig {
//     int num_train = 3000;
//     std::string mode = "nr";
//     template <class V> void visit(V& v) {
//       v("num_train", num_train, "number of training scenes");
//       v.choice("mode", mode, {"nr", "r", "awm"}, "role assignment");
//     }
//   };
//
// Field types: bool, int, int64_t, uint64_t, float, double, std::string,
// std::vector<int|double|std::string>, and nested structs with `visit`
// (sections). Every operation below is one visitor over that method.
// Precedence is the order of application: defaults < YAML file(s) < --set.
// Unknown keys, mistyped values and bad choices throw ConfigError naming the
// source (file path or "--set"), the dotted key and the value.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <yaml-cpp/yaml.h>

namespace awm::config {

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// One leaf key of a config, as listed by `describe`.
struct KeyDoc {
  std::string key;            // dotted, e.g. "generate.num_train"
  std::string type;           // "int", "list of float", "one of: nr, r, awm", ...
  std::string default_value;  // YAML spelling of the value in the described instance
  std::string doc;
};

namespace detail {

// Leaf handling, one overload per supported field type (config.cpp).
// parse_value throws ConfigError "<source>: key '<key>' has value ..., expected <type>".
/// The leaf types a config section may hold (declared here, defined in config.cpp).
#define AWM_CONFIG_LEAF_TYPES(X)                                                           \
  X(bool) X(int) X(std::int64_t) X(std::uint64_t) X(float) X(double) X(std::string)      \
  X(std::vector<int>) X(std::vector<double>) X(std::vector<std::string>)
#define AWM_CONFIG_LEAF(T)                                                         \
  void parse_value(const YAML::Node& node, const std::string& source,             \
                   const std::string& key, T& out);                               \
  std::string format_value(const T& value);                                       \
  std::string type_name(const T& value);
AWM_CONFIG_LEAF_TYPES(AWM_CONFIG_LEAF)
#undef AWM_CONFIG_LEAF

void check_choice(const std::string& value, const std::vector<std::string>& choices,
                  const std::string& source, const std::string& key);
std::string choice_type_name(const std::vector<std::string>& choices);

/// Throws unless `node` is a map or null (an empty section).
void check_section(const YAML::Node& node, const std::string& source, const std::string& key);
/// Throws for the first key of map `node` not in `known`, suggesting the nearest.
void check_known_keys(const YAML::Node& node, const std::vector<std::string>& known,
                      const std::string& source, const std::string& prefix);

YAML::Node parse_yaml(const std::string& text, const std::string& source);
YAML::Node read_yaml_file(const std::string& path);
/// "a.b=v" -> {a: {b: v}}, with v parsed as YAML.
YAML::Node parse_override(const std::string& assignment);

struct Probe {
  template <class T> void operator()(const char*, T&, const char*) {}
  void choice(const char*, std::string&, const std::vector<std::string>&, const char*) {}
};

template <class T, class = void> struct is_section : std::false_type {};
template <class T>
struct is_section<T, std::void_t<decltype(std::declval<T&>().visit(std::declval<Probe&>()))>>
    : std::true_type {};
template <class T> constexpr bool is_section_v = is_section<T>::value;

/// Overlays the keys present in a YAML map onto a section.
struct Loader {
  YAML::Node node;
  const std::string& source;
  std::string prefix;  // "" or "generate."
  std::vector<std::string> known = {};

  template <class T> void operator()(const char* key, T& field, const char* /*doc*/) {
    known.emplace_back(key);
    const YAML::Node child = node[key];
    if (!child) return;
    const std::string path = prefix + key;
    if constexpr (is_section_v<T>) {
      check_section(child, source, path);
      if (child.IsNull()) return;
      Loader sub{child, source, path + "."};
      field.visit(sub);
      sub.finish();
    } else {
      parse_value(child, source, path, field);
    }
  }
  void choice(const char* key, std::string& field, const std::vector<std::string>& choices,
              const char* /*doc*/) {
    known.emplace_back(key);
    const YAML::Node child = node[key];
    if (!child) return;
    std::string value;
    parse_value(child, source, prefix + key, value);
    check_choice(value, choices, source, prefix + key);
    field = value;
  }
  void finish() const { check_known_keys(node, known, source, prefix); }
};

/// Writes a section as block YAML.
struct Emitter {
  std::string indent;
  std::string out = {};

  template <class T> void operator()(const char* key, T& field, const char* /*doc*/) {
    if constexpr (is_section_v<T>) {
      Emitter sub{indent + "  "};
      field.visit(sub);
      out += indent + key + (sub.out.empty() ? ": {}\n" : ":\n" + sub.out);
    } else {
      out += indent + key + ": " + format_value(field) + "\n";
    }
  }
  void choice(const char* key, std::string& field, const std::vector<std::string>&,
              const char* doc) {
    (*this)(key, field, doc);
  }
};

/// Lists the leaves of a section.
struct Describer {
  std::string prefix;
  std::vector<KeyDoc>& out;

  template <class T> void operator()(const char* key, T& field, const char* doc) {
    if constexpr (is_section_v<T>) {
      Describer sub{prefix + key + ".", out};
      field.visit(sub);
    } else {
      out.push_back({prefix + key, type_name(field), format_value(field), doc});
    }
  }
  void choice(const char* key, std::string& field, const std::vector<std::string>& choices,
              const char* doc) {
    out.push_back({prefix + key, choice_type_name(choices), format_value(field), doc});
  }
};

template <class C> void overlay_yaml_node(C& cfg, const YAML::Node& root, const std::string& source) {
  if (root.IsNull()) return;
  if (!root.IsMap()) throw ConfigError(source + ": the top level must be a map of keys");
  Loader loader{root, source, ""};
  cfg.visit(loader);
  loader.finish();
}

}  // namespace detail

/// Overlays the keys of YAML file `path` onto `cfg`; keys absent from the file keep their value.
template <class C> void overlay_yaml_file(C& cfg, const std::string& path) {
  detail::overlay_yaml_node(cfg, detail::read_yaml_file(path), path);
}

/// As overlay_yaml_file, for YAML text; `source_name` names it in error messages.
template <class C>
void overlay_yaml_string(C& cfg, const std::string& yaml, const std::string& source_name) {
  detail::overlay_yaml_node(cfg, detail::parse_yaml(yaml, source_name), source_name);
}

/// Applies one `a.b.c=value` override; the value is read as YAML (`[x, y]` is a list).
template <class C> void apply_override(C& cfg, const std::string& assignment) {
  detail::overlay_yaml_node(cfg, detail::parse_override(assignment), "--set");
}

template <class C> void apply_overrides(C& cfg, const std::vector<std::string>& assignments) {
  for (const auto& a : assignments) apply_override(cfg, a);
}

/// The whole config as YAML; overlaying it onto any instance reproduces `cfg` exactly.
template <class C> std::string to_yaml(const C& cfg) {
  C copy = cfg;
  detail::Emitter emitter{""};
  copy.visit(emitter);
  return emitter.out;
}

/// Every leaf key of `cfg` in declaration order, with type, value in `cfg` and doc.
template <class C> std::vector<KeyDoc> describe(const C& cfg) {
  C copy = cfg;
  std::vector<KeyDoc> keys;
  detail::Describer describer{"", keys};
  copy.visit(describer);
  return keys;
}

/// A Markdown reference: a `# title`, then one table per top-level section.
std::string markdown_reference(const std::vector<KeyDoc>& keys, const std::string& title);

}  // namespace awm::config
