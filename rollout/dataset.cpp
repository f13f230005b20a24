#include "rollout/dataset.h"

#include "rollout/hdf5_handles.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <iterator>
#include <limits>
#include <utility>

namespace awm {

namespace {

using namespace h5;
namespace fs = std::filesystem;

static_assert(sizeof(AgentState) == 5 * sizeof(float), "AgentState must be 5 packed floats");
static_assert(sizeof(Vec2f) == 2 * sizeof(float), "Vec2f must be 2 packed floats");

const char* const kTrafficLightStatusNames[] = {"green", "yellow", "red", "unknown"};
constexpr int kNumTrafficLightStatuses = 4;

template <class T>
std::string join(const std::vector<T>& items, const char* sep) {
  std::string out;
  for (size_t i = 0; i < items.size(); ++i) out += fmt::format("{}{}", i ? sep : "", items[i]);
  return out;
}

std::string shape_str(const std::vector<hsize_t>& dims) { return "[" + join(dims, ", ") + "]"; }

std::string scene_label(size_t index, uint64_t seed) {
  return fmt::format("scene {} (seed {})", index, seed);
}

// True when none of the n floats at p is NaN or +-inf; a flat, branch-free
// scan over the bit patterns so that it vectorises.
bool floats_finite(const void* p, size_t n) {
  const auto* bytes = static_cast<const unsigned char*>(p);
  uint32_t bad = 0;
  for (size_t i = 0; i < n; ++i) {
    uint32_t w;
    std::memcpy(&w, bytes + 4 * i, 4);
    bad |= static_cast<uint32_t>((w & 0x7f800000u) == 0x7f800000u);
  }
  return bad == 0;
}

// True when every flag is 0 or 1.
bool flags_binary(const uint8_t* v, size_t n) {
  unsigned acc = 0;
  for (size_t i = 0; i < n; ++i) acc |= v[i] & 0xfeu;
  return acc == 0;
}

bool state_finite(const AgentState& x) {
  return std::isfinite(x.x) && std::isfinite(x.y) && std::isfinite(x.heading) && std::isfinite(x.vx) &&
         std::isfinite(x.vy);
}

// ---------------------------------------------------------------------------
// Scene content checks, shared by the writer (before writing) and the reader
// (after decoding). `where` prefixes every message.

[[noreturn]] void fail(const std::string& where, const std::string& what) {
  throw DatasetError(where + ": " + what);
}

void check_points(const std::vector<Vec2f>& pts, const std::string& where, const char* kind, size_t index,
                  const char* part = "") {
  if (floats_finite(pts.data(), 2 * pts.size())) return;
  for (size_t i = 0; i < pts.size(); ++i)
    if (!std::isfinite(pts[i].x) || !std::isfinite(pts[i].y))
      fail(where,
           fmt::format("{} {}: {}point {} is not finite ({}, {})", kind, index, part, i, pts[i].x, pts[i].y));
}

// `states_checked` / `points_checked`: the caller already knows that all
// valid states / map points are finite and all valid flags binary (the
// reader's flat pre-scan of what it read).
void validate_scene(const Scene& s, int T, const std::string& where, bool states_checked = false,
                    bool points_checked = false) {
  const int st = static_cast<int>(s.type), sp = static_cast<int>(s.split);
  if (st >= kNumScenarioTypes)
    fail(where, fmt::format("scenario type code {} out of range [0, {})", st, kNumScenarioTypes));
  if (sp >= kNumSplits) fail(where, fmt::format("split code {} out of range [0, {})", sp, kNumSplits));
  if (s.num_steps != T) fail(where, fmt::format("num_steps {} differs from the file's {}", s.num_steps, T));
  if (s.history_steps < 0 || s.history_steps > s.num_steps)
    fail(where, fmt::format("history_steps {} outside [0, num_steps = {}]", s.history_steps, s.num_steps));
  if (!std::isfinite(s.dt) || s.dt <= 0.f)
    fail(where, fmt::format("dt {} is not a positive finite number", s.dt));
  if (!std::isfinite(s.goal.x) || !std::isfinite(s.goal.y))
    fail(where, fmt::format("goal ({}, {}) is not finite", s.goal.x, s.goal.y));
  if (s.agents.empty()) fail(where, "has no agents (agent 0 must be the ego)");

  for (size_t a = 0; a < s.agents.size(); ++a) {
    const Agent& ag = s.agents[a];
    const int code = static_cast<int>(ag.type);
    if (code >= kNumAgentTypes)
      fail(where, fmt::format("agent {}: type code {} out of range [0, {})", a, code, kNumAgentTypes));
    if (!std::isfinite(ag.length) || !std::isfinite(ag.width) || ag.length < 0.f || ag.width < 0.f)
      fail(where,
           fmt::format("agent {}: box {} x {} is not a finite non-negative size", a, ag.length, ag.width));
    if (ag.states.size() != static_cast<size_t>(T) || ag.valid.size() != static_cast<size_t>(T))
      fail(where, fmt::format("agent {}: has {} states and {} valid flags, expected num_steps = {}", a,
                              ag.states.size(), ag.valid.size(), T));
    if (states_checked || (floats_finite(ag.states.data(), 5 * ag.states.size()) &&
                           flags_binary(ag.valid.data(), ag.valid.size())))
      continue;
    for (int t = 0; t < T; ++t) {
      const AgentState& x = ag.states[t];
      if (ag.valid[t] > 1)
        fail(where, fmt::format("agent {}: valid flag {} at step {} (must be 0 or 1)", a, ag.valid[t], t));
      if (ag.valid[t] && !state_finite(x))
        fail(where,
             fmt::format("agent {}: state at step {} is not finite (x={}, y={}, heading={}, vx={}, vy={})", a,
                         t, x.x, x.y, x.heading, x.vx, x.vy));
    }
  }

  const int n = static_cast<int>(s.map.lanes.size());
  auto check_link = [&](int32_t v, int lo, size_t lane, const char* what) {
    if (v < lo || v >= n)
      fail(where, fmt::format("lane {}: {} {} out of range [{}, {}) (the scene has {} lanes)", lane, what, v,
                              lo, n, n));
  };
  for (size_t l = 0; l < s.map.lanes.size(); ++l) {
    const Lane& lane = s.map.lanes[l];
    if (!points_checked) {
      check_points(lane.centerline, where, "lane", l, "centerline ");
      check_points(lane.left_boundary, where, "lane", l, "left boundary ");
      check_points(lane.right_boundary, where, "lane", l, "right boundary ");
    }
    if (!std::isfinite(lane.width) || !std::isfinite(lane.speed_limit))
      fail(where,
           fmt::format("lane {}: width {} / speed limit {} not finite", l, lane.width, lane.speed_limit));
    check_link(lane.left, -1, l, "left neighbour");
    check_link(lane.right, -1, l, "right neighbour");
    if (lane.lane_group < -1) fail(where, fmt::format("lane {}: lane_group {} < -1", l, lane.lane_group));
    for (int32_t v : lane.successors) check_link(v, 0, l, "successor");
    for (int32_t v : lane.predecessors) check_link(v, 0, l, "predecessor");
  }
  for (size_t c = 0; c < s.map.crosswalks.size() && !points_checked; ++c)
    check_points(s.map.crosswalks[c].polygon, where, "crosswalk", c);
  for (size_t d = 0; d < s.map.drivable_area.size() && !points_checked; ++d)
    check_points(s.map.drivable_area[d], where, "drivable polygon", d);
  for (size_t r = 0; r < s.route.size(); ++r)
    if (s.route[r] < 0 || s.route[r] >= n)
      fail(where, fmt::format("route entry {}: lane {} out of range [0, {})", r, s.route[r], n));
  for (size_t g = 0; g < s.traffic_lights.size(); ++g) {
    const TrafficLight& tl = s.traffic_lights[g];
    if (tl.lane < 0 || tl.lane >= n)
      fail(where, fmt::format("traffic light {}: lane {} out of range [0, {})", g, tl.lane, n));
    if (tl.status.size() != static_cast<size_t>(T))
      fail(where, fmt::format("traffic light {}: has {} status entries, expected num_steps = {}", g,
                              tl.status.size(), T));
    for (int t = 0; t < T; ++t)
      if (tl.status[t] >= kNumTrafficLightStatuses)
        fail(where, fmt::format("traffic light {}: status code {} at step {} out of range [0, {})", g,
                                tl.status[t], t, kNumTrafficLightStatuses));
  }
}

// ---------------------------------------------------------------------------
// Writing

PlistH no_times_plist(hid_t cls) {
  PlistH p(H5Pcreate(cls));
  if (!p.valid() || H5Pset_obj_track_times(p.get(), 0) < 0)
    throw DatasetError("creating an HDF5 property list failed" + hdf5_detail());
  return p;
}

TypeH fixed_string_type(size_t max_len) {
  TypeH t(H5Tcopy(H5T_C_S1));
  if (!t.valid() || H5Tset_size(t.get(), max_len + 1) < 0 || H5Tset_strpad(t.get(), H5T_STR_NULLTERM) < 0 ||
      H5Tset_cset(t.get(), H5T_CSET_ASCII) < 0)
    throw DatasetError("creating an HDF5 string type failed" + hdf5_detail());
  return t;
}

void write_string_attr(hid_t obj, const char* name, const std::vector<std::string>& values, bool scalar) {
  size_t max_len = 0;
  for (const auto& v : values) max_len = std::max(max_len, v.size());
  TypeH type = fixed_string_type(max_len);
  std::vector<char> buf(values.size() * (max_len + 1), '\0');
  for (size_t i = 0; i < values.size(); ++i)
    std::memcpy(&buf[i * (max_len + 1)], values[i].data(), values[i].size());
  const hsize_t n = values.size();
  SpaceH space(scalar ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &n, nullptr));
  AttrH attr(H5Acreate2(obj, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT));
  if (!attr.valid() || H5Awrite(attr.get(), type.get(), buf.data()) < 0)
    throw DatasetError(fmt::format("writing attribute '{}' failed{}", name, hdf5_detail()));
}

template <class T>
void write_scalar_attr(hid_t obj, const char* name, T value) {
  SpaceH space(H5Screate(H5S_SCALAR));
  AttrH attr(H5Acreate2(obj, name, H5Of<T>::file(), space.get(), H5P_DEFAULT, H5P_DEFAULT));
  if (!attr.valid() || H5Awrite(attr.get(), H5Of<T>::mem(), &value) < 0)
    throw DatasetError(fmt::format("writing attribute '{}' failed{}", name, hdf5_detail()));
}

// Streams rows of one fixed-size dataset to disk in ~4 MiB hyperslab writes.
class ColumnWriter {
 public:
  ColumnWriter(hid_t parent, const std::string& name, hid_t file_type, hid_t mem_type, size_t elem_size,
               std::vector<hsize_t> dims)
      : name_(name), mem_type_(mem_type), dims_(std::move(dims)) {
    row_elems_ = 1;
    for (size_t i = 1; i < dims_.size(); ++i) row_elems_ *= dims_[i];
    row_bytes_ = row_elems_ * elem_size;
    PlistH dcpl = no_times_plist(H5P_DATASET_CREATE);
    SpaceH space(H5Screate_simple(static_cast<int>(dims_.size()), dims_.data(), nullptr));
    if (!space.valid() || H5Pset_layout(dcpl.get(), H5D_CONTIGUOUS) < 0 ||
        H5Pset_fill_time(dcpl.get(), H5D_FILL_TIME_NEVER) < 0)
      throw DatasetError(fmt::format("creating dataset '{}' failed{}", name_, hdf5_detail()));
    ds_ = DatasetH(
        H5Dcreate2(parent, name.c_str(), file_type, space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT));
    if (!ds_.valid()) throw DatasetError(fmt::format("creating dataset '{}' failed{}", name_, hdf5_detail()));
  }

