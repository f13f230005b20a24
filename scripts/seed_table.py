#!/usr/bin/env python3
"""Tabulates closed-loop results over training seeds: mean and 95 % t-interval.

    seed_table.py RUN [RUN ...] [--metrics] [--out table.csv] [--versus BASE OTHER]

Each RUN is an experiment directory (runs/<run.name>, one training seed).
Every per-scenario CSV its `awm eval` runs wrote (RUN/eval/eval_<split>_<mode>_<label>.csv)
gives one value per seed; the run's own name in the label becomes <run>, so
`ckpt:runs/std-s1/planner/checkpoint.pt` of seed 1 and that of seed 2 are
one row (`ckpt:<run>/planner_checkpoint_pt`), and a checkpoint of a run
whose name extends the seed's (`runs/std-s1-noret/stage-b/best.pt`) is
`ckpt:<run>-noret/stage-b_best_pt`. A score is the mean over the file's scenarios (x 100), as `awm eval`
reports it. Prints the scores (rows: planners, columns: split / mode) as
Markdown, with --metrics also every sub-metric per split and mode, and
writes every cell as CSV (mean, half-width of the interval, seeds).

--versus BASE OTHER (two labels as the table prints them) adds the paired
difference OTHER - BASE per split and mode: per run over the scenarios both
CSVs hold (matched by their seed column), with its 95 % interval over
scenarios (1.96 standard errors), and over the runs the mean with its
t-interval.
"""
import argparse
import csv
import math
import os
import re
import sys

METRICS = ["score", "no_at_fault_collisions", "drivable_area_compliance", "driving_direction_compliance",
           "making_progress", "progress", "ttc", "speed_limit", "comfort"]
SHORT = {"no_at_fault_collisions": "no_col", "drivable_area_compliance": "drivable",
         "driving_direction_compliance": "dir", "making_progress": "making"}
MODES = ("nr", "r", "host")
# Student's t, two-sided 95 %, by degrees of freedom.
T975 = [None, 12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
        2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042]
# A checkpoint's stage folder (the label after the run's name).
STAGES = "(world|planner|grpo|stage-a|stage-b)_"
FILE = re.compile(r"^eval_([^_]+)_(" + "|".join(MODES) + r")_(.+)\.csv$")


def interval(values):
    """Mean and half-width of the 95 % t-interval (0 for one value)."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, 0.0
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    t = T975[n - 1] if n - 1 < len(T975) else 1.960
    return mean, t * sd / math.sqrt(n)


def scenario_scores(path):
    """{scenario seed: score x 100} of one per-scenario CSV."""
    with open(path, newline="") as f:
        return {r["seed"]: 100.0 * float(r["score"]) for r in csv.DictReader(f)}


def normal_interval(differences):
    """Mean of paired differences and its 95 % normal half-width (1.96 standard errors; 0 for one)."""
    n = len(differences)
    mean = sum(differences) / n
    sd = math.sqrt(sum((x - mean) ** 2 for x in differences) / (n - 1)) if n > 1 else 0.0
    return mean, 1.960 * sd / math.sqrt(n)


def paired(base_path, other_path):
    """Mean of other - base over the scenarios both hold, its 95 % normal half-width, their number."""
    a, b = scenario_scores(base_path), scenario_scores(other_path)
    d = [b[k] - a[k] for k in a if k in b]
    if not d:
        sys.exit(f"{base_path} and {other_path} share no scenario")
    mean, half = normal_interval(d)
    return mean, half, len(d)


def file_means(path):
    """Each metric's mean over the scenarios of one per-scenario CSV, x 100."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        sys.exit(f"{path}: no scenarios")
    missing = [m for m in METRICS if m not in rows[0]]
    if missing:
        sys.exit(f"{path}: not a per-scenario eval CSV (no column {', '.join(missing)})")
    try:
        return {m: 100.0 * sum(float(r[m]) for r in rows) / len(rows) for m in METRICS}, len(rows)
    except ValueError as e:
        sys.exit(f"{path}: {e}")


