#!/usr/bin/env python3
"""Draws the training curves of an `awm pretrain` or `awm finetune` run.

    plot_run.py RUN_DIR [--out curves.png]

Reads RUN_DIR/metrics.jsonl ("train" and "val" events). Pretraining: the
train loss, the learning rate and the validation loss and top-1 / top-5
token accuracy per agent type. Fine-tuning (events keyed by "iteration"):
the reward and its terms, collision / off-road rates, KL, clip fraction,
entropy and grad norm, and the closed-loop validation score. Needs Debian's
python3-matplotlib (/usr/bin/python3).
"""
import argparse
import json
import os
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir")
    ap.add_argument("--out", default=None, help="PNG to write (default RUN_DIR/curves.png)")
    args = ap.parse_args()
    path = os.path.join(args.run_dir, "metrics.jsonl")
    if not os.path.exists(path):
        sys.exit(f"{path}: no such file (is {args.run_dir} an awm run directory?)")
    train, val = [], []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            try:
                e = json.loads(line)
            except json.JSONDecodeError as err:
                sys.exit(f"{path}:{n}: not JSON ({err})")
            if e.get("event") == "train":
                key = "iteration" if "iteration" in e else "step"
                if train and e[key] <= train[-1][key]:
                    # A fresh run in the same directory (draw the latest), or a
                    # resumed one (drop what the checkpoint did not keep).
                    train = [t for t in train if t[key] < e[key]]
                    val = [v for v in val if v[key] < e[key]]
                train.append(e)
            elif e.get("event") == "val":
                val.append(e)
    if not train:
        sys.exit(f"{path}: no 'train' events (run `awm pretrain` or `awm finetune` first)")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as err:
        sys.exit(f"{err}: needs Debian's python3-matplotlib (run with /usr/bin/python3)")
    out = args.out or os.path.join(args.run_dir, "curves.png")
    if "iteration" in train[0]:
        plot_finetune(plt, train, val, out)
        print(f"wrote {out}")
        return
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    steps = [e["step"] for e in train]
    ax[0].plot(steps, [e["loss"] for e in train], lw=0.8, label="train")
    if val:
        ax[0].plot([e["step"] for e in val], [e["loss"] for e in val], "o-", label="val14")
    ax[0].set(xlabel="step", ylabel="cross-entropy", title="loss")
    ax[0].legend()
    ax[1].plot(steps, [e["lr"] for e in train])
    ax[1].set(xlabel="step", ylabel="learning rate", title="schedule")
    for kind in ("vehicle", "pedestrian", "cyclist"):
        if val and any(e.get(f"top1_{kind}", 0) > 0 for e in val):
            vs = [e["step"] for e in val]
            ax[2].plot(vs, [e[f"top1_{kind}"] for e in val], "o-", label=f"{kind} top-1")
            ax[2].plot(vs, [e[f"top5_{kind}"] for e in val], "s--", label=f"{kind} top-5")
    ax[2].set(xlabel="step", ylabel="accuracy", title="val14 next-token accuracy", ylim=(0, 1))
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


def plot_finetune(plt, train, val, out):
    it = [e["iteration"] for e in train]
    fig, ax = plt.subplots(1, 4, figsize=(20, 4))
    for key in ("reward", "comfort", "ttc", "speed_limit", "progress"):
        ax[0].plot(it, [e[key] for e in train], lw=0.9 if key == "reward" else 0.6, label=key)
    ax[0].set(xlabel="iteration", title="Plan-R1 reward and its terms (per counted step)", ylim=(0, 1.05))
    ax[0].legend(fontsize=7)
    for key in ("collision_rate", "offroad_rate"):
        ax[1].plot(it, [e[key] for e in train], lw=0.8, label=key)
    ax[1].set(xlabel="iteration", title="ego events per rollout", ylim=(0, 1))
    ax[1].legend(fontsize=7)
    for key in ("kl", "clip_fraction", "entropy", "grad_norm"):
        ax[2].plot(it, [e[key] for e in train], lw=0.8, label=key)
    ax[2].set(xlabel="iteration", title="optimisation", yscale="log")
    ax[2].legend(fontsize=7)
    if val:
        ax[3].plot([e["iteration"] for e in val], [e["score"] for e in val], "o-")
    ax[3].set(xlabel="iteration", ylabel="score", title="val14 closed-loop score")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main()
