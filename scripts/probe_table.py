#!/usr/bin/env python3
"""Tabulates `awm probe` results: the paper's Table 6 columns per AWM, or
Table 13's per planner.

    probe_table.py [LABEL=]PATH [...] [--table 6|13] [--out table.csv]
                   [--versus BASE OTHER [--split val14] [--mode adaptive]]

Each PATH is an experiment directory (its probe/metrics.jsonl), a probe
directory or a metrics.jsonl; the row is the file's last "branches" event
(the last probe written there). LABEL names the row (default: the
experiment's name). Table 6: utilities, drops, coalition sizes, calibration,
the attackers' realism. Table 13: the planner under pi_pred and under the
AWM (U normal, U adversarial, Tail-CVaR) and its ego collision rates.
Prints Markdown; --out also writes the same cells as CSV.

--versus BASE OTHER (two labels of the rows) adds the paired differences
OTHER - BASE over the scenes both probes hold (matched by seed, from each
probe's branches_<split>.csv): U normal and U adversarial with their 95 %
interval over scenes (1.96 standard errors), and Tail-CVaR (the mean U
adversarial of the worst 20 % of those scenes, each planner's own worst)
with a paired bootstrap 95 % interval (2000 resamples of the scenes, fixed
seed). CSVs written before the u_adversarial column need --mode (k1, k2 or
adaptive: the p of (1 - p) U_top1 + p U_pair).
"""
import argparse
import csv
import json
import math
import os
import random
import sys

TABLE6 = [
    ("U normal", "{u_normal:.2f}"), ("U adv.", "{u_adversarial:.2f}"), ("Worst R", "{worst_adversarial:.2f}"),
    ("Tail R", "{tail_cvar:.2f}"), ("drop (95 % CI)", "{drop:.2f} +- {drop_ci95:.2f}"), ("worst drop", "{worst_drop:.2f}"),
    ("tail drop", "{tail_drop:.2f}"), ("attackers / scene", "{attackers_per_scene:.2f}"),
    ("pairs", "{pair_fraction_pct:.1f} %"), ("p_s / label (gap)", "{p_pair:.3f} / {pair_label:.3f} ({calibration_gap:.3f})"),
    ("pair gain pred. / oracle", "{gain_predicted:.2f} / {gain_oracle:.2f}"), ("P_s / R_s", "{pool_size:.2f} / {runner_ups:.2f}"),
    ("attacker ADE / FDE (same agents, pi_pred)",
     "{attacker_ade:.2f} / {attacker_fde:.2f} ({attacker_ade_pred:.2f} / {attacker_fde_pred:.2f})"),
    ("diversity", "{attacker_diversity:.2f}"), ("kin. viol. pi_pred / attackers", "{kinematic_pred:.4f} / {kinematic_attacker:.4f}"),
    ("ego collisions normal -> adv.", "{collision_normal:.3f} -> {collision_adversarial:.3f}"),
]
TABLE13 = [
    ("U under pi_pred", "{u_normal:.2f}"), ("U under the AWM", "{u_adversarial:.2f}"),
    ("Tail-CVaR under the AWM", "{tail_cvar:.2f}"), ("worst scene under the AWM", "{worst_adversarial:.2f}"),
    ("ego collisions pi_pred -> AWM", "{collision_normal:.3f} -> {collision_adversarial:.3f}"),
]


def metrics_file(path):
    if os.path.isfile(path):
        return path
    for candidate in (os.path.join(path, "probe", "metrics.jsonl"), os.path.join(path, "metrics.jsonl")):
        if os.path.isfile(candidate):
            return candidate
    raise SystemExit(f"probe_table: no probe metrics under '{path}' (looked for probe/metrics.jsonl and metrics.jsonl)")


def last_branches(path):
    last = None
    with open(path) as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                event = json.loads(line)
            except json.JSONDecodeError as e:
                raise SystemExit(f"probe_table: {path}:{n} is not JSON ({e})")
            if event.get("event") == "branches":
                last = event
    if last is None:
        raise SystemExit(f"probe_table: {path} holds no 'branches' event: was `awm probe` run to the end?")
    return last


def default_label(path):
    parts = os.path.normpath(os.path.abspath(path)).split(os.sep)
    if parts[-1] == "metrics.jsonl":
        parts = parts[:-1]
    if parts[-1] == "probe":
        parts = parts[:-1]
    return parts[-1]


