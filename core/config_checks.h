// Range checks for the validate() function of a config section: each
// throws std::invalid_argument naming the dotted key, the bound and the value
// (commands report it as a config error). Floats are already finite (the
// YAML loader refuses NaN and infinities).
#pragma once

#include <stdexcept>
#include <string>

#include <fmt/format.h>

namespace awm {

class SectionChecks {
 public:
  explicit SectionChecks(std::string section) : section_(std::move(section)) {}

  template <class T>
  void at_least(const char* key, T value, T low) const {
    if (!(value >= low)) fail(key, fmt::format("must be >= {}", low), value);
  }
  template <class T>
  void positive(const char* key, T value) const {
    if (!(value > T(0))) fail(key, "must be > 0", value);
  }
  template <class T>
  void in_range(const char* key, T value, T low, T high) const {
    if (!(value >= low && value <= high)) fail(key, fmt::format("must be in [{}, {}]", low, high), value);
  }
  void non_empty(const char* key, const std::string& value, const char* what = "a path") const {
    if (value.empty()) throw std::invalid_argument(fmt::format("{}.{} is empty: name {}", section_, key, what));
  }

 private:
  template <class T>
  [[noreturn]] void fail(const char* key, const std::string& rule, T value) const {
    throw std::invalid_argument(fmt::format("{}.{} {}, got {}", section_, key, rule, value));
  }
  std::string section_;
};

}  // namespace awm
