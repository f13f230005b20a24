#!/usr/bin/env python3
"""scripts/seed_table.py on hand-made per-scenario CSVs: the mean over
scenarios per run, the runs' labels merged through <run>, and the 95 %
t-interval written from its formula (mean +- t_{0.975, n-1} s / sqrt(n))."""
import csv
import math
import os
import sys
import tempfile

from script_checks import Checks, run_script, script

SCRIPT = script("seed_table.py")
HEADER = ["seed", "scenario_type", "score", "no_at_fault_collisions", "drivable_area_compliance",
          "driving_direction_compliance", "making_progress", "progress", "ttc", "speed_limit", "comfort"]


def write_eval(run, fname, scores, seeds=None):
    os.makedirs(os.path.join(run, "eval"), exist_ok=True)
    with open(os.path.join(run, "eval", fname), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(HEADER)
        for i, s in zip(seeds or range(len(scores)), scores):
            w.writerow([i, "changing_lane", s, 1, 1, 1, 1, s, 1, 1, 0])


def run(*args):
    return run_script(SCRIPT, *args)


def main():
    check = Checks("seed_table")

    with tempfile.TemporaryDirectory() as tmp:
        runs = [os.path.join(tmp, f"exp-s{s}") for s in (1, 2, 3)]
        # Per-run means 60, 80, 70 (x 100 of the scenario scores).
        for r, scores in zip(runs, ([0.5, 0.7], [0.8, 0.8], [0.6, 0.8])):
            name = os.path.basename(r)
            write_eval(r, f"eval_test14-random_nr_ckpt_runs_{name}_planner_checkpoint_pt_stopping_check.csv", scores)
        write_eval(runs[0], "eval_val14_r_idm.csv", [0.9, 1.0, 0.95])
        with open(os.path.join(runs[0], "eval", "notes.csv"), "w") as f:  # not an eval CSV: ignored
            f.write("x\n1\n")
        out = os.path.join(tmp, "table.csv")
        p = run(*runs, "--out", out)
        check(p.returncode == 0, f"exit {p.returncode}: {p.stderr}")
        with open(out, newline="") as f:
            rows = {(r["planner"], r["split"], r["mode"]): r for r in csv.DictReader(f)}
        key = ("ckpt:<run>/planner_checkpoint_pt_stopping_check", "test14-random", "nr")
        check(key in rows, f"the three runs' planner is one row: {sorted(rows)}")
        if key in rows:
            r = rows[key]
            values = [60.0, 80.0, 70.0]
            mean = sum(values) / 3
            sd = math.sqrt(sum((v - mean) ** 2 for v in values) / 2)
            check(r["seeds"] == "3", f"seeds {r['seeds']}")
            check(abs(float(r["score_mean"]) - mean) < 1e-4, f"mean {r['score_mean']} != {mean}")
            check(abs(float(r["score_ci95"]) - 4.303 * sd / math.sqrt(3)) < 1e-3, f"ci {r['score_ci95']}")
            check(abs(float(r["comfort_mean"])) < 1e-9, "comfort 0 in every scenario")
            check(r["scenarios"] == "2/2/2", f"scenarios {r['scenarios']}")
        idm = rows.get(("idm", "val14", "r"))
        check(idm is not None and abs(float(idm["score_mean"]) - 95.0) < 1e-4 and float(idm["score_ci95"]) == 0.0,
              f"one run: its value, no interval: {idm}")
        check("70.00 +- 24.84 (3)" in p.stdout, f"the Markdown cell: {p.stdout}")
        # --versus: per run the paired difference over the scenarios both
        # files hold (by seed, whatever their order; scenario 7 only in
        # one), over runs the t-interval. Differences +10 / +20, 0 / +20,
        # +10 / +10 points.
        others = ([0.9, 0.6, 0.3], [0.8, 1.0], [0.7, 0.9])
        orders = ([1, 0, 7], [0, 1], [0, 1])
        for r, scores, seeds in zip(runs, others, orders):
            write_eval(r, f"eval_test14-random_nr_ckpt_runs_{os.path.basename(r)}_stage-b_best_pt.csv", scores, seeds)
        p = run(*runs, "--versus", "ckpt:<run>/planner_checkpoint_pt_stopping_check", "ckpt:<run>/stage-b_best_pt")
        check(p.returncode == 0, f"--versus exit {p.returncode}: {p.stderr}")
        half1 = 1.960 * math.sqrt(50.0) / math.sqrt(2)
        check(f"+15.00 +- {half1:.2f} (2)" in p.stdout, f"seed 1's paired difference: {p.stdout}")
        check("+10.00 +- 0.00 (2)" in p.stdout, f"seed 3's: {p.stdout}")
        diffs = [15.0, 10.0, 10.0]
        mean = sum(diffs) / 3
        sd = math.sqrt(sum((d - mean) ** 2 for d in diffs) / 2)
        check(f"+{mean:.2f} +- {4.303 * sd / math.sqrt(3):.2f} (3)" in p.stdout, f"over the runs: {p.stdout}")
        # A run whose name extends the seed's (exp-s1-noret beside exp-s1): its
        # checkpoints are one row over the seeds, the suffix kept.
        for r, score in zip(runs, (0.2, 0.4, 0.6)):
            name = os.path.basename(r)
            write_eval(r, f"eval_test14-hard_nr_ckpt_runs_{name}-noret_stage-b_best_pt.csv", [score])
            write_eval(r, f"eval_test14-hard_nr_ckpt_runs_{name}-expected_regret_stage-b_best_pt.csv", [score])
        p = run(*runs, "--out", out)
        with open(out, newline="") as f:
            rows = {(r["planner"], r["split"], r["mode"]): r for r in csv.DictReader(f)}
        noret = rows.get(("ckpt:<run>-noret/stage-b_best_pt", "test14-hard", "nr"))
        check(noret is not None and noret["seeds"] == "3" and abs(float(noret["score_mean"]) - 40.0) < 1e-4,
              f"extended run names: {sorted(rows)}")
        check(("ckpt:<run>-expected_regret/stage-b_best_pt", "test14-hard", "nr") in rows,
              f"an underscore in the run's name: {sorted(rows)}")
        p = run(*runs, "--versus", "ckpt:<run>/planner_checkpoint_pt_stopping_check", "nobody")
        check(p.returncode != 0 and "no planner 'nobody'" in p.stderr, f"unknown label: {p.stderr}")
        # A CSV without the metric columns is named, not averaged.
        bad = os.path.join(runs[1], "eval", "eval_val14_nr_idm.csv")
        with open(bad, "w") as f:
            f.write("seed,score\n1,0.5\n")
        p = run(*runs)
        check(p.returncode != 0 and bad in p.stderr and "no column" in p.stderr, f"bad file: {p.stderr}")
        p = run(os.path.join(tmp, "missing"))
        check(p.returncode != 0 and "no eval/ directory" in p.stderr, f"missing run: {p.stderr}")
    return check.report()


if __name__ == "__main__":
    sys.exit(main())
