#!/usr/bin/env bash
# Builds AWM with AddressSanitizer + UndefinedBehaviorSanitizer in
# build-asan/ (RelWithDebInfo) and runs the unit tests under them; any
# sanitizer report fails the test that triggered it.
#   scripts/sanitize.sh [ctest arguments, e.g. -R test_dataset]
# Leak detection is off: libtorch keeps its global allocations to exit.
# (Takes about 3x the release build on 2 cores.)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${AWM_ASAN_BUILD_DIR:-$ROOT/build-asan}"
JOBS="${AWM_JOBS:-$(nproc)}"
FLAGS="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
if [ ! -f "$BUILD/CMakeCache.txt" ]; then
  cmake -S "$ROOT" -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DAWM_BUILD_TESTS=ON \
    -DCMAKE_CXX_FLAGS="$FLAGS" -DCMAKE_C_FLAGS="$FLAGS" \
    -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined"
fi
cmake --build "$BUILD" -j "$JOBS" ${AWM_ASAN_TARGETS:+--target $AWM_ASAN_TARGETS}
export ASAN_OPTIONS="detect_leaks=0:abort_on_error=1:halt_on_error=1${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"
if [ "${AWM_ASAN_BUILD_ONLY:-0}" = 1 ]; then exit 0; fi
cd "$BUILD"
ctest --output-on-failure -j "$JOBS" "$@"
