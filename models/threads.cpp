#include "models/threads.h"

#include <dlfcn.h>

#include <algorithm>
#include <thread>

#include <ATen/Parallel.h>

namespace awm {

bool set_blas_threads(int threads) {
  // Looked up at run time: present only when OpenBLAS is the BLAS libtorch loaded.
  using SetThreads = void (*)(int);
  auto set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (set) set(threads);
  return set != nullptr;
}

int configure_torch_threads(int threads, bool gemm_heavy) {
  const int n = threads > 0 ? threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  set_blas_threads(gemm_heavy ? n : 1);
  at::set_num_threads(gemm_heavy ? 1 : n);
  return n;
}

}  // namespace awm
