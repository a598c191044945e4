"""Error against the number of modes (projection only) and the ECSW points, from the CSV
that `cargo run --release --example rom_study` writes.

    .venv/bin/python examples/plot_rom.py results/rom/rom_study.csv results/rom/rom_error.png
"""

import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(src: str, dst: str) -> None:
    rows = list(csv.DictReader(open(src)))
    proj = [r for r in rows if r["model"] == "projection"]
    ecsw = [r for r in rows if r["model"] == "ecsw"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, label in (
        (axes[0], "force_err", "tendon force"),
        (axes[1], "fascicle_err", "fascicle length"),
    ):
        k = [int(r["k"]) for r in proj]
        ax.semilogy(k, [float(r[key]) for r in proj], "o-", label="projection (full assembly)")
        for tol in sorted({float(r["ecsw_tol"]) for r in ecsw}, reverse=True):
            pts = [r for r in ecsw if float(r["ecsw_tol"]) == tol]
            ax.semilogy(
                [int(r["k"]) for r in pts],
                [float(r[key]) for r in pts],
                "s--",
                label=f"ECSW tol {tol:g}",
            )
        ax.axhline(0.01, color="grey", lw=0.8, ls=":", label="1 % goal")
        ax.set_xlabel("modes k")
        ax.set_ylabel(f"worst-case {label} error vs full level 1")
        ax.set_title(label)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(dst, dpi=120)
    print(f"wrote {dst}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
