"""Plots the mesh-convergence study written by `myofem convergence`.

usage: python examples/plot_convergence.py docs/convergence/convergence.json out.png
"""
import json
import sys

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(src, dst):
    with open(src) as f:
        data = json.load(f)
    levels = data["study"]["levels"]
    hexes = [lv["hexes"] for lv in levels]
    labels = [lv["label"] for lv in levels]
    rich = dict((name, r) for name, r in data["study"].get("richardson", []))
    lopt = data.get("lopt") or []
    fig, axes = plt.subplots(1, 5 if lopt else 4, figsize=(22 if lopt else 18, 4.2))
    ax = axes[0]
    for key, name, fmt in [
        ("at30", "MVC +30°", "o-"),
        ("at20", "MVC +20°", "s-"),
    ]:
        ax.plot(hexes, [lv[key]["mvc_force_n"] for lv in levels], fmt, label=name)
    ax.plot(hexes, [lv["at30"]["passive_force_n"] for lv in levels], "^-", label="passive +30°")
    r = rich.get("F_MVC +30° (N)")
    if r:
        ax.axhline(r["estimate"], color="C0", ls=":", label=f"Richardson {r['estimate']:.1f} N")
    ax.axhline(281.42, color="k", ls="--", lw=0.8, label="in vivo 281 N (paper)")
    ax.set_xscale("log")
    ax.set_xlabel("hex8 elements")
    ax.set_ylabel("tendon force (N)")
    ax.set_title("forces")
    ax.legend(fontsize=8)
    for ax, quantity, ylabel, title in [
        (axes[1], "length_mm", "fascicle length at +30° (mm)", "fascicle length"),
        (axes[2], "pennation_deg", "pennation at +30° (°)", "pennation"),
    ]:
        for half, fmt in [("superficial", "o-"), ("deep", "s-")]:
            key = f"{half}_{quantity}"
            ax.plot(hexes, [lv["at30"]["rest"][key] for lv in levels], fmt, label="rest " + half)
            ax.plot(hexes, [lv["at30"]["mvc"][key] for lv in levels], fmt, mfc="none", label="MVC " + half)
        ax.set_xscale("log")
        ax.set_xlabel("hex8 elements")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.legend(fontsize=8)
    ax = axes[3]
    for lv in levels:
        h = lv.get("r0_histogram_30") or []
        centres = [0.6 + 0.1 * (k + 0.5) for k in range(len(h))]
        ax.step(centres, h, where="mid", label=lv["label"])
    ax.axvline(1.6, color="k", ls=":", lw=0.8)
    ax.set_xlabel("r0 = l / l_opt, passive +30°")
    ax.set_ylabel("fraction of PCSA")
    ax.set_title("memory r0 (PCSA-weighted)")
    ax.legend(fontsize=8)
    if lopt:
        # F_AB at +30° against L_opt, L_opt = passive fascicle length at θ_opt.
        ax = axes[4]
        ax.plot([r[1] for r in lopt], [r[2] for r in lopt], "o-")
        for theta, l_opt, f in lopt:
            ax.annotate(f"θ_opt {theta:g}°", (l_opt, f), fontsize=7, textcoords="offset points", xytext=(4, 4))
        ax.axhline(281.42, color="k", ls="--", lw=0.8, label="in vivo 281 N (paper)")
        ax.set_xlabel("L_opt (mm)")
        ax.set_ylabel("F_AB at +30° (N)")
        ax.set_title("sensitivity to L_opt (default level)")
        ax.legend(fontsize=8)
    for a in axes[:3]:
        a.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        for h, lab in zip(hexes, labels):
            a.annotate(lab, (h, a.get_ylim()[0]), fontsize=7, ha="center", va="bottom")
    fig.tight_layout()
    fig.savefig(dst, dpi=120)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
