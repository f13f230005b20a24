#!/usr/bin/env python3
"""Evaluates several planner checkpoints in the closed loop and tabulates them.

    eval_checkpoints.py CKPT [CKPT ...] [--names a,b] [--config @quickstart]
                        [--split val14[,test14-hard,...]] [--mode nr[,r]]
                        [--max-scenes N] [--per-type N] [--world-model CKPT]
                        [--replan-interval 5] [--baselines idm,pdm-closed]
                        [--awm build/cli/awm] [--out table.csv]

Each checkpoint runs through `awm eval --set eval.planner=ckpt:PATH` (rule
planners by name with --baselines) on every split and mode given; the
scores come from the run's metrics.jsonl. Prints one Markdown table per
split and mode (every sub-metric), then a summary of the scores (planners x
split / mode), and writes every row as CSV.
"""
import argparse
import csv
import json
import os
import subprocess
import sys

COLUMNS = ["score", "no_at_fault_collisions", "drivable_area_compliance", "driving_direction_compliance",
           "making_progress", "progress", "ttc", "speed_limit", "comfort"]


def evaluate(args, planner, index, split, mode):
    run_name = f"eval_checkpoints_{index}"
    cmd = [args.awm, "eval", "--config", args.config, "--set", f"eval.planner={planner}",
           "--set", f"eval.split={split}", "--set", f"eval.mode={mode}",
           "--set", f"run.name={run_name}", "--set", f"eval.max_scenes={args.max_scenes}",
           "--set", f"eval.per_type={args.per_type}"]
    if args.replan_all or planner.startswith("ckpt:"):
        cmd += ["--set", f"eval.replan_interval={args.replan_interval}"]
        if args.world_model:
            cmd += ["--set", f"eval.world_model={args.world_model}"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{proc.stdout[-2000:]}{proc.stderr[-2000:]}")
    metrics = os.path.join(args.runs, run_name, "eval", "metrics.jsonl")
    last = None
    with open(metrics) as f:
        for line in f:
            e = json.loads(line)
            if e.get("event") == "eval" and (e.get("planner"), e.get("split"), e.get("mode")) == (planner, split, mode):
                last = e
    if last is None:
        sys.exit(f"{metrics}: no eval event for {planner} on {split} {mode}")
    return last


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="*")
    ap.add_argument("--config", default="@quickstart")
    ap.add_argument("--split", default="val14", help="split, or comma-separated splits")
    ap.add_argument("--mode", default="nr", help="nr, r, or both: nr,r")
    ap.add_argument("--names", default="", help="comma-separated labels of the checkpoints in the tables")
    ap.add_argument("--max-scenes", type=int, default=0)
    ap.add_argument("--per-type", type=int, default=0, help="the first N scenes of each scenario type (0: all)")
    ap.add_argument("--world-model", default="")
    ap.add_argument("--replan-interval", type=int, default=5, help="steps between plans of the checkpoints (rule planners: 1)")
    ap.add_argument("--replan-all", action="store_true", help="use --replan-interval for the rule planners too")
    ap.add_argument("--baselines", default="")
    ap.add_argument("--awm", default=os.path.join("build", "cli", "awm"))
    ap.add_argument("--runs", default="runs", help="run.root of the config")
    ap.add_argument("--out", default="eval_checkpoints.csv")
    args = ap.parse_args()
    planners = [b for b in args.baselines.split(",") if b] + [f"ckpt:{c}" for c in args.checkpoints]
    if not planners:
        sys.exit("nothing to evaluate: give checkpoints and/or --baselines")
    for c in args.checkpoints:
        if not os.path.exists(c):
            sys.exit(f"{c}: no such checkpoint")
    names = [n for n in args.names.split(",") if n]
    if names and len(names) != len(args.checkpoints):
        sys.exit(f"--names has {len(names)} labels for {len(args.checkpoints)} checkpoints")
    label = {f"ckpt:{c}": n for c, n in zip(args.checkpoints, names)}
    splits = [x for x in args.split.split(",") if x]
    modes = [x for x in args.mode.split(",") if x]
    rows = []
    for split in splits:
        for mode in modes:
            for i, p in enumerate(planners):
                rows.append((p, split, mode, evaluate(args, p, i, split, mode)))
            print(f"| planner ({split}, {mode}) | " + " | ".join(COLUMNS) + " |")
            print("|---" * (len(COLUMNS) + 1) + "|")
            for p, sp, m, e in rows:
                if (sp, m) == (split, mode):
                    print(f"| {label.get(p, p)} | " + " | ".join(f"{e[c]:.2f}" for c in COLUMNS) + " |")
            print(flush=True)
    if len(splits) * len(modes) > 1:
        keys = [(sp, m) for sp in splits for m in modes]
        print("| planner | " + " | ".join(f"{sp} {m.upper()}" for sp, m in keys) + " |")
        print("|---" * (len(keys) + 1) + "|")
        score = {(p, sp, m): e["score"] for p, sp, m, e in rows}
        for p in planners:
            print(f"| {label.get(p, p)} | " + " | ".join(f"{score[(p, sp, m)]:.2f}" for sp, m in keys) + " |")
    with open(args.out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["planner", "split", "mode", "scenarios"] + COLUMNS)
        for p, sp, m, e in rows:
            w.writerow([label.get(p, p), sp, m, int(e["scenarios"])] + [f"{e[c]:.4f}" for c in COLUMNS])
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
