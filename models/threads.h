// Thread settings for torch work on small machines. libtorch parallelises
// element-wise work with OpenMP while OpenBLAS (Debian's
// libopenblas0-pthread) runs its own pthread pool inside every GEMM; with
// both pools spinning on the same cores they slow each other down, so one
// of them gets the cores and the other one thread. Which one depends on how
// GEMM-heavy the model is (measured on 2 cores, one training step):
//   hidden 64 (quickstart):  torch 2 / BLAS 1: 0.6 s   torch 1 / BLAS 2: 0.7 s   both 2: 1.8 s
//   hidden 128 (reference):  torch 2 / BLAS 1: 6.8 s   torch 1 / BLAS 2: 3.4 s
#pragma once

namespace awm {

/// Gives `threads` (0: one per core) to OpenBLAS and one to torch when
/// `gemm_heavy`, else to torch and one to OpenBLAS (when it is the BLAS in
/// use). Returns the thread count.
int configure_torch_threads(int threads, bool gemm_heavy = false);

/// OpenBLAS threads; false when OpenBLAS is not the BLAS in use.
bool set_blas_threads(int threads);

/// The models whose training time is mostly GEMM: hidden size 128 and up.
inline bool gemm_heavy(int hidden) { return hidden >= 128; }

}  // namespace awm
