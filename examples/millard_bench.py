#!/usr/bin/env python3
"""Cost of MyoFEM through its FMU against an OpenSim Millard2012EquilibriumMuscle, on the
same inputs, in one process run.

    python3 -m venv .venv-bench
    .venv-bench/bin/pip install -r examples/requirements-bench.txt
    cargo run --release -- fmu
    taskset -c 0 .venv-bench/bin/python examples/millard_bench.py [--runs 3]
        [--presets fast,default,fast-reduced,default-reduced] [--fmu target/fmu/MyoFEM.fmu]
        [--inputs target/fmu/MyoFEM_in.csv] [--out docs/bench]

Scene: the gait-like cycle of `src/scenes.rs` (`gait_inputs`: 1 s, 100 communication steps
of 10 ms), read from the FMU's cross-check input file `MyoFEM_in.csv` (columns time,
mtu.length, mtu.velocity, activation). Before step k both models get the row of t_k and
are advanced to t_k + 10 ms; the inputs are held over the step.

Peer: an OpenSim Millard2012EquilibriumMuscle with the gait2392 tibialis anterior
parameters (`tib_ant_r`: F0 905 N, optimal fibre length 0.098 m, tendon slack length
0.223 m, pennation at optimal fibre length 5 deg), every other property at its OpenSim
default (elastic tendon, fibre damping 0.1, minimum activation 0.01). Activation dynamics
are off (`ignore_activation_dynamics`), so the muscle's activation is its control, which a
PrescribedController holds at the input activation of the step. The muscle spans from the
ground to a body on a slider joint; before each step the slider coordinate and its speed
are set to mtu.length and mtu.velocity of the step. The body weighs 1e9 kg, so the muscle
force (< 1 kN) moves it by less than 1e-10 m in a step: the path length follows
L_k + v_k (t - t_k), as the FMU moves its tendon end; the script checks it at the end of
every step. Each step is a fresh `Manager` (a new Runge-Kutta-Merson integrator, accuracy
1e-5) initialised on the state the last one ended in: an integrator restart per step, as an
FMU master drives a muscle.

MTU lengths: MyoFEM's ankle table (`resources/ankle_mtu_length.json` of the FMU) is the
tib_ant_r path length of gait2392 against the ankle angle, so the same ankle path gives
the same MTU length in both models and the inputs go to the Millard muscle unchanged
(`mapping` in the JSON). On the gait cycle (296.3 ... 317.7 mm) the Millard fibres work
below their optimum (l_s + l_opt cos 5 deg = 320.6 mm).

MyoFEM: `MyoFEM.fmu` through fmpy's FMU2Slave, one instance per run, `fidelity` set to the
preset (a preset with `-reduced`, e.g. `default-reduced`, also sets `model.order = reduced`:
the reduced-order model shipped in the FMU's resources/rom/; a suffix `@MS`, e.g.
`default-reduced@3.333`, also sets `time.max_step` to MS ms, and `/L`, e.g.
`fast-reduced/1`, `mesh.level` to L, and `:MM`, e.g. `default-reduced:0.07`, `time.tolerance`
to MM mm, error-controlled internal steps), fmi2SetupExperiment tolerance 1e-4 (the DefaultExperiment one, which leaves the preset unchanged); only
`tendon.force` is read.

Timing: `run` is the whole run (Millard: model built, initSystem, muscle equilibrium, 100
steps; MyoFEM: fmi2Instantiate to the last fmi2DoStep, the finite-element model and its
initial passive equilibrium included), `steps` the 100 steps alone. The real-time factor is
simulated time / wall time (median over `--runs`, the models interleaved run by run after
one untimed warm-up run each). One core: the script runs on the CPUs it was given and says
how many; with more than one it pins itself to the first (as `taskset -c 0`).

Writes <out>/millard.txt (the printed table) and <out>/millard.json (settings, machine,
load averages, every run time and the force traces). Exit code non-zero when a model
returns a non-finite force, an FMI call returns anything but fmi2OK, the slider misses the
prescribed path, or the FMU's `default` trace differs from the native run of
`MyoFEM_ref.csv`.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_FMU = ROOT / "target" / "fmu" / "MyoFEM.fmu"
DEFAULT_INPUTS = ROOT / "target" / "fmu" / "MyoFEM_in.csv"
DEFAULT_OUT = ROOT / "docs" / "bench"

STEP = 0.01  # communication step (s)
N_STEPS = 100  # the 1 s gait-like cycle
FMU_TOLERANCE = 1e-4  # DefaultExperiment tolerance of the FMU
PRESETS = {"fast": 1, "default": 2, "reference": 3}  # Enumeration Fidelity
PRESET_LEVEL = {"fast": 0, "default": 1, "reference": 2}
REDUCED = "-reduced"  # suffix of a preset: model.order = reduced (Enumeration ModelOrder, 2)


def split_preset(name: str) -> tuple[str, int, float | None, int | None, float | None]:
    """('default', 1, None, None, None) for 'default', ('default', 2, None, None, None) for
    'default-reduced', ('default', 2, 0.0033, None, None) for 'default-reduced@3.3'
    (time.max_step in ms after '@'), ('fast', 2, None, 1, None) for 'fast-reduced/1'
    (mesh.level after '/'), ('default', 2, None, None, 0.07) for 'default-reduced:0.07'
    (time.tolerance in mm after ':', error-controlled internal steps)."""
    tol = None
    if ":" in name:
        name, mm = name.split(":", 1)
        tol = float(mm)
        if not (math.isfinite(tol) and tol >= 0.0):
            raise ValueError(f"time.tolerance {mm} mm must be finite and >= 0")
    step = None
    if "@" in name:
        name, ms = name.split("@", 1)
        step = float(ms) * 1e-3
        if not (math.isfinite(step) and step > 0.0):
            raise ValueError(f"time.max_step {ms} ms must be finite and > 0")
    level = None
    if "/" in name:
        name, lv = name.split("/", 1)
        level = int(lv)
        if level not in (0, 1, 2, 3):
            raise ValueError(f"mesh.level {lv} must be 0, 1, 2 or 3")
    if name.endswith(REDUCED):
        return name[: -len(REDUCED)], 2, step, level, tol
    return name, 1, step, level, tol

# gait2392 tib_ant_r (OpenSim Examples/Gait2392_Simbody/gait2392_simbody.osim)
TA_F0_N = 905.0
TA_LOPT_M = 0.098
TA_SLACK_M = 0.223
TA_PENNATION_DEG = 5.0
SLIDER_MASS_KG = 1e9
MILLARD_ACCURACY = 1e-5
PATH_TOLERANCE_M = 1e-6  # allowed miss of the prescribed MTU length at a step end
REF_TOLERANCE = 1e-6  # allowed relative deviation of the FMU default trace from MyoFEM_ref.csv


class BenchFailure(RuntimeError):
    """A model misbehaved: the run is not a measurement."""


def gait_activation(t: float) -> float:
    """The activation of `gait_inputs` in src/scenes.rs, to check the input file."""
    a = 0.6 * math.exp(-(((t - 0.05) / 0.04) ** 2)) + 0.4 * math.exp(-(((t - 0.75) / 0.08) ** 2))
    return min(max(a, 0.0), 1.0)


def read_inputs(path: Path) -> list[tuple[float, float, float, float]]:
    """Rows (t, mtu.length, mtu.velocity, activation) of the cross-check input file."""
    if not path.is_file():
        raise BenchFailure(f"{path} missing: run `cargo run --release -- fmu`")
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        want = ["time", "mtu.length", "mtu.velocity", "activation"]
        if header != want:
            raise BenchFailure(f"{path}: columns {header}, expected {want}")
        rows = [tuple(float(x) for x in r) for r in reader if r]
    if len(rows) < N_STEPS:
        raise BenchFailure(f"{path}: {len(rows)} rows, the gait cycle needs {N_STEPS}")
    for k, (t, length, velocity, a) in enumerate(rows[:N_STEPS]):
        if abs(t - k * STEP) > 1e-9 or not all(map(math.isfinite, (length, velocity, a))):
            raise BenchFailure(f"{path}: row {k} is not the 10 ms grid ({t}, {length}, {velocity}, {a})")
        if abs(a - gait_activation(t)) > 1e-9:
            raise BenchFailure(f"{path}: activation at t = {t} is {a}, the gait cycle has {gait_activation(t)}")
    return rows


def read_reference_force(path: Path) -> list[float] | None:
    """tendon.force of MyoFEM_ref.csv (the native run on the default configuration)."""
    if not path.is_file():
        return None
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return [float(r["tendon.force"]) for r in reader]


def check_finite(model: str, k: int, force: float) -> None:
    if not math.isfinite(force):
        raise BenchFailure(f"{model}: tendon force {force} after step {k}")


# --- OpenSim Millard2012EquilibriumMuscle --------------------------------------------------


def millard_run(osim, rows) -> dict:
    """One timed run of the Millard muscle on the inputs; returns times and the trace."""
    t_start = time.perf_counter()
    model = osim.Model()
    model.setName("millard_ta")
    model.setGravity(osim.Vec3(0.0))
    end = osim.Body("tendon_end", SLIDER_MASS_KG, osim.Vec3(0.0), osim.Inertia(1.0))
    model.addBody(end)
    slider = osim.SliderJoint("mtu", model.getGround(), end)
    model.addJoint(slider)
    coord = slider.updCoordinate()
    coord.setRangeMin(0.0)
    coord.setRangeMax(1.0)
    coord.setDefaultValue(rows[0][1])
    muscle = osim.Millard2012EquilibriumMuscle(
        "tib_ant", TA_F0_N, TA_LOPT_M, TA_SLACK_M, math.radians(TA_PENNATION_DEG))
    muscle.set_ignore_activation_dynamics(True)
    muscle.addNewPathPoint("origin", model.getGround(), osim.Vec3(0.0))
    muscle.addNewPathPoint("insertion", end, osim.Vec3(0.0))
    model.addForce(muscle)
    controller = osim.PrescribedController()
    controller.addActuator(muscle)
    controller.prescribeControlForActuator("tib_ant", osim.Constant(rows[0][3]))
    model.addController(controller)

    state = model.initSystem()
    drive = osim.Constant.safeDownCast(controller.upd_ControlFunctions().get(0))
    _, length0, velocity0, a0 = rows[0]
    drive.setValue(a0)
    coord.setValue(state, length0, False)
    coord.setSpeedValue(state, velocity0)
    model.equilibrateMuscles(state)
    model.realizeDynamics(state)
    forces = [muscle.getTendonForce(state)]
    check_finite("Millard2012", -1, forces[0])

    t_steps = time.perf_counter()
    worst_path = 0.0
    worst_activation = 0.0
    for k in range(N_STEPS):
        t, length, velocity, a = rows[k]
        drive.setValue(a)
        state.setTime(t)
        coord.setValue(state, length, False)
        coord.setSpeedValue(state, velocity)
        manager = osim.Manager(model)
        manager.setIntegratorMethod(osim.Manager.IntegratorMethod_RungeKuttaMerson)
        manager.setIntegratorAccuracy(MILLARD_ACCURACY)
        manager.initialize(state)
        # the manager owns the state it returns: keep a copy that outlives it
        state = osim.State(manager.integrate(t + STEP))
        model.realizeDynamics(state)
        force = muscle.getTendonForce(state)
        check_finite("Millard2012", k, force)
        forces.append(force)
        worst_path = max(worst_path, abs(muscle.getLength(state) - (length + velocity * STEP)))
        worst_activation = max(worst_activation, abs(muscle.getActivation(state) - max(a, 0.01)))
    t_end = time.perf_counter()
    if worst_path > PATH_TOLERANCE_M:
        raise BenchFailure(f"Millard2012: MTU length off the prescribed path by {worst_path:.3e} m")
    return {
        "run_s": t_end - t_start,
        "steps_s": t_end - t_steps,
        "force": forces,
        "path_error_m": worst_path,
        "activation_error": worst_activation,
    }


# --- MyoFEM through fmpy --------------------------------------------------------------------


def strict_slave_class():
    """FMU2Slave whose every status-returning FMI call must return fmi2OK (fmpy itself
    raises only above fmi2Warning). fmpy names the C functions after the class name,
    which must therefore start with FMU2."""
    from fmpy.fmi2 import FMU2Slave, fmi2OK

    class FMU2StrictSlave(FMU2Slave):
        def _call(self, fname, *args):
            res = super()._call(fname, *args)
            f = self._functions[fname]
            if f.restype is not None and f.restype.__name__ == "c_int" and res != fmi2OK:
                raise BenchFailure(f"{fname} returned status {res}, not fmi2OK")
            return res

    return FMU2StrictSlave


class MyoFemFmu:
    def __init__(self, fmu_path: Path):
        from fmpy import extract, read_model_description

        if not fmu_path.is_file():
            raise BenchFailure(f"{fmu_path} missing: run `cargo run --release -- fmu`")
        self.path = fmu_path
        self.md = read_model_description(str(fmu_path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        for name in ("mtu.length", "mtu.velocity", "activation", "tendon.force", "fidelity",
                     "mesh.level"):
            if name not in self.vr:
                raise BenchFailure(f"{fmu_path} has no variable {name}")
        self.unzipdir = extract(str(fmu_path))
        self.slave_class = strict_slave_class()
        self.inputs = [self.vr["mtu.length"], self.vr["mtu.velocity"], self.vr["activation"]]
        self.force = [self.vr["tendon.force"]]

    def close(self) -> None:
        shutil.rmtree(self.unzipdir, ignore_errors=True)

    def run(self, preset: str, rows) -> dict:
        slave = self.slave_class(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier,
                                 instanceName=f"bench_{preset}")
        try:
            t_start = time.perf_counter()
            slave.instantiate()
            slave.setupExperiment(tolerance=FMU_TOLERANCE, startTime=0.0, stopTime=N_STEPS * STEP)
            fidelity, order, max_step, want_level, tol = split_preset(preset)
            slave.setInteger([self.vr["fidelity"]], [PRESETS[fidelity]])
            if order != 1:
                slave.setInteger([self.vr["model.order"]], [order])
            if want_level is not None:
                slave.setInteger([self.vr["mesh.level"]], [want_level])
            if max_step is not None:
                slave.setReal([self.vr["time.max_step"]], [max_step])
            if tol is not None:
                slave.setReal([self.vr["time.tolerance"]], [tol])
            slave.enterInitializationMode()
            slave.setReal(self.inputs, list(rows[0][1:4]))
            slave.exitInitializationMode()
            forces = [slave.getReal(self.force)[0]]
            check_finite(f"MyoFEM {preset}", -1, forces[0])
            t_steps = time.perf_counter()
            for k in range(N_STEPS):
                t, length, velocity, a = rows[k]
                slave.setReal(self.inputs, [length, velocity, a])
                slave.doStep(currentCommunicationPoint=t, communicationStepSize=STEP)
                force = slave.getReal(self.force)[0]
                check_finite(f"MyoFEM {preset}", k, force)
                forces.append(force)
            t_end = time.perf_counter()
            level = slave.getInteger([self.vr["mesh.level"]])[0]
            expected = PRESET_LEVEL[fidelity] if want_level is None else want_level
            if level != expected:
                raise BenchFailure(f"MyoFEM {preset}: mesh.level reads {level}, expected "
                                   f"{expected}")
            slave.terminate()
        finally:
            slave.freeInstance()
        return {"run_s": t_end - t_start, "steps_s": t_end - t_steps, "force": forces}


# --- the bench -----------------------------------------------------------------------------


def pin_one_core() -> list[int]:
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) > 1:
        os.sched_setaffinity(0, {cpus[0]})
        print(f"note: {len(cpus)} CPUs allowed; pinned to CPU {cpus[0]} (use taskset -c N to choose)",
              file=sys.stderr)
    return sorted(os.sched_getaffinity(0))


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "uptime unavailable"


def shown(path: Path) -> str:
    """A path as written to the JSON: relative to the repository when inside it."""
    p = path.resolve()
    return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def git_head() -> str | None:
    try:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def table(rows: list[dict]) -> str:
    head = (f"{'model':<26} {'runs':>4} {'wall_s':>8} {'RT_x':>8} {'steps_s':>8} {'RT_x_steps':>10} "
            f"{'cost_vs_Millard':>15} {'F_peak_N':>9}")
    lines = [head]
    for r in rows:
        lines.append(
            f"{r['model']:<26} {r['runs']:>4} {r['wall_median_s']:>8.3f} {r['rtf']:>8.2f} "
            f"{r['steps_median_s']:>8.3f} {r['rtf_steps']:>10.2f} {r['cost_vs_millard']:>14.1f}x "
            f"{r['force_peak_n']:>9.1f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--fmu", type=Path, default=DEFAULT_FMU)
    p.add_argument("--inputs", type=Path, default=DEFAULT_INPUTS)
    p.add_argument("--runs", type=int, default=3, help="timed runs per model (median; >= 3)")
    p.add_argument("--presets", default="fast,default",
                   help="comma-separated fidelity presets of the FMU (fast, default, reference; "
                        "with -reduced: its reduced-order model; with @MS: time.max_step MS ms, "
                        "e.g. default-reduced@3.333; with /L: mesh.level L, e.g. fast-reduced/1)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args(argv)
    if args.runs < 3:
        p.error("--runs must be at least 3 (the figures are medians of >= 3 runs)")
    presets = [s.strip() for s in args.presets.split(",") if s.strip()]
    try:
        bad = [s for s in presets if split_preset(s)[0] not in PRESETS]
    except ValueError as e:
        p.error(str(e))
    if bad or not presets:
        p.error(f"unknown presets {bad}; choose from {sorted(PRESETS)}")

    cpus = pin_one_core()
    import fmpy
    import opensim as osim

    osim.Logger.removeFileSink()  # no opensim.log in the working directory
    osim.Logger.setLevelString("warn")  # the per-build info lines would land in the timing

    rows = read_inputs(args.inputs)
    ref_force = read_reference_force(args.inputs.with_name("MyoFEM_ref.csv"))
    load_start, uptime_start = os.getloadavg(), uptime()
    print(f"load before: {uptime_start}", file=sys.stderr)

    fmu = MyoFemFmu(args.fmu)
    models = [("OpenSim Millard2012", lambda: millard_run(osim, rows))]
    for preset in presets:
        models.append((f"MyoFEM FMU {preset}", lambda preset=preset: fmu.run(preset, rows)))
    results: dict[str, list[dict]] = {name: [] for name, _ in models}
    try:
        for name, run in models:
            print(f"warm-up: {name}", file=sys.stderr)
            run()
        for i in range(args.runs):
            for name, run in models:
                r = run()
                results[name].append(r)
                print(f"run {i + 1}/{args.runs}: {name}: {r['run_s']:.3f} s", file=sys.stderr)
    finally:
        fmu.close()
    load_end, uptime_end = os.getloadavg(), uptime()
    print(f"load after:  {uptime_end}", file=sys.stderr)

    simulated = N_STEPS * STEP
    summary = []
    for name, _ in models:
        runs = results[name]
        wall = statistics.median(r["run_s"] for r in runs)
        steps = statistics.median(r["steps_s"] for r in runs)
        force = runs[-1]["force"]
        summary.append({
            "model": name,
            "runs": len(runs),
            "wall_s": [r["run_s"] for r in runs],
            "steps_s": [r["steps_s"] for r in runs],
            "wall_median_s": wall,
            "steps_median_s": steps,
            "rtf": simulated / wall,
            "rtf_steps": simulated / steps,
            "force_peak_n": max(force),
            "force_n": force,
        })
    millard_wall = summary[0]["wall_median_s"]
    for s in summary:
        s["cost_vs_millard"] = s["wall_median_s"] / millard_wall

    # every run of a model gives the same trace; the default preset is the native reference run
    for name, _ in models:
        first = results[name][0]["force"]
        for r in results[name][1:]:
            if r["force"] != first:
                raise BenchFailure(f"{name}: runs differ in force")
    ref_check = None
    if ref_force is not None and "default" in presets:
        fem = results["MyoFEM FMU default"][0]["force"]
        n = min(len(fem), len(ref_force))
        scale = max(abs(x) for x in ref_force[:n])
        dev = max(abs(a - b) for a, b in zip(fem[:n], ref_force[:n])) / scale
        ref_check = {"file": shown(args.inputs.with_name("MyoFEM_ref.csv")), "points": n,
                     "max_relative_deviation": dev}
        if dev > REF_TOLERANCE:
            raise BenchFailure(f"MyoFEM default through the FMU is {dev:.2e} (relative) off "
                               f"MyoFEM_ref.csv: stale FMU or input file?")

    text = table(summary)
    print(text)
    footer = [
        "",
        f"gait-like cycle 1 s, {N_STEPS} steps of {STEP * 1e3:.0f} ms, inputs {args.inputs.name}; "
        f"median of {args.runs} runs after one warm-up each, interleaved",
        "wall_s/RT_x: whole run (Millard: model build + initSystem + equilibrium + steps; "
        "MyoFEM: fmi2Instantiate .. last fmi2DoStep); steps_s/RT_x_steps: the steps alone",
        f"Millard2012: gait2392 tib_ant (F0 {TA_F0_N:.0f} N, l_opt {TA_LOPT_M} m, l_s {TA_SLACK_M} m, "
        f"{TA_PENNATION_DEG:.0f} deg), activation dynamics off, RK-Merson {MILLARD_ACCURACY:g}, "
        "new integrator per step",
        f"CPUs {cpus}; load average before {load_start[0]:.2f} {load_start[1]:.2f} {load_start[2]:.2f}, "
        f"after {load_end[0]:.2f} {load_end[1]:.2f} {load_end[2]:.2f} (2-core machine shared with other jobs)",
        f"opensim {osim.__version__}, fmpy {fmpy.__version__}, Python {platform.python_version()}",
    ]
    if ref_check is not None:
        footer.append(f"FMU default vs native MyoFEM_ref.csv: {ref_check['max_relative_deviation']:.1e} "
                      "relative (max over the trace)")
    full = text + "\n" + "\n".join(footer) + "\n"
    print("\n".join(footer[1:]))

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "millard.txt").write_text(full)
    doc = {
        "scene": "gait-like cycle (src/scenes.rs gait_inputs), 1 s",
        "communication_step_s": STEP,
        "steps": N_STEPS,
        "inputs": shown(args.inputs),
        "runs": args.runs,
        "timing": "median of runs after one untimed warm-up per model, models interleaved; "
                  "wall_s = whole run, steps_s = the 100 steps; rtf = simulated time / wall time",
        "mapping": "identity: MyoFEM's ankle table is gait2392's tib_ant_r path length, so the "
                   "same ankle path gives the same MTU length and velocity in both models",
        "millard": {
            "opensim": osim.__version__,
            "muscle": "Millard2012EquilibriumMuscle",
            "max_isometric_force_n": TA_F0_N,
            "optimal_fiber_length_m": TA_LOPT_M,
            "tendon_slack_length_m": TA_SLACK_M,
            "pennation_at_optimal_deg": TA_PENNATION_DEG,
            "activation": "activation dynamics off: activation = control = input (minimum 0.01)",
            "mtu_length": f"slider joint, body {SLIDER_MASS_KG:g} kg, coordinate value and speed "
                          "set before each step",
            "integrator": f"RungeKuttaMerson, accuracy {MILLARD_ACCURACY:g}, new Manager per step",
            "max_path_error_m": max(r["path_error_m"] for r in results["OpenSim Millard2012"]),
            "max_activation_error": max(r["activation_error"] for r in results["OpenSim Millard2012"]),
        },
        "myofem": {
            "fmu": shown(args.fmu),
            "fmu_sha256": sha256(args.fmu),
            "fmpy": fmpy.__version__,
            "tolerance": FMU_TOLERANCE,
            "presets": presets,
            "reference_check": ref_check,
        },
        "machine": {
            "cpus_used": cpus,
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "load_average_start": list(load_start),
            "load_average_end": list(load_end),
            "uptime_start": uptime_start,
            "uptime_end": uptime_end,
        },
        "git_head": git_head(),
        "rows": summary,
    }
    (args.out / "millard.json").write_text(json.dumps(doc, indent=1) + "\n")
    # read back what was written
    back = json.loads((args.out / "millard.json").read_text())
    if [r["model"] for r in back["rows"]] != [s["model"] for s in summary]:
        raise BenchFailure("millard.json does not read back")
    print(f"wrote {args.out / 'millard.txt'} and {args.out / 'millard.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    from fmpy.fmi1 import FMICallException  # fmpy's own exception above fmi2Warning

    try:
        sys.exit(main())
    except (BenchFailure, FMICallException) as e:
        print(f"millard_bench: FAILED: {e}", file=sys.stderr)
        sys.exit(1)
