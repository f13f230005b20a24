#include "core/config.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <iterator>
#include <string_view>

#include <fmt/format.h>

namespace awm::config::detail {
namespace {

constexpr std::uintmax_t kMaxConfigBytes = std::uintmax_t(1) << 20;

std::string render(const YAML::Node& node) {
  if (node.IsScalar() || node.IsNull()) return node.Scalar();
  YAML::Node flow = YAML::Clone(node);
  flow.SetStyle(YAML::EmitterStyle::Flow);
  YAML::Emitter out;
  out << flow;
  return out.c_str();
}

ConfigError type_error(const YAML::Node& node, const std::string& source, const std::string& key,
                       const std::string& expected) {
  if (node.IsNull() && node.Scalar().empty())
    return ConfigError(fmt::format("{}: key '{}' has no value, expected {}", source, key, expected));
  return ConfigError(
      fmt::format("{}: key '{}' has value '{}', expected {}", source, key, render(node), expected));
}

template <class T> struct is_vector : std::false_type {};
template <class T> struct is_vector<std::vector<T>> : std::true_type {};

template <class T> std::string name_of() {
  if constexpr (std::is_same_v<T, bool>) return "bool";
  else if constexpr (std::is_same_v<T, int>) return "int";
  else if constexpr (std::is_same_v<T, std::int64_t>) return "int64";
  else if constexpr (std::is_same_v<T, std::uint64_t>) return "uint64";
  else if constexpr (std::is_floating_point_v<T>) return "finite float";
  else if constexpr (std::is_same_v<T, std::string>) return "string";
  else return "list of " + name_of<typename T::value_type>();
}

template <class T> std::optional<T> read_number(std::string_view s) {
  if (s.size() > 1 && s[0] == '+' && s[1] != '-') s.remove_prefix(1);
  if constexpr (std::is_floating_point_v<T>) {
    for (auto inf : {".inf", ".Inf", ".INF"}) {
      if (s == inf) return std::numeric_limits<T>::infinity();
      if (s.size() == 5 && s[0] == '-' && s.substr(1) == inf) return -std::numeric_limits<T>::infinity();
    }
    if (s == ".nan" || s == ".NaN" || s == ".NAN") return std::numeric_limits<T>::quiet_NaN();
  }
  T value{};
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  if (ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return value;
}

// Floats are finite: no key means anything by NaN or an infinity, and a
// non-finite rate or size would only surface later as a NaN loss or a hang.
template <class T> std::optional<T> read_finite(std::string_view s) {
  const std::optional<T> v = read_number<T>(s);
  if constexpr (std::is_floating_point_v<T>)
    if (v && !std::isfinite(*v)) return std::nullopt;
  return v;
}

template <class T> std::optional<T> read(const YAML::Node& node) {
  if constexpr (std::is_same_v<T, std::string>) {
    if (node.IsNull()) return std::string();
    if (!node.IsScalar()) return std::nullopt;
    return node.Scalar();
  } else if constexpr (is_vector<T>::value) {
    if (!node.IsSequence()) return std::nullopt;
    T out;
    for (const auto& element : node) {
      auto value = read<typename T::value_type>(element);
      if (!value) return std::nullopt;
      out.push_back(*value);
    }
    return out;
  } else {
    if (!node.IsScalar()) return std::nullopt;
    const std::string& s = node.Scalar();
    if constexpr (std::is_same_v<T, bool>) {
      if (s == "true") return true;
      if (s == "false") return false;
      return std::nullopt;
    } else {
      return read_finite<T>(s);
    }
  }
}

template <class T>
void parse(const YAML::Node& node, const std::string& source, const std::string& key, T& out) {
  auto value = read<T>(node);
  if (!value) throw type_error(node, source, key, name_of<T>());
  out = std::move(*value);
}

template <class T> std::string format_float(T v) {
  if (std::isnan(v)) return ".nan";
  if (std::isinf(v)) return v > 0 ? ".inf" : "-.inf";
  std::string s = fmt::format("{}", v);  // shortest representation that round-trips
  if (s.find_first_of(".e") == std::string::npos) s += ".0";
  return s;
}

bool is_plain_safe(const std::string& s) {
  static const char* const reserved[] = {"true", "false", "yes", "no", "on", "off", "y", "n", "null"};
  if (s.empty() || !(std::isalpha(static_cast<unsigned char>(s[0])) || s[0] == '_' || s[0] == '/'))
    return false;
  for (char c : s)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_' && c != '.' && c != '/' && c != '-')
      return false;
  std::string lower = s;
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return std::find(std::begin(reserved), std::end(reserved), lower) == std::end(reserved);
}

std::string quote(const std::string& s) {
  if (is_plain_safe(s)) return s;
  std::string out = "\"";
  for (char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) out += fmt::format("\\x{:02x}", static_cast<unsigned char>(c));
        else out += c;
    }
  }
  return out + "\"";
}

template <class T> std::string format_list(const std::vector<T>& values) {
  std::string out = "[";
  for (std::size_t i = 0; i < values.size(); ++i) out += (i ? ", " : "") + format_value(values[i]);
  return out + "]";
}

std::string join(const std::vector<std::string>& items, const std::string& sep) {
  std::string out;
  for (std::size_t i = 0; i < items.size(); ++i) out += (i ? sep : "") + items[i];
  return out;
}

std::size_t levenshtein(const std::string& a, const std::string& b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t above = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] != b[j - 1])});
      diagonal = above;
    }
  }
  return row[b.size()];
}

