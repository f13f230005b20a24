// HDF5 scene datasets: round trip, determinism, atomic writes, and every
// reader error path on deliberately corrupted files.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <thread>

#include "scenario/dataset.h"

namespace awm {
namespace {

namespace fs = std::filesystem;

constexpr int kT = 12;

std::vector<Vec2f> line(float x0, float y, int n, float dx = 2.f) {
  std::vector<Vec2f> pts;
  for (int i = 0; i < n; ++i) pts.push_back({x0 + dx * i, y});
  return pts;
}

std::vector<Vec2f> square(float cx, float cy, float h) {
  return {{cx - h, cy - h}, {cx + h, cy - h}, {cx + h, cy + h}, {cx - h, cy + h}};
}

// A small hand-built scene; counts vary per call so the offsets matter.
Scene make_scene(uint64_t seed, int num_agents, int num_lanes, int num_crosswalks, bool with_light,
                 int T = kT) {
  Scene s;
  s.seed = seed;
  s.type = static_cast<ScenarioType>(seed % kNumScenarioTypes);
  s.split = static_cast<Split>(seed % kNumSplits);
  s.dt = 0.1f;
  s.num_steps = T;
  s.history_steps = 4;
  for (int l = 0; l < num_lanes; ++l) {
    Lane lane;
    const float y = 3.5f * l;
    lane.centerline = line(0.f, y, 5 + l);
    lane.left_boundary = line(0.f, y + 1.75f, 4 + l);
    lane.right_boundary = line(0.f, y - 1.75f, 3 + 2 * l);
    lane.width = 3.5f + 0.1f * l;
    lane.speed_limit = 10.f + l;
    lane.left = l + 1 < num_lanes ? l + 1 : -1;
    lane.right = l - 1;
    lane.lane_group = l / 2;
    lane.is_connector = l == num_lanes - 1 && num_lanes > 2;
    if (num_lanes > 1) {
      lane.successors = {(l + 1) % num_lanes};
      lane.predecessors = {(l + num_lanes - 1) % num_lanes};
      if (l == 0) lane.successors.push_back(num_lanes - 1);
    }
    s.map.lanes.push_back(lane);
  }
  for (int c = 0; c < num_crosswalks; ++c) s.map.crosswalks.push_back({square(20.f + 5 * c, 0.f, 1.5f + c)});
  s.map.drivable_area.push_back(square(10.f, 2.f, 15.f));
  if (num_lanes > 1) s.map.drivable_area.push_back({{0, 0}, {5, 0}, {5, 5}});
  for (int a = 0; a < num_agents; ++a) {
    Agent ag;
    ag.type = static_cast<AgentType>(a % kNumAgentTypes);
    ag.length = 4.5f + 0.25f * (a % 10);
    ag.width = 1.9f - 0.1f * (a % 10);
    for (int t = 0; t < T; ++t) {
      ag.states.push_back({0.5f * t + 7.f * a, 0.1f * a * t, 0.01f * t - 0.3f * a, 5.f + a % 50, 0.2f * (a % 50)});
      ag.valid.push_back(a == 2 && t < 3 ? 0 : 1);
    }
    s.agents.push_back(ag);
  }
  if (num_lanes > 0) s.route = {0, num_lanes - 1};
  s.goal = {42.f + seed, -1.f};
  if (with_light && num_lanes > 0) {
    TrafficLight tl;
    tl.lane = num_lanes - 1;
    for (int t = 0; t < T; ++t)
      tl.status.push_back(
          static_cast<uint8_t>(t < 6 ? TrafficLightStatus::kRed : TrafficLightStatus::kGreen));
    s.traffic_lights.push_back(tl);
    tl.lane = 0;
    tl.status.assign(T, static_cast<uint8_t>(TrafficLightStatus::kYellow));
    s.traffic_lights.push_back(tl);
  }
  return s;
}

std::vector<Scene> make_scenes() {
  return {make_scene(11, 3, 4, 2, true), make_scene(22, 5, 2, 0, false), make_scene(33, 1, 0, 1, false)};
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// --- Helpers that corrupt a valid file in place with the HDF5 C API.

hid_t open_rw(const std::string& path) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  EXPECT_GE(f, 0) << path;
  return f;
}

void delete_dataset(const std::string& path, const char* name) {
  const hid_t f = open_rw(path);
  ASSERT_GE(H5Ldelete(f, name, H5P_DEFAULT), 0);
  H5Fclose(f);
}

// Replaces `name` by a rank-1 float dataset of n elements.
void replace_with_rank1(const std::string& path, const char* name, hsize_t n) {
  const hid_t f = open_rw(path);
  ASSERT_GE(H5Ldelete(f, name, H5P_DEFAULT), 0);
  const hid_t space = H5Screate_simple(1, &n, nullptr);
  const hid_t ds = H5Dcreate2(f, name, H5T_IEEE_F32LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  ASSERT_GE(ds, 0);
  std::vector<float> zeros(n, 0.f);
  H5Dwrite(ds, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, zeros.data());
  H5Dclose(ds);
  H5Sclose(space);
  H5Fclose(f);
}

void set_int_attr(const std::string& path, const char* name, int32_t value) {
  const hid_t f = open_rw(path);
  const hid_t a = H5Aopen(f, name, H5P_DEFAULT);
  ASSERT_GE(a, 0);
  ASSERT_GE(H5Awrite(a, H5T_NATIVE_INT32, &value), 0);
  H5Aclose(a);
  H5Fclose(f);
}

template <class T>
void write_element(const std::string& path, const char* name, std::vector<hsize_t> coord, T value,
                   hid_t mem_type) {
  const hid_t f = open_rw(path);
  const hid_t ds = H5Dopen2(f, name, H5P_DEFAULT);
  ASSERT_GE(ds, 0) << name;
  const hid_t space = H5Dget_space(ds);
  ASSERT_GE(H5Sselect_elements(space, H5S_SELECT_SET, 1, coord.data()), 0);
  const hsize_t one = 1;
  const hid_t mem = H5Screate_simple(1, &one, nullptr);
  ASSERT_GE(H5Dwrite(ds, mem_type, mem, space, H5P_DEFAULT, &value), 0);
  H5Sclose(mem);
  H5Sclose(space);
  H5Dclose(ds);
  H5Fclose(f);
}

// Runs `fn`, expects a DatasetError, and returns its message.
template <class Fn>
std::string error_of(Fn&& fn) {
  try {
    fn();
  } catch (const DatasetError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected DatasetError, got: " << e.what();
    return {};
  }
  ADD_FAILURE() << "expected DatasetError, nothing thrown";
  return {};
}

#define EXPECT_HAS(msg, part) EXPECT_NE((msg).find(part), std::string::npos) << "message: " << (msg)

class DatasetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ =
        (fs::path(::testing::TempDir()) / ("awm_dataset_" + std::to_string(::getpid()) + "_" + info->name()))
            .string();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    scenes_ = make_scenes();
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string file(const std::string& name) const { return dir_ + "/" + name; }
  std::string written(const std::string& name = "scenes.h5") const {
    const std::string p = file(name);
    write_dataset(p, scenes_);
    return p;
  }

  std::string dir_;
  std::vector<Scene> scenes_;
};

TEST_F(DatasetTest, RoundTrip) {
  const std::string path = written();
  const DatasetReader reader(path);
  ASSERT_EQ(reader.size(), scenes_.size());
  EXPECT_EQ(reader.num_steps(), kT);
  EXPECT_EQ(reader.path(), path);
  std::vector<Scene> individual;
  for (size_t i = 0; i < scenes_.size(); ++i) {
    individual.push_back(reader.read(i));
    EXPECT_TRUE(individual.back() == scenes_[i]) << "scene " << i;
    EXPECT_EQ(reader.seed(i), scenes_[i].seed);
    EXPECT_EQ(reader.type(i), scenes_[i].type);
    EXPECT_EQ(reader.split(i), scenes_[i].split);
    EXPECT_EQ(reader.num_agents(i), static_cast<int>(scenes_[i].agents.size()));
    EXPECT_EQ(reader.num_lanes(i), static_cast<int>(scenes_[i].map.lanes.size()));
    EXPECT_EQ(reader.dt(i), scenes_[i].dt);
  }
  EXPECT_TRUE(reader.read_range(0, scenes_.size()) == individual);
  const std::vector<Scene> tail = reader.read_range(1, 3);
  ASSERT_EQ(tail.size(), 2u);
  EXPECT_TRUE(tail[0] == scenes_[1]);
  EXPECT_TRUE(tail[1] == scenes_[2]);
  EXPECT_TRUE(reader.read_range(2, 2).empty());
}

TEST_F(DatasetTest, InvalidStatesMayHoldNonFiniteValues) {
  scenes_[0].agents[2].states[0].x = std::numeric_limits<float>::quiet_NaN();  // valid[0] == 0
  const DatasetReader reader(written());
  EXPECT_TRUE(std::isnan(reader.read(0).agents[2].states[0].x));
}

TEST_F(DatasetTest, EmptyDataset) {
  scenes_.clear();
  const DatasetReader reader(written());
  EXPECT_EQ(reader.size(), 0u);
  EXPECT_TRUE(reader.read_range(0, 0).empty());
  EXPECT_EQ(summarize(reader).num_scenes, 0u);
}

TEST_F(DatasetTest, ByteIdenticalForIdenticalInput) {
  const std::string a = written("a.h5");
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));  // a timestamp would differ
  const std::string b = written("b.h5");
  const std::string bytes_a = read_bytes(a), bytes_b = read_bytes(b);
  EXPECT_FALSE(bytes_a.empty());
  EXPECT_TRUE(bytes_a == bytes_b);
}

