"""The reduced model's guard against its error (`examples/rom_indicator.rs`): one panel per
preset, each point a window of ten 10 ms communication steps, the full model's residual
at the reduced state at the window's end (x) against the largest force difference from
the full model within the window (y, of the full model's peak over the run), coloured by
the number of displacement basis vectors (the shipped file, and the same file cut down). The
dashed line is the guard's default limit, `solver.reduced_residual_limit` = 200 N.

    .venv/bin/python examples/plot_rom_indicator.py docs/rom/indicator.png \
        results/rom_indicator/default.csv results/rom_indicator/fast.csv
"""
import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

LIMIT_N = 200.0


def main() -> int:
    if len(sys.argv) < 3:
        print(__doc__)
        return 2
    out, files = Path(sys.argv[1]), [Path(f) for f in sys.argv[2:]]
    fig, axes = plt.subplots(1, len(files), figsize=(5.2 * len(files), 4.4), squeeze=False)
    for ax, f in zip(axes[0], files):
        rows = list(csv.DictReader(f.open()))
        if not rows:
            raise SystemExit(f"{f}: no windows")
        modes = sorted({int(r["modes"]) for r in rows}, reverse=True)
        for i, m in enumerate(modes):
            pts = [(float(r["indicator_n"]), 100.0 * float(r["window_force_err"]))
                   for r in rows if int(r["modes"]) == m]
            x = [max(p[0], 1e-3) for p in pts]
            y = [max(p[1], 1e-4) for p in pts]
            label = f"{m} vectors" + (" (shipped)" if i == 0 else "")
            ax.scatter(x, y, s=10, alpha=0.7, label=label)
        ax.axvline(LIMIT_N, color="k", ls="--", lw=1, label=f"limit {LIMIT_N:.0f} N")
        ax.axhline(1.0, color="grey", ls=":", lw=1, label="1 % of the peak")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("full model's residual at the reduced state (N)")
        ax.set_ylabel("largest force difference in the window (% of peak)")
        ax.set_title(f"{f.stem}: gait cycle and 4 held-out trajectories")
        ax.grid(True, which="both", alpha=0.2)
        ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
