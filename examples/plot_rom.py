"""Worst-case tendon-force and fascicle-length errors of the reduced model against the
number of displacement modes (penalty form, mixed form without and with supremizers, the
best approximation of the full states) and the ECSW points, each with the reduced
model's own internal steps (solid) and on the full model's sub-steps (dashed, when the
study ran `--substeps own,full`), from the CSVs that
`cargo run --release --example rom_study` writes (rom_study.csv, and rom_best.csv next to
it when present). Panels: the tendon-force output (the variational ℓᵀ(f + Mü)), the
tendon-end element reaction (diagnostic), the fascicle lengths.

    .venv/bin/python examples/plot_rom.py results/rom/rom_study.csv results/rom/rom_error.png
"""

import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def pod_modes(r: dict) -> int:
    """Displacement POD modes of a row (the k column counts supremizers too)."""
    k, kp = int(r["k"]), int(r["kp"])
    return k - kp if r["supremizers"] == "1" else k


def finite(v: str) -> float:
    x = float(v)
    return x if x == x and x != float("inf") else float("nan")


def main(src: str, dst: str) -> None:
    all_rows = list(csv.DictReader(open(src)))
    best_path = os.path.join(os.path.dirname(src), "rom_best.csv")
    best = list(csv.DictReader(open(best_path))) if os.path.exists(best_path) else []
    fig, axes = plt.subplots(1, 3, figsize=(16, 5))
    panels = (
        (axes[0], "force_err", "tendon-force output (variational ℓᵀ(f + Mü))"),
        (axes[1], "reaction_force_err", "tendon-end element reaction (diagnostic)"),
        (axes[2], "fascicle_err", "fascicle length"),
    )
    best_keys = {
        "force_err": ("force_err_variational", "best approximation (variational, exact p)"),
        "reaction_force_err": ("force_err_exact_pressure", "best approximation (exact pressures)"),
    }
    for ax, key, label in panels:
        for sub, ls in (("own", "-"), ("full", "--")):
            rows = [r for r in all_rows if r.get("substeps", "own") == sub]
            tag = "" if sub == "own" else ", on the full model's sub-steps"
            pen = [r for r in rows if r["model"] == "penalty"]
            if pen:
                ax.semilogy(
                    [pod_modes(r) for r in pen],
                    [finite(r[key]) for r in pen],
                    "ko" + ls,
                    label="penalty form" + tag,
                )
            mixed = [r for r in rows if r["model"] == "mixed"]
            for kp in sorted({int(r["kp"]) for r in mixed}):
                for sup, marker in (("0", "^"), ("1", "o")):
                    pts = [r for r in mixed if int(r["kp"]) == kp and r["supremizers"] == sup]
                    if pts:
                        ax.semilogy(
                            [pod_modes(r) for r in pts],
                            [finite(r[key]) for r in pts],
                            marker + ls,
                            label=f"mixed kp={kp}"
                            + (", supremizers" if sup == "1" else "")
                            + tag,
                        )
            ecsw = [r for r in rows if r["model"] == "mixed-ecsw"]
            for tol in sorted({float(r["ecsw_tol"]) for r in ecsw}, reverse=True):
                pts = [r for r in ecsw if float(r["ecsw_tol"]) == tol]
                ax.semilogy(
                    [pod_modes(r) for r in pts],
                    [finite(r[key]) for r in pts],
                    "s" if sub == "own" else "D",
                    ms=9,
                    mfc="none",
                    label=f"mixed ECSW tol {tol:g} (kp={pts[0]['kp']})" + tag,
                )
        if best and key in best_keys:
            bkey, blabel = best_keys[key]
            kp0 = best[0]["kp"]
            pts = [b for b in best if b["kp"] == kp0]
            ax.semilogy(
                [int(b["k"]) for b in pts],
                [finite(b[bkey]) for b in pts],
                "x:",
                color="grey",
                label=blabel,
            )
        ax.axhline(0.01, color="grey", lw=0.8, ls=":", label="1 % goal")
        ax.set_xlabel("displacement POD modes k (without supremizers)")
        ax.set_ylabel("worst-case error vs full model")
        ax.set_title(label, fontsize=10)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(dst, dpi=120)
    print(f"wrote {dst}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
