#!/usr/bin/env bash
# Configures (once) and builds AWM incrementally in build/ (Release).
# Shared by run.sh and test.sh.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${AWM_BUILD_DIR:-$ROOT/build}"
JOBS="${AWM_JOBS:-$(nproc)}"
if [ ! -f "$BUILD/CMakeCache.txt" ]; then
  cmake -S "$ROOT" -B "$BUILD" -DCMAKE_BUILD_TYPE=Release -DAWM_BUILD_TESTS=ON
fi
cmake --build "$BUILD" -j "$JOBS"
