#!/usr/bin/python3
"""Draw one scene of an AWM scene file (layout: docs/dataset-format.md) as a PNG.

    scripts/render.py FILE --scene N [--step K] [--out scene.png]

Shows the drivable area, lanes (dashed centerlines, boundaries; connectors
dotted), hatched crosswalks, the ego route and goal, traffic-light states on
the first segment of the connectors they control, and every agent as an
oriented box at step K (default: history_steps, where closed-loop simulation
starts) with its logged path. The ego is red; agents named with
`--attackers 3,5` (slots, e.g. from awm probe's branches file) are outlined
in magenta and labelled.
"""
import argparse
import os
import sys


def fail(msg):
    print(f"render.py: error: {msg}", file=sys.stderr)
    sys.exit(1)


try:
    import h5py
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Polygon
except ImportError as e:  # pragma: no cover
    fail(f"{e}: needs Debian's python3-h5py, python3-matplotlib and python3-numpy (run with /usr/bin/python3)")

SUPPORTED_VERSION = 1
AGENT_COLOURS = {"vehicle": "tab:blue", "pedestrian": "tab:green", "cyclist": "tab:purple", "static": "tab:brown"}
LIGHT_COLOURS = {"green": "limegreen", "yellow": "gold", "red": "red", "unknown": "grey"}
EGO_COLOUR = "red"
ATTACKER_COLOUR = "magenta"


def text(v):
    return v.decode() if isinstance(v, bytes) else str(v)


def names(f, attr):
    return [text(n) for n in f.attrs[attr]]


def span(f, offsets, i):
    o = f[offsets][i : i + 2]
    return int(o[0]), int(o[1])


def ragged(f, offsets, values, begin, end):
    """Rows begin..end of a CSR table `offsets` -> `values`, as a list of arrays."""
    off = f[offsets][begin : end + 1]
    vals = f[values][off[0] : off[-1]]
    return [vals[a - off[0] : b - off[0]] for a, b in zip(off[:-1], off[1:])]


def open_file(path):
    if not os.path.exists(path):
        fail(f"dataset '{path}' not found")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        fail(f"dataset '{path}' is not a readable HDF5 file ({e})")
    if text(f.attrs.get("format", b"")) != "awm-scenes":
        fail(f"dataset '{path}' is not an AWM scene file (no format = 'awm-scenes' attribute)")
    version = int(f.attrs.get("format_version", -1))
    if version != SUPPORTED_VERSION:
        fail(f"dataset '{path}' has format_version {version}; this script reads {SUPPORTED_VERSION}")
    return f


def load_scene(f, i):
    a0, a1 = span(f, "/scenes/agent_offsets", i)
    l0, l1 = span(f, "/scenes/lane_offsets", i)
    c0, c1 = span(f, "/scenes/crosswalk_offsets", i)
    d0, d1 = span(f, "/scenes/drivable_offsets", i)
    r0, r1 = span(f, "/scenes/route_offsets", i)
    g0, g1 = span(f, "/scenes/light_offsets", i)
    return {
        "seed": int(f["/scenes/seed"][i]),
        "type": names(f, "scenario_types")[int(f["/scenes/type"][i])],
        "split": names(f, "splits")[int(f["/scenes/split"][i])],
        "history_steps": int(f["/scenes/history_steps"][i]),
        "num_steps": int(f.attrs["num_steps"]),
        "goal": f["/scenes/goal"][i],
        "agent_type": [names(f, "agent_types")[t] for t in f["/agents/type"][a0:a1]],
        "length": f["/agents/length"][a0:a1],
        "width": f["/agents/width"][a0:a1],
        "states": f["/agents/states"][a0:a1],  # [A, T, 5]: x, y, heading, vx, vy
        "valid": f["/agents/valid"][a0:a1].astype(bool),
        "centerline": ragged(f, "/lanes/centerline_offsets", "/lanes/centerline", l0, l1),
        "left": ragged(f, "/lanes/left_offsets", "/lanes/left_boundary", l0, l1),
        "right": ragged(f, "/lanes/right_offsets", "/lanes/right_boundary", l0, l1),
        "is_connector": f["/lanes/is_connector"][l0:l1].astype(bool),
        "crosswalks": ragged(f, "/crosswalks/point_offsets", "/crosswalks/points", c0, c1),
        "drivable": ragged(f, "/drivable/point_offsets", "/drivable/points", d0, d1),
        "route": f["/routes/lane"][r0:r1],
        "light_lane": f["/traffic_lights/lane"][g0:g1],
        "light_status": f["/traffic_lights/status"][g0:g1],  # [L, T]
        "light_names": names(f, "traffic_light_statuses"),
    }


