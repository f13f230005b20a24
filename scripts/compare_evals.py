#!/usr/bin/env python3
"""Paired comparison of two closed-loop evaluations of the same split, by scenario type.

    compare_evals.py BASE.csv OTHER.csv [--out by_type.csv]

BASE and OTHER are per-scenario CSVs of `awm eval` (RUN/eval/eval_<split>_<mode>_<label>.csv).
Scenarios are matched by their seed column. Prints, over all matched scenarios
and per scenario type, both scores (x 100) and the paired difference
OTHER - BASE with its 95 % interval over scenarios (1.96 standard errors,
as seed_table.py --versus), and how many scenarios score 0 on making
progress in each. --out writes the same rows as CSV.
"""
import argparse
import csv
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from seed_table import file_means, normal_interval  # noqa: E402


def rows_by_seed(path):
    with open(path, newline="") as f:
        return {r["seed"]: r for r in csv.DictReader(f)}


def paired_row(name, keys, base, other):
    """Scores, paired difference with its 95 % half-width, zero-progress counts over `keys`."""
    a = [100.0 * float(base[k]["score"]) for k in keys]
    b = [100.0 * float(other[k]["score"]) for k in keys]
    mean, half = normal_interval([y - x for x, y in zip(a, b)])
    n = len(keys)
    stuck = lambda rows: sum(1 for k in keys if float(rows[k]["making_progress"]) == 0.0)
    return {"scenario_type": name, "scenarios": n, "base": sum(a) / n, "other": sum(b) / n, "difference": mean,
            "half_width": half, "base_no_progress": stuck(base), "other_no_progress": stuck(other)}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("base")
    p.add_argument("other")
    p.add_argument("--out")
    args = p.parse_args()
    for path in (args.base, args.other):
        if not os.path.isfile(path):
            sys.exit(f"{path}: no such file")
        file_means(path)  # exits naming the file when a column is missing
    base, other = rows_by_seed(args.base), rows_by_seed(args.other)
    keys = [k for k in base if k in other]
    if not keys:
        sys.exit(f"{args.base} and {args.other} share no scenario")
    types = {}
    for k in keys:
        if base[k]["scenario_type"] != other[k]["scenario_type"]:
            sys.exit(f"scenario {k}: type {base[k]['scenario_type']} in {args.base}, {other[k]['scenario_type']} in {args.other}")
        types.setdefault(base[k]["scenario_type"], []).append(k)
    rows = [paired_row("all", keys, base, other)] + [paired_row(t, ks, base, other) for t, ks in sorted(types.items())]
    print("| scenario type | scenarios | base | other | other - base | no progress (base / other) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['scenario_type']} | {r['scenarios']} | {r['base']:.2f} | {r['other']:.2f} | "
              f"{r['difference']:+.2f} +- {r['half_width']:.2f} | {r['base_no_progress']} / {r['other_no_progress']} |")
    if args.out:
        with open(args.out, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
