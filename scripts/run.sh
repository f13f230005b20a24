#!/usr/bin/env bash
# One command from a fresh Debian machine: install what is missing, build,
# then run the main job on the embedded quickstart config. Extra arguments
# are passed to `awm generate` (e.g. --set generate.num_train=500).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
"$ROOT/scripts/build.sh"
cd "$ROOT"
exec "${AWM_BUILD_DIR:-$ROOT/build}/cli/awm" generate --config @quickstart "$@"
