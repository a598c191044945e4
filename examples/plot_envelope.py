"""Heat map of the stability envelope (`myofem envelope`): one panel per preset, rows the
activation change and MTU velocity, columns the MTU length and communication step, the
colour the outcome of the case step (direct, solved within the step, internal cut-back, discard
recovered by halving, dead end; hatched: the MTU leaves the declared length range
during the step). Beside it a second panel per preset: the cost of the case step, its
factorisations over those of an ordinary step at the same communication step (as in the
map's text table: the median over the moving start states of the step with activation
held), the number written in each cell; green up to the goal of 5×, red beyond.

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


def ordinary_steps(rows: list) -> dict:
    """Per (preset, communication step): the ordinary step's factorisations, the median
    over the moving start states of the held-activation step (`myofem envelope`'s
    `ord_fact`; the upper median, as there)."""
    out = {}
    for key in dict.fromkeys((r["preset"], r["step_s"]) for r in rows):
        v = sorted(float(r["ordinary_factorizations"]) for r in rows
                   if (r["preset"], r["step_s"]) == key and float(r["velocity"]) != 0.0)
        out[key] = v[len(v) // 2] if v else float("nan")
    return out


def cost_ratio(r: dict, ordinary: dict) -> float:
    """Factorisations of the case step over those of the ordinary step (nan if unknown)."""
    o = ordinary.get((r["preset"], r["step_s"]), float("nan"))
    if r["outcome"] == "setup failed" or o != o:
        return float("nan")
    return float(r["factorizations"]) / max(o, 1.0)


def main(src: str, dst: str) -> None:
    rows = list(csv.DictReader(open(src)))
    presets = list(dict.fromkeys(r["preset"] for r in rows))
    ordinary = ordinary_steps(rows)
    fig, axes = plt.subplots(1, 2 * len(presets), figsize=(12 * len(presets), 11), squeeze=False)
    for k, p in enumerate(presets):
        ax, cax = axes[0][2 * k], axes[0][2 * k + 1]
        rs = [r for r in rows if r["preset"] == p]
        ylab = list(dict.fromkeys((r["a_from"], r["a_to"], r["velocity"]) for r in rs))
        ylab.sort(key=lambda k: (float(k[0]) > 0, float(k[0]), float(k[1]), float(k[2])))
        xlab = sorted(dict.fromkeys((float(r["length_m"]), float(r["step_s"])) for r in rs))
        grid = [[float("nan")] * len(xlab) for _ in ylab]
        cost = [[float("nan")] * len(xlab) for _ in ylab]
        for r in rs:
            i = ylab.index((r["a_from"], r["a_to"], r["velocity"]))
            j = xlab.index((float(r["length_m"]), float(r["step_s"])))
            grid[i][j] = OUTCOMES.index(r["outcome"])
            cost[i][j] = cost_ratio(r, ordinary)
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
        steps = sorted(dict.fromkeys(r["step_s"] for r in rs), key=float)
        meds, over, n_in = [], 0, 0
        for h in steps:
            c = sorted(x for x in (cost_ratio(r, ordinary) for r in rs
                                   if r["inside"] == "true" and r["step_s"] == h) if x == x)
            over += sum(x > GOAL for x in c)
            n_in += len(c)
            if c:
                o = ordinary[(p, h)]
                meds.append(f"{float(h) * 1e3:g} ms {c[len(c) // 2]:.1f}× (ordinary {o:g})")
        for a in (ax, cax):
            a.set_xticks(range(len(xlab)))
            a.set_xticklabels([f"{l * 1e3:.0f} mm\n{h * 1e3:g} ms" for l, h in xlab], fontsize=6)
            a.set_yticks(range(len(ylab)))
            a.set_yticklabels([f"{a_}→{b}, {float(v):+g} m/s" for a_, b, v in ylab], fontsize=6)
            a.set_xlabel("MTU length at the step, communication step")
        ax.set_title(f"{p}: outcome ({len(rs)} cases)")
        cax.set_title(f"{p}: factorisations / an ordinary step's, inside the ranges: median\n"
                      f"{', '.join(meds)}; {over} of {n_in} above {GOAL:g}×", fontsize=8)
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
