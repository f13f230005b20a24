#include "core/run_directory.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <fmt/format.h>

#include "core/progress.h"

namespace awm {

namespace fs = std::filesystem;

void write_file_atomic(const std::string& path, const std::string& content) {
  const fs::path target(path);
  std::error_code ec;
  if (target.has_parent_path()) fs::create_directories(target.parent_path(), ec);
  const std::string tmp = path + ".tmp." + std::to_string(getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << content;
    out.flush();
    if (!out) {
      fs::remove(tmp, ec);
      throw std::runtime_error("cannot write '" + path + "'");
    }
  }
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw std::runtime_error("cannot write '" + path + "': " + ec.message());
  }
}

void check_stage_files(const std::string& section, const std::vector<std::pair<std::string, std::string>>& inputs,
                       const std::vector<std::string>& outputs) {
  for (const auto& [key, path] : inputs)
    if (path.empty()) throw std::invalid_argument(section + "." + key + " is empty: name a checkpoint");
  for (const auto& [key, path] : inputs)
    for (const std::string& out : outputs)
      if (std::filesystem::exists(path) && std::filesystem::exists(out) && std::filesystem::equivalent(path, out))
        throw std::invalid_argument(section + "." + key + " '" + path +
                                    "' is where this run writes its checkpoints: choose another run.name");
}

bool read_best_record(const std::string& path, int* iteration, double* value) {
  std::ifstream in(path);
  int it = 0;
  double v = 0.0;
  if (!(in >> it >> v)) return false;
  *iteration = it;
  *value = v;
  return true;
}

void write_best_record(const std::string& path, int iteration, double value) {
  write_file_atomic(path, std::to_string(iteration) + " " + std::to_string(value) + "\n");
}

RunDirectory::RunDirectory(const std::string& root, const std::string& name, const std::string& config_yaml)
    : path_((fs::path(root) / name).string()) {
  std::error_code ec;
  fs::create_directories(path_, ec);
  if (ec) throw std::runtime_error("cannot create run directory '" + path_ + "': " + ec.message());
  write_file_atomic(file("config.yaml"), config_yaml);
  Log::open_file(file("log.txt"));
}

RunDirectory::~RunDirectory() { Log::close_file(); }

namespace {

std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    if (static_cast<unsigned char>(c) < 0x20) {
      out += fmt::format("\\u{:04x}", static_cast<int>(c));
      continue;
    }
    out += c;
  }
  return out + "\"";
}

}  // namespace

void RunDirectory::log_metrics(const std::string& event,
                               const std::vector<std::pair<std::string, double>>& values,
                               const std::vector<std::pair<std::string, std::string>>& labels) const {
  std::string line = "{\"event\": " + json_string(event);
  for (const auto& [k, v] : labels) line += ", " + json_string(k) + ": " + json_string(v);
  for (const auto& [k, v] : values)
    line += ", " + json_string(k) + ": " + (std::isfinite(v) ? fmt::format("{}", v) : std::string("null"));
  line += "}\n";
  std::ofstream out(file("metrics.jsonl"), std::ios::app);
  out << line;
  if (!out) throw std::runtime_error("cannot append to '" + file("metrics.jsonl") + "'");
}

}  // namespace awm
