"""The tendon force after a release through the packaged FMU, on fixed internal steps and
on error-controlled ones (`time.tolerance`), against the passive force at the same length.

Activation 0.9 -> 0 at t = 0.1 s within one 10 ms step while the MTU lengthens at
0.04 m/s from 313 mm (the `default` preset otherwise); fmpy's simulate_fmu, output every
10 ms (and every 1 ms for the resolved curve). Writes a table and a PNG:

    .venv/bin/python examples/release_ringing.py docs/bench/release_ringing.txt docs/bench/release_ringing.png
"""
import sys

import matplotlib
import numpy as np
from fmpy import simulate_fmu

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

FMU = "target/fmu/MyoFEM.fmu"
T_REL, STOP, V, L0 = 0.1, 0.3, 0.04, 0.313


def run(tol, interval):
    t = np.linspace(0.0, STOP, 31)
    sig = np.array(
        list(zip(t, L0 + V * t, np.full_like(t, V), np.where(t < T_REL - 1e-9, 0.9, 0.0))),
        dtype=[("time", float), ("mtu.length", float), ("mtu.velocity", float), ("activation", float)],
    )
    r = simulate_fmu(
        FMU, stop_time=STOP, output_interval=interval, input=sig,
        start_values={"fidelity": 2, "time.tolerance": tol}, output=["tendon.force"],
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
    runs = {tol: run(tol, 0.01) for tol in (0.0, 0.03)}
    fine = run(0.03, 0.001)
    ends = [0.15, 0.2, 0.25, 0.3]
    p = {te: passive(L0 + V * te) for te in ends}
    lines = [
        "tendon force (N) after activation 0.9 -> 0 at t = 0.1 s, MTU lengthening at 0.04 m/s (default preset, 10 ms communication)",
        f"{'t_s':>6} {'passive_N':>10} {'fixed_N':>9} {'tol0.03_N':>10}",
    ]
    for te in ends:
        row = [runs[tol][1][np.argmin(abs(runs[tol][0] - te))] for tol in (0.0, 0.03)]
        lines.append(f"{te:6.2f} {p[te]:10.2f} {row[0]:9.2f} {row[1]:10.2f}")
    for tol in (0.0, 0.03):
        t, f = runs[tol]
        after = t >= T_REL + 0.05
        pas = np.interp(t[after], ends, [p[e] for e in ends])
        lines.append(
            f"time.tolerance {tol} mm: largest |F - passive| from 50 ms after the release: "
            f"{np.max(np.abs(f[after] - pas)):.2f} N"
        )
    open(txt, "w").write("\n".join(lines) + "\n")
    print("\n".join(lines))
    fig, ax = plt.subplots(figsize=(7, 4))
    for tol, style in ((0.0, "o-"), (0.03, "s-")):
        t, f = runs[tol]
        label = "fixed 5 ms steps" if tol == 0.0 else f"error-controlled, {tol} mm"
        ax.plot(t, f, style, ms=3, label=label + " (10 ms outputs)")
    ax.plot(fine[0], fine[1], "-", lw=0.8, color="0.5", label="error-controlled, 1 ms outputs")
    ax.plot(ends, [p[e] for e in ends], "k^", label="passive force at the same length")
    ax.set_xlim(0.08, STOP)
    ax.set_ylim(0, 80)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tendon force (N)")
    ax.set_title("After a release: numerical damping of fixed steps against the resolved ringing")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=120)


if __name__ == "__main__":
    main()