def collect(runs):
    """{(label, split, mode): [(run, means, scenarios)]} over the runs' eval CSVs."""
    cells = {}
    for run in runs:
        d = os.path.join(run, "eval")
        if not os.path.isdir(d):
            sys.exit(f"{run}: no eval/ directory (run awm eval with run.name={os.path.basename(run.rstrip('/'))})")
        name = os.path.basename(os.path.normpath(run))
        for fname in sorted(os.listdir(d)):
            m = FILE.match(fname)
            if not m:
                continue
            split, mode, label = m.groups()
            # runs/<run>/... and runs/<run><suffix>/... (another run of the same seed, e.g. std-s1-noret)
            label = re.sub("^ckpt_runs_" + re.escape(name) + "(.*?)_" + STAGES, r"ckpt:<run>\1/\2_", label)
            label = label.replace(name, "<run>")
            path = os.path.join(d, fname)
            means, n = file_means(path)
            cells.setdefault((label, split, mode), []).append((name, means, n, path))
    return cells


def cell_text(entries, metric):
    mean, half = interval([e[1][metric] for e in entries])
    return f"{mean:.2f}" if len(entries) < 2 else f"{mean:.2f} +- {half:.2f} ({len(entries)})"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", help="experiment directories, one per training seed")
    ap.add_argument("--metrics", action="store_true", help="also every sub-metric, one table per split and mode")
    ap.add_argument("--out", default="", help="CSV of every cell (default: none)")
    ap.add_argument("--versus", nargs=2, metavar=("BASE", "OTHER"), default=None,
                    help="paired difference OTHER - BASE of two planner labels, per run and over runs")
    args = ap.parse_args()
    cells = collect(args.runs)
    if not cells:
        sys.exit("no eval_<split>_<mode>_<label>.csv in " + ", ".join(os.path.join(r, "eval") for r in args.runs))
    labels = sorted({k[0] for k in cells})
    order = {"val14": 0, "test14-random": 1, "test14-hard": 2, "interplan": 3}
    columns = sorted({(k[1], k[2]) for k in cells}, key=lambda c: (order.get(c[0], 9), c[0], MODES.index(c[1])))
    print("score: mean +- 95 % t-interval (number of runs) where more than one run has the cell, else its value\n")
    print("| planner | " + " | ".join(f"{s} {m.upper()}" for s, m in columns) + " |")
    print("|---" * (len(columns) + 1) + "|")
    for label in labels:
        row = [cell_text(cells[(label, s, m)], "score") if (label, s, m) in cells else "" for s, m in columns]
        print(f"| {label} | " + " | ".join(row) + " |")
    if args.metrics:
        for s, m in columns:
            print(f"\n{s} {m.upper()}\n")
            print("| planner | " + " | ".join(SHORT.get(x, x) for x in METRICS) + " |")
            print("|---" * (len(METRICS) + 1) + "|")
            for label in labels:
                if (label, s, m) in cells:
                    print(f"| {label} | " + " | ".join(cell_text(cells[(label, s, m)], x) for x in METRICS) + " |")
    if args.versus:
        base, other = args.versus
        for lab in (base, other):
            if lab not in labels:
                sys.exit(f"--versus: no planner '{lab}'; the planners are: " + ", ".join(labels))
        print(f"\n{other} - {base}, paired over scenarios: per run the mean +- 95 % interval over scenarios "
              "(scenarios), over runs the mean +- 95 % t-interval\n")
        print("| split | " + " | ".join(os.path.basename(os.path.normpath(r)) for r in args.runs) + " | over runs |")
        print("|---" * (len(args.runs) + 2) + "|")
        for s, m in columns:
            if (base, s, m) not in cells or (other, s, m) not in cells:
                continue
            by_run = {e[0]: e[3] for e in cells[(base, s, m)]}
            diffs, row = [], []
            for r in args.runs:
                name = os.path.basename(os.path.normpath(r))
                o = [e[3] for e in cells[(other, s, m)] if e[0] == name]
                if name not in by_run or not o:
                    row.append("")
                    continue
                mean, half, n = paired(by_run[name], o[0])
                diffs.append(mean)
                row.append(f"{mean:+.2f} +- {half:.2f} ({n})")
            if diffs:
                mean, half = interval(diffs)
                over = f"{mean:+.2f} +- {half:.2f} ({len(diffs)})" if len(diffs) > 1 else f"{mean:+.2f}"
                print(f"| {s} {m.upper()} | " + " | ".join(row) + f" | {over} |")
    if args.out:
        with open(args.out, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["planner", "split", "mode", "seeds", "scenarios"] +
                       [f"{x}_{kind}" for x in METRICS for kind in ("mean", "ci95")])
            for (label, s, m), entries in sorted(cells.items()):
                stats = [interval([e[1][x] for e in entries]) for x in METRICS]
                w.writerow([label, s, m, len(entries), "/".join(str(e[2]) for e in entries)] +
                           [f"{v:.4f}" for st in stats for v in st])
        print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
