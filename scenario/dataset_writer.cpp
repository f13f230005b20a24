#include "scenario/dataset.h"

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

#include "core/hdf5_handles.h"
#include "scenario/dataset_checks.h"

namespace awm {

namespace {

using namespace h5;
using namespace dataset_detail;
namespace fs = std::filesystem;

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
  PlistH fapl(checksummed_file_access());
  FileH file(H5Fcreate(file_path.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()));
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

}  // namespace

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

}  // namespace awm
