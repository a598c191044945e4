"""Largest stable communication step of the ankle loop, with and without tendon.stiffness.

    .venv/bin/python examples/gait/stable_step.py [--level 0] [--t-end 1.0] [--scheme gauss-seidel]

Reference: the same scene with h_ref = 1 ms (stiffness correction on).  A run with macro
step h is called *stable* when it (i) completes the cycle (no fmi2Error: a diverging loop
drives mtu.length out of MyoFEM's range) and (ii) its ankle angle stays within
TOL_DEG = 2° of the reference at every macro point.  Prints a table and writes
results/gait/stable_step_L<level>.csv.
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
STEPS_MS = (2, 4, 5, 8, 10, 12.5, 20, 25, 40, 50, 100)


def measure(level, t_end, scheme, steps_ms=STEPS_MS, h_ref=0.001, log=print):
    ref = cosim.run(t_end, h_ref, level=level, scheme=scheme, use_stiffness=True)
    rows = []
    for use_k in (False, True):
        for h_ms in steps_ms:
            t0 = time.perf_counter()
            try:
                res = cosim.run(t_end, h_ms * 1e-3, level=level, scheme=scheme, use_stiffness=use_k)
                err = math.degrees(cosim.angle_error(res, ref))
                done = True
            except cosim.CouplingError as e:
                err, done = math.inf, False
                log(f"  h = {h_ms} ms, stiffness {use_k}: {e}")
            stable = done and err < TOL_DEG
            rows.append((use_k, h_ms, done, err, stable, time.perf_counter() - t0))
            log(f"stiffness={use_k!s:5} h={h_ms:6g} ms completed={done!s:5} "
                f"max|Δθ|={err:8.3f}° stable={stable}")
    largest = {}
    for use_k in (False, True):
        ok = [h for k, h, _, _, s, _ in rows if k == use_k and s]
        # largest h such that it and every smaller tested h are stable
        lim = None
        for k, h, _, _, s, _ in rows:
            if k != use_k:
                continue
            if not s:
                break
            lim = h
        largest[use_k] = (lim, max(ok) if ok else None)
    return rows, largest


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level", type=int, default=0)
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--scheme", default="gauss-seidel", choices=("gauss-seidel", "jacobi"))
    args = ap.parse_args(argv)
    rows, largest = measure(args.level, args.t_end, args.scheme)
    out = cosim.ROOT / "results" / "gait"
    out.mkdir(parents=True, exist_ok=True)
    with open(out / f"stable_step_L{args.level}_{args.scheme}.csv", "w") as fh:
        fh.write("stiffness,h_ms,completed,max_angle_error_deg,stable,wall_s\n")
        for r in rows:
            fh.write(",".join(str(x) for x in r) + "\n")
    for use_k, (lim, mx) in largest.items():
        print(f"largest stable step ({args.scheme}, level {args.level}, "
              f"{'with' if use_k else 'without'} tendon.stiffness): {lim} ms")


if __name__ == "__main__":
    main()