TEST_F(DatasetTest, AtomicWriteLeavesNoTempFileAndCreatesParents) {
  const std::string path = file("sub/dir/scenes.h5");
  write_dataset(path, scenes_);
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(fs::path(path).parent_path()))
    names.push_back(e.path().filename());
  EXPECT_EQ(names, std::vector<std::string>{"scenes.h5"});
}

TEST_F(DatasetTest, FailedWriteKeepsTheOldFile) {
  const std::string path = written();
  const std::string before = read_bytes(path);
  std::vector<Scene> bad = scenes_;
  bad[1].num_steps = kT + 1;
  const std::string msg = error_of([&] { write_dataset(path, bad); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "num_steps");
  EXPECT_HAS(msg, "scene 1");
  EXPECT_EQ(read_bytes(path), before);
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 1);
  EXPECT_TRUE(DatasetReader(path).read(1) == scenes_[1]);
}

TEST_F(DatasetTest, WriterRejectsBadScenes) {
  std::vector<Scene> bad = scenes_;
  bad[1].agents[3].states[5].vy = std::numeric_limits<float>::infinity();
  std::string msg = error_of([&] { write_dataset(file("x.h5"), bad); });
  EXPECT_HAS(msg, file("x.h5"));
  EXPECT_HAS(msg, "scene 1 (seed 22)");
  EXPECT_HAS(msg, "agent 3");
  EXPECT_HAS(msg, "step 5");

  bad = scenes_;
  bad[0].map.lanes[1].predecessors.push_back(4);
  msg = error_of([&] { write_dataset(file("x.h5"), bad); });
  EXPECT_HAS(msg, "lane 1: predecessor 4 out of range");

  bad = scenes_;
  bad[0].agents[1].valid.pop_back();
  msg = error_of([&] { write_dataset(file("x.h5"), bad); });
  EXPECT_HAS(msg, "agent 1");
  EXPECT_FALSE(fs::exists(file("x.h5")));

  // The parent "directory" is a file: the write fails, naming the path.
  std::ofstream(file("blocker")) << "x";
  msg = error_of([&] { write_dataset(file("blocker/x.h5"), scenes_); });
  EXPECT_HAS(msg, file("blocker/x.h5"));
}

