#!/usr/bin/env python3
"""Tabulates `awm probe` results: the paper's Table 6 columns per AWM, or
Table 13's per planner.

    probe_table.py [LABEL=]PATH [...] [--table 6|13] [--out table.csv]

Each PATH is an experiment directory (its probe/metrics.jsonl), a probe
directory or a metrics.jsonl; the row is the file's last "branches" event
(the last probe written there). LABEL names the row (default: the
experiment's name). Table 6: utilities, drops, coalition sizes, calibration,
the attackers' realism. Table 13: the planner under pi_pred and under the
AWM (U normal, U adversarial, Tail-CVaR) and its ego collision rates.
Prints Markdown; --out also writes the same cells as CSV.
"""
import argparse
import csv
import json
import os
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


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("entries", nargs="+", metavar="[LABEL=]PATH")
    ap.add_argument("--table", choices=("6", "13"), default="6")
    ap.add_argument("--out", help="also write the cells as CSV")
    args = ap.parse_args()
    columns = TABLE6 if args.table == "6" else TABLE13
    rows = []
    for entry in args.entries:
        label, _, path = entry.rpartition("=")
        file = metrics_file(path)
        event = last_branches(file)
        event["pair_fraction_pct"] = 100.0 * event.get("pair_fraction", 0.0)
        cells = []
        for name, fmt in columns:
            try:
                cells.append(fmt.format(**event))
            except KeyError as e:
                raise SystemExit(f"probe_table: {file} lacks {e} (column '{name}'): a probe of an older binary?")
        rows.append([label or default_label(path)] + cells)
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