def scene_utilities(probe_dir, split, mode):
    """{seed: (u_normal, u_adversarial)} of a probe's branches CSV."""
    path = os.path.join(probe_dir, f"branches_{split}.csv")
    if not os.path.isfile(path):
        raise SystemExit(f"probe_table: no per-scene utilities at '{path}' (--split?)")
    out = {}
    with open(path, newline="") as f:
        for n, row in enumerate(csv.DictReader(f), 2):
            try:
                if "u_adversarial" in row and row["u_adversarial"] not in (None, ""):
                    adv = float(row["u_adversarial"])
                elif mode is None:
                    raise SystemExit(f"probe_table: {path} has no u_adversarial column: give --mode k1|k2|adaptive")
                else:
                    p = 0.0 if int(row["primary"]) < 0 or mode == "k1" else 1.0 if mode == "k2" else float(row["p_pair"])
                    adv = (1.0 - p) * float(row["u_top1"]) + p * float(row["u_pair"])
                out[row["seed"]] = (float(row["u_normal"]), adv)
            except (KeyError, ValueError) as e:
                raise SystemExit(f"probe_table: {path}:{n}: {e}")
    return out


def tail_mean(values):
    k = max(1, math.ceil(0.2 * len(values)))
    return sum(sorted(values)[:k]) / k


def paired_mean(diffs):
    n = len(diffs)
    m = sum(diffs) / n
    if n < 2:
        return m, 0.0
    var = sum((d - m) ** 2 for d in diffs) / (n - 1)
    return m, 1.96 * math.sqrt(var / n)


def versus(base, other, resamples=2000, seed=20261221):
    """Paired differences other - base over the common scenes."""
    common = sorted(set(base) & set(other))
    if not common:
        raise SystemExit("probe_table: --versus: the two probes share no scene")
    d_normal, ci_normal = paired_mean([other[s][0] - base[s][0] for s in common])
    d_adv, ci_adv = paired_mean([other[s][1] - base[s][1] for s in common])
    d_tail = tail_mean([other[s][1] for s in common]) - tail_mean([base[s][1] for s in common])
    rng = random.Random(seed)
    boot = []
    for _ in range(resamples):
        pick = [common[rng.randrange(len(common))] for _ in common]
        boot.append(tail_mean([other[s][1] for s in pick]) - tail_mean([base[s][1] for s in pick]))
    boot.sort()
    low, high = boot[int(0.025 * resamples)], boot[int(0.975 * resamples) - 1]
    return {"scenes": len(common), "u_normal": (d_normal, ci_normal), "u_adversarial": (d_adv, ci_adv),
            "tail_cvar": (d_tail, low, high)}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("entries", nargs="+", metavar="[LABEL=]PATH")
    ap.add_argument("--table", choices=("6", "13"), default="6")
    ap.add_argument("--out", help="also write the cells as CSV")
    ap.add_argument("--versus", nargs=2, metavar=("BASE", "OTHER"), help="paired differences OTHER - BASE over scenes")
    ap.add_argument("--split", default="val14", help="the probes' split (their branches_<split>.csv)")
    ap.add_argument("--mode", choices=("k1", "k2", "adaptive"), help="coalition mode of CSVs without u_adversarial")
    args = ap.parse_args()
    columns = TABLE6 if args.table == "6" else TABLE13
    rows, dirs = [], {}
    for entry in args.entries:
        label, _, path = entry.rpartition("=")
        label = label or default_label(path)
        file = metrics_file(path)
        dirs[label] = os.path.dirname(file)
        event = last_branches(file)
        event["pair_fraction_pct"] = 100.0 * event.get("pair_fraction", 0.0)
        cells = []
        for name, fmt in columns:
            try:
                cells.append(fmt.format(**event))
            except KeyError as e:
                raise SystemExit(f"probe_table: {file} lacks {e} (column '{name}'): a probe of an older binary?")
        rows.append([label] + cells)
    header = ["AWM" if args.table == "6" else "planner"] + [name for name, _ in columns]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        print("| " + " | ".join(row) + " |")
    if args.out:
        with open(args.out, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows(rows)
    if args.versus:
        for label in args.versus:
            if label not in dirs:
                raise SystemExit(f"probe_table: --versus: no row '{label}' (rows: {', '.join(dirs)})")
        base, other = args.versus
        d = versus(scene_utilities(dirs[base], args.split, args.mode), scene_utilities(dirs[other], args.split, args.mode))
        print(f"\n{other} - {base}, paired over {d['scenes']} scenes (95 % intervals):")
        print(f"  U normal      {d['u_normal'][0]:+.2f} +- {d['u_normal'][1]:.2f}")
        print(f"  U adversarial {d['u_adversarial'][0]:+.2f} +- {d['u_adversarial'][1]:.2f}")
        print(f"  Tail-CVaR     {d['tail_cvar'][0]:+.2f} [{d['tail_cvar'][1]:+.2f}, {d['tail_cvar'][2]:+.2f}] (paired bootstrap)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
