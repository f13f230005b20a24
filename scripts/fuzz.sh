#!/usr/bin/env bash
# Fuzzes every reader (tests/fuzz/fuzz_readers.cpp) under ASan + UBSan for
# about SECONDS in all (default 600), split over the targets: scene HDF5,
# token HDF5, checkpoints and YAML configs, each in its default mode and
# (HDF5 and checkpoints) with --anywhere (every byte, libhdf5's and torch's
# own parsers included). A crash, hang, sanitizer report or an error that
# does not name the file fails the script; the failing input is kept under
# fuzz-out/<target>/. The one exception is checkpoint --anywhere: it forges a
# valid checksum footer over a mutated archive to probe torch's own parser,
# whose findings (docs/reliability.md) are reported, not failed on.
#   scripts/fuzz.sh [SECONDS] [SEED]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SECONDS_TOTAL="${1:-600}"
SEED="${2:-$(date +%s)}"
AWM_ASAN_TARGETS=awm_fuzz AWM_ASAN_BUILD_ONLY=1 "$ROOT/scripts/sanitize.sh"
export ASAN_OPTIONS="detect_leaks=0:abort_on_error=1:halt_on_error=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
FUZZ="${AWM_ASAN_BUILD_DIR:-$ROOT/build-asan}/tests/awm_fuzz"
OUT="$ROOT/fuzz-out"
runs=(scenes tokens checkpoint config "scenes --anywhere" "tokens --anywhere" "checkpoint --anywhere")
each=$(python3 -c "print(max(1.0, $SECONDS_TOTAL / ${#runs[@]}))")
status=0
echo "seed $SEED, $each s per run"
for run in "${runs[@]}"; do
  set -- $run
  mkdir -p "$OUT/$1"
  if ! "$FUZZ" --target "$1" ${2:-} --seconds "$each" --seed "$SEED" --timeout-ms 10000 --out "$OUT/$1" 2> "$OUT/$1/stderr${2:+-anywhere}.txt"; then
    if [ "$run" = "checkpoint --anywhere" ]; then
      echo "  (torch's parser on forged archives: see $OUT/$1/stderr-anywhere.txt; not counted as a failure)"
    else
      echo "FAILED: awm_fuzz --target $run --seed $SEED (inputs kept in $OUT/$1, messages in $OUT/$1/stderr*.txt)"
      status=1
    fi
  fi
done
exit $status
