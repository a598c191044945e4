"""Pareto plot of the benchmark: tendon-force error against wall time, one panel per
scene, with the targets drawn in (real time and 10x real time at 1 % and 5 % force error
for the gait cycle, 10 000x faster than the paper's 5 h for the protocol).

    .venv/bin/python examples/plot_bench.py results/bench/bench.csv results/bench/pareto.png [docs/bench/millard.json]

With the OpenSim Millard2012 run of `examples/millard_bench.py` (its JSON) the gait panel
also marks the Millard muscle's wall time on the same cycle: a vertical line, since its
force is another model's and has no error against the reference.
"""
import json
import csv
import math
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import NullFormatter  # noqa: E402

MARKERS = "osD^vP*Xhp<>"


def main(src: str, dst: str, millard: str = "") -> None:
    millard_s = None
    if millard:
        doc = json.load(open(millard))
        row = next(r for r in doc["rows"] if r["model"].startswith("OpenSim"))
        millard_s = row["wall_median_s"]
    rows = [r for r in csv.DictReader(open(src)) if math.isfinite(float(r["force_error"]))]
    scenes = defaultdict(list)
    for r in rows:
        scenes[r["scene"]].append(r)
    settings = list(dict.fromkeys(r["setting"] for r in rows))
    style = {s: (f"C{i % 10}", MARKERS[i % len(MARKERS)]) for i, s in enumerate(settings)}
    fig, axes = plt.subplots(1, len(scenes), figsize=(5.0 * len(scenes) + 2.2, 4.4), squeeze=False)
    for ax, (scene, rs) in zip(axes[0], scenes.items()):
        for r in rs:
            t, e = float(r["wall_median_s"]), max(float(r["force_error"]), 1e-7)
            c, m = style[r["setting"]]
            ax.loglog(t, e, m, color=c, label=r["setting"], ms=7)
        vlines, hlines = [], []
        if scene.startswith("gait"):
            duration = float(rs[0]["realtime_factor"]) * float(rs[0]["wall_median_s"])
            vlines = [(duration, "real time"), (duration / 5, "5x real time (goal)"),
                      (duration / 10, "10x real time")]
            hlines = [(0.01, "1 %"), (0.05, "5 %")]
            if millard_s is not None:
                vlines.append((millard_s, "OpenSim Millard2012"))
        if scene.startswith("paper"):
            vlines = [(5 * 3600 / 10_000, "paper's 5 h / 10 000")]
        # Labels of lines close together (the Millard muscle near 10x real time) go at
        # alternating heights so that they do not overprint each other.
        prev, low = None, True
        for x, label in sorted(vlines):
            low = not low if prev is not None and x / prev < 1.35 else True
            prev = x
            ax.axvline(x, color="grey", ls="--", lw=0.8)
            ax.text(x, 0.03 if low else 0.55, " " + label, rotation=90, fontsize=7,
                    color="grey", transform=ax.get_xaxis_transform(), va="bottom")
        for y, label in hlines:
            ax.axhline(y, color="grey", ls=":", lw=0.8)
            ax.text(0.01, y, label, fontsize=7, color="grey",
                    transform=ax.get_yaxis_transform(), va="bottom")
        lo, hi = ax.get_ylim()
        if hlines:
            ax.set_ylim(min(lo, 0.005), hi)
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_title(scene)
        ax.set_xlabel("wall time (s, median)")
        ax.set_ylabel("max tendon-force error vs reference (relative)")
        ax.grid(True, which="both", alpha=0.3)
    handles = [plt.Line2D([], [], color=c, marker=m, ls="", ms=7) for c, m in style.values()]
    fig.legend(handles, settings, loc="center right", fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1 - 2.0 / fig.get_figwidth(), 1))
    fig.savefig(dst, dpi=120)
    print(dst)


if __name__ == "__main__":
    main(*sys.argv[1:4])
