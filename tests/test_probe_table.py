#!/usr/bin/env python3
"""scripts/probe_table.py on hand-made probe metrics: the row is the last
"branches" event, the cells are its values, a label names the row, and a
file without the event or without a column's field is an error naming it."""
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "probe_table.py")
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


def run(*args):
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True)


def cells(stdout, row):
    return [c.strip() for c in stdout.splitlines()[row].strip("|").split("|")]


def main():
    failures = []

    def check(cond, what):
        if not cond:
            failures.append(what)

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

    for f in failures:
        print("FAIL:", f)
    print(f"{len(failures)} failure(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
