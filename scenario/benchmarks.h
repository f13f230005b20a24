// `awm bench`: throughput of scenario generation and of scene files.
#pragma once

#include <cstdint>

#include "scenario/scenario_generator.h"

namespace awm {

struct SuiteThroughput {
  int scenes = 0;
  int threads = 0;                  ///< of the multi-threaded generation
  double generate_one_thread_s = 0.0, generate_threads_s = 0.0;
  double write_s = 0.0;
  uint64_t file_bytes = 0;
  size_t decoded = 0;               ///< scenes read in blocks of 256 (5 passes)
  double read_s = 0.0;
  size_t random_reads = 0;          ///< single scenes read in a scattered order
  double random_read_s = 0.0;
};

/// Generates `num_scenes` of the train mix of `config` with one thread and
/// with config.threads (0: every core), writes them to a temporary file and
/// reads them back in blocks and one at a time.
SuiteThroughput measure_suite_throughput(const GeneratorConfig& config, int num_scenes);

}  // namespace awm