std::string unknown_key_hint(const std::string& name, const std::vector<std::string>& known,
                             const std::string& prefix) {
  const std::string section = prefix.empty() ? "" : prefix.substr(0, prefix.size() - 1);
  if (known.empty()) return fmt::format("(section '{}' has no keys)", section);
  const auto best = std::min_element(known.begin(), known.end(), [&](const auto& a, const auto& b) {
    return levenshtein(name, a) < levenshtein(name, b);
  });
  if (levenshtein(name, *best) <= std::max<std::size_t>(2, name.size() / 3))
    return fmt::format("(did you mean '{}{}'?)", prefix, *best);
  if (section.empty()) return fmt::format("(valid top-level keys: {})", join(known, ", "));
  return fmt::format("(valid keys in '{}': {})", section, join(known, ", "));
}

std::string section_of(const std::string& key) {
  const auto dot = key.find('.');
  return dot == std::string::npos ? "" : key.substr(0, dot);
}

std::string escape_cell(const std::string& s) {
  std::string out;
  for (char c : s) out += c == '|' ? std::string("\\|") : c == '\n' ? std::string(" ") : std::string(1, c);
  return out;
}

}  // namespace

#define AWM_CONFIG_LEAF(T)                                                                      \
  void parse_value(const YAML::Node& node, const std::string& source, const std::string& key, \
                   T& out) {                                                                   \
    parse(node, source, key, out);                                                             \
  }                                                                                            \
  std::string type_name(const T&) { return name_of<T>(); }
AWM_CONFIG_LEAF_TYPES(AWM_CONFIG_LEAF)
#undef AWM_CONFIG_LEAF

std::string format_value(const bool& v) { return v ? "true" : "false"; }
std::string format_value(const int& v) { return std::to_string(v); }
std::string format_value(const std::int64_t& v) { return std::to_string(v); }
std::string format_value(const std::uint64_t& v) { return std::to_string(v); }
std::string format_value(const float& v) { return format_float(v); }
std::string format_value(const double& v) { return format_float(v); }
std::string format_value(const std::string& v) { return quote(v); }
std::string format_value(const std::vector<int>& v) { return format_list(v); }
std::string format_value(const std::vector<double>& v) { return format_list(v); }
std::string format_value(const std::vector<std::string>& v) { return format_list(v); }

void check_choice(const std::string& value, const std::vector<std::string>& choices,
                  const std::string& source, const std::string& key) {
  if (std::find(choices.begin(), choices.end(), value) == choices.end())
    throw ConfigError(fmt::format("{}: key '{}' has value '{}', expected {}", source, key, value,
                                  choice_type_name(choices)));
}

std::string choice_type_name(const std::vector<std::string>& choices) {
  return "one of: " + join(choices, ", ");
}

void check_section(const YAML::Node& node, const std::string& source, const std::string& key) {
  if (!node.IsMap() && !node.IsNull()) throw type_error(node, source, key, "a section (map)");
}

