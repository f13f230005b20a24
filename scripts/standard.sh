#!/usr/bin/env bash
# The standard configuration for one training seed: generate and tokenize
# the suite (once, shared by all seeds), pretrain the world model, pretrain
# the planner from it, GRPO-fine-tune the planner against it, Stage A (the
# adversarial world model against the GRPO planner), Stage B (the robust
# planner against the frozen AWM). A stage that
# finished is skipped; one that was interrupted resumes from its checkpoint,
# so `scripts/standard.sh 1; scripts/standard.sh 2; ...` can be killed and
# re-run at any point. The seed's experiment is runs/standard-s<SEED>/ with
# world/, planner/, grpo/, stage-a/ and stage-b/; each stage's wall time and peak memory go to
# its stage.txt.
#   scripts/standard.sh SEED [--set key=value ...]
# The whole script is one function, read before it runs: editing the file
# (a git pull) during a 45-minute chain cannot change what runs.
main() {
  set -euo pipefail
  ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
  cd "$ROOT"
  SEED="${1:?usage: scripts/standard.sh SEED [--set key=value ...]}"
  shift
  AWM="${AWM_BUILD_DIR:-$ROOT/build}/cli/awm"
  CFG=(--config @standard "$@")
  RUNS="$("$AWM" config "${CFG[@]}" | awk '/^run:/{r=1; next} /^[a-z]/{r=0} r&&/^  root:/{print $2}')"
  DATA="$("$AWM" config "${CFG[@]}" | awk '/^generate:/{g=1; next} /^[a-z]/{g=0} g&&/^  output_dir:/{print $2}')"
  EXP="standard-s$SEED"
  CFG+=(--set run.name="$EXP")

  # Runs a stage unless its run directory says it finished: wall time and
  # peak resident memory (GNU time when installed) into <run>/stage.txt.
  stage() {
    local name=$1 dir="$RUNS/$EXP/$1"; shift
    if [[ -f "$dir/stage.txt" ]]; then echo "standard: $name finished before, skipped"; return; fi
    mkdir -p "$dir"
    local start=$SECONDS
    if [[ -x /usr/bin/time ]]; then
      /usr/bin/time -f "peak_rss_kb %M" -o "$dir/time.txt" "$@"
    else
      "$@"
    fi
    { echo "wall_s $((SECONDS - start))"; cat "$dir/time.txt" 2>/dev/null || true; } > "$dir/stage.txt"
    echo "standard: $name done ($(tr '\n' ' ' < "$dir/stage.txt"))"
  }
  resume_flag() { [[ -f "$RUNS/$EXP/$1/checkpoint.pt" ]] && echo --resume || true; }

  if [[ ! -f "$DATA/standard.complete" ]]; then
    "$AWM" generate "${CFG[@]}"
    "$AWM" tokenize "${CFG[@]}"
    touch "$DATA/standard.complete"
  fi
  # Each stage reads its predecessors' outputs in the experiment directory.
  stage world "$AWM" pretrain "${CFG[@]}" --set pretrain.seed="$SEED" $(resume_flag world)
  stage planner "$AWM" pretrain "${CFG[@]}" --set pretrain.seed="$SEED" --set pretrain.target=planner $(resume_flag planner)
  stage grpo "$AWM" finetune "${CFG[@]}" --set finetune.seed="$SEED" $(resume_flag grpo)
  stage stage-a "$AWM" stage-a "${CFG[@]}" --set stage_a.seed="$SEED" $(resume_flag stage-a)
  stage stage-b "$AWM" stage-b "${CFG[@]}" --set stage_b.seed="$SEED" $(resume_flag stage-b)
  echo "standard: seed $SEED: world $RUNS/$EXP/world/checkpoint.pt, planner $RUNS/$EXP/planner/checkpoint.pt, GRPO $RUNS/$EXP/grpo/best.pt, AWM $RUNS/$EXP/stage-a/awm.pt, robust planner $RUNS/$EXP/stage-b/best.pt"
}
main "$@"
exit
