#!/usr/bin/env bash
# One command from a fresh Debian machine: install what is missing, build,
# then run every test with ctest.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
"$ROOT/scripts/build.sh"
cd "${AWM_BUILD_DIR:-$ROOT/build}"
ctest --output-on-failure -j "${AWM_JOBS:-$(nproc)}" "$@"
