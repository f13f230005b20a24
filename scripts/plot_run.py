#!/usr/bin/env python3
"""Draws the training curves of an `awm pretrain` run.

    plot_run.py RUN_DIR [--out curves.png]

Reads RUN_DIR/metrics.jsonl ("train" and "val" events) and draws the train
loss, the learning rate and the validation loss and top-1 / top-5 token
accuracy per agent type. Needs Debian's python3-matplotlib (/usr/bin/python3).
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
                if train and e["step"] <= train[-1]["step"]:
                    # A fresh run in the same directory (draw the latest), or a
                    # resumed one (drop what the checkpoint did not keep).
                    train = [t for t in train if t["step"] < e["step"]]
                    val = [v for v in val if v["step"] < e["step"]]
                train.append(e)
            elif e.get("event") == "val":
                val.append(e)
    if not train:
        sys.exit(f"{path}: no 'train' events (run `awm pretrain` first)")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as err:
        sys.exit(f"{err}: needs Debian's python3-matplotlib (run with /usr/bin/python3)")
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
    out = args.out or os.path.join(args.run_dir, "curves.png")
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
