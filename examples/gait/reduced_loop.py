#!/usr/bin/env python3
"""The closed-loop ankle scene on the full and on the reduced MyoFEM model.

    .venv/bin/python examples/gait/reduced_loop.py [--level 1] [--h 0.005] [--t-end 1.0]
        [--fmu target/fmu/MyoFEM.fmu] [--out results/gait]

The scene of `cosim.py` (MyoFEM, the foot pendulum and the activation pattern, coupled
Gauss-Seidel with the tendon stiffness), run twice: with `model.order` = full and
= reduced. Prints the wall time of each and the largest differences of the reduced run
from the full one: tendon force (of the full run's peak) and ankle angle. Also prints
the FMU's Warnings of the reduced run (a hand-over to the full model, and why). Writes
<out>/reduced_loop.csv (both runs, step by step) and <out>/reduced_loop.png.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import build_fmus  # noqa: E402
import cosim  # noqa: E402

ORDERS = {"full": 1, "reduced": 2}  # Enumeration ModelOrder


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level", type=int, default=1)
    ap.add_argument("--h", type=float, default=0.005, help="communication step (s)")
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--fmu", type=Path, default=cosim.MYOFEM)
    ap.add_argument("--out", type=Path, default=cosim.ROOT / "results" / "gait")
    args = ap.parse_args(argv)
    foot, pattern = cosim.helper_paths()
    if not (foot.is_file() and pattern.is_file()):
        build_fmus.build_helpers(cosim.OUT)
    cosim.MYOFEM = args.fmu
    runs, warnings = {}, []
    for order in ("full", "reduced"):
        params = {"model.order": ORDERS[order]}
        comps = cosim.make_scene(args.level, 0.0, params, stop_time=args.t_end)
        try:
            t0 = time.perf_counter()
            res = cosim.run(args.t_end, args.h, level=args.level, components=comps)
            wall = time.perf_counter() - t0
            if order == "reduced":
                warnings = comps["muscle"].warnings()
        finally:
            for c in comps.values():
                c.close()
        runs[order] = (res, wall)
        print(f"{order:8s} {wall:7.2f} s: {len(res.rows) - 1} steps of {args.h * 1e3:g} ms, "
              f"{len(res.rollbacks)} rollbacks", flush=True)
    full, red = runs["full"][0], runs["reduced"][0]
    f0, f1 = full.column("tendon.force"), red.column("tendon.force")
    th0, th1 = full.column("theta"), red.column("theta")
    peak = max(abs(v) for v in f0)
    df = max(abs(a - b) for a, b in zip(f1, f0)) / peak
    dth = math.degrees(max(abs(a - b) for a, b in zip(th1, th0)))
    print(f"reduced against full: force {100 * df:.3f} % of the peak ({peak:.1f} N), "
          f"ankle angle {dth:.3f} deg; wall time {runs['full'][1] / runs['reduced'][1]:.1f}x shorter")
    print("reduced run's Warnings: " + ("; ".join(warnings) if warnings else "none"))
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "reduced_loop.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "theta_full_rad", "theta_reduced_rad", "force_full_n", "force_reduced_n"])
        for r0, r1 in zip(full.rows, red.rows):
            w.writerow([r0["t"], r0["theta"], r1["theta"], r0["tendon.force"], r1["tendon.force"]])
    t = full.column("t")
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax[0].plot(t, [math.degrees(v) for v in th0], label=f"full ({runs['full'][1]:.1f} s)")
    ax[0].plot(t, [math.degrees(v) for v in th1], "--", label=f"reduced ({runs['reduced'][1]:.2f} s)")
    ax[0].set_ylabel("ankle angle θ (deg, PF +)")
    ax[0].legend()
    ax[1].plot(t, f0, label="full")
    ax[1].plot(t, f1, "--", label="reduced")
    ax[1].set_ylabel("TA tendon force (N)")
    ax[1].set_xlabel("time (s)")
    ax[1].legend()
    fig.suptitle(f"closed-loop ankle scene, mesh.level {args.level}, h = {args.h * 1e3:g} ms: "
                 f"reduced within {100 * df:.2f} % / {dth:.2f}°")
    fig.tight_layout()
    fig.savefig(args.out / "reduced_loop.png", dpi=110)
    print(f"wrote {args.out / 'reduced_loop.csv'} and {args.out / 'reduced_loop.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