def box_corners(x, y, heading, length, width):
    c, s = np.cos(heading), np.sin(heading)
    local = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]]) * [length, width]
    return np.stack([x + local[:, 0] * c - local[:, 1] * s, y + local[:, 0] * s + local[:, 1] * c], axis=1)


def draw(sc, index, step, out, attackers=(), title=""):
    fig, ax = plt.subplots(figsize=(9, 9))
    for poly in sc["drivable"]:
        ax.add_patch(Polygon(poly, closed=True, facecolor="0.9", edgecolor="none", zorder=0))
    for poly in sc["crosswalks"]:
        ax.add_patch(Polygon(poly, closed=True, facecolor="none", edgecolor="0.5", hatch="////", lw=0.5, zorder=1))

    for cl, left, right, conn in zip(sc["centerline"], sc["left"], sc["right"], sc["is_connector"]):
        alpha = 0.35 if conn else 0.8
        for b in (left, right):
            if len(b):
                ax.plot(b[:, 0], b[:, 1], color="0.6", lw=0.6, alpha=alpha, zorder=2)
        if len(cl):
            style = dict(ls=":", color="tab:cyan") if conn else dict(ls="--", color="0.55")
            ax.plot(cl[:, 0], cl[:, 1], lw=0.7, zorder=2, **style)
    for lane in sc["route"]:
        cl = sc["centerline"][lane]
        if len(cl):
            ax.plot(cl[:, 0], cl[:, 1], color="orange", lw=5, alpha=0.35, solid_capstyle="round", zorder=3)
    for lane, status in zip(sc["light_lane"], sc["light_status"]):
        cl = sc["centerline"][lane]
        if len(cl) >= 2:
            name = sc["light_names"][status[step]] if status[step] < len(sc["light_names"]) else "unknown"
            ax.plot(cl[:2, 0], cl[:2, 1], color=LIGHT_COLOURS.get(name, "grey"), lw=4, zorder=4)

    for a in reversed(range(len(sc["agent_type"]))):  # ego drawn last, on top
        ego = a == 0
        kind = sc["agent_type"][a]
        attacker = a in attackers
        colour = EGO_COLOUR if ego else ATTACKER_COLOUR if attacker else AGENT_COLOURS.get(kind, "black")
        st, valid = sc["states"][a], sc["valid"][a]
        path = st[valid]
        if len(path) > 1 and kind != "static":
            ax.plot(path[:, 0], path[:, 1], color=colour, lw=2.0 if ego or attacker else 0.8,
                    alpha=0.9 if ego or attacker else 0.6, zorder=5)
        if valid[step]:
            x, y, h = st[step, :3]
            corners = box_corners(x, y, h, sc["length"][a], sc["width"][a])
            ax.add_patch(Polygon(corners, closed=True, facecolor=colour, edgecolor="black" if ego else colour,
                                 lw=1.5 if ego else 0.8, alpha=0.85 if ego else 0.6,
                                 hatch="xx" if kind == "static" else None, zorder=7 if ego else 6))
            front = (corners[0] + corners[3]) / 2
            ax.plot([x, front[0]], [y, front[1]], color="black", lw=0.8, zorder=8)
            if attacker:
                ax.add_patch(Polygon(corners, closed=True, facecolor="none", edgecolor=ATTACKER_COLOUR, lw=2.5, zorder=8))
                ax.annotate(f"atk {a}", (x, y), xytext=(6, 6), textcoords="offset points", color=ATTACKER_COLOUR,
                            fontsize=8, weight="bold", zorder=9)
    ax.plot(*sc["goal"], marker="*", ms=16, color="gold", markeredgecolor="black", zorder=9)

    ego_path = sc["states"][0][sc["valid"][0], :2]
    pts = ego_path if len(ego_path) else np.array([sc["goal"]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, max(hi - lo) / 2 + 20.0
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"scene {index}   seed {sc['seed']}   split {sc['split']}\n{sc['type']}   "
                 f"step {step} / {sc['num_steps'] - 1}" + (f"\n{title}" if title else ""))

    handles = [Patch(color=EGO_COLOUR, label="ego")]
    if attackers:
        handles.append(Patch(color=ATTACKER_COLOUR, label="attacker"))
    handles += [Patch(color=c, alpha=0.6, label=k) for k, c in AGENT_COLOURS.items()]
    handles += [Line2D([], [], color="orange", lw=5, alpha=0.35, label="ego route"),
                Line2D([], [], color="0.55", ls="--", label="lane"),
                Line2D([], [], color="tab:cyan", ls=":", label="connector"),
                Line2D([], [], marker="*", color="gold", markeredgecolor="black", ls="", ms=12, label="goal")]
    handles += [Line2D([], [], color=c, lw=4, label=f"light {k}") for k, c in LIGHT_COLOURS.items() if k != "unknown"]
    ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.85)

    if os.path.dirname(out):
        os.makedirs(os.path.dirname(out), exist_ok=True)
    fig.savefig(out, dpi=150, bbox_inches="tight")
    plt.close(fig)


