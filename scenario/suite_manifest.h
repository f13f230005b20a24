// The manifest of a generated scenario suite: `awm generate` removes it
// first and writes it last, so that a suite directory is complete exactly
// when it holds one (a killed or failed run leaves none). It lists each split
// file with its size in bytes and its scene count; `awm select-hard` adds
// the split it derives. Readers of a suite's splits check their file against
// it (DESIGN.md 1).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace awm {

struct SuiteManifest {
  struct Entry {
    std::string file;  ///< name inside the suite directory, e.g. "train.h5"
    uint64_t bytes = 0;
    int64_t scenes = 0;
  };
  std::vector<Entry> files;
};

/// <dir>/manifest.yaml
std::string manifest_path(const std::string& dir);
/// Removes the manifest (the suite is incomplete from now on); no error when absent.
void remove_manifest(const std::string& dir);
/// Writes the manifest atomically.
void write_manifest(const std::string& dir, const SuiteManifest& manifest);
/// Throws DatasetError naming the directory when there is no manifest
/// ("incomplete: re-run awm generate") or it cannot be parsed.
SuiteManifest read_manifest(const std::string& dir);
/// Adds or replaces the entry of `file` (its current size) and rewrites the manifest.
void add_to_manifest(const std::string& dir, const std::string& file, int64_t scenes);
/// Throws DatasetError unless `file` is listed in the suite's manifest with
/// its current size (missing from the suite, or changed since it was generated).
void check_suite_file(const std::string& dir, const std::string& file);

}  // namespace awm