  void append(const void* data, size_t rows) {
    if (rows == 0) return;
    if (row_bytes_ > 0) {
      const auto* p = static_cast<const unsigned char*>(data);
      buf_.insert(buf_.end(), p, p + rows * row_bytes_);
    }
    pending_ += rows;
    if (buf_.size() >= kFlushBytes) flush();
  }
  template <class T>
  void push(const T& value) {
    append(&value, 1);
  }

  void finish() {
    flush();
    if (written_ != dims_[0])
      throw DatasetError(
          fmt::format("internal error: dataset '{}' got {} rows, expected {}", name_, written_, dims_[0]));
    if (!ds_.close()) throw DatasetError(fmt::format("closing dataset '{}' failed{}", name_, hdf5_detail()));
  }

 private:
  static constexpr size_t kFlushBytes = size_t(4) << 20;

  void flush() {
    if (pending_ == 0) return;
    if (written_ + pending_ > dims_[0])
      throw DatasetError(fmt::format("internal error: too many rows for dataset '{}'", name_));
    if (row_elems_ > 0) {
      std::vector<hsize_t> start(dims_.size(), 0), count(dims_);
      start[0] = written_;
      count[0] = pending_;
      SpaceH file_space(H5Dget_space(ds_.get()));
      SpaceH mem_space(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr));
      if (!file_space.valid() || !mem_space.valid() ||
          H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(),
                              nullptr) < 0 ||
          H5Dwrite(ds_.get(), mem_type_, mem_space.get(), file_space.get(), H5P_DEFAULT, buf_.data()) < 0)
        throw DatasetError(fmt::format("writing dataset '{}' failed{}", name_, hdf5_detail()));
    }
    written_ += pending_;
    pending_ = 0;
    buf_.clear();
  }

  std::string name_;
  hid_t mem_type_;
  std::vector<hsize_t> dims_;
  hsize_t row_elems_ = 1;
  size_t row_bytes_ = 0;
  DatasetH ds_;
  std::vector<unsigned char> buf_;
  hsize_t pending_ = 0;
  hsize_t written_ = 0;
};

// Creates the dataset `name` of element type T and shape dims, lets `fill`
// append all rows, then checks the row count.
template <class T, class Fill>
void write_column(hid_t parent, const std::string& name, std::vector<hsize_t> dims, Fill&& fill) {
  ColumnWriter col(parent, name, H5Of<T>::file(), H5Of<T>::mem(), sizeof(T), std::move(dims));
  fill(col);
  col.finish();
}

GroupH make_group(hid_t file, const char* name) {
  PlistH gcpl = no_times_plist(H5P_GROUP_CREATE);
  GroupH g(H5Gcreate2(file, name, H5P_DEFAULT, gcpl.get(), H5P_DEFAULT));
  if (!g.valid()) throw DatasetError(fmt::format("creating group '{}' failed{}", name, hdf5_detail()));
  return g;
}

template <class T>
std::vector<std::string> name_table(int n, const char* (*name)(T)) {
  std::vector<std::string> out;
  for (int i = 0; i < n; ++i) out.emplace_back(name(static_cast<T>(i)));
  return out;
}

