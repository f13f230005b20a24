// The host allocator's policy for tensor buffers. glibc serves every block
// above its mmap threshold (at most 32 MiB) with a fresh mmap and returns it
// with munmap on free, so a training step whose activations are tens of MiB
// each re-faults and zeroes those pages on every step. Measured with
// `awm bench --models` on 2 cores (reference size 128 / 8 / 6):
//   training step        8.99 s -> 4.35 s   (14 % -> 29 % of GEMM peak)
//   GRPO iteration      83.1 s  -> 25.5 s
//   rollout           916 -> 1765 agent-tokens/s
//   minor page faults   17.0 M  -> 1.5 M for the whole bench
// at the cost of the process keeping its peak heap (5.1 GB vs 4.8 GB max RSS
// for the bench).
#pragma once

namespace awm {

/// Keeps freed buffers in the heap for reuse: no mmap for large blocks in the
/// main arena and no trimming of the heap top. Leaves glibc's settings alone
/// when the user set MALLOC_MMAP_MAX_ or MALLOC_TRIM_THRESHOLD_ (or when the
/// C library is not glibc). Returns whether it changed anything.
bool keep_freed_buffers_in_heap();

}  // namespace awm
