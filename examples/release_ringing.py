"""The tendon force after a release through the packaged FMU, on fixed internal steps and
on error-controlled ones (`time.tolerance`), against the passive force at the same length.

Activation 0.9 -> 0 at t = 0.1 s within one 10 ms step while the MTU lengthens at
0.04 m/s from 313 mm (the `default` preset otherwise); fmpy's simulate_fmu, output every
10 ms (and every 1 ms for the resolved curves). The error-controlled run is repeated with
the passive fibre damper (`material.fibre_damping` = BETA, default 0.1). Writes a table
and a PNG:

    .venv/bin/python examples/release_ringing.py docs/bench/release_ringing.txt docs/bench/release_ringing.png [BETA]
"""
import sys

import matplotlib
import numpy as np
from fmpy import simulate_fmu

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

FMU = "target/fmu/MyoFEM.fmu"
T_REL, STOP, V, L0 = 0.1, 0.3, 0.04, 0.313


def run(tol, interval, damping=0.0):
    t = np.linspace(0.0, STOP, 31)
    sig = np.array(
        list(zip(t, L0 + V * t, np.full_like(t, V), np.where(t < T_REL - 1e-9, 0.9, 0.0))),
        dtype=[("time", float), ("mtu.length", float), ("mtu.velocity", float), ("activation", float)],
    )
    r = simulate_fmu(
        FMU, stop_time=STOP, output_interval=interval, input=sig,
        start_values={"fidelity": 2, "time.tolerance": tol, "material.fibre_damping": damping},
        output=["tendon.force"],
    )
    return r["time"], r["tendon.force"]


def passive(length):
    return simulate_fmu(
        FMU, stop_time=0.01, output_interval=0.01,
        start_values={"fidelity": 2, "mtu.length": length, "activation": 0.0},
        output=["tendon.force"],
    )["tendon.force"][-1]


def main():
    txt, png = sys.argv[1], sys.argv[2]
    beta = float(sys.argv[3]) if len(sys.argv) > 3 else 0.1
    cases = [(0.0, 0.0), (0.03, 0.0), (0.03, beta)]
    names = ["fixed_N", "tol0.03_N", f"tol0.03_beta{beta}_N"]
    runs = {c: run(c[0], 0.01, c[1]) for c in cases}
    fine = {c: run(c[0], 0.001, c[1]) for c in cases[1:]}
    ends = [0.15, 0.2, 0.25, 0.3]
    p = {te: passive(L0 + V * te) for te in ends}
    lines = [
        "tendon force (N) after activation 0.9 -> 0 at t = 0.1 s, MTU lengthening at 0.04 m/s (default preset, 10 ms communication)",
        f"{'t_s':>6} {'passive_N':>10} " + " ".join(f"{n:>18}" for n in names),
    ]
    for te in ends:
        row = [runs[c][1][np.argmin(abs(runs[c][0] - te))] for c in cases]
        lines.append(f"{te:6.2f} {p[te]:10.2f} " + " ".join(f"{v:18.2f}" for v in row))
    for c in cases:
        for label, (t, f) in (("10 ms", runs[c]), ("1 ms", fine.get(c))) if c in fine else (("10 ms", runs[c]),):
            after = t >= T_REL + 0.05
            pas = np.interp(t[after], ends, [p[e] for e in ends])
            lines.append(
                f"time.tolerance {c[0]} mm, fibre damping {c[1]}, {label} outputs: largest "
                f"|F - passive| from 50 ms after the release: {np.max(np.abs(f[after] - pas)):.2f} N"
            )
    open(txt, "w").write("\n".join(lines) + "\n")
    print("\n".join(lines))
    fig, ax = plt.subplots(figsize=(7, 4))
    for c, style in zip(cases, ("o-", "s-", "d-")):
        t, f = runs[c]
        label = "fixed 5 ms steps" if c[0] == 0.0 else f"error-controlled, {c[0]} mm"
        if c[1] > 0.0:
            label += f", fibre damping {c[1]}"
        ax.plot(t, f, style, ms=3, label=label + " (10 ms outputs)")
    for c, colour in zip(cases[1:], ("0.5", "tab:green")):
        ax.plot(fine[c][0], fine[c][1], "-", lw=0.8, color=colour,
                label=f"error-controlled, fibre damping {c[1]}, 1 ms outputs")
    ax.plot(ends, [p[e] for e in ends], "k^", label="passive force at the same length")
    ax.set_xlim(0.08, STOP)
    ax.set_ylim(0, 80)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tendon force (N)")
    ax.set_title("Tendon force after a release (activation 0.9 -> 0 at t = 0.1 s)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=120)


if __name__ == "__main__":
    main()
