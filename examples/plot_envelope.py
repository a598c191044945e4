"""Heat map of the stability envelope (`myofem envelope`): one panel per preset, rows the
activation change and MTU velocity, columns the MTU length and communication step, the
colour the outcome of the case step (direct, solved within the step, internal cut-back, discard
recovered by halving, dead end; hatched: the MTU leaves the declared length range
during the step). Beside it a second panel per preset: the cost of the case step, its
factorisations over those of an ordinary step (the same scene with activation held), the
number written in each cell; green up to the goal of 5×, red beyond.

    .venv/bin/python examples/plot_envelope.py results/envelope/envelope.csv docs/envelope/envelope.png
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import BoundaryNorm, ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

OUTCOMES = ["direct", "continuation", "cut-back", "discard", "dead end", "setup failed"]
COLOURS = ["#2b8a3e", "#74c476", "#ffd43b", "#f76707", "#c92a2a", "#495057"]
# Cost ratio bins (case step / ordinary step factorisations): the goal is at most 5x.
GOAL = 5.0
COST_EDGES = [0.0, 2.0, 3.5, GOAL, 10.0, 20.0, 50.0, 1e9]
COST_COLOURS = ["#2b8a3e", "#69b34c", "#acd653", "#fdae61", "#f46d43", "#d73027", "#7f0000"]


def cost_ratio(r: dict) -> float:
    """Factorisations of the case step over those of the ordinary step (nan if unknown)."""
    try:
        f, o = float(r["factorizations"]), float(r["ordinary_factorizations"])
    except (KeyError, ValueError):
        return float("nan")
    return f / o if o > 0 else float("nan")


def main(src: str, dst: str) -> None:
    rows = list(csv.DictReader(open(src)))
    presets = list(dict.fromkeys(r["preset"] for r in rows))
    fig, axes = plt.subplots(1, 2 * len(presets), figsize=(12 * len(presets), 11), squeeze=False)
    for k, p in enumerate(presets):
        ax, cax = axes[0][2 * k], axes[0][2 * k + 1]
        rs = [r for r in rows if r["preset"] == p]
        ylab = list(dict.fromkeys((r["a_from"], r["a_to"], r["velocity"]) for r in rs))
        ylab.sort(key=lambda k: (float(k[0]) > 0, float(k[0]), float(k[1]), float(k[2])))
        xlab = sorted(dict.fromkeys((float(r["length_m"]), float(r["step_s"])) for r in rs))
        grid = [[float("nan")] * len(xlab) for _ in ylab]
        cost = [[float("nan")] * len(xlab) for _ in ylab]
        # Cases whose ordinary step does no work (at rest, isometric): no ratio; the
        # case step's own factorisations are written instead.
        absolute = {}
        for r in rs:
            i = ylab.index((r["a_from"], r["a_to"], r["velocity"]))
            j = xlab.index((float(r["length_m"]), float(r["step_s"])))
            grid[i][j] = OUTCOMES.index(r["outcome"])
            cost[i][j] = cost_ratio(r)
            if cost[i][j] != cost[i][j]:
                absolute[(i, j)] = r["factorizations"]
            if r["inside"] == "false":
                for a in (ax, cax):
                    a.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///",
                                              lw=0, color="white"))
        ax.imshow(grid, cmap=ListedColormap(COLOURS), vmin=-0.5, vmax=len(OUTCOMES) - 0.5,
                  aspect="auto", interpolation="nearest")
        cmap = ListedColormap(COST_COLOURS)
        img = cax.imshow(cost, cmap=cmap, norm=BoundaryNorm(COST_EDGES, cmap.N),
                         aspect="auto", interpolation="nearest")
        small = len(xlab) * len(ylab) > 300
        for i, line in enumerate(cost):
            for j, c in enumerate(line):
                if c == c:  # not nan
                    cax.text(j, i, f"{c:.1f}" if c < 10 else f"{c:.0f}", ha="center",
                             va="center", fontsize=4 if small else 7,
                             color="white" if c >= 20 else "black")
        for (i, j), f in absolute.items():
            cax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, color="#ced4da", lw=0))
            cax.text(j, i, f"{f} f.\n(ordinary 0)", ha="center", va="center",
                     fontsize=3 if small else 6, color="#495057")
        inside = [cost_ratio(r) for r in rs if r["inside"] == "true"]
        inside = sorted(c for c in inside if c == c)
        over = sum(c > GOAL for c in inside)
        med = inside[len(inside) // 2] if inside else float("nan")
        for a in (ax, cax):
            a.set_xticks(range(len(xlab)))
            a.set_xticklabels([f"{l * 1e3:.0f} mm\n{h * 1e3:g} ms" for l, h in xlab], fontsize=6)
            a.set_yticks(range(len(ylab)))
            a.set_yticklabels([f"{a_}→{b}, {float(v):+g} m/s" for a_, b, v in ylab], fontsize=6)
            a.set_xlabel("MTU length at the step, communication step")
        ax.set_title(f"{p}: outcome ({len(rs)} cases)")
        cax.set_title(f"{p}: cost / ordinary step (factorisations)\n"
                      f"inside the ranges: median {med:.1f}×, {over} of {len(inside)} above {GOAL:g}×",
                      fontsize=9)
        bar = fig.colorbar(img, ax=cax, fraction=0.04, pad=0.02)
        bar.set_ticks(COST_EDGES[1:-1])
        bar.set_label("factorisations, case step / ordinary step")
    axes[0][0].set_ylabel("activation change, MTU velocity")
    # "continuation" in the CSV: solved within the step after a failed direct solve (passive
    # start, relaxation or continuation in the load parameter).
    labels = {"continuation": "within the step"}
    handles = [Patch(color=c, label=labels.get(o, o)) for c, o in zip(COLOURS, OUTCOMES)]
    handles.append(Patch(facecolor="white", edgecolor="grey", hatch="///",
                         label="leaves the declared length range"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(dst, dpi=110)
    print(f"written {dst}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
