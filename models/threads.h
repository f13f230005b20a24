// Thread settings for torch work on small machines. libtorch parallelises
// with OpenMP while OpenBLAS (Debian's libopenblas0-pthread) runs its own
// pthread pool inside every GEMM; with both spinning on 2 cores training
// runs about 2x slower (measured: 0.85 s vs 1.8 s per quickstart step), so
// torch gets the cores and OpenBLAS one thread.
#pragma once

namespace awm {

/// torch intra-op threads = `torch_threads` (0: one per core) and OpenBLAS
/// single-threaded when it is the BLAS in use. Returns the torch thread count.
int configure_torch_threads(int torch_threads);

}  // namespace awm