def main():
    p = argparse.ArgumentParser(description="Render one scene of an AWM HDF5 scene file to PNG.")
    p.add_argument("file", help="scene file (.h5)")
    p.add_argument("--scene", type=int, default=0, help="scene index (default 0)")
    p.add_argument("--step", type=int, default=None, help="step to draw (default: the scene's history_steps)")
    p.add_argument("--out", default="scene.png", help="output PNG (default scene.png)")
    p.add_argument("--attackers", default="", help="comma-separated agent slots to mark as attackers")
    p.add_argument("--title", default="", help="extra title line")
    args = p.parse_args()

    with open_file(args.file) as f:
        n = int(f["/scenes/seed"].shape[0])
        if not 0 <= args.scene < n:
            fail(f"scene {args.scene} out of range: '{args.file}' holds {n} scenes (0..{n - 1})")
        try:
            sc = load_scene(f, args.scene)
        except (KeyError, IndexError, ValueError) as e:
            fail(f"dataset '{args.file}': scene {args.scene} cannot be read ({e})")
    step = sc["history_steps"] if args.step is None else args.step
    if not 0 <= step < sc["num_steps"]:
        fail(f"step {step} out of range: scenes in '{args.file}' have {sc['num_steps']} steps")
    if len(sc["agent_type"]) == 0:
        fail(f"dataset '{args.file}': scene {args.scene} has no agents")
    try:
        attackers = {int(a) for a in args.attackers.split(",") if a.strip()}
    except ValueError:
        fail(f"--attackers '{args.attackers}': expected comma-separated agent slots such as 3,5")
    bad = [a for a in attackers if not 0 < a < len(sc["agent_type"])]
    if bad:
        fail(f"--attackers: slot {bad[0]} is not a non-ego agent of scene {args.scene} (1..{len(sc['agent_type']) - 1})")
    draw(sc, args.scene, step, args.out, attackers, args.title)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
