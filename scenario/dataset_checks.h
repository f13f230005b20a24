// Internal to scenario/: what the scene-file writer and reader share (the
// content checks a scene passes before it is written and after it is
// read, and the message helpers). Not part of the public dataset API.
#pragma once

#include <fmt/format.h>
#include <hdf5.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "scenario/dataset.h"

namespace awm::dataset_detail {

static_assert(sizeof(AgentState) == 5 * sizeof(float), "AgentState must be 5 packed floats");
static_assert(sizeof(Vec2f) == 2 * sizeof(float), "Vec2f must be 2 packed floats");

inline const char* const kTrafficLightStatusNames[] = {"green", "yellow", "red", "unknown"};
constexpr int kNumTrafficLightStatuses = 4;

template <class T>
std::string join(const std::vector<T>& items, const char* sep) {
  std::string out;
  for (size_t i = 0; i < items.size(); ++i) out += fmt::format("{}{}", i ? sep : "", items[i]);
  return out;
}

/// The names of codes 0 .. n-1 of an enum (the files' name-table attributes).
template <class T>
std::vector<std::string> name_table(int n, const char* (*name)(T)) {
  std::vector<std::string> out;
  for (int i = 0; i < n; ++i) out.emplace_back(name(static_cast<T>(i)));
  return out;
}

inline std::string shape_str(const std::vector<hsize_t>& dims) { return "[" + join(dims, ", ") + "]"; }

inline std::string scene_label(size_t index, uint64_t seed) { return fmt::format("scene {} (seed {})", index, seed); }

/// Physical ranges of scene values (the generator's scenes are far inside).
constexpr float kMaxCoordinate = 1e6f;    ///< |x|, |y| of states, map points, goals (m)
constexpr float kMaxHeading = 1e3f;       ///< |heading| (rad; headings need not be wrapped)
constexpr float kMaxSpeed = 100.f;        ///< m/s
constexpr float kMaxBoxSide = 50.f;       ///< agent length / width (m)
constexpr float kMaxLaneWidth = 50.f;     ///< m
constexpr float kMaxDt = 1.f;             ///< s per step

/// True when each of the n states has |x|, |y| <= kMaxCoordinate, |heading|
/// <= kMaxHeading and speed <= kMaxSpeed (so none is NaN); branch-free.
bool states_plausible(const AgentState* p, size_t n);
/// True when each of the n points has |x|, |y| <= kMaxCoordinate.
bool points_plausible(const Vec2f* p, size_t n);
/// True when every flag is 0 or 1.
bool flags_binary(const uint8_t* v, size_t n);

/// Throws DatasetError("where: what").
[[noreturn]] void fail(const std::string& where, const std::string& what);

/// Scene content checks, shared by the writer (before writing) and the
/// reader (after decoding); `where` prefixes every message.
/// `states_checked` / `points_checked`: the caller already knows that all
/// valid states / map points are finite and all valid flags binary (the
/// reader's flat pre-scan of what it read).
void validate_scene(const Scene& s, int T, const std::string& where, bool states_checked = false,
                    bool points_checked = false);

}  // namespace awm::dataset_detail
