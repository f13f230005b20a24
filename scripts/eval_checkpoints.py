#!/usr/bin/env python3
"""Evaluates several planner checkpoints in the closed loop and tabulates them.

    eval_checkpoints.py CKPT [CKPT ...] [--config @quickstart] [--split val14]
                        [--mode nr] [--max-scenes N] [--world-model CKPT] [--replan-interval 5]
                        [--baselines idm,pdm-closed] [--awm build/cli/awm]
                        [--out table.csv]

Each checkpoint runs through `awm eval --set eval.planner=ckpt:PATH` (rule
planners by name with --baselines); the scores come from the run's
metrics.jsonl. Prints one Markdown table and writes it as CSV.
"""
import argparse
import csv
import json
import os
import subprocess
import sys

COLUMNS = ["score", "no_at_fault_collisions", "drivable_area_compliance", "driving_direction_compliance",
           "making_progress", "progress", "ttc", "speed_limit", "comfort"]


def evaluate(args, planner, index):
    run_name = f"eval_checkpoints_{index}"
    cmd = [args.awm, "eval", "--config", args.config, "--set", f"eval.planner={planner}",
           "--set", f"eval.split={args.split}", "--set", f"eval.mode={args.mode}",
           "--set", f"run.name={run_name}", "--set", f"eval.max_scenes={args.max_scenes}"]
    if planner.startswith("ckpt:"):
        cmd += ["--set", f"eval.replan_interval={args.replan_interval}"]
        if args.world_model:
            cmd += ["--set", f"eval.world_model={args.world_model}"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{proc.stdout[-2000:]}{proc.stderr[-2000:]}")
    metrics = os.path.join(args.runs, run_name, "metrics.jsonl")
    last = None
    with open(metrics) as f:
        for line in f:
            e = json.loads(line)
            if e.get("event") == "eval" and e.get("planner") == planner:
                last = e
    if last is None:
        sys.exit(f"{metrics}: no eval event for {planner}")
    return last


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="*")
    ap.add_argument("--config", default="@quickstart")
    ap.add_argument("--split", default="val14")
    ap.add_argument("--mode", default="nr")
    ap.add_argument("--max-scenes", type=int, default=0)
    ap.add_argument("--world-model", default="")
    ap.add_argument("--replan-interval", type=int, default=5, help="steps between plans of the checkpoints (rule planners: 1)")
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
    rows = [(p, evaluate(args, p, i)) for i, p in enumerate(planners)]
    print(f"| planner ({args.split}, {args.mode}) | " + " | ".join(COLUMNS) + " |")
    print("|---" * (len(COLUMNS) + 1) + "|")
    for p, e in rows:
        print(f"| {p} | " + " | ".join(f"{e[c]:.2f}" for c in COLUMNS) + " |")
    with open(args.out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["planner", "split", "mode", "scenarios"] + COLUMNS)
        for p, e in rows:
            w.writerow([p, args.split, args.mode, int(e["scenarios"])] + [f"{e[c]:.4f}" for c in COLUMNS])
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
