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

// What one scene may hold (the generator's scenes are far below).
constexpr int64_t kMaxAgentsPerScene = 4096;
constexpr int64_t kMaxLanesPerScene = 100000;
constexpr int64_t kMaxPolygonsPerScene = 100000;
constexpr int kMaxStepsPerScene = 100000;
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
    if (n > 1024) error(fmt::format("root attribute '{}' holds {} strings, more than a name table has", name, n));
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
      if (size > 4096) error(fmt::format("root attribute '{}' has strings of {} bytes", name, size));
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
      check_storage(d, type.get());
    }
  }

  // An unfiltered dataset must store every element it declares: a declared
  // shape beyond the stored bytes is a damaged (or forged) file, whose reads
  // would allocate for and return data that is not there.
  void check_storage(int d, hid_t type) const {
    const Spec& sp = kSpecs[d];
    hsize_t elements = 1;
    for (hsize_t n : dims[d]) {
      if (n > 0 && elements > (hsize_t(1) << 62) / n)
        error(fmt::format("dataset '{}' declares shape {}, too large for any file", sp.path, shape_str(dims[d])));
      elements *= n;
    }
    const size_t elem = H5Tget_size(type);
    if (elem == 0 || elem > 8)
      error(fmt::format("dataset '{}' has {}-byte elements, expected 1 to 8", sp.path, elem));
    const hsize_t declared = elements * elem;
    hsize_t stored = 0;
    if (stores_fewer_bytes(ds[d].get(), declared, &stored))
      error(fmt::format("dataset '{}' declares shape {} ({} bytes) but stores {} bytes: the file is damaged",
                        sp.path, shape_str(dims[d]), declared, stored));
  }

  // Per-scene sizes within reason, before anything is allocated for them.
  void check_scene_sizes() const {
    struct Limit {
      size_t offsets;
      const char* what;
      int64_t max;
    };
    const Limit limits[] = {{0, "agents", kMaxAgentsPerScene},      {1, "lanes", kMaxLanesPerScene},
                            {2, "crosswalks", kMaxPolygonsPerScene}, {3, "drivable polygons", kMaxPolygonsPerScene},
                            {4, "route lanes", kMaxLanesPerScene},   {5, "traffic lights", kMaxLanesPerScene}};
    for (const Limit& l : limits)
      for (size_t i = 0; i < S; ++i) {
        const int64_t n = offsets[l.offsets][i + 1] - offsets[l.offsets][i];
        if (n > l.max)
          throw DatasetError(scene_where(i) + fmt::format(": declares {} {}, more than the {} a scene may have", n,
                                                          l.what, l.max));
      }
    if (T > kMaxStepsPerScene) error(fmt::format("num_steps {} is more than {}", T, kMaxStepsPerScene));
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
    check_scene_sizes();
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
      blk_ok = states_plausible(states.data(), states.size()) && flags_binary(valid.data(), valid.size());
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
    const bool points_checked = points_plausible(center.data(), center.size()) &&
                                points_plausible(left_b.data(), left_b.size()) &&
                                points_plausible(right_b.data(), right_b.size()) &&
                                points_plausible(cw_pts.data(), cw_pts.size()) &&
                                points_plausible(dv_pts.data(), dv_pts.size());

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

}  // namespace awm
