"""One gait cycle of the closed-loop ankle scene, with the master loop and with the .ssp.

    .venv/bin/python examples/gait/run_gait.py [--level 1] [--h 0.005] [--t-end 1.0] [--no-ssp]

Builds the helper FMUs and the .ssp if missing, runs cosim.run (Gauss-Seidel, stiffness
correction on) and fmpy.ssp.simulate_ssp (Jacobi), and writes
results/gait/gait_cycle.png and results/gait/gait_cycle.csv.
"""

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
import build_fmus  # noqa: E402
import cosim  # noqa: E402
import ssp_run  # noqa: E402

RESULTS = ROOT / "results" / "gait"


def ensure_built(level):
    foot, pattern = cosim.helper_paths()
    if not (foot.is_file() and pattern.is_file()):
        build_fmus.build_helpers(cosim.OUT)
    return build_fmus.build_ssp(cosim.OUT, level=level, name=f"AnkleGait_L{level}.ssp")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level", type=int, default=1)
    ap.add_argument("--h", type=float, default=0.005, help="communication step (s)")
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--no-ssp", action="store_true")
    args = ap.parse_args(argv)
    ssp = ensure_built(args.level)
    RESULTS.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    res = cosim.run(args.t_end, args.h, level=args.level)
    print(f"master loop: {len(res.rows) - 1} steps, {len(res.rollbacks)} rollbacks, "
          f"{time.perf_counter() - t0:.1f} s")
    ssp_res = None
    if not args.no_ssp:
        t0 = time.perf_counter()
        ssp_res = ssp_run.run_ssp(ssp, args.t_end, args.h)
        print(f"simulate_ssp: {len(ssp_res)} steps, {time.perf_counter() - t0:.1f} s")

    with open(RESULTS / "gait_cycle.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(res.rows[0]))
        w.writeheader()
        w.writerows(res.rows)

    phase = [r["t"] / 1.0 * 100 for r in res.rows]
    deg = 180 / math.pi
    fig, ax = plt.subplots(5, 1, figsize=(7, 11), sharex=True)
    ax[0].plot(phase, [r["theta"] * deg for r in res.rows], label="master (Gauss-Seidel, k)")
    ax[0].set_ylabel("ankle angle θ (deg, PF +)")
    ax[1].plot(phase, res.column("tendon.force"), label="master")
    ax[1].set_ylabel("TA tendon force (N)")
    ax[2].plot(phase, [r["fascicle.superficial.length"] * 1e3 for r in res.rows], label="superficial")
    ax[2].plot(phase, [r["fascicle.deep.length"] * 1e3 for r in res.rows], label="deep")
    ax[2].set_ylabel("fascicle length (mm)")
    ax[3].plot(phase, [r["fascicle.superficial.pennation"] * deg for r in res.rows], label="superficial")
    ax[3].plot(phase, [r["fascicle.deep.pennation"] * deg for r in res.rows], label="deep")
    ax[3].set_ylabel("pennation (deg)")
    ax[4].plot(phase, res.column("activation"), label="activation")
    ax[4].plot(phase, [r["M_ext"] / 5 for r in res.rows], label="M_ext / 5 N·m")
    ax[4].set_ylabel("input")
    if ssp_res is not None:
        # simulate_ssp's rows hold the time at the start of the step and the values at its end
        ph = (ssp_res["time"] + args.h) * 100
        ax[0].plot(ph, ssp_res["foot.theta"] * deg, "--", label="simulate_ssp (Jacobi, k)")
        ax[1].plot(ph, ssp_res["muscle.tendon.force"], "--", label="simulate_ssp")
    for a in ax:
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    ax[-1].set_xlabel("gait cycle (%)")
    fig.suptitle(f"MyoFEM TA in the ankle loop (mesh.level={args.level}, h={args.h * 1e3:g} ms)")
    fig.tight_layout()
    png = RESULTS / "gait_cycle.png"
    fig.savefig(png, dpi=110)
    print("wrote", png)


if __name__ == "__main__":
    main()
    cosim.exit_skipping_library_teardown(0)
