#!/usr/bin/env python3
"""The reduced-order model against the full model through the packaged FMU (fmpy).

    cargo run --release -- fmu
    .venv/bin/python examples/rom_fmu_compare.py [--presets fast,default] [--stop 1.0]
        [--out docs/rom/fmu]

Scene: the gait-like cycle of `src/scenes.rs` (`gait_inputs`, 1 s, 100 communication
steps of 10 ms), read from the FMU's cross-check input file `MyoFEM_in.csv`; it is not a
training trajectory of the shipped models. For each preset the FMU runs it twice with
fmpy's `simulate_fmu`, `model.order` full and reduced, and the table gives the largest
differences of the reduced outputs from the full ones (force as a share of the full
model's peak, the others relative, pennation in degrees), the factorisations, the wall
times (one run each, the FMU's own initial equilibrium included: a noisy figure on a
shared machine; `cargo run --release -- bench --rom` gives the medians), and whether the
reduced run handed over to the full model (a Warning).

Writes <out>/rom_fmu.txt and <out>/rom_fmu.png (force and fascicle length, both models).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIDELITY = {"fast": 1, "default": 2, "reference": 3}
OUT = ["tendon.force", "fascicle.superficial.length", "fascicle.deep.pennation",
       "tendon.elongation", "tendon.stiffness", "solver.factorizations"]


def read_inputs(path: Path, stop: float) -> np.ndarray:
    with path.open() as f:
        rows = [r for r in csv.DictReader(f)]
    names = ["time", "mtu.length", "mtu.velocity", "activation"]
    data = [tuple(float(r[n]) for n in names) for r in rows if float(r["time"]) <= stop + 1e-9]
    return np.array(data, dtype=[(n, float) for n in names])


def run(fmu: Path, signal: np.ndarray, preset: str, order: int, stop: float):
    from fmpy import simulate_fmu

    said = []

    def logger(env, name, status, category, message):
        if status >= 1:
            said.append(message.decode())

    t0 = time.perf_counter()
    res = simulate_fmu(str(fmu), stop_time=stop, output_interval=0.01, input=signal,
                       start_values={"fidelity": FIDELITY[preset], "model.order": order},
                       output=OUT, debug_logging=True, logger=logger)
    return res, time.perf_counter() - t0, said


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu", type=Path, default=ROOT / "target" / "fmu" / "MyoFEM.fmu")
    ap.add_argument("--inputs", type=Path, default=ROOT / "target" / "fmu" / "MyoFEM_in.csv")
    ap.add_argument("--presets", default="fast,default")
    ap.add_argument("--stop", type=float, default=1.0)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "rom" / "fmu")
    args = ap.parse_args(argv)
    for p in (args.fmu, args.inputs):
        if not p.is_file():
            sys.exit(f"{p} missing: run `cargo run --release -- fmu`")
    presets = [p for p in args.presets.split(",") if p]
    bad = [p for p in presets if p not in FIDELITY]
    if bad:
        sys.exit(f"unknown presets {bad}; choose from {sorted(FIDELITY)}")
    signal = read_inputs(args.inputs, args.stop)
    head = (f"{'preset':<9} {'F_err_%peak':>11} {'L_err_%':>8} {'pen_err_deg':>11} "
            f"{'elong_err_%':>11} {'K_err_%':>8} {'fact_red':>8} {'fact_full':>9} "
            f"{'wall_red_s':>10} {'wall_full_s':>11}  hand-over")
    lines = [head]
    traces = {}
    for preset in presets:
        print(f"{preset}: full model ...", file=sys.stderr)
        full, wf, _ = run(args.fmu, signal, preset, 1, args.stop)
        print(f"{preset}: reduced model ...", file=sys.stderr)
        red, wr, said = run(args.fmu, signal, preset, 2, args.stop)
        traces[preset] = (full, red)
        rel = lambda n: 100 * np.max(np.abs(red[n] / full[n] - 1))
        f_err = 100 * np.max(np.abs(red["tendon.force"] - full["tendon.force"])) / np.max(
            np.abs(full["tendon.force"]))
        pen = np.degrees(np.max(np.abs(red["fascicle.deep.pennation"] - full["fascicle.deep.pennation"])))
        handed = "yes" if any("takes over" in m or "full model initialises" in m for m in said) else "no"
        lines.append(
            f"{preset:<9} {f_err:>11.3f} {rel('fascicle.superficial.length'):>8.3f} {pen:>11.3f} "
            f"{rel('tendon.elongation'):>11.3f} {rel('tendon.stiffness'):>8.2f} "
            f"{int(red['solver.factorizations'].sum()):>8d} {int(full['solver.factorizations'].sum()):>9d} "
            f"{wr:>10.2f} {wf:>11.2f}  {handed}")
    text = "\n".join(lines) + (
        f"\n\ngait-like cycle {args.stop:g} s ({args.inputs.name}), 10 ms communication steps, "
        "simulate_fmu; errors are the largest over the trace of the reduced outputs against the "
        "full model's (force as a share of its peak); wall times: one run each\n")
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "rom_fmu.txt").write_text(text)
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return 0
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for preset, (full, red) in traces.items():
        for ax, name, scale, unit in ((axes[0], "tendon.force", 1.0, "N"),
                                      (axes[1], "fascicle.superficial.length", 1e3, "mm")):
            line, = ax.plot(full["time"], full[name] * scale, label=f"{preset} full")
            ax.plot(red["time"], red[name] * scale, "--", color=line.get_color(),
                    label=f"{preset} reduced")
            ax.set_ylabel(f"{name} ({unit})")
    axes[0].legend()
    axes[1].set_xlabel("time (s)")
    axes[0].set_title("gait-like cycle through the FMU: full and reduced model")
    fig.tight_layout()
    fig.savefig(args.out / "rom_fmu.png", dpi=110)
    print(f"wrote {args.out / 'rom_fmu.txt'} and {args.out / 'rom_fmu.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
