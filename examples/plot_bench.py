"""Pareto plot of the benchmark: tendon-force error against wall time, one panel per scene.

    .venv/bin/python examples/plot_bench.py results/bench/bench.csv results/bench/pareto.png
"""
import csv
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(src: str, dst: str) -> None:
    rows = list(csv.DictReader(open(src)))
    scenes = defaultdict(list)
    for r in rows:
        scenes[r["scene"]].append(r)
    fig, axes = plt.subplots(1, len(scenes), figsize=(5.2 * len(scenes), 4.4), squeeze=False)
    for ax, (scene, rs) in zip(axes[0], scenes.items()):
        for r in rs:
            t, e = float(r["wall_median_s"]), max(float(r["force_error"]), 1e-7)
            ax.loglog(t, e, "o")
            ax.annotate(r["setting"], (t, e), fontsize=7, xytext=(3, 3), textcoords="offset points")
        ax.set_title(scene)
        ax.set_xlabel("wall time (s, median)")
        ax.set_ylabel("max tendon-force error vs reference (relative)")
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(dst, dpi=120)
    print(dst)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
