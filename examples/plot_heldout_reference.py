"""Force on a held-out random trajectory: the time-converged full reference and the full
and reduced runs of `examples/heldout_reference.rs` (its `--csv` output).

    .venv/bin/python examples/plot_heldout_reference.py CSV PNG [SEED]

Top: the force of every run over the trajectory, with the activation. Bottom: each run's
difference from the reference, in % of the reference's peak.
"""

import csv
import sys
from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    src, png = sys.argv[1], sys.argv[2]
    runs: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    seeds: list[str] = []
    with open(src, newline="") as f:
        for row in csv.DictReader(f):
            if row["seed"] not in seeds:
                seeds.append(row["seed"])
            key = (row["seed"], row["run"])
            r = runs[key]
            r["t"].append(float(row["t_s"]))
            r["a"].append(float(row["activation"]))
            r["f"].append(float(row["force_n"]))
    seed = sys.argv[3] if len(sys.argv) > 3 else seeds[0]
    mine = {name: r for (s, name), r in runs.items() if s == seed}
    ref_name = next((n for n in mine if n.startswith("reference")), None)
    if ref_name is None:
        sys.exit(f"{src}: no reference run for seed {seed}")
    ref = mine[ref_name]
    peak = max(abs(v) for v in ref["f"])
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    ax.plot(ref["t"], ref["f"], "k-", lw=2.0, label=ref_name)
    for name, r in mine.items():
        if name == ref_name:
            continue
        ax.plot(r["t"], r["f"], lw=1.0, label=name)
        n = min(len(r["f"]), len(ref["f"]))
        bx.plot(
            r["t"][:n],
            [100.0 * (r["f"][k] - ref["f"][k]) / peak for k in range(n)],
            lw=1.0,
            label=name,
        )
    ax2 = ax.twinx()
    ax2.fill_between(ref["t"], ref["a"], color="0.85", step="pre", zorder=0)
    ax2.set_ylim(0, 4)
    ax2.set_ylabel("activation (grey)")
    ax.set_zorder(ax2.get_zorder() + 1)
    ax.patch.set_visible(False)
    ax.set_ylabel("tendon force (N)")
    ax.set_title(f"held-out trajectory, seed {seed}, `default` mesh")
    ax.legend(fontsize=8, loc="upper left")
    bx.axhline(0.0, color="k", lw=0.5)
    bx.set_ylabel("difference from the reference (% of peak)")
    bx.set_xlabel("time (s)")
    bx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
