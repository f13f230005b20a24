#include "scenario/benchmarks.h"

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <string>
#include <thread>

#include "core/stopwatch.h"
#include "scenario/dataset.h"

namespace awm {

SuiteThroughput measure_suite_throughput(const GeneratorConfig& config, int num_scenes) {
  GeneratorConfig g = config;
  validate(g);
  g.num_train = num_scenes;  // the training mix covers every scenario type
  SuiteThroughput r;
  r.scenes = num_scenes;
  r.threads = g.threads > 0 ? g.threads : static_cast<int>(std::thread::hardware_concurrency());
  std::vector<Scene> scenes;
  const int threads[2] = {1, r.threads};
  double* const seconds[2] = {&r.generate_one_thread_s, &r.generate_threads_s};
  for (int k = 0; k < 2; ++k) {
    g.threads = threads[k];
    const Stopwatch watch;
    scenes = generate_split(g, Split::kTrain);
    *seconds[k] = watch.seconds();
  }

  const std::string file =
      (std::filesystem::temp_directory_path() / ("awm_bench_" + std::to_string(getpid()) + ".h5")).string();
  Stopwatch watch;
  write_dataset(file, scenes);
  r.write_s = watch.seconds();
  r.file_bytes = std::filesystem::file_size(file);

  // Sequential decoding in blocks, and random access one scene at a time.
  const DatasetReader reader(file);
  watch.restart();
  for (int pass = 0; pass < 5; ++pass)
    for (size_t b = 0; b < reader.size(); b += 256)
      r.decoded += reader.read_range(b, std::min(reader.size(), b + 256)).size();
  r.read_s = watch.seconds();
  watch.restart();
  for (size_t i = 0; i < reader.size(); ++i) r.random_reads += reader.read((i * 7919) % reader.size()).agents.size() > 0;
  r.random_read_s = watch.seconds();
  std::filesystem::remove(file);
  return r;
}

}  // namespace awm
