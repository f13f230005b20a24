// HDF5 scene datasets (DESIGN.md 3, 4.1; layout in docs/dataset-format.md).
//
// A file holds many scenes in a columnar layout: one array per field over all
// scenes of the file, plus CSR offsets that say which rows belong to which
// scene (and, one level down, which points belong to which lane / polygon).
// Reading a contiguous range of scenes therefore costs one H5Dread per array,
// whatever the number of scenes in the range.
//
// Files are versioned and validated: opening checks the format tag and
// version, every dataset's presence, rank, shape and dtype class, and the
// per-scene offsets; reading a scene checks its content (finite states and
// map points, link / route / light indices inside the scene, enum codes in
// range). Every failure is an awm::DatasetError whose message names the file
// and, where relevant, the dataset path, the scene index and seed.
//
// Thread safety: a DatasetReader may be shared by threads (all accessors are
// const; libhdf5 serialises its own calls); decoding runs outside libhdf5.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "scenario/scene.h"

namespace awm {

/// Every dataset I/O or validation failure.
class DatasetError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// `format` root attribute of a scene file.
constexpr const char* kDatasetFormat = "awm-scenes";
/// The one `format_version` this build reads and writes.
constexpr int kDatasetFormatVersion = 1;

/// Writes `scenes` to `path` (parent directories created). All scenes must
/// have the same num_steps T: agent states are stored as one [A, T, 5] array.
/// Scenes are validated first (sizes, finite values, indices and codes in
/// range; the checks the reader applies). The file is written to
/// `path + ".tmp.<pid>"`, synced and renamed onto `path`, so `path` is either
/// the old file or the complete new one. Identical input gives a
/// byte-identical file. Throws DatasetError naming `path` (and the scene) on
/// failure; the temporary file is removed.
void write_dataset(const std::string& path, const std::vector<Scene>& scenes);

/// Random and range access to the scenes of one file. Opening reads only the
/// per-scene index ([S] and [S+1] arrays: seeds, codes, offsets), never the
/// agents or the map. Movable, not copyable.
class DatasetReader {
 public:
  /// Opens and validates `path`; throws DatasetError ("dataset 'PATH' not
  /// found", not HDF5, wrong format / version, missing or mis-shaped dataset,
  /// inconsistent offsets).
  explicit DatasetReader(const std::string& path);
  ~DatasetReader();
  DatasetReader(DatasetReader&&) noexcept;
  DatasetReader& operator=(DatasetReader&&) noexcept;
  DatasetReader(const DatasetReader&) = delete;
  DatasetReader& operator=(const DatasetReader&) = delete;

  const std::string& path() const;
  /// Number of scenes S.
  size_t size() const;
  /// Steps per scene T (shared by every scene of the file).
  int num_steps() const;

  /// Scene `index` in [0, size()), decoded and validated.
  Scene read(size_t index) const;
  /// Scenes [begin, end), read with one contiguous hyperslab H5Dread per
  /// array (agent states / valid flags in blocks of <= 4 MiB, so that they
  /// are decoded while in cache). Batches of 16-256 scenes are fastest.
  std::vector<Scene> read_range(size_t begin, size_t end) const;

  // Per-scene metadata from the in-memory index (no decoding). Each throws
  // DatasetError for an index out of range or an invalid stored code.
  uint64_t seed(size_t index) const;
  ScenarioType type(size_t index) const;
  Split split(size_t index) const;
  float dt(size_t index) const;
  int num_agents(size_t index) const;
  int num_lanes(size_t index) const;

  /// Agents of each AgentType over the whole file (streams /agents/type).
  std::array<uint64_t, kNumAgentTypes> count_agent_types() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// What `awm dataset info FILE` prints.
struct DatasetSummary {
  std::string path;
  uint64_t num_scenes = 0;
  int num_steps = 0;
  std::array<uint64_t, kNumSplits> scenes_per_split{};
  std::array<uint64_t, kNumScenarioTypes> scenes_per_type{};
  uint64_t num_agents = 0;  ///< over all scenes
  double mean_agents_per_scene = 0.0;
  int max_agents_per_scene = 0;
  std::array<uint64_t, kNumAgentTypes> agents_per_type{};
  uint64_t num_lanes = 0;
  double mean_lanes_per_scene = 0.0;
  double min_duration_s = 0.0;  ///< num_steps * dt, over scenes
  double max_duration_s = 0.0;
};

DatasetSummary summarize(const DatasetReader& reader);
/// Aligned multi-line text table, newline-terminated.
std::string format_summary(const DatasetSummary& summary);

}  // namespace awm
