#!/usr/bin/env bash
# kill -9 at random points of pretrain, finetune, stage-a and stage-b (the
# smoke config, lengthened so that a kill lands mid-run), then --resume, and
# compare the final checkpoints byte for byte with an uninterrupted run.
#   scripts/crash_resume.sh [TRIALS per stage, default 5] [SEED]
# Needs a built build/cli/awm. Prints one line per trial and a summary;
# exits 1 if any resumed run differs or fails. AWM_CRASH_WORK=DIR keeps the
# runs there (a differing one as differs-<stage>-<trial>/);
# AWM_CRASH_STAGES="stage-a" runs only the stages named.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
AWM="${AWM_BIN:-$ROOT/build/cli/awm}"
TRIALS="${1:-5}"
SEED="${2:-1}"
WORK="${AWM_CRASH_WORK:-$(mktemp -d /tmp/awm_crash_resume.XXXXXX)}"
mkdir -p "$WORK"
[ -n "${AWM_CRASH_WORK:-}" ] || trap 'rm -rf "$WORK"' EXIT  # AWM_CRASH_WORK=DIR keeps the runs
STAGES_RUN="${AWM_CRASH_STAGES:-pretrain finetune stage-a stage-b}"
RANDOM=$SEED
BASE=(--config "$ROOT/configs/smoke.yaml" --set "generate.output_dir=$WORK/data" --set tokens.vocab_size=64
      --set pretrain.steps=30 --set pretrain.checkpoint_every=3 --set pretrain.val_every=10
      --set finetune.iterations=6 --set stage_a.iterations=5 --set stage_b.iterations=5)
awm() { "$AWM" "$1" "${BASE[@]}" --set "run.root=$2" "${@:3}"; }
# The same, replacing the (background) shell, so that $! is awm itself.
awm_exec() { exec "$AWM" "$1" "${BASE[@]}" --set "run.root=$2" "${@:3}"; }

echo "crash_resume: preparing the smoke suite and its upstream checkpoints in $WORK"
awm generate "$WORK/runs" > /dev/null
awm tokenize "$WORK/runs" > /dev/null
# The stages' inputs, shared by every trial through explicit paths.
UP="$WORK/runs/smoke"
awm pretrain "$WORK/runs" > /dev/null
awm pretrain "$WORK/runs" --set pretrain.target=planner > /dev/null
awm finetune "$WORK/runs" > /dev/null
awm stage-a "$WORK/runs" > /dev/null
INPUTS=(--set "pretrain.init=$UP/world/checkpoint.pt"
        --set "finetune.planner=$UP/planner/checkpoint.pt" --set "finetune.world_model=$UP/world/checkpoint.pt"
        --set "stage_a.planner=$UP/grpo/best.pt" --set "stage_a.world_model=$UP/world/checkpoint.pt"
        --set "stage_b.planner=$UP/grpo/best.pt" --set "stage_b.awm=$UP/stage-a/awm.pt"
        --set "stage_b.world_model=$UP/world/checkpoint.pt")

# stage name, command, extra --set, run subdirectory, files compared
STAGES=("pretrain|pretrain|pretrain.target=world|world|checkpoint.pt"
        "finetune|finetune|finetune.val_every=2|grpo|checkpoint.pt best.pt"
        "stage-a|stage-a|stage_a.val_every=2|stage-a|checkpoint.pt best.pt awm.pt"
        "stage-b|stage-b|stage_b.val_every=2|stage-b|checkpoint.pt best.pt")
# Every run of a stage uses the same run.root (the AWM bundle holds the
# resolved config, paths included); the reference is moved aside.
root="$WORK/run"
fail=0
total=0
all_identical=0
for spec in "${STAGES[@]}"; do
  IFS='|' read -r name cmd extra sub files <<< "$spec"
  [[ " $STAGES_RUN " == *" $name "* ]] || continue
  ref="$WORK/ref-$name"
  rm -rf "$root"
  start=$(date +%s.%N)
  awm "$cmd" "$root" "${INPUTS[@]}" --set "$extra" > /dev/null
  span=$(python3 -c "print($(date +%s.%N) - $start)")
  mv "$root" "$ref"
  identical=0
  for trial in $(seq 1 "$TRIALS"); do
    rm -rf "$root"
    delay=$(python3 -c "import random; random.seed($SEED * 1000 + $trial + len('$name')); print(round(random.uniform(0.05, 0.95) * $span, 2))")
    (awm_exec "$cmd" "$root" "${INPUTS[@]}" --set "$extra" > /dev/null 2>&1) &
    pid=$!
    sleep "$delay"
    kill -9 "$pid" 2> /dev/null || true
    wait "$pid" 2> /dev/null || true
    resumed="--resume"
    [ -f "$root/smoke/$sub/checkpoint.pt" ] || resumed=""
    total=$((total + 1))
    if ! awm "$cmd" "$root" "${INPUTS[@]}" --set "$extra" $resumed > "$WORK/resume.log" 2>&1; then
      echo "  $name trial $trial: killed after ${delay}s, ${resumed:-restarted}: the resumed run FAILED"
      tail -3 "$WORK/resume.log"
      fail=1
      continue
    fi
    same=1
    for f in $files; do
      a="$ref/smoke/$sub/$f" b="$root/smoke/$sub/$f"
      # Absent from both runs is the same (e.g. no best.pt when no validation qualified).
      if [ -e "$a" ] || [ -e "$b" ]; then cmp -s "$a" "$b" || same=0; fi
    done
    if [ $same = 1 ]; then
      identical=$((identical + 1))
      echo "  $name trial $trial: killed after ${delay}s of ${span%.*}s, ${resumed:-restarted (no checkpoint yet)}: identical"
    else
      echo "  $name trial $trial: killed after ${delay}s, ${resumed:-restarted}: DIFFERS from the uninterrupted run"
      cp -r "$root" "$WORK/differs-$name-$trial"
      fail=1
    fi
  done
  echo "$name: $identical/$TRIALS resumed runs byte-identical ($files)"
  all_identical=$((all_identical + identical))
done
echo "crash_resume: $all_identical/$total killed and resumed runs byte-identical to an uninterrupted run"
exit $fail