TEST_F(DatasetTest, MissingFile) {
  const std::string path = file("nope.h5");
  EXPECT_EQ(error_of([&] { DatasetReader r(path); }), "dataset '" + path + "' not found");
}

TEST_F(DatasetTest, NotAnHdf5File) {
  const std::string path = file("garbage.h5");
  std::ofstream(path) << "this is not an HDF5 file, just some garbage bytes\n";
  const std::string msg = error_of([&] { DatasetReader r(path); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "not an HDF5 file");
}

TEST_F(DatasetTest, Hdf5FileWithoutFormat) {
  const std::string path = file("other.h5");
  H5Fclose(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT));
  const std::string msg = error_of([&] { DatasetReader r(path); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "'format'");
}

TEST_F(DatasetTest, UnsupportedVersion) {
  const std::string path = written();
  set_int_attr(path, "format_version", 7);
  const std::string msg = error_of([&] { DatasetReader r(path); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "format_version 7");
  EXPECT_HAS(msg, "supports format_version 1");
}

TEST_F(DatasetTest, MissingDataset) {
  const std::string path = written();
  delete_dataset(path, "/lanes/width");
  const std::string msg = error_of([&] { DatasetReader r(path); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "missing dataset '/lanes/width'");
}

TEST_F(DatasetTest, WrongRank) {
  const std::string path = written();
  replace_with_rank1(path, "/agents/states", 9 * kT * 5);
  std::string msg = error_of([&] { DatasetReader r(path); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "'/agents/states'");
  EXPECT_HAS(msg, "rank 1");
}

TEST_F(DatasetTest, WrongShapeAndDtype) {
  std::string path = written();
  replace_with_rank1(path, "/agents/length", 8);  // 9 agents in the file
  std::string msg = error_of([&] { DatasetReader r(path); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "'/agents/length' has shape [8], expected [A=9]");

  path = written("b.h5");
  replace_with_rank1(path, "/routes/lane", 4);  // float instead of integer
  msg = error_of([&] { DatasetReader r(path); });
  EXPECT_HAS(msg, "'/routes/lane' has dtype class float, expected integer");
}

TEST_F(DatasetTest, InconsistentSceneOffsets) {
  const std::string path = written();
  write_element<int64_t>(path, "/scenes/agent_offsets", {1}, 9, H5T_NATIVE_INT64);  // 0, 9, 8, 9
  std::string msg = error_of([&] { DatasetReader r(path); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "'/scenes/agent_offsets' are not monotone");

  write_element<int64_t>(path, "/scenes/agent_offsets", {3}, 10, H5T_NATIVE_INT64);
  write_element<int64_t>(path, "/scenes/agent_offsets", {1}, 3, H5T_NATIVE_INT64);
  msg = error_of([&] { DatasetReader r(path); });
  EXPECT_HAS(msg, "'/scenes/agent_offsets' end at 10 but '/agents/type' has 9 rows");
}

TEST_F(DatasetTest, InconsistentLaneOffsets) {
  const std::string path = written();
  write_element<int64_t>(path, "/lanes/centerline_offsets", {2}, 1000, H5T_NATIVE_INT64);
  const DatasetReader reader(path);  // only the ends are checked on open
  const std::string msg = error_of([&] { reader.read(0); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "scene 0 (seed 11)");
  EXPECT_HAS(msg, "'/lanes/centerline_offsets'");
  EXPECT_TRUE(reader.read(1) == scenes_[1]);
}

TEST_F(DatasetTest, NanInValidState) {
  const std::string path = written();
  // Scene 1 holds agents 3..7; agent 1 of scene 1 is row 4.
  write_element<float>(path, "/agents/states", {4, 6, 1}, std::numeric_limits<float>::quiet_NaN(),
                       H5T_NATIVE_FLOAT);
  const DatasetReader reader(path);
  EXPECT_TRUE(reader.read(0) == scenes_[0]);
  std::string msg = error_of([&] { reader.read(1); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "scene 1 (seed 22)");
  EXPECT_HAS(msg, "agent 1");
  EXPECT_HAS(msg, "step 6");
  msg = error_of([&] { reader.read_range(0, 3); });
  EXPECT_HAS(msg, "scene 1 (seed 22)");
}

// Values outside physical ranges (a dt of 1e30 s would stall the simulator's
// clock; a speed of 1e4 m/s or a 1 km box is no vehicle) are refused.
TEST_F(DatasetTest, ValuesOutsidePhysicalRanges) {
  std::string path = written();
  write_element<float>(path, "/scenes/dt", {2}, 1e30f, H5T_NATIVE_FLOAT);
  EXPECT_HAS(error_of([&] { DatasetReader(path).read(2); }), "scene 2 (seed 33): dt 1e+30 is outside (0, 1] s");
  path = written("speed.h5");
  write_element<float>(path, "/agents/states", {4, 6, 3}, 1e4f, H5T_NATIVE_FLOAT);
  std::string msg = error_of([&] { DatasetReader(path).read(1); });
  EXPECT_HAS(msg, "scene 1 (seed 22): agent 1: state at step 6");
  EXPECT_HAS(msg, "100 m/s");
  path = written("box.h5");
  write_element<float>(path, "/agents/length", {0}, 1000.f, H5T_NATIVE_FLOAT);
  EXPECT_HAS(error_of([&] { DatasetReader(path).read(0); }), "agent 0: box 1000 x");
  path = written("far.h5");
  write_element<float>(path, "/lanes/centerline", {0, 0}, 3e7f, H5T_NATIVE_FLOAT);
  EXPECT_HAS(error_of([&] { DatasetReader(path).read(0); }), "lane 0: centerline point 0 is not finite within");
}

// A dataset whose declared shape exceeds what the file stores (2^31 agents
// in an unallocated chunked table) is refused at open, before any read
// allocates for it; so is a scene declaring more agents than a scene may have.
TEST_F(DatasetTest, DeclaredSizesBeyondStorageOrLimits) {
  const std::string path = written();
  {
    const hid_t f = open_rw(path);
    ASSERT_GE(H5Ldelete(f, "/agents/type", H5P_DEFAULT), 0);
    const hsize_t n = hsize_t(1) << 31, chunk = 1024;
    const hid_t space = H5Screate_simple(1, &n, nullptr);
    const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    H5Pset_chunk(dcpl, 1, &chunk);
    const hid_t ds = H5Dcreate2(f, "/agents/type", H5T_STD_U8LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    ASSERT_GE(ds, 0);
    H5Dclose(ds);
    H5Pclose(dcpl);
    H5Sclose(space);
    H5Fclose(f);
  }
  const std::string msg = error_of([&] { DatasetReader reader(path); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "dataset '/agents/type' declares shape [2147483648]");
  EXPECT_HAS(msg, "but stores 0 bytes");

  std::vector<Scene> crowded = {make_scene(44, 1, 0, 0, false)};
  const Agent ego = crowded[0].agents[0];
  crowded[0].agents.assign(4097, ego);
  const std::string many = file("many.h5");
  write_dataset(many, crowded);
  EXPECT_HAS(error_of([&] { DatasetReader reader(many); }),
             "scene 0 (seed 44): declares 4097 agents, more than the 4096 a scene may have");
}

// Files are written in the 1.8+ format, whose metadata carries checksums:
// any flipped byte of the superblock is refused when the file is opened
// (the 1.0 format's superblock has unchecked and reserved bytes).
TEST_F(DatasetTest, DamagedMetadataIsRefusedByItsChecksum) {
  const std::string path = written();
  const std::string bytes = read_bytes(path);
  ASSERT_EQ(bytes.substr(1, 3), "HDF");
  EXPECT_GE(static_cast<int>(bytes[8]), 2) << "superblock version (2 and up carry a checksum)";
  const std::string damaged = file("damaged.h5");
  for (size_t at = 9; at < 48; ++at) {
    std::string b = bytes;
    b[at] = static_cast<char>(b[at] ^ 0x04);
    std::ofstream(damaged, std::ios::binary | std::ios::trunc) << b;
    const std::string msg = error_of([&] { DatasetReader reader(damaged); });
    EXPECT_HAS(msg, damaged);
  }
}

TEST_F(DatasetTest, NanInMapPoint) {
  const std::string path = written();
  write_element<float>(path, "/drivable/points", {1, 0}, std::numeric_limits<float>::infinity(),
                       H5T_NATIVE_FLOAT);
  const std::string msg = error_of([&] { DatasetReader(path).read(0); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "scene 0 (seed 11)");
  EXPECT_HAS(msg, "drivable polygon 0: point 1 is not finite");
}

TEST_F(DatasetTest, OutOfRangeLaneLink) {
  const std::string path = written();
  // Scene 0 has 4 lanes; lane 0 has 2 successors, so successors[2] is lane 1's.
  write_element<int32_t>(path, "/lanes/successors", {2}, 4, H5T_NATIVE_INT32);
  const std::string msg = error_of([&] { DatasetReader(path).read(0); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "scene 0 (seed 11)");
  EXPECT_HAS(msg, "lane 1: successor 4 out of range [0, 4)");
}

TEST_F(DatasetTest, OutOfRangeRouteAndCodes) {
  std::string path = written("route.h5");
  write_element<int32_t>(path, "/routes/lane", {3}, 2, H5T_NATIVE_INT32);  // scene 1 has 2 lanes
  std::string msg = error_of([&] { DatasetReader(path).read(1); });
  EXPECT_HAS(msg, "scene 1 (seed 22)");
  EXPECT_HAS(msg, "route entry 1: lane 2 out of range [0, 2)");

  path = written("agent_type.h5");
  write_element<uint8_t>(path, "/agents/type", {8}, 9, H5T_NATIVE_UINT8);
  const DatasetReader agent_reader(path);
  msg = error_of([&] { agent_reader.read(2); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "scene 2 (seed 33)");
  EXPECT_HAS(msg, "agent 0: type code 9 out of range");
  msg = error_of([&] { summarize(agent_reader); });
  EXPECT_HAS(msg, "scene 2 (seed 33)");

  path = written("scene_type.h5");
  write_element<uint8_t>(path, "/scenes/type", {0}, 200, H5T_NATIVE_UINT8);
  write_element<uint8_t>(path, "/scenes/split", {1}, 17, H5T_NATIVE_UINT8);
  const DatasetReader reader(path);
  msg = error_of([&] { reader.type(0); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "scene 0 (seed 11): scenario type code 200");
  msg = error_of([&] { reader.read(0); });
  EXPECT_HAS(msg, "scenario type code 200");
  msg = error_of([&] { reader.split(1); });
  EXPECT_HAS(msg, "scene 1 (seed 22): split code 17");

  path = written("light.h5");
  write_element<uint8_t>(path, "/traffic_lights/status", {1, 3}, 4, H5T_NATIVE_UINT8);
  msg = error_of([&] { DatasetReader(path).read(0); });
  EXPECT_HAS(msg, "traffic light 1: status code 4 at step 3");
}

TEST_F(DatasetTest, OutOfRangeIndex) {
  const std::string path = written();
  const DatasetReader reader(path);
  std::string msg = error_of([&] { reader.read(3); });
  EXPECT_HAS(msg, path);
  EXPECT_HAS(msg, "scene index 3 out of range (size 3)");
  msg = error_of([&] { reader.seed(7); });
  EXPECT_HAS(msg, "scene index 7 out of range (size 3)");
  msg = error_of([&] { reader.read_range(2, 4); });
  EXPECT_HAS(msg, "[2, 4) out of range (size 3)");
}

// 1500 agents x 200 steps exceed one internal state block (4 MiB), so a
// range read decodes scenes that straddle blocks.
TEST_F(DatasetTest, LargeRangeAcrossStateBlocks) {
  scenes_ = {make_scene(1, 700, 3, 1, true, 200), make_scene(2, 600, 2, 0, false, 200),
             make_scene(3, 200, 4, 1, true, 200)};
  const std::string path = written();
  {
    const DatasetReader reader(path);
    const std::vector<Scene> all = reader.read_range(0, 3);
    ASSERT_EQ(all.size(), 3u);
    for (size_t i = 0; i < 3; ++i) EXPECT_TRUE(all[i] == scenes_[i]) << "scene " << i;
  }  // closed before the file is modified

  write_element<float>(path, "/agents/states", {1250, 100, 2}, std::numeric_limits<float>::quiet_NaN(),
                       H5T_NATIVE_FLOAT);  // scene 1, agent 550
  const DatasetReader corrupted(path);
  const std::string msg = error_of([&] { corrupted.read_range(0, 3); });
  EXPECT_HAS(msg, "scene 1 (seed 2): agent 550: state at step 100 is not finite");
  EXPECT_TRUE(corrupted.read(2) == scenes_[2]);
}

TEST_F(DatasetTest, ConcurrentReaders) {
  const DatasetReader reader(written());
  std::vector<std::thread> threads;
  std::atomic<int> mismatches{0};
  for (int k = 0; k < 2; ++k)
    threads.emplace_back([&] {
      for (int rep = 0; rep < 50; ++rep)
        for (size_t i = 0; i < reader.size(); ++i)
          if (!(reader.read(i) == scenes_[i])) ++mismatches;
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(mismatches.load(), 0);
}

TEST_F(DatasetTest, ReaderIsMovable) {
  DatasetReader a(written());
  DatasetReader b(std::move(a));
  EXPECT_TRUE(b.read(2) == scenes_[2]);
}

TEST_F(DatasetTest, Summary) {
  const DatasetReader reader(written());
  const DatasetSummary s = summarize(reader);
  EXPECT_EQ(s.num_scenes, 3u);
  EXPECT_EQ(s.num_steps, kT);
  EXPECT_EQ(s.num_agents, 9u);
  EXPECT_DOUBLE_EQ(s.mean_agents_per_scene, 3.0);
  EXPECT_EQ(s.max_agents_per_scene, 5);
  EXPECT_EQ(s.num_lanes, 6u);
  // Agent types cycle vehicle, pedestrian, cyclist, static per scene: 3 + 5 + 1 agents.
  EXPECT_EQ(s.agents_per_type, (std::array<uint64_t, kNumAgentTypes>{4, 2, 2, 1}));
  for (const Scene& sc : scenes_) {
    EXPECT_GE(s.scenes_per_type[static_cast<size_t>(sc.type)], 1u);
    EXPECT_GE(s.scenes_per_split[static_cast<size_t>(sc.split)], 1u);
  }
  EXPECT_NEAR(s.min_duration_s, kT * 0.1, 1e-6);
  EXPECT_NEAR(s.max_duration_s, kT * 0.1, 1e-6);
  const std::string text = format_summary(s);
  EXPECT_HAS(text, reader.path());
  EXPECT_HAS(text, scenario_type_name(scenes_[0].type));
  EXPECT_HAS(text, "pedestrian");
  EXPECT_HAS(text, "test14-hard");
}

}  // namespace
}  // namespace awm
