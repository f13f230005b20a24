#!/usr/bin/env bash
# Sanitizer runs.
#   scripts/sanitize.sh [ctest arguments]   ASan + UBSan: builds build-asan/
#       (RelWithDebInfo) and runs the unit tests under them; any report
#       aborts the test that triggered it. Leak detection is off: libtorch
#       keeps its global allocations to exit.
#   scripts/sanitize.sh --thread            TSan: builds build-tsan/ (the awm
#       executable) and runs a multi-threaded `awm eval` on a smoke suite with
#       a learned planner, a learned world model inside its plans and a learned
#       host for the other agents (every worker holds its own policy state);
#       any report fails the script.
# Each takes about 2-3x the release build on 2 cores.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
JOBS="${AWM_JOBS:-$(nproc)}"

configure() {  # build dir, sanitizer flags
  if [ ! -f "$1/CMakeCache.txt" ]; then
    cmake -S "$ROOT" -B "$1" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DAWM_BUILD_TESTS=ON \
      -DCMAKE_CXX_FLAGS="$2" -DCMAKE_C_FLAGS="$2" -DCMAKE_EXE_LINKER_FLAGS="${2%% *}"
  fi
}

if [ "${1:-}" = "--thread" ]; then
  BUILD="${AWM_TSAN_BUILD_DIR:-$ROOT/build-tsan}"
  configure "$BUILD" "-fsanitize=thread -fno-omit-frame-pointer"
  cmake --build "$BUILD" -j "$JOBS" --target awm
  AWM="$BUILD/cli/awm"
  WORK="$(mktemp -d /tmp/awm_tsan.XXXXXX)"
  trap 'rm -rf "$WORK"' EXIT
  CFG=(--config "$ROOT/configs/smoke.yaml" --set "generate.output_dir=$WORK/data" --set "run.root=$WORK/runs")
  export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1${TSAN_OPTIONS:+:$TSAN_OPTIONS}"
  "$AWM" generate "${CFG[@]}" --set "generate.splits=[train,val14]" > /dev/null
  "$AWM" tokenize "${CFG[@]}" --set tokens.vocab_size=64 > /dev/null
  "$AWM" pretrain "${CFG[@]}" --set pretrain.steps=2 --set pretrain.threads=1 > /dev/null
  CKPT="$WORK/runs/smoke/world/checkpoint.pt"
  echo "TSan: awm eval, 2 worker threads, learned planner, world model and host on val14"
  "$AWM" eval "${CFG[@]}" --set eval.threads=2 --set eval.batch_scenes=2 --set "eval.planner=ckpt:$CKPT" \
    --set "eval.world_model=$CKPT" --set eval.mode=host --set "eval.host_model=$CKPT" --set eval.max_scenes=8 \
    --set eval.replan_interval=10
  echo "TSan: no report"
  exit 0
fi

BUILD="${AWM_ASAN_BUILD_DIR:-$ROOT/build-asan}"
configure "$BUILD" "-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
cmake --build "$BUILD" -j "$JOBS" ${AWM_ASAN_TARGETS:+--target $AWM_ASAN_TARGETS}
export ASAN_OPTIONS="detect_leaks=0:abort_on_error=1:halt_on_error=1${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"
if [ "${AWM_ASAN_BUILD_ONLY:-0}" = 1 ]; then exit 0; fi
cd "$BUILD"
# Sanitized code runs 3-10x slower: the end-to-end tests need longer than their release timeouts.
ctest --output-on-failure -j "$JOBS" --timeout "${AWM_SANITIZE_TIMEOUT:-3600}" "$@"