void write_file(const std::string& file_path, const std::vector<Scene>& scenes, int T) {
  const hsize_t S = scenes.size();
  const hsize_t HT = static_cast<hsize_t>(T);
  hsize_t A = 0, N = 0, C = 0, D = 0, R = 0, L = 0;
  for (const Scene& s : scenes) {
    A += s.agents.size();
    N += s.map.lanes.size();
    C += s.map.crosswalks.size();
    D += s.map.drivable_area.size();
    R += s.route.size();
    L += s.traffic_lights.size();
  }

  PlistH fcpl = no_times_plist(H5P_FILE_CREATE);
  FileH file(H5Fcreate(file_path.c_str(), H5F_ACC_TRUNC, fcpl.get(), H5P_DEFAULT));
  if (!file.valid()) throw DatasetError("cannot create '" + file_path + "'" + hdf5_detail());
  const hid_t f = file.get();

  write_string_attr(f, "format", {kDatasetFormat}, true);
  write_scalar_attr<int32_t>(f, "format_version", kDatasetFormatVersion);
  write_scalar_attr<uint64_t>(f, "num_scenes", S);
  write_scalar_attr<int32_t>(f, "num_steps", T);
  write_string_attr(f, "scenario_types", name_table<ScenarioType>(kNumScenarioTypes, scenario_type_name),
                    false);
  write_string_attr(f, "splits", name_table<Split>(kNumSplits, split_name), false);
  write_string_attr(f, "agent_types", name_table<AgentType>(kNumAgentTypes, agent_type_name), false);
  write_string_attr(
      f, "traffic_light_statuses",
      std::vector<std::string>(kTrafficLightStatusNames, kTrafficLightStatusNames + kNumTrafficLightStatuses),
      false);

  // Per scene, then CSR offsets into the child tables.
  {
    GroupH g = make_group(f, "scenes");
    const hid_t h = g.get();
    write_column<uint64_t>(h, "seed", {S}, [&](ColumnWriter& c) {
      for (const Scene& s : scenes) c.push(s.seed);
    });
    write_column<uint8_t>(h, "type", {S}, [&](ColumnWriter& c) {
      for (const Scene& s : scenes) c.push(static_cast<uint8_t>(s.type));
    });
    write_column<uint8_t>(h, "split", {S}, [&](ColumnWriter& c) {
      for (const Scene& s : scenes) c.push(static_cast<uint8_t>(s.split));
    });
    write_column<int32_t>(h, "num_steps", {S}, [&](ColumnWriter& c) {
      for (const Scene& s : scenes) c.push(s.num_steps);
    });
    write_column<int32_t>(h, "history_steps", {S}, [&](ColumnWriter& c) {
      for (const Scene& s : scenes) c.push(s.history_steps);
    });
    write_column<float>(h, "dt", {S}, [&](ColumnWriter& c) {
      for (const Scene& s : scenes) c.push(s.dt);
    });
    write_column<float>(h, "goal", {S, 2}, [&](ColumnWriter& c) {
      for (const Scene& s : scenes) c.push(s.goal);
    });
    auto offsets = [&](const char* name, auto count) {
      write_column<int64_t>(h, name, {S + 1}, [&](ColumnWriter& c) {
        int64_t o = 0;
        c.push(o);
        for (const Scene& s : scenes) c.push(o += static_cast<int64_t>(count(s)));
      });
    };
    offsets("agent_offsets", [](const Scene& s) { return s.agents.size(); });
    offsets("lane_offsets", [](const Scene& s) { return s.map.lanes.size(); });
    offsets("crosswalk_offsets", [](const Scene& s) { return s.map.crosswalks.size(); });
    offsets("drivable_offsets", [](const Scene& s) { return s.map.drivable_area.size(); });
    offsets("route_offsets", [](const Scene& s) { return s.route.size(); });
    offsets("light_offsets", [](const Scene& s) { return s.traffic_lights.size(); });
  }

  {
    GroupH g = make_group(f, "agents");
    const hid_t h = g.get();
    auto each = [&](auto fn) {
      return [&, fn](ColumnWriter& c) {
        for (const Scene& s : scenes)
          for (const Agent& a : s.agents) fn(c, a);
      };
    };
    write_column<uint8_t>(
        h, "type", {A}, each([](ColumnWriter& c, const Agent& a) { c.push(static_cast<uint8_t>(a.type)); }));
    write_column<float>(h, "length", {A}, each([](ColumnWriter& c, const Agent& a) { c.push(a.length); }));
    write_column<float>(h, "width", {A}, each([](ColumnWriter& c, const Agent& a) { c.push(a.width); }));
    write_column<float>(h, "states", {A, HT, 5},
                        each([](ColumnWriter& c, const Agent& a) { c.append(a.states.data(), 1); }));
    write_column<uint8_t>(h, "valid", {A, HT},
                          each([](ColumnWriter& c, const Agent& a) { c.append(a.valid.data(), 1); }));
  }

  {
    GroupH g = make_group(f, "lanes");
    const hid_t h = g.get();
    auto each = [&](auto fn) {
      return [&, fn](ColumnWriter& c) {
        for (const Scene& s : scenes)
          for (const Lane& l : s.map.lanes) fn(c, l);
      };
    };
    write_column<float>(h, "width", {N}, each([](ColumnWriter& c, const Lane& l) { c.push(l.width); }));
    write_column<float>(h, "speed_limit", {N},
                        each([](ColumnWriter& c, const Lane& l) { c.push(l.speed_limit); }));
    write_column<int32_t>(h, "left", {N}, each([](ColumnWriter& c, const Lane& l) { c.push(l.left); }));
    write_column<int32_t>(h, "right", {N}, each([](ColumnWriter& c, const Lane& l) { c.push(l.right); }));
    write_column<int32_t>(h, "lane_group", {N},
                          each([](ColumnWriter& c, const Lane& l) { c.push(l.lane_group); }));
    write_column<uint8_t>(h, "is_connector", {N}, each([](ColumnWriter& c, const Lane& l) {
                            c.push(static_cast<uint8_t>(l.is_connector ? 1 : 0));
                          }));
    // A variable-length member of every lane: offsets [N+1] and values.
    auto ragged = [&](const char* off_name, const char* values_name, auto member, auto value_type,
                      std::vector<hsize_t> inner) {
      using V = decltype(value_type);
      hsize_t total = 0;
      for (const Scene& s : scenes)
        for (const Lane& l : s.map.lanes) total += member(l).size();
      write_column<int64_t>(h, off_name, {N + 1}, [&](ColumnWriter& c) {
        int64_t o = 0;
        c.push(o);
        for (const Scene& s : scenes)
          for (const Lane& l : s.map.lanes) c.push(o += static_cast<int64_t>(member(l).size()));
      });
      inner.insert(inner.begin(), total);
      write_column<V>(h, values_name, inner, [&](ColumnWriter& c) {
        for (const Scene& s : scenes)
          for (const Lane& l : s.map.lanes) c.append(member(l).data(), member(l).size());
      });
    };
    ragged("centerline_offsets", "centerline", [](const Lane& l) -> const auto& { return l.centerline; }, 0.f,
           {2});
    ragged("left_offsets", "left_boundary", [](const Lane& l) -> const auto& { return l.left_boundary; }, 0.f,
           {2});
    ragged("right_offsets", "right_boundary", [](const Lane& l) -> const auto& { return l.right_boundary; },
           0.f, {2});
    ragged("succ_offsets", "successors", [](const Lane& l) -> const auto& { return l.successors; },
           int32_t(0), {});
    ragged("pred_offsets", "predecessors", [](const Lane& l) -> const auto& { return l.predecessors; },
           int32_t(0), {});
  }

  // Polygon tables: offsets [K+1] into points [P, 2].
  auto polygons = [&](const char* group, hsize_t K, auto for_each_polygon) {
    GroupH g = make_group(f, group);
    hsize_t P = 0;
    for_each_polygon([&](const std::vector<Vec2f>& poly) { P += poly.size(); });
    write_column<int64_t>(g.get(), "point_offsets", {K + 1}, [&](ColumnWriter& c) {
      int64_t o = 0;
      c.push(o);
      for_each_polygon(
          [&](const std::vector<Vec2f>& poly) { c.push(o += static_cast<int64_t>(poly.size())); });
    });
    write_column<float>(g.get(), "points", {P, 2}, [&](ColumnWriter& c) {
      for_each_polygon([&](const std::vector<Vec2f>& poly) { c.append(poly.data(), poly.size()); });
    });
  };
  polygons("crosswalks", C, [&](auto fn) {
    for (const Scene& s : scenes)
      for (const Crosswalk& cw : s.map.crosswalks) fn(cw.polygon);
  });
  polygons("drivable", D, [&](auto fn) {
    for (const Scene& s : scenes)
      for (const auto& poly : s.map.drivable_area) fn(poly);
  });

  {
    GroupH g = make_group(f, "routes");
    write_column<int32_t>(g.get(), "lane", {R}, [&](ColumnWriter& c) {
      for (const Scene& s : scenes) c.append(s.route.data(), s.route.size());
    });
  }
  {
    GroupH g = make_group(f, "traffic_lights");
    write_column<int32_t>(g.get(), "lane", {L}, [&](ColumnWriter& c) {
      for (const Scene& s : scenes)
        for (const TrafficLight& tl : s.traffic_lights) c.push(tl.lane);
    });
    write_column<uint8_t>(g.get(), "status", {L, HT}, [&](ColumnWriter& c) {
      for (const Scene& s : scenes)
        for (const TrafficLight& tl : s.traffic_lights) c.append(tl.status.data(), 1);
    });
  }

  if (!file.close()) throw DatasetError("closing '" + file_path + "' failed" + hdf5_detail());
}

