#!/usr/bin/env python3
"""scripts/compare_evals.py on hand-made per-scenario CSVs: the paired
difference per scenario type with its 95 % half-width written from the
formula (1.96 s / sqrt(n) of the per-scenario differences), scenarios
matched by seed whatever their order, and clear errors on bad input."""
import csv
import math
import os
import tempfile

from script_checks import Checks, run_script, script

SCRIPT = script("compare_evals.py")
HEADER = ["seed", "scenario_type", "score", "no_at_fault_collisions", "drivable_area_compliance",
          "driving_direction_compliance", "making_progress", "progress", "ttc", "speed_limit", "comfort"]


def write(path, rows):
    """rows: (seed, type, score, making_progress)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(HEADER)
        for seed, t, s, mp in rows:
            w.writerow([seed, t, s, 1, 1, 1, mp, s, 1, 1, 1])


def main():
    check = Checks("compare_evals")
    with tempfile.TemporaryDirectory() as tmp:
        base, other, out = (os.path.join(tmp, n) for n in ("base.csv", "other.csv", "out.csv"))
        write(base, [(1, "starting_left_turn", 0.0, 0), (2, "starting_left_turn", 0.5, 1), (3, "changing_lane", 0.9, 1),
                     (4, "changing_lane", 0.7, 1), (9, "changing_lane", 0.1, 1)])
        # Another order, and scenario 9 missing: 4 matched scenarios.
        write(other, [(4, "changing_lane", 0.8, 1), (2, "starting_left_turn", 0.9, 1), (1, "starting_left_turn", 0.6, 1),
                      (3, "changing_lane", 0.9, 1)])
        r = run_script(SCRIPT, base, other, "--out", out)
        check(r.returncode == 0, f"exit {r.returncode}: {r.stderr}")
        with open(out, newline="") as f:
            rows = {row["scenario_type"]: row for row in csv.DictReader(f)}

        def expect(name, n, b, o, diffs, stuck):
            row = rows.get(name)
            if row is None:
                check(False, f"no row {name}")
                return
            m = sum(diffs) / len(diffs)
            half = 1.960 * math.sqrt(sum((d - m) ** 2 for d in diffs) / (len(diffs) - 1)) / math.sqrt(len(diffs))
            check(int(row["scenarios"]) == n, f"{name}: {row['scenarios']} scenarios, expected {n}")
            for key, want in (("base", b), ("other", o), ("difference", m), ("half_width", half)):
                check(abs(float(row[key]) - want) < 1e-9, f"{name}: {key} {row[key]}, expected {want}")
            check((int(row["base_no_progress"]), int(row["other_no_progress"])) == stuck,
                  f"{name}: no progress {row['base_no_progress']} / {row['other_no_progress']}, expected {stuck}")

        expect("all", 4, 52.5, 80.0, [60.0, 40.0, 0.0, 10.0], (1, 0))
        expect("starting_left_turn", 2, 25.0, 75.0, [60.0, 40.0], (1, 0))
        expect("changing_lane", 2, 80.0, 85.0, [0.0, 10.0], (0, 0))
        check("| starting_left_turn | 2 | 25.00 | 75.00 | +50.00 +- 19.60 | 1 / 0 |" in r.stdout, r.stdout)

        write(other, [(1, "changing_lane", 0.6, 1)])
        r = run_script(SCRIPT, base, other)
        check(r.returncode != 0 and "scenario 1" in r.stderr, f"a type mismatch: {r.returncode} {r.stderr}")
        r = run_script(SCRIPT, base, os.path.join(tmp, "missing.csv"))
        check(r.returncode != 0 and "missing.csv" in r.stderr, f"a missing file: {r.returncode} {r.stderr}")
        write(other, [(7, "changing_lane", 0.6, 1)])
        r = run_script(SCRIPT, base, other)
        check(r.returncode != 0 and "share no scenario" in r.stderr, f"disjoint files: {r.returncode} {r.stderr}")
    return check.report()


if __name__ == "__main__":
    raise SystemExit(main())
