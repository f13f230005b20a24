#!/usr/bin/env bash
# One command from a fresh Debian machine: install what is missing, build,
# then run the main job on the embedded quickstart config: the scenario
# suite, the motion-token vocabulary, next-token pretraining of the world
# model (with its validation and open-loop figures) and its TorchScript
# export. Extra arguments are passed to every step (e.g. --set run.name=x).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
"$ROOT/scripts/build.sh"
cd "$ROOT"
AWM="${AWM_BUILD_DIR:-$ROOT/build}/cli/awm"
"$AWM" generate --config @quickstart "$@"
"$AWM" tokenize --config @quickstart "$@"
"$AWM" pretrain --config @quickstart "$@"
RUN_DIR="$("$AWM" config --config @quickstart "$@" | awk '/^run:/{r=1; next} /^[a-z]/{r=0} r&&/^  root:/{root=$2} r&&/^  name:/{name=$2} END{print root "/" name "/world"}')"
"$AWM" export --checkpoint "$RUN_DIR/checkpoint.pt" --out "$RUN_DIR/world_model.pt"
