#!/usr/bin/env python3
"""scripts/probe_table.py on hand-made probe metrics: the row is the last
"branches" event, the cells are its values, a label names the row, and a
file without the event or without a column's field is an error naming it.
--versus: the paired differences over the scenes both probes hold, written
from their formulas (mean +- 1.96 s / sqrt(n); Tail-CVaR the mean of the
worst ceil(0.2 n) scenes), and U adversarial rebuilt with --mode where the
CSV predates its column."""
import csv
import json
import math
import os
import sys
import tempfile

from script_checks import Checks, run_script, script

SCRIPT = script("probe_table.py")
FIELDS = ["u_normal", "u_adversarial", "worst_adversarial", "tail_cvar", "drop", "drop_ci95", "worst_drop", "tail_drop",
          "attackers_per_scene", "pair_fraction", "p_pair", "pair_label", "calibration_gap", "gain_predicted",
          "gain_oracle", "pool_size", "runner_ups", "attacker_ade", "attacker_fde", "attacker_ade_pred",
          "attacker_fde_pred", "attacker_diversity", "kinematic_pred", "kinematic_attacker", "collision_normal",
          "collision_adversarial"]


def write_probe(run, events):
    os.makedirs(os.path.join(run, "probe"), exist_ok=True)
    with open(os.path.join(run, "probe", "metrics.jsonl"), "w") as f:
        for e in events:
            f.write(json.dumps(e) + "\n")


def branches(base):
    e = {"event": "branches"}
    e.update({k: base + i for i, k in enumerate(FIELDS)})
    return e


def write_branches(run, rows, with_adversarial=True):
    header = ["seed", "scenario_type", "primary", "partner", "p_pair", "u_normal", "u_top1", "u_pair"]
    with open(os.path.join(run, "probe", "branches_val14.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header + (["u_adversarial"] if with_adversarial else []))
        for r in rows:
            w.writerow(r if with_adversarial else r[:-1])


def run(*args):
    return run_script(SCRIPT, *args)


def cells(stdout, row):
    return [c.strip() for c in stdout.splitlines()[row].strip("|").split("|")]


def main():
    check = Checks("probe_table")

    with tempfile.TemporaryDirectory() as tmp:
        a, b = os.path.join(tmp, "exp-a"), os.path.join(tmp, "exp-b")
        write_probe(a, [{"event": "probe", "scenes": 3}, branches(100.0), branches(0.0)])
        first = branches(0.5)
        first["pair_fraction"] = 0.25
        write_probe(b, [first])
        r = run(a, "hybrid=" + b, "--out", os.path.join(tmp, "t.csv"))
        check(r.returncode == 0, f"table 6 failed: {r.stderr}")
        if r.returncode == 0:
            row_a, row_b = cells(r.stdout, 2), cells(r.stdout, 3)
            check(row_a[0] == "exp-a", f"default label {row_a[0]}")
            check(row_a[1] == "0.00" and row_a[2] == "1.00", f"the last branches event: {row_a[1:3]}")
            check(row_a[5] == "4.00 +- 5.00", f"drop cell {row_a[5]}")
            check(row_b[0] == "hybrid", f"label {row_b[0]}")
            check(row_b[9] == "25.0 %", f"pairs in percent: {row_b[9]}")
            check(row_b[10] == "10.500 / 11.500 (12.500)", f"calibration cell {row_b[10]}")
            check(os.path.isfile(os.path.join(tmp, "t.csv")), "no CSV")
        r = run("--table", "13", os.path.join(a, "probe"))
        check(r.returncode == 0, f"table 13 failed: {r.stderr}")
        if r.returncode == 0:
            row = cells(r.stdout, 2)
            check(row == ["exp-a", "0.00", "1.00", "3.00", "2.00", "24.000 -> 25.000"], f"table 13 row {row}")
        empty = os.path.join(tmp, "exp-empty")
        write_probe(empty, [{"event": "probe", "scenes": 3}])
        r = run(empty)
        check(r.returncode != 0 and "no 'branches' event" in r.stderr, f"no branches: {r.returncode} {r.stderr}")
        old = os.path.join(tmp, "exp-old")
        e = branches(0.0)
        del e["attacker_ade"]
        write_probe(old, [e])
        r = run(old)
        check(r.returncode != 0 and "attacker_ade" in r.stderr, f"missing field: {r.stderr}")
        r = run(os.path.join(tmp, "nowhere"))
        check(r.returncode != 0 and "nowhere" in r.stderr, f"missing path: {r.stderr}")

        # --versus: five scenes in common (seed 1-5), scene 9 only in the other probe.
        base_u = [(10.0, 8.0), (0.0, -4.0), (5.0, 5.0), (-20.0, -30.0), (2.0, 1.0)]
        other_u = [(12.0, 9.0), (1.0, -1.0), (5.0, 6.0), (-18.0, -22.0), (3.0, 1.0)]
        write_branches(a, [[i + 1, "changing_lane", 1, -1, 0.0, n, adv, adv, adv] for i, (n, adv) in enumerate(base_u)])
        write_branches(b, [[i + 1, "changing_lane", 1, -1, 0.0, n, adv, adv, adv] for i, (n, adv) in enumerate(other_u)]
                       + [[9, "changing_lane", 1, -1, 0.0, 100.0, 100.0, 100.0, 100.0]])
        r = run(a, "hybrid=" + b, "--versus", "exp-a", "hybrid")
        check(r.returncode == 0, f"--versus failed: {r.stderr}")
        dn = [o[0] - x[0] for o, x in zip(other_u, base_u)]
        da = [o[1] - x[1] for o, x in zip(other_u, base_u)]

        def ci(d):
            m = sum(d) / len(d)
            return m, 1.96 * math.sqrt(sum((x - m) ** 2 for x in d) / (len(d) - 1) / len(d))

        m, h = ci(dn)
        check(f"U normal      {m:+.2f} +- {h:.2f}" in r.stdout, f"U normal line: {r.stdout}")
        m, h = ci(da)
        check(f"U adversarial {m:+.2f} +- {h:.2f}" in r.stdout, f"U adversarial line: {r.stdout}")
        check("paired over 5 scenes" in r.stdout, "scene 9 is not in both probes")
        # ceil(0.2 x 5) = 1 scene: the worst U adversarial, -22 against -30.
        check("Tail-CVaR     +8.00 [" in r.stdout, f"Tail-CVaR line: {r.stdout}")
        again = run(a, "hybrid=" + b, "--versus", "exp-a", "hybrid")
        check(again.stdout == r.stdout, "the bootstrap is not deterministic")
        # A CSV from before the u_adversarial column: k2 takes U_pair.
        write_branches(b, [[i + 1, "changing_lane", 1, 2, 0.3, n, 0.0, adv, 0.0] for i, (n, adv) in enumerate(other_u)],
                       with_adversarial=False)
        r = run(a, "hybrid=" + b, "--versus", "exp-a", "hybrid")
        check(r.returncode != 0 and "--mode" in r.stderr, f"no column, no mode: {r.stderr}")
        r = run(a, "hybrid=" + b, "--versus", "exp-a", "hybrid", "--mode", "k2")
        m, h = ci(da)
        check(r.returncode == 0 and f"U adversarial {m:+.2f} +- {h:.2f}" in r.stdout, f"--mode k2: {r.stdout} {r.stderr}")
        r = run(a, "--versus", "exp-a", "nobody")
        check(r.returncode != 0 and "nobody" in r.stderr, f"unknown label: {r.stderr}")

    return check.report()


if __name__ == "__main__":
    sys.exit(main())