void fsync_file(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0)
    throw DatasetError(fmt::format("cannot reopen '{}' to sync it: {}", path, std::strerror(errno)));
  const int r = ::fsync(fd);
  const int e = errno;
  ::close(fd);
  if (r != 0) throw DatasetError(fmt::format("fsync of '{}' failed: {}", path, std::strerror(e)));
}

// ---------------------------------------------------------------------------
// Reading: the required datasets and their shapes.

enum Ds : int {
  kScSeed,
  kScType,
  kScSplit,
  kScNumSteps,
  kScHistory,
  kScDt,
  kScGoal,
  kScAgentOff,
  kScLaneOff,
  kScCrosswalkOff,
  kScDrivableOff,
  kScRouteOff,
  kScLightOff,
  kAgType,
  kAgLength,
  kAgWidth,
  kAgStates,
  kAgValid,
  kLnWidth,
  kLnSpeed,
  kLnLeft,
  kLnRight,
  kLnGroup,
  kLnConnector,
  kLnCenterOff,
  kLnCenter,
  kLnLeftOff,
  kLnLeftB,
  kLnRightOff,
  kLnRightB,
  kLnSuccOff,
  kLnSucc,
  kLnPredOff,
  kLnPred,
  kCwOff,
  kCwPoints,
  kDrvOff,
  kDrvPoints,
  kRouteLane,
  kLightLane,
  kLightStatus,
  kNumDs
};

// Symbolic dimensions. kFree: any length (a values table, checked through
// the offsets that index it).
enum Sym : uint8_t { kS, kS1, kA, kT, kN, kN1, kC1, kD1, kR, kL, kFree, k2, k5 };

struct Spec {
  const char* path;
  H5T_class_t cls;
  int rank;
  Sym dims[3];
};

constexpr H5T_class_t kI = H5T_INTEGER, kF = H5T_FLOAT;
const Spec kSpecs[kNumDs] = {
    {"/scenes/seed", kI, 1, {kS}},
    {"/scenes/type", kI, 1, {kS}},
    {"/scenes/split", kI, 1, {kS}},
    {"/scenes/num_steps", kI, 1, {kS}},
    {"/scenes/history_steps", kI, 1, {kS}},
    {"/scenes/dt", kF, 1, {kS}},
    {"/scenes/goal", kF, 2, {kS, k2}},
    {"/scenes/agent_offsets", kI, 1, {kS1}},
    {"/scenes/lane_offsets", kI, 1, {kS1}},
    {"/scenes/crosswalk_offsets", kI, 1, {kS1}},
    {"/scenes/drivable_offsets", kI, 1, {kS1}},
    {"/scenes/route_offsets", kI, 1, {kS1}},
    {"/scenes/light_offsets", kI, 1, {kS1}},
    {"/agents/type", kI, 1, {kA}},
    {"/agents/length", kF, 1, {kA}},
    {"/agents/width", kF, 1, {kA}},
    {"/agents/states", kF, 3, {kA, kT, k5}},
    {"/agents/valid", kI, 2, {kA, kT}},
    {"/lanes/width", kF, 1, {kN}},
    {"/lanes/speed_limit", kF, 1, {kN}},
    {"/lanes/left", kI, 1, {kN}},
    {"/lanes/right", kI, 1, {kN}},
    {"/lanes/lane_group", kI, 1, {kN}},
    {"/lanes/is_connector", kI, 1, {kN}},
    {"/lanes/centerline_offsets", kI, 1, {kN1}},
    {"/lanes/centerline", kF, 2, {kFree, k2}},
    {"/lanes/left_offsets", kI, 1, {kN1}},
    {"/lanes/left_boundary", kF, 2, {kFree, k2}},
    {"/lanes/right_offsets", kI, 1, {kN1}},
    {"/lanes/right_boundary", kF, 2, {kFree, k2}},
    {"/lanes/succ_offsets", kI, 1, {kN1}},
    {"/lanes/successors", kI, 1, {kFree}},
    {"/lanes/pred_offsets", kI, 1, {kN1}},
    {"/lanes/predecessors", kI, 1, {kFree}},
    {"/crosswalks/point_offsets", kI, 1, {kC1}},
    {"/crosswalks/points", kF, 2, {kFree, k2}},
    {"/drivable/point_offsets", kI, 1, {kD1}},
    {"/drivable/points", kF, 2, {kFree, k2}},
    {"/routes/lane", kI, 1, {kR}},
    {"/traffic_lights/lane", kI, 1, {kL}},
    {"/traffic_lights/status", kI, 2, {kL, kT}},
};

// Offsets and the table whose rows they index (`child_is_offsets`: the
// child is itself an offsets array, one row longer than its table).
struct SceneOffsets {
  Ds offsets;
  Ds child;
  bool child_is_offsets = false;
};
const SceneOffsets kSceneOffsets[] = {
    {kScAgentOff, kAgType},          {kScLaneOff, kLnWidth},    {kScCrosswalkOff, kCwOff, true},
    {kScDrivableOff, kDrvOff, true}, {kScRouteOff, kRouteLane}, {kScLightOff, kLightLane},
};
// Lower-level offsets and the values table they index.
const SceneOffsets kChildOffsets[] = {
    {kLnCenterOff, kLnCenter}, {kLnLeftOff, kLnLeftB}, {kLnRightOff, kLnRightB}, {kLnSuccOff, kLnSucc},
    {kLnPredOff, kLnPred},     {kCwOff, kCwPoints},    {kDrvOff, kDrvPoints},
};

const char* class_name(H5T_class_t c) {
  switch (c) {
    case H5T_INTEGER:
      return "integer";
    case H5T_FLOAT:
      return "float";
    case H5T_STRING:
      return "string";
    case H5T_COMPOUND:
      return "compound";
    case H5T_ENUM:
      return "enum";
    case H5T_ARRAY:
      return "array";
    case H5T_VLEN:
      return "vlen";
    default:
      return "other";
  }
}

}  // namespace

// ---------------------------------------------------------------------------

void write_dataset(const std::string& path, const std::vector<Scene>& scenes) {
  init_hdf5();
  const std::string where = "cannot write dataset '" + path + "'";
  const int T = scenes.empty() ? 0 : scenes.front().num_steps;
  if (T < 0) fail(where, fmt::format("{}: negative num_steps {}", scene_label(0, scenes[0].seed), T));
  for (size_t i = 0; i < scenes.size(); ++i) {
    if (scenes[i].num_steps != T)
      fail(where,
           fmt::format("scenes differ in num_steps (scene 0 has {}, {} has {}); a file holds one num_steps",
                       T, scene_label(i, scenes[i].seed), scenes[i].num_steps));
    validate_scene(scenes[i], T, where + ": " + scene_label(i, scenes[i].seed));
  }

  const std::string tmp = fmt::format("{}.tmp.{}", path, static_cast<long>(::getpid()));
  try {
    const fs::path parent = fs::path(path).parent_path();
    if (!parent.empty()) {
      std::error_code ec;
      fs::create_directories(parent, ec);
      if (ec) fail(where, fmt::format("cannot create directory '{}': {}", parent.string(), ec.message()));
    }
    write_file(tmp, scenes, T);
    fsync_file(tmp);
    if (std::rename(tmp.c_str(), path.c_str()) != 0)
      fail(where, fmt::format("renaming '{}' onto it failed: {}", tmp, std::strerror(errno)));
  } catch (const std::exception& e) {
    std::error_code ec;
    fs::remove(tmp, ec);
    const std::string msg = e.what();
    if (msg.rfind(where, 0) == 0) throw DatasetError(msg);
    throw DatasetError(where + ": " + msg);
  }
}

// ---------------------------------------------------------------------------

namespace {

template <class T>
struct Span {
  const T* ptr = nullptr;
  size_t n = 0;
  const T* data() const { return ptr; }
  size_t size() const { return n; }
};

// Per-thread read buffers for the large arrays of read_range, kept between
// calls up to kKeepScratchBytes.
struct Scratch {
  std::vector<AgentState> states;
  std::vector<uint8_t> valid, status;
  std::vector<Vec2f> center, left, right, crosswalk, drivable;
  size_t bytes() const {
    return states.size() * sizeof(AgentState) + valid.size() + status.size() +
           (center.size() + left.size() + right.size() + crosswalk.size() + drivable.size()) * sizeof(Vec2f);
  }
};
constexpr size_t kKeepScratchBytes = size_t(64) << 20;
constexpr size_t kStateBlockBytes = size_t(4) << 20;

}  // namespace

