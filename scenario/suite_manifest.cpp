#include "scenario/suite_manifest.h"

#include <filesystem>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "core/run_directory.h"
#include "scenario/dataset.h"

namespace awm {

namespace {

namespace fs = std::filesystem;
constexpr const char* kManifestFormat = "awm-suite";
constexpr int kManifestVersion = 1;

[[noreturn]] void fail(const std::string& dir, const std::string& what) {
  throw DatasetError(fmt::format("scenario suite '{}': {}", dir, what));
}

}  // namespace

std::string manifest_path(const std::string& dir) { return (fs::path(dir) / "manifest.yaml").string(); }

void remove_manifest(const std::string& dir) {
  std::error_code ec;
  fs::remove(manifest_path(dir), ec);
  if (ec) fail(dir, "cannot remove the old manifest: " + ec.message());
}

void write_manifest(const std::string& dir, const SuiteManifest& manifest) {
  YAML::Emitter out;
  out << YAML::BeginMap << YAML::Key << "format" << YAML::Value << kManifestFormat << YAML::Key << "version"
      << YAML::Value << kManifestVersion << YAML::Key << "files" << YAML::Value << YAML::BeginSeq;
  for (const SuiteManifest::Entry& e : manifest.files)
    out << YAML::Flow << YAML::BeginMap << YAML::Key << "file" << YAML::Value << e.file << YAML::Key << "bytes"
        << YAML::Value << e.bytes << YAML::Key << "scenes" << YAML::Value << e.scenes << YAML::EndMap;
  out << YAML::EndSeq << YAML::EndMap;
  write_file_atomic(manifest_path(dir), std::string(out.c_str()) + "\n");
}

SuiteManifest read_manifest(const std::string& dir) {
  const std::string path = manifest_path(dir);
  std::error_code ec;
  if (!fs::is_regular_file(path, ec))
    fail(dir, "incomplete: it has no manifest.yaml (awm generate was interrupted or failed): re-run awm generate");
  SuiteManifest m;
  try {
    const YAML::Node root = YAML::LoadFile(path);
    if (!root.IsMap() || root["format"].as<std::string>("") != kManifestFormat)
      fail(dir, "manifest.yaml is not an awm suite manifest");
    if (root["version"].as<int>(-1) != kManifestVersion)
      fail(dir, fmt::format("manifest.yaml has version {}, this awm reads {}", root["version"].as<int>(-1),
                            kManifestVersion));
    for (const YAML::Node& f : root["files"]) {
      SuiteManifest::Entry e;
      e.file = f["file"].as<std::string>();
      e.bytes = f["bytes"].as<uint64_t>();
      e.scenes = f["scenes"].as<int64_t>();
      m.files.push_back(e);
    }
  } catch (const YAML::Exception& e) {
    fail(dir, std::string("manifest.yaml is malformed: ") + e.what());
  }
  return m;
}

void add_to_manifest(const std::string& dir, const std::string& file, int64_t scenes) {
  SuiteManifest m = read_manifest(dir);
  std::error_code ec;
  const uint64_t bytes = fs::file_size(fs::path(dir) / file, ec);
  if (ec) fail(dir, fmt::format("cannot read the size of {}: {}", file, ec.message()));
  bool found = false;
  for (SuiteManifest::Entry& e : m.files)
    if (e.file == file) {
      e = {file, bytes, scenes};
      found = true;
    }
  if (!found) m.files.push_back({file, bytes, scenes});
  write_manifest(dir, m);
}

void check_suite_file(const std::string& dir, const std::string& file) {
  const SuiteManifest m = read_manifest(dir);
  for (const SuiteManifest::Entry& e : m.files) {
    if (e.file != file) continue;
    std::error_code ec;
    const uint64_t bytes = fs::file_size(fs::path(dir) / file, ec);
    if (ec) fail(dir, fmt::format("{} is listed in its manifest but cannot be read: {}", file, ec.message()));
    if (bytes != e.bytes)
      fail(dir, fmt::format("{} has {} bytes, its manifest says {}: it changed since awm generate wrote it; re-run "
                            "awm generate",
                            file, bytes, e.bytes));
    return;
  }
  fail(dir, fmt::format("{} is not in its manifest (not a configured split of this suite: see generate.splits, or "
                        "awm select-hard for test14-hard)",
                        file));
}

}  // namespace awm