void check_known_keys(const YAML::Node& node, const std::vector<std::string>& known,
                      const std::string& source, const std::string& prefix) {
  std::vector<std::string> seen;
  for (const auto& entry : node) {
    const std::string name = render(entry.first);
    if (std::find(seen.begin(), seen.end(), name) != seen.end())
      throw ConfigError(fmt::format("{}: duplicate key '{}{}'", source, prefix, name));
    seen.push_back(name);
    if (!entry.first.IsScalar() || std::find(known.begin(), known.end(), name) == known.end())
      throw ConfigError(fmt::format("{}: unknown key '{}{}' {}", source, prefix, name,
                                    unknown_key_hint(name, known, prefix)));
  }
}

YAML::Node parse_yaml(const std::string& text, const std::string& source) {
  try {
    std::vector<YAML::Node> documents = YAML::LoadAll(text);
    if (documents.size() > 1)
      throw ConfigError(fmt::format("{}: holds {} YAML documents (separated by '---'); a config is one document",
                                    source, documents.size()));
    return documents.empty() ? YAML::Node() : documents.front();
  } catch (const YAML::Exception& e) {
    if (e.mark.is_null()) throw ConfigError(fmt::format("{}: malformed YAML: {}", source, e.msg));
    throw ConfigError(fmt::format("{}:{}:{}: malformed YAML: {}", source, e.mark.line + 1,
                                  e.mark.column + 1, e.msg));
  }
}

YAML::Node read_yaml_file(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec))
    throw ConfigError(fmt::format("config file '{}' not found", path));
  if (std::filesystem::is_directory(path, ec))
    throw ConfigError(fmt::format("config file '{}' is a directory", path));
  // A device, FIFO or socket could block or never end.
  if (!std::filesystem::is_regular_file(path, ec))
    throw ConfigError(fmt::format("config file '{}' is not a regular file", path));
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) throw ConfigError(fmt::format("config file '{}' cannot be read: {}", path, ec.message()));
  if (size > kMaxConfigBytes)
    throw ConfigError(fmt::format("config file '{}' is {} bytes; a config is at most {} bytes", path, size,
                                  kMaxConfigBytes));
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(fmt::format("config file '{}' cannot be read", path));
  const std::string text{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  if (in.bad()) throw ConfigError(fmt::format("config file '{}' cannot be read", path));
  return parse_yaml(text, path);
}

YAML::Node parse_override(const std::string& assignment) {
  const auto eq = assignment.find('=');
  const std::string key = assignment.substr(0, eq);
  std::vector<std::string> parts;
  for (std::size_t start = 0;;) {
    const auto dot = key.find('.', start);
    parts.push_back(key.substr(start, dot - start));
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  const bool empty_part = std::any_of(parts.begin(), parts.end(), [](const auto& p) { return p.empty(); });
  if (eq == std::string::npos || empty_part)
    throw ConfigError(fmt::format("override '{}' must look like key=value", assignment));
  YAML::Node node;
  try {
    node = YAML::Load(assignment.substr(eq + 1));
  } catch (const YAML::Exception& e) {
    throw ConfigError(fmt::format("--set: cannot parse the value of '{}': {}", key, e.msg));
  }
  for (auto it = parts.rbegin(); it != parts.rend(); ++it) {
    YAML::Node parent(YAML::NodeType::Map);
    parent[*it] = node;
    node.reset(parent);
  }
  return node;
}

}  // namespace awm::config::detail

namespace awm::config {

std::string markdown_reference(const std::vector<KeyDoc>& keys, const std::string& title) {
  using detail::escape_cell;
  using detail::section_of;
  std::vector<std::string> sections;
  for (const auto& k : keys)
    if (std::find(sections.begin(), sections.end(), section_of(k.key)) == sections.end())
      sections.push_back(section_of(k.key));
  std::string out = fmt::format("# {}\n", title);
  for (const auto& section : sections) {
    out += section.empty() ? "\n## Top level\n\n" : fmt::format("\n## `{}`\n\n", section);
    out += "| Key | Type | Default | Description |\n|---|---|---|---|\n";
    for (const auto& k : keys)
      if (section_of(k.key) == section)
        out += fmt::format("| `{}` | {} | `{}` | {} |\n", k.key, escape_cell(k.type),
                           escape_cell(k.default_value), escape_cell(k.doc));
  }
  return out;
}

}  // namespace awm::config