struct DatasetReader::Impl {
  std::string path;
  std::string where;  // "dataset 'PATH'"
  FileH file;
  std::array<DatasetH, kNumDs> ds;
  std::array<std::vector<hsize_t>, kNumDs> dims;
  int T = 0;
  size_t S = 0;

  // The per-scene index, [S] / [S+1].
  std::vector<uint64_t> seed;
  std::vector<uint8_t> type, split;
  std::vector<int32_t> num_steps, history_steps;
  std::vector<float> dt;
  std::vector<Vec2f> goal;
  std::array<std::vector<int64_t>, std::size(kSceneOffsets)> offsets;
  const std::vector<int64_t>& agent_off() const { return offsets[0]; }
  const std::vector<int64_t>& lane_off() const { return offsets[1]; }
  const std::vector<int64_t>& crosswalk_off() const { return offsets[2]; }
  const std::vector<int64_t>& drivable_off() const { return offsets[3]; }
  const std::vector<int64_t>& route_off() const { return offsets[4]; }
  const std::vector<int64_t>& light_off() const { return offsets[5]; }

  [[noreturn]] void error(const std::string& what) const { throw DatasetError(where + ": " + what); }
  std::string scene_where(size_t i) const { return where + ": " + scene_label(i, seed[i]); }

  // Reads rows [begin, end) of dataset d (all trailing dimensions) into out.
  void read_rows(Ds d, hid_t mem_type, hsize_t begin, hsize_t end, void* out) const {
    const std::vector<hsize_t>& full = dims[d];
    std::vector<hsize_t> start(full.size(), 0), count(full);
    start[0] = begin;
    count[0] = end - begin;
    hsize_t n = 1;
    for (hsize_t c : count) n *= c;
    if (n == 0) return;
    SpaceH file_space(H5Dget_space(ds[d].get()));
    SpaceH mem_space(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr));
    if (!file_space.valid() || !mem_space.valid() ||
        H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr) <
            0 ||
        H5Dread(ds[d].get(), mem_type, mem_space.get(), file_space.get(), H5P_DEFAULT, out) < 0)
      error(fmt::format("reading rows [{}, {}) of '{}' failed{}", begin, end, kSpecs[d].path, hdf5_detail()));
  }
  template <class T>
  std::vector<T> read_vec(Ds d, hsize_t begin, hsize_t end) const {
    std::vector<T> v(end - begin);
    read_rows(d, H5Of<T>::mem(), begin, end, v.data());
    return v;
  }
  // Elements in rows [begin, end) of d, counting trailing dimensions.
  hsize_t elements(Ds d, hsize_t begin, hsize_t end) const {
    hsize_t n = end - begin;
    for (size_t k = 1; k < dims[d].size(); ++k) n *= dims[d][k];
    return n;
  }
  // Rows [begin, end) of d into `buf`, which only ever grows (so a reused
  // thread-local buffer is neither re-zeroed nor re-faulted). Elem is a
  // scalar or a packed float struct (Vec2f, AgentState).
  template <class Elem>
  Span<Elem> read_into(Ds d, hid_t mem_type, hsize_t scalar_size, hsize_t begin, hsize_t end,
                       std::vector<Elem>& buf) const {
    const size_t n = static_cast<size_t>(elements(d, begin, end) * scalar_size / sizeof(Elem));
    if (buf.size() < n) buf.resize(n + n / 4);
    read_rows(d, mem_type, begin, end, buf.data());
    return {buf.data(), n};
  }
  template <class Elem>
  Span<Elem> read_points(Ds d, hsize_t begin, hsize_t end, std::vector<Elem>& buf) const {
    return read_into(d, H5T_NATIVE_FLOAT, sizeof(float), begin, end, buf);
  }

  bool has_attr(const char* name) const { return H5Aexists(file.get(), name) > 0; }

  AttrH open_attr(const char* name) const {
    if (!has_attr(name)) error(fmt::format("missing root attribute '{}' (not an AWM scene file?)", name));
    AttrH a(H5Aopen(file.get(), name, H5P_DEFAULT));
    if (!a.valid()) error(fmt::format("cannot open root attribute '{}'{}", name, hdf5_detail()));
    return a;
  }

  int64_t read_int_attr(const char* name) const {
    AttrH a = open_attr(name);
    TypeH type(H5Aget_type(a.get()));
    SpaceH space(H5Aget_space(a.get()));
    if (H5Tget_class(type.get()) != H5T_INTEGER || H5Sget_simple_extent_npoints(space.get()) != 1)
      error(fmt::format("root attribute '{}' must be a scalar integer", name));
    int64_t v = 0;
    if (H5Aread(a.get(), H5T_NATIVE_INT64, &v) < 0)
      error(fmt::format("cannot read root attribute '{}'{}", name, hdf5_detail()));
    return v;
  }

  std::vector<std::string> read_string_attr(const char* name) const {
    AttrH a = open_attr(name);
    TypeH type(H5Aget_type(a.get()));
    SpaceH space(H5Aget_space(a.get()));
    if (H5Tget_class(type.get()) != H5T_STRING)
      error(fmt::format("root attribute '{}' must be a string", name));
    const hssize_t n = H5Sget_simple_extent_npoints(space.get());
    if (n < 0) error(fmt::format("cannot read root attribute '{}'{}", name, hdf5_detail()));
    std::vector<std::string> out;
    if (H5Tis_variable_str(type.get()) > 0) {
      TypeH mem(H5Tcopy(H5T_C_S1));
      H5Tset_size(mem.get(), H5T_VARIABLE);
      std::vector<char*> buf(static_cast<size_t>(n), nullptr);
      if (H5Aread(a.get(), mem.get(), buf.data()) < 0)
        error(fmt::format("cannot read root attribute '{}'{}", name, hdf5_detail()));
      for (char* s : buf) out.emplace_back(s ? s : "");
      H5Dvlen_reclaim(mem.get(), space.get(), H5P_DEFAULT, buf.data());
    } else {
      const size_t size = H5Tget_size(type.get());
      std::vector<char> buf(static_cast<size_t>(n) * size + 1, '\0');
      if (size == 0 || H5Aread(a.get(), type.get(), buf.data()) < 0)
        error(fmt::format("cannot read root attribute '{}'{}", name, hdf5_detail()));
      for (hssize_t i = 0; i < n; ++i) {
        const char* s = &buf[static_cast<size_t>(i) * size];
        out.emplace_back(s, strnlen(s, size));
      }
    }
    return out;
  }

  // The file's code -> name table must agree with this build's.
  void check_name_table(const char* attr, const std::vector<std::string>& expected) const {
    const std::vector<std::string> names = read_string_attr(attr);
    if (names.size() > expected.size())
      error(
          fmt::format("root attribute '{}' lists {} names, this build knows {}; the file is from a newer AWM",
                      attr, names.size(), expected.size()));
    for (size_t i = 0; i < names.size(); ++i)
      if (names[i] != expected[i])
        error(fmt::format("root attribute '{}': code {} is '{}' in the file but '{}' in this build", attr, i,
                          names[i], expected[i]));
  }

  void open_datasets() {
    for (int d = 0; d < kNumDs; ++d) {
      const Spec& sp = kSpecs[d];
      if (H5Lexists(file.get(), sp.path, H5P_DEFAULT) <= 0 ||
          H5Oexists_by_name(file.get(), sp.path, H5P_DEFAULT) <= 0)
        error(fmt::format("missing dataset '{}'", sp.path));
      ds[d] = DatasetH(H5Dopen2(file.get(), sp.path, H5P_DEFAULT));
      if (!ds[d].valid()) error(fmt::format("'{}' is not a readable dataset{}", sp.path, hdf5_detail()));
      TypeH type(H5Dget_type(ds[d].get()));
      const H5T_class_t cls = H5Tget_class(type.get());
      if (cls != sp.cls)
        error(fmt::format("dataset '{}' has dtype class {}, expected {}", sp.path, class_name(cls),
                          class_name(sp.cls)));
      SpaceH space(H5Dget_space(ds[d].get()));
      const int rank = H5Sget_simple_extent_ndims(space.get());
      if (rank < 0) error(fmt::format("cannot read the shape of '{}'{}", sp.path, hdf5_detail()));
      dims[d].assign(static_cast<size_t>(rank), 0);
      if (rank > 0) H5Sget_simple_extent_dims(space.get(), dims[d].data(), nullptr);
      if (rank != sp.rank)
        error(fmt::format("dataset '{}' has rank {} (shape {}), expected rank {}", sp.path, rank,
                          shape_str(dims[d]), sp.rank));
    }
  }

  void check_shapes() {
    auto len = [&](Ds d) -> int64_t { return static_cast<int64_t>(dims[d][0]); };
    if (len(kCwOff) < 1)
      error("dataset '/crosswalks/point_offsets' is empty, expected at least the leading 0");
    if (len(kDrvOff) < 1)
      error("dataset '/drivable/point_offsets' is empty, expected at least the leading 0");
    const int64_t S64 = len(kScSeed), N64 = len(kLnWidth);
    int64_t value[] = {S64,
                       S64 + 1,
                       len(kAgType),
                       static_cast<int64_t>(dims[kAgStates][1]),
                       N64,
                       N64 + 1,
                       len(kCwOff),
                       len(kDrvOff),
                       len(kRouteLane),
                       len(kLightLane),
                       -1,
                       2,
                       5};
    const char* name[] = {"S", "S+1", "A", "T", "N", "N+1", "C+1", "D+1", "R", "L", "*", "", ""};
    for (int d = 0; d < kNumDs; ++d) {
      const Spec& sp = kSpecs[d];
      bool ok = true;
      std::vector<std::string> expected;
      for (int k = 0; k < sp.rank; ++k) {
        const int64_t v = value[sp.dims[k]];
        if (v >= 0 && static_cast<int64_t>(dims[d][k]) != v) ok = false;
        const std::string nm = name[sp.dims[k]];
        expected.push_back(nm.empty() ? std::to_string(v) : v < 0 ? nm : fmt::format("{}={}", nm, v));
      }
      if (!ok)
        error(fmt::format("dataset '{}' has shape {}, expected [{}]", sp.path, shape_str(dims[d]),
                          join(expected, ", ")));
    }
    S = static_cast<size_t>(S64);
    T = static_cast<int>(dims[kAgStates][1]);
  }

  void check_offsets(const std::vector<int64_t>& off, Ds d, Ds child, bool child_is_offsets) const {
    const int64_t n = static_cast<int64_t>(dims[child][0]) - (child_is_offsets ? 1 : 0);
    if (off.front() != 0)
      error(fmt::format("offsets '{}' start at {}, expected 0", kSpecs[d].path, off.front()));
    for (size_t i = 1; i < off.size(); ++i)
      if (off[i] < off[i - 1])
        error(fmt::format("offsets '{}' are not monotone: entry {} is {} after {}", kSpecs[d].path, i, off[i],
                          off[i - 1]));
    if (off.back() != n)
      error(fmt::format("offsets '{}' end at {} but '{}' {} {} rows", kSpecs[d].path, off.back(),
                        kSpecs[child].path, child_is_offsets ? "indexes" : "has", n));
  }

  void open(const std::string& p) {
    path = p;
    where = "dataset '" + p + "'";
    std::error_code ec;
    const fs::file_status st = fs::status(p, ec);
    if (ec || !fs::exists(st)) throw DatasetError(where + " not found");
    if (fs::is_directory(st)) throw DatasetError(where + " is a directory, not a file");
    const htri_t is_h5 = H5Fis_hdf5(p.c_str());
    if (is_h5 < 0) throw DatasetError(where + " cannot be read" + hdf5_detail());
    if (is_h5 == 0) throw DatasetError(where + " is not an HDF5 file");
    file = FileH(H5Fopen(p.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
    if (!file.valid()) throw DatasetError(where + " cannot be opened" + hdf5_detail());

    const std::vector<std::string> format = read_string_attr("format");
    if (format.size() != 1 || format[0] != kDatasetFormat)
      error(fmt::format("format is '{}', expected '{}'", join(format, ","), kDatasetFormat));
    const int64_t version = read_int_attr("format_version");
    if (version != kDatasetFormatVersion)
      error(fmt::format("unsupported format_version {} (this build supports format_version {})", version,
                        kDatasetFormatVersion));
    check_name_table("scenario_types", name_table<ScenarioType>(kNumScenarioTypes, scenario_type_name));
    check_name_table("splits", name_table<Split>(kNumSplits, split_name));
    check_name_table("agent_types", name_table<AgentType>(kNumAgentTypes, agent_type_name));
    check_name_table("traffic_light_statuses",
                     std::vector<std::string>(kTrafficLightStatusNames,
                                              kTrafficLightStatusNames + kNumTrafficLightStatuses));

    open_datasets();
    check_shapes();
    const int64_t num_scenes = read_int_attr("num_scenes"), steps = read_int_attr("num_steps");
    if (num_scenes != static_cast<int64_t>(S))
      error(fmt::format("root attribute num_scenes = {} but '/scenes/seed' has {} rows", num_scenes, S));
    if (steps != T)
      error(fmt::format("root attribute num_steps = {} but '/agents/states' has T = {}", steps, T));

    seed = read_vec<uint64_t>(kScSeed, 0, S);
    type = read_vec<uint8_t>(kScType, 0, S);
    split = read_vec<uint8_t>(kScSplit, 0, S);
    num_steps = read_vec<int32_t>(kScNumSteps, 0, S);
    history_steps = read_vec<int32_t>(kScHistory, 0, S);
    dt = read_vec<float>(kScDt, 0, S);
    read_points(kScGoal, 0, S, goal);
    for (size_t k = 0; k < std::size(kSceneOffsets); ++k) {
      offsets[k] = read_vec<int64_t>(kSceneOffsets[k].offsets, 0, S + 1);
      check_offsets(offsets[k], kSceneOffsets[k].offsets, kSceneOffsets[k].child,
                    kSceneOffsets[k].child_is_offsets);
    }
    // Lower-level offsets: both ends here, monotonicity per range on access
    // (reading them all would cost O(file) at open).
    for (const SceneOffsets& co : kChildOffsets) {
      const hsize_t n = dims[co.offsets][0];
      const int64_t first = read_vec<int64_t>(co.offsets, 0, 1)[0];
      const int64_t last = read_vec<int64_t>(co.offsets, n - 1, n)[0];
      const int64_t values = static_cast<int64_t>(dims[co.child][0]);
      if (first != 0)
        error(fmt::format("offsets '{}' start at {}, expected 0", kSpecs[co.offsets].path, first));
      if (last != values)
        error(fmt::format("offsets '{}' end at {} but '{}' has {} rows", kSpecs[co.offsets].path, last,
                          kSpecs[co.child].path, values));
    }
  }

  void check_index(size_t i) const {
    if (i >= S) error(fmt::format("scene index {} out of range (size {})", i, S));
  }

  // Reads a slice [begin, end] of lower-level offsets and checks that it is
  // monotone and inside the values table; `scene_rows` maps a row of the
  // parent table to its scene for the message.
  std::vector<int64_t> read_child_offsets(Ds d, Ds child, int64_t begin, int64_t end,
                                          const std::vector<int64_t>& scene_rows, size_t first_scene) const {
    std::vector<int64_t> off =
        read_vec<int64_t>(d, static_cast<hsize_t>(begin), static_cast<hsize_t>(end + 1));
    const int64_t n = static_cast<int64_t>(dims[child][0]);
    for (size_t k = 0; k < off.size(); ++k) {
      const bool bad = off[k] < 0 || off[k] > n || (k > 0 && off[k] < off[k - 1]);
      if (!bad) continue;
      const int64_t row = begin + static_cast<int64_t>(k > 0 ? k - 1 : 0);
      size_t s =
          static_cast<size_t>(std::upper_bound(scene_rows.begin() + static_cast<std::ptrdiff_t>(first_scene),
                                               scene_rows.end(), row) -
                              scene_rows.begin()) -
          1;
      s = std::min(s, S - 1);
      throw DatasetError(
          scene_where(s) +
          fmt::format(": offsets '{}' are inconsistent at entry {} (value {}, '{}' has {} rows)",
                      kSpecs[d].path, begin + static_cast<int64_t>(k), off[k], kSpecs[child].path, n));
    }
    return off;
  }

  std::vector<Scene> read_range(size_t b, size_t e) const {
    if (b > e || e > S) error(fmt::format("scene range [{}, {}) out of range (size {})", b, e, S));
    std::vector<Scene> out(e - b);
    if (b == e) return out;

    const int64_t a0 = agent_off()[b], a1 = agent_off()[e];
    const auto ag_type = read_vec<uint8_t>(kAgType, a0, a1);
    const auto ag_len = read_vec<float>(kAgLength, a0, a1);
    const auto ag_wid = read_vec<float>(kAgWidth, a0, a1);
    thread_local Scratch scratch;
    struct Trim {
      Scratch& s;
      ~Trim() {
        if (s.bytes() > kKeepScratchBytes) s = Scratch();
      }
    } trim{scratch};
    // States and valid flags are read in blocks of agents of a few MiB, so
    // that they are decoded while still in cache.
    const int64_t na = a1 - a0;
    const int64_t block_rows = std::max<int64_t>(
        1, static_cast<int64_t>(kStateBlockBytes / (std::max(T, 1) * (sizeof(AgentState) + 1))));
    Span<AgentState> states;
    Span<uint8_t> valid;
    int64_t blk_begin = 0, blk_end = 0;
    bool blk_ok = true;
    auto load_block = [&](int64_t a) {
      blk_begin = a;
      blk_end = std::min(na, a + block_rows);
      states = read_points(kAgStates, a0 + blk_begin, a0 + blk_end, scratch.states);
      valid = read_into(kAgValid, H5T_NATIVE_UINT8, 1, a0 + blk_begin, a0 + blk_end, scratch.valid);
      blk_ok = floats_finite(states.data(), 5 * states.size()) && flags_binary(valid.data(), valid.size());
    };

    const int64_t l0 = lane_off()[b], l1 = lane_off()[e];
    const auto ln_width = read_vec<float>(kLnWidth, l0, l1);
    const auto ln_speed = read_vec<float>(kLnSpeed, l0, l1);
    const auto ln_left = read_vec<int32_t>(kLnLeft, l0, l1);
    const auto ln_right = read_vec<int32_t>(kLnRight, l0, l1);
    const auto ln_group = read_vec<int32_t>(kLnGroup, l0, l1);
    const auto ln_conn = read_vec<uint8_t>(kLnConnector, l0, l1);
    auto ragged_points = [&](Ds off_ds, Ds values_ds, std::vector<int64_t>* off, std::vector<Vec2f>& buf) {
      *off = read_child_offsets(off_ds, values_ds, l0, l1, lane_off(), b);
      return read_points(values_ds, off->front(), off->back(), buf);
    };
    std::vector<int64_t> co, lo, ro, so, po;
    const auto center = ragged_points(kLnCenterOff, kLnCenter, &co, scratch.center);
    const auto left_b = ragged_points(kLnLeftOff, kLnLeftB, &lo, scratch.left);
    const auto right_b = ragged_points(kLnRightOff, kLnRightB, &ro, scratch.right);
    so = read_child_offsets(kLnSuccOff, kLnSucc, l0, l1, lane_off(), b);
    const auto succ = read_vec<int32_t>(kLnSucc, so.front(), so.back());
    po = read_child_offsets(kLnPredOff, kLnPred, l0, l1, lane_off(), b);
    const auto pred = read_vec<int32_t>(kLnPred, po.front(), po.back());

    const int64_t c0 = crosswalk_off()[b], c1 = crosswalk_off()[e];
    const auto cwo = read_child_offsets(kCwOff, kCwPoints, c0, c1, crosswalk_off(), b);
    const auto cw_pts = read_points(kCwPoints, cwo.front(), cwo.back(), scratch.crosswalk);
    const int64_t d0 = drivable_off()[b], d1 = drivable_off()[e];
    const auto dvo = read_child_offsets(kDrvOff, kDrvPoints, d0, d1, drivable_off(), b);
    const auto dv_pts = read_points(kDrvPoints, dvo.front(), dvo.back(), scratch.drivable);

    const int64_t r0 = route_off()[b], r1 = route_off()[e];
    const auto route = read_vec<int32_t>(kRouteLane, r0, r1);
    const int64_t g0 = light_off()[b], g1 = light_off()[e];
    const auto tl_lane = read_vec<int32_t>(kLightLane, g0, g1);
    const auto tl_status = read_into(kLightStatus, H5T_NATIVE_UINT8, 1, g0, g1, scratch.status);

    // Flat pre-scans; on any hit, each affected scene is checked in detail
    // (non-finite values are allowed in invalid states).
    const bool points_checked =
        floats_finite(center.data(), 2 * center.size()) && floats_finite(left_b.data(), 2 * left_b.size()) &&
        floats_finite(right_b.data(), 2 * right_b.size()) &&
        floats_finite(cw_pts.data(), 2 * cw_pts.size()) && floats_finite(dv_pts.data(), 2 * dv_pts.size());

    // Decode (only the state blocks still touch libhdf5 below).
    auto slice = [](const auto& v, int64_t from, int64_t to, auto& dst) {
      dst.assign(v.data() + from, v.data() + to);
    };
    for (size_t k = 0; k < out.size(); ++k) {
      const size_t i = b + k;
      Scene& s = out[k];
      s.seed = seed[i];
      s.type = static_cast<ScenarioType>(type[i]);
      s.split = static_cast<Split>(split[i]);
      s.dt = dt[i];
      s.num_steps = num_steps[i];
      s.history_steps = history_steps[i];
      s.goal = goal[i];

      const int64_t ab = agent_off()[i] - a0, ae = agent_off()[i + 1] - a0;
      s.agents.resize(static_cast<size_t>(ae - ab));
      bool states_checked = true;
      for (int64_t a = ab; a < ae; ++a) {
        if (a >= blk_end) load_block(a);
        states_checked = states_checked && blk_ok;
        Agent& ag = s.agents[static_cast<size_t>(a - ab)];
        ag.type = static_cast<AgentType>(ag_type[a]);
        ag.length = ag_len[a];
        ag.width = ag_wid[a];
        slice(states, (a - blk_begin) * T, (a - blk_begin + 1) * T, ag.states);
        slice(valid, (a - blk_begin) * T, (a - blk_begin + 1) * T, ag.valid);
      }

      const int64_t lb = lane_off()[i] - l0, le = lane_off()[i + 1] - l0;
      s.map.lanes.resize(static_cast<size_t>(le - lb));
      for (int64_t l = lb; l < le; ++l) {
        Lane& lane = s.map.lanes[static_cast<size_t>(l - lb)];
        if (ln_conn[l] > 1)
          throw DatasetError(scene_where(i) + fmt::format(": lane {}: is_connector code {} (must be 0 or 1)",
                                                          l - lb, ln_conn[l]));
        slice(center, co[l] - co[0], co[l + 1] - co[0], lane.centerline);
        slice(left_b, lo[l] - lo[0], lo[l + 1] - lo[0], lane.left_boundary);
        slice(right_b, ro[l] - ro[0], ro[l + 1] - ro[0], lane.right_boundary);
        lane.width = ln_width[l];
        lane.speed_limit = ln_speed[l];
        lane.left = ln_left[l];
        lane.right = ln_right[l];
        lane.lane_group = ln_group[l];
        lane.is_connector = ln_conn[l] != 0;
        slice(succ, so[l] - so[0], so[l + 1] - so[0], lane.successors);
        slice(pred, po[l] - po[0], po[l + 1] - po[0], lane.predecessors);
      }

      const int64_t cb = crosswalk_off()[i] - c0, ce = crosswalk_off()[i + 1] - c0;
      s.map.crosswalks.resize(static_cast<size_t>(ce - cb));
      for (int64_t c = cb; c < ce; ++c)
        slice(cw_pts, cwo[c] - cwo[0], cwo[c + 1] - cwo[0],
              s.map.crosswalks[static_cast<size_t>(c - cb)].polygon);
      const int64_t db = drivable_off()[i] - d0, de = drivable_off()[i + 1] - d0;
      s.map.drivable_area.resize(static_cast<size_t>(de - db));
      for (int64_t d = db; d < de; ++d)
        slice(dv_pts, dvo[d] - dvo[0], dvo[d + 1] - dvo[0], s.map.drivable_area[static_cast<size_t>(d - db)]);

      slice(route, route_off()[i] - r0, route_off()[i + 1] - r0, s.route);
      const int64_t gb = light_off()[i] - g0, ge = light_off()[i + 1] - g0;
      s.traffic_lights.resize(static_cast<size_t>(ge - gb));
      for (int64_t g = gb; g < ge; ++g) {
        TrafficLight& tl = s.traffic_lights[static_cast<size_t>(g - gb)];
        tl.lane = tl_lane[g];
        slice(tl_status, g * T, (g + 1) * T, tl.status);
      }
      validate_scene(s, T, scene_where(i), states_checked, points_checked);
    }
    return out;
  }
};

DatasetReader::DatasetReader(const std::string& path) : impl_(std::make_unique<Impl>()) {
  init_hdf5();
  impl_->open(path);
}
DatasetReader::~DatasetReader() = default;
DatasetReader::DatasetReader(DatasetReader&&) noexcept = default;
DatasetReader& DatasetReader::operator=(DatasetReader&&) noexcept = default;

const std::string& DatasetReader::path() const { return impl_->path; }
size_t DatasetReader::size() const { return impl_->S; }
int DatasetReader::num_steps() const { return impl_->T; }

Scene DatasetReader::read(size_t index) const {
  impl_->check_index(index);
  init_hdf5();
  return std::move(impl_->read_range(index, index + 1).front());
}

std::vector<Scene> DatasetReader::read_range(size_t begin, size_t end) const {
  init_hdf5();
  return impl_->read_range(begin, end);
}

uint64_t DatasetReader::seed(size_t index) const {
  impl_->check_index(index);
  return impl_->seed[index];
}

ScenarioType DatasetReader::type(size_t index) const {
  impl_->check_index(index);
  const int code = impl_->type[index];
  if (code >= kNumScenarioTypes)
    throw DatasetError(impl_->scene_where(index) +
                       fmt::format(": scenario type code {} out of range [0, {})", code, kNumScenarioTypes));
  return static_cast<ScenarioType>(code);
}

Split DatasetReader::split(size_t index) const {
  impl_->check_index(index);
  const int code = impl_->split[index];
  if (code >= kNumSplits)
    throw DatasetError(impl_->scene_where(index) +
                       fmt::format(": split code {} out of range [0, {})", code, kNumSplits));
  return static_cast<Split>(code);
}

float DatasetReader::dt(size_t index) const {
  impl_->check_index(index);
  return impl_->dt[index];
}

int DatasetReader::num_agents(size_t index) const {
  impl_->check_index(index);
  return static_cast<int>(impl_->agent_off()[index + 1] - impl_->agent_off()[index]);
}

int DatasetReader::num_lanes(size_t index) const {
  impl_->check_index(index);
  return static_cast<int>(impl_->lane_off()[index + 1] - impl_->lane_off()[index]);
}

std::array<uint64_t, kNumAgentTypes> DatasetReader::count_agent_types() const {
  init_hdf5();
  std::array<uint64_t, kNumAgentTypes> counts{};
  const hsize_t A = impl_->dims[kAgType][0];
  constexpr hsize_t kBlock = hsize_t(1) << 20;
  for (hsize_t begin = 0; begin < A; begin += kBlock) {
    const hsize_t end = std::min(A, begin + kBlock);
    const auto codes = impl_->read_vec<uint8_t>(kAgType, begin, end);
    for (size_t k = 0; k < codes.size(); ++k) {
      if (codes[k] < kNumAgentTypes) {
        ++counts[codes[k]];
        continue;
      }
      const auto& off = impl_->agent_off();
      const int64_t row = static_cast<int64_t>(begin + k);
      const size_t s = static_cast<size_t>(std::upper_bound(off.begin(), off.end(), row) - off.begin()) - 1;
      throw DatasetError(impl_->scene_where(s) + fmt::format(": agent {}: type code {} out of range [0, {})",
                                                             row - off[s], codes[k], kNumAgentTypes));
    }
  }
  return counts;
}

// ---------------------------------------------------------------------------

DatasetSummary summarize(const DatasetReader& reader) {
  DatasetSummary s;
  s.path = reader.path();
  s.num_scenes = reader.size();
  s.num_steps = reader.num_steps();
  s.min_duration_s = std::numeric_limits<double>::infinity();
  s.max_duration_s = 0.0;
  for (size_t i = 0; i < reader.size(); ++i) {
    ++s.scenes_per_split[static_cast<size_t>(reader.split(i))];
    ++s.scenes_per_type[static_cast<size_t>(reader.type(i))];
    const int n = reader.num_agents(i);
    s.num_agents += static_cast<uint64_t>(n);
    s.max_agents_per_scene = std::max(s.max_agents_per_scene, n);
    s.num_lanes += static_cast<uint64_t>(reader.num_lanes(i));
    const double duration = s.num_steps * static_cast<double>(reader.dt(i));
    s.min_duration_s = std::min(s.min_duration_s, duration);
    s.max_duration_s = std::max(s.max_duration_s, duration);
  }
  if (s.num_scenes == 0) s.min_duration_s = 0.0;
  if (s.num_scenes > 0) {
    s.mean_agents_per_scene = static_cast<double>(s.num_agents) / static_cast<double>(s.num_scenes);
    s.mean_lanes_per_scene = static_cast<double>(s.num_lanes) / static_cast<double>(s.num_scenes);
  }
  s.agents_per_type = reader.count_agent_types();
  return s;
}

std::string format_summary(const DatasetSummary& s) {
  auto pct = [](uint64_t n, uint64_t total) {
    return total ? 100.0 * static_cast<double>(n) / static_cast<double>(total) : 0.0;
  };
  std::string out;
  out += fmt::format("{:<16}{}\n", "dataset", s.path);
  out += fmt::format("{:<16}{}\n", "scenes", s.num_scenes);
  out += fmt::format("{:<16}{} per scene, duration {:.1f} s .. {:.1f} s\n", "steps", s.num_steps,
                     s.min_duration_s, s.max_duration_s);
  out += fmt::format("{:<16}{} total, {:.1f} per scene (max {})\n", "agents", s.num_agents,
                     s.mean_agents_per_scene, s.max_agents_per_scene);
  out += fmt::format("{:<16}{} total, {:.1f} per scene\n", "lanes", s.num_lanes, s.mean_lanes_per_scene);

  size_t width = 13;
  for (int t = 0; t < kNumScenarioTypes; ++t)
    if (s.scenes_per_type[t])
      width = std::max(width, std::strlen(scenario_type_name(static_cast<ScenarioType>(t))));
  width += 2;

  out += fmt::format("\n{:<{}}{:>10}{:>9}\n", "split", width, "scenes", "share");
  for (int i = 0; i < kNumSplits; ++i)
    out += fmt::format("{:<{}}{:>10}{:>8.1f}%\n", split_name(static_cast<Split>(i)), width,
                       s.scenes_per_split[i], pct(s.scenes_per_split[i], s.num_scenes));
  out += fmt::format("\n{:<{}}{:>10}{:>9}\n", "scenario type", width, "scenes", "share");
  int listed = 0;
  for (int t = 0; t < kNumScenarioTypes; ++t) {
    if (!s.scenes_per_type[t]) continue;
    ++listed;
    out += fmt::format("{:<{}}{:>10}{:>8.1f}%\n", scenario_type_name(static_cast<ScenarioType>(t)), width,
                       s.scenes_per_type[t], pct(s.scenes_per_type[t], s.num_scenes));
  }
  if (listed < kNumScenarioTypes)
    out += fmt::format("({} other types: 0 scenes)\n", kNumScenarioTypes - listed);
  out += fmt::format("\n{:<{}}{:>10}{:>9}\n", "agent type", width, "agents", "share");
  for (int a = 0; a < kNumAgentTypes; ++a)
    out += fmt::format("{:<{}}{:>10}{:>8.1f}%\n", agent_type_name(static_cast<AgentType>(a)), width,
                       s.agents_per_type[a], pct(s.agents_per_type[a], s.num_agents));
  return out;
}

}  // namespace awm
