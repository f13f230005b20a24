#include <chrono>
#include <filesystem>
#include <thread>

#include <unistd.h>

#include "cli/commands.h"
#include "rollout/dataset.h"
#include "rollout/progress.h"

namespace awm {

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int run_bench(const AwmConfig& cfg, int num_scenes) {
  GeneratorConfig g = cfg.generate;
  validate(g);
  g.num_train = num_scenes;  // the training mix covers every scenario type
  const int cores = static_cast<int>(std::thread::hardware_concurrency());
  Log::info("awm bench: {} scenes of the train mix, {} cores", num_scenes, cores);

  std::vector<Scene> scenes;
  double gen_seconds[2] = {0.0, 0.0};
  const int threads[2] = {1, g.threads > 0 ? g.threads : cores};
  for (int k = 0; k < 2; ++k) {
    g.threads = threads[k];
    const auto t0 = std::chrono::steady_clock::now();
    scenes = generate_split(g, Split::kTrain);
    gen_seconds[k] = seconds_since(t0);
  }

  const std::string file = (std::filesystem::temp_directory_path() /
                            ("awm_bench_" + std::to_string(getpid()) + ".h5")).string();
  auto t0 = std::chrono::steady_clock::now();
  write_dataset(file, scenes);
  const double write_seconds = seconds_since(t0);
  const auto bytes = std::filesystem::file_size(file);

  // Sequential decoding in blocks, and random access one scene at a time.
  const DatasetReader reader(file);
  const int repeats = 5;
  size_t decoded = 0;
  t0 = std::chrono::steady_clock::now();
  for (int r = 0; r < repeats; ++r)
    for (size_t b = 0; b < reader.size(); b += 256) decoded += reader.read_range(b, std::min(reader.size(), b + 256)).size();
  const double read_seconds = seconds_since(t0);
  size_t random_reads = 0;
  t0 = std::chrono::steady_clock::now();
  for (size_t i = 0; i < reader.size(); ++i) random_reads += reader.read((i * 7919) % reader.size()).agents.size() > 0;
  const double random_seconds = seconds_since(t0);
  std::filesystem::remove(file);

  Log::info("");
  Log::info("{:<44} {:>12} {:>10}", "benchmark", "scenes/s", "target");
  Log::info("{:<44} {:>12.0f} {:>10}", "generate (1 thread)", num_scenes / gen_seconds[0], "");
  Log::info("{:<44} {:>12.0f} {:>10}", fmt::format("generate ({} threads)", threads[1]),
            num_scenes / gen_seconds[1], ">= 300");
  Log::info("{:<44} {:>12.0f} {:>10}", "dataset write", num_scenes / write_seconds, "");
  Log::info("{:<44} {:>12.0f} {:>10}", "dataset read (blocks of 256, decoded)", decoded / read_seconds, ">= 10000");
  Log::info("{:<44} {:>12.0f} {:>10}", "dataset read (random single scenes)", random_reads / random_seconds, "");
  Log::info("file size: {:.1f} MB ({:.0f} kB per scene)", bytes / 1e6, bytes / 1e3 / num_scenes);
  return 0;
}

}  // namespace awm
