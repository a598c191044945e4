"""Largest stable communication step of the ankle loop, with and without tendon.stiffness.

    .venv/bin/python examples/gait/stable_step.py [--level 0] [--t-end 1.0] [--scheme gauss-seidel]

For each macro step h (list STEPS_MS) the scene runs one gait cycle with the zero-order
hold of the muscle force ("zoh", tendon.stiffness unused), with the stiffness-linearised
force ("stiffness") and with that plus the extrapolation in time ("stiffness+rate"); see
cosim.py.  Two criteria:

* **stable**: the cycle completes and stays bounded: every mtu.length the foot sends is
  accepted by MyoFEM (its range 0.28–0.345 m, i.e. about −25°…+45°; a diverging loop leaves
  it and gets fmi2Error) and |θ| < 45° at every communication point;
* **accurate**: in addition max |θ − θ_ref| < 2° at every communication point, θ_ref from
  the same scene at h_ref = 1 ms with the stiffness correction.

The largest stable / accurate h is the largest h of the list such that it and every smaller
h of the list meet the criterion.  Prints a table, writes results/gait/stable_step_*.csv.
"""

import argparse
import math
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import cosim  # noqa: E402

TOL_DEG = 2.0
BOUND_DEG = 45.0
# zoh: force held over the step (tendon.stiffness unused); stiffness: linearised in the
# foot's length with tendon.stiffness; stiffness+rate: also extrapolated in time
MODES = ("zoh", "stiffness", "stiffness+rate")
STEPS_MS = (2, 5, 10, 20, 25, 40, 50, 62.5, 80, 100, 125, 200, 250)


def largest(rows, mode, col):
    lim = None
    for r in rows:
        if r["coupling"] != mode:
            continue
        if not r[col]:
            break
        lim = r["h_ms"]
    return lim


def measure(level, t_end, scheme, steps_ms=STEPS_MS, h_ref=0.001, log=print):
    ref = cosim.run(t_end, h_ref, level=level, scheme=scheme, use_stiffness=True)
    rows = []
    for use_k in MODES:
        for h_ms in steps_ms:
            t0 = time.perf_counter()
            try:
                res = cosim.run(t_end, h_ms * 1e-3, level=level, scheme=scheme,
                                use_stiffness=use_k != "zoh", extrapolate=use_k == "stiffness+rate")
                err = math.degrees(cosim.angle_error(res, ref))
                peak = math.degrees(max(abs(x) for x in res.column("theta")))
                done = True
            except cosim.CouplingError as e:
                err = peak = math.inf
                done = False
                log(f"  h = {h_ms} ms, coupling {use_k}: {e}")
            stable = done and peak < BOUND_DEG
            r = {"coupling": use_k, "h_ms": h_ms, "completed": done, "max_abs_theta_deg": peak,
                 "max_angle_error_deg": err, "stable": stable,
                 "accurate": stable and err < TOL_DEG, "wall_s": time.perf_counter() - t0}
            rows.append(r)
            log(f"coupling={use_k:14} h={h_ms:6g} ms completed={done!s:5} "
                f"max|θ|={peak:7.2f}° max|θ-θref|={err:8.3f}° stable={stable!s:5} "
                f"accurate={r['accurate']}")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level", type=int, default=0)
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--scheme", default="gauss-seidel", choices=("gauss-seidel", "jacobi"))
    args = ap.parse_args(argv)
    rows = measure(args.level, args.t_end, args.scheme)
    out = cosim.ROOT / "results" / "gait"
    out.mkdir(parents=True, exist_ok=True)
    with open(out / f"stable_step_L{args.level}_{args.scheme}.csv", "w") as fh:
        fh.write(",".join(rows[0]) + "\n")
        for r in rows:
            fh.write(",".join(str(x) for x in r.values()) + "\n")
    for use_k in MODES:
        print(f"{args.scheme}, level {args.level}, coupling {use_k}: largest stable step "
              f"{largest(rows, use_k, 'stable')} ms, largest accurate (< {TOL_DEG}°) step "
              f"{largest(rows, use_k, 'accurate')} ms")


if __name__ == "__main__":
    main()
    cosim.exit_skipping_library_teardown(0)
