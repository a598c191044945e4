"""Master algorithm of the closed-loop ankle scene over fmpy.fmi2.FMU2Slave instances.

Components: ``muscle`` (MyoFEM.fmu), ``foot`` (AnkleFoot.fmu), ``pattern`` (GaitPattern.fmu),
coupled as in build_fmus.CONNECTIONS.  One macro step [t, t+h]:

* ``scheme="gauss-seidel"`` (default): the foot steps first with the muscle's force F(t)
  (and, with ``use_stiffness``, its stiffness k(t) for the linearised correction
  F(θ) = F(t) + k(t)·(L(θ) − L(t)) inside the step); the muscle then steps with
  mtu.length = L(t) and mtu.velocity = (L(t+h) − L(t))/h, so its tendon end follows the
  foot's length exactly at both ends of the step; the pattern steps independently.
* ``scheme="jacobi"``: all three step in parallel on the values at t (the muscle gets
  mtu.velocity = dL/dθ·θ̇ at t, so its length at t+h is extrapolated, not the foot's).
  This is what fmpy.ssp.simulate_ssp does.
  In both, activation is the pattern's value at t, held over the step.

Rollback: before each attempt the master takes fmi2GetFMUstate of all three FMUs.
fmpy 0.3.32's FMU2Slave.doStep raises fmpy.fmi1.FMICallException for any status above
fmi2Warning, with the status in ``.status`` (2 = fmi2Discard, 3 = fmi2Error).  On
fmi2Discard from any FMU the master restores all three states (fmi2SetFMUstate), halves
the step and retries (at most ``max_halvings`` times); the rest of the macro step is then
covered with the reduced step, the next macro step starts again at ``h``.  fmi2Error is
not retried (it means bad input, e.g. an mtu.length outside MyoFEM's range after the
loop diverged) and is raised as CouplingError.

Stiffness option (``use_stiffness``): MyoFEM's tendon.stiffness (dF/dL_MT of its converged
state) is passed to the foot as k_ta, so the foot integrates the muscle force as a
function of its own angle over the step instead of a constant (zero-order hold).  This is
the linearisation of the muscle's response, an implicit treatment of the stiff part of
the interface: without it the explicit coupling sees the spring k·r² only through a
one-step delay and goes unstable once h exceeds ~2/ω with ω = sqrt(k r²/I).

Extrapolation option (``extrapolate``, needs ``use_stiffness``): the part of the force
change over the last accepted step that the length change does not explain,
Ḟ = (F_n − F_{n−1} − k_{n−1}(L_n − L_{n−1}))/h, mostly activation-driven, is passed as
dF_ta and the foot uses F(τ, θ) = F_n + Ḟ·(τ − t_n) + k_n·(L(θ) − L_n) over the step.
"""

import math
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
import gait_lib as gl  # noqa: E402

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
MYOFEM = ROOT / "target" / "fmu" / "MyoFEM.fmu"
OUT = ROOT / "target" / "gait"


class CouplingError(RuntimeError):
    pass


# PythonFMU 0.7.0's export library, loaded into a Python process (as fmpy does), frees its
# interpreter state twice when that process exits: its library destructor resets a static
# that the C++ runtime has already destroyed (valgrind: an invalid read in
# `finalizePythonInterpreter` of a block freed during `exit`). After everything has run,
# glibc then sometimes aborts the process ("corrupted double-linked list", exit 134).
# MyoFEM.fmu is not involved (valgrind is clean on it alone). A process that has loaded
# such an FMU ends through `exit_skipping_library_teardown`.
pythonfmu_loaded = False


def exit_skipping_library_teardown(status=0):
    """Flushes Python's streams and ends the process without running the exit handlers of
    loaded libraries (see `pythonfmu_loaded`); a plain `sys.exit` when none was loaded."""
    if not pythonfmu_loaded:
        sys.exit(status)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


class Component:
    """One FMU2Slave instance with name-based access."""

    def __init__(self, fmu_path, name, params=None, start_time=0.0, stop_time=None):
        global pythonfmu_loaded
        self.name = name
        self.md = read_model_description(str(fmu_path), validate=False)
        if (self.md.generationTool or "").startswith("PythonFMU"):
            pythonfmu_loaded = True
        self.unzip = extract(str(fmu_path), unzipdir=tempfile.mkdtemp(prefix=f"gait_{name}_"))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        # fmpy's default callbacks, with a logger that also keeps the Warnings (e.g.
        # MyoFEM's reduced model handing over to the full one).
        self._warnings = []

        def log(env, instance, status, category, message):
            if status == 1:  # fmi2Warning
                self._warnings.append(message.decode("utf-8", errors="replace"))
            if status > 0:
                defaultCallbacks.logger(env, instance, status, category, message)

        self._logger = fmi2CallbackLoggerTYPE(log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self._callbacks.freeMemory = defaultCallbacks.freeMemory
        self._callbacks.stepFinished = defaultCallbacks.stepFinished
        # Warnings only where the FMU has that category (MyoFEM): every other message
        # stays as it was (Discard and worse, through fmpy's logger).
        warn = "logStatusWarning" in {c.name for c in self.md.logCategories}
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=warn)
        if warn:
            self.fmu.setDebugLogging(True, ["logStatusWarning"])
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        for k, v in (params or {}).items():
            self.set(k, v)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def warnings(self):
        """The fmi2Warning messages the FMU has logged so far."""
        return list(self._warnings)

    def set(self, name, value):
        v = self.vars[name]
        try:
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            else:
                self.fmu.setInteger([v.valueReference], [int(value)])
        except FMICallException as e:  # e.g. mtu.length out of range once the loop diverged
            raise CouplingError(f"{self.name}: setting {name} = {value} failed ({e})") from e

    def get(self, name):
        v = self.vars[name]
        if v.type == "Real":
            return self.fmu.getReal([v.valueReference])[0]
        return self.fmu.getInteger([v.valueReference])[0]

    def step(self, t, h):
        """fmi2DoStep; returns the fmi2Status (raises only for fmi2Fatal/Pending)."""
        try:
            self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            return OK
        except FMICallException as e:
            if e.status in (DISCARD, ERROR):
                return e.status
            raise

    def close(self):
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()
        shutil.rmtree(self.unzip, ignore_errors=True)


MUSCLE_OUT = ("tendon.force", "tendon.stiffness", "fascicle.superficial.length",
              "fascicle.deep.length", "fascicle.superficial.pennation",
              "fascicle.deep.pennation", "solver.iterations")
FOOT_OUT = ("theta", "omega", "alpha", "mtu_length", "mtu_velocity", "M_ta", "M_grav",
            "M_joint", "M_ext", "F_used")


@dataclass
class Result:
    rows: list = field(default_factory=list)  # dicts, one per accepted (sub-)step end
    rollbacks: list = field(default_factory=list)  # (t, h that was discarded)

    def column(self, key):
        return [r[key] for r in self.rows]


def helper_paths(out=OUT):
    return Path(out) / "AnkleFoot.fmu", Path(out) / "GaitPattern.fmu"


def make_scene(level=0, theta0=0.0, muscle_params=None, out=OUT, stop_time=None):
    foot_fmu, pattern_fmu = helper_paths(out)
    for p in (MYOFEM, foot_fmu, pattern_fmu):
        if not p.is_file():
            raise FileNotFoundError(f"{p} missing: build MyoFEM (cargo build --release && "
                                    "target/release/myofem fmu) and run examples/gait/build_fmus.py")
    params = {"mesh.level": level, "mtu.length": gl.mtu_length(theta0)[0]}
    params.update(muscle_params or {})
    return {
        "muscle": Component(MYOFEM, "muscle", params, stop_time=stop_time),
        "foot": Component(foot_fmu, "foot", {"theta0": theta0}, stop_time=stop_time),
        "pattern": Component(pattern_fmu, "pattern", stop_time=stop_time),
    }


def snapshot(c, t):
    m, f, p = c["muscle"], c["foot"], c["pattern"]
    row = {"t": t}
    for k in MUSCLE_OUT:
        row[k] = m.get(k)
    for k in FOOT_OUT:
        row[k] = f.get(k)
    row["activation"] = p.get("activation")
    row["phase"] = p.get("phase")
    return row


def run(t_end, h, level=0, scheme="gauss-seidel", use_stiffness=True, theta0=0.0,
        muscle_params=None, max_halvings=8, out=OUT, components=None, extrapolate=False):
    """Runs the scene from 0 to t_end with macro step h; returns a Result."""
    c = components or make_scene(level, theta0, muscle_params, out, stop_time=t_end)
    res = Result()
    try:
        _loop(c, res, t_end, h, scheme, use_stiffness, max_halvings, extrapolate)
    finally:
        if components is None:
            for comp in c.values():
                comp.close()
    return res


def _loop(c, res, t_end, h_macro, scheme, use_stiffness, max_halvings, extrapolate=False):
    """Macro steps of exactly h_macro (time accumulated as t += h, like fmpy's simulate_ssp);
    a discarded step is retried with h/2, h/4, … and the rest of the macro step covered
    with that reduced step."""
    m, f, p = c["muscle"], c["foot"], c["pattern"]
    t = 0.0
    res.rows.append(snapshot(c, t))
    for _ in range(int(round(t_end / h_macro))):
        remaining, h, halvings = h_macro, h_macro, 0
        while remaining > 0.0:
            if h >= remaining * (1.0 - 1e-9):
                h = remaining
            states = {k: comp.fmu.getFMUstate() for k, comp in c.items()}
            rate = _force_rate(res.rows) if extrapolate else 0.0
            status = _attempt(m, f, p, t, h, scheme, use_stiffness, rate)
            if status == OK:
                for k, comp in c.items():
                    comp.fmu.freeFMUstate(states[k])
                t += h
                remaining = 0.0 if h == remaining else remaining - h
                res.rows.append(snapshot(c, t))
                continue
            for k, comp in c.items():
                comp.fmu.setFMUstate(states[k])
                comp.fmu.freeFMUstate(states[k])
            if status == ERROR:
                raise CouplingError(f"fmi2Error at t = {t:.6g} s, h = {h:.3g} s")
            res.rollbacks.append((t, h))
            halvings += 1
            if halvings > max_halvings:
                raise CouplingError(f"step still discarded after {max_halvings} halvings at t = {t}")
            h *= 0.5


def _force_rate(rows):
    """Rate of the muscle force not explained by its length change over the last accepted
    step: (F_n − F_{n−1} − k_{n−1}(L_n − L_{n−1}))/h (0 before the second point)."""
    if len(rows) < 2:
        return 0.0
    a, b = rows[-2], rows[-1]
    return ((b["tendon.force"] - a["tendon.force"]
             - a["tendon.stiffness"] * (b["mtu_length"] - a["mtu_length"])) / (b["t"] - a["t"]))


def _attempt(m, f, p, t, h, scheme, use_stiffness, rate=0.0):
    force, stiff = m.get("tendon.force"), m.get("tendon.stiffness")
    act = p.get("activation")
    l0, v0 = f.get("mtu_length"), f.get("mtu_velocity")
    f.set("F_ta", force)
    f.set("k_ta", stiff if use_stiffness else 0.0)
    f.set("dF_ta", rate)
    status = f.step(t, h)
    if status != OK:
        return status
    if scheme == "gauss-seidel":
        v = (f.get("mtu_length") - l0) / h
    elif scheme == "jacobi":
        v = v0
    else:
        raise ValueError(scheme)
    for k, val in (("mtu.length", l0), ("mtu.velocity", v), ("activation", act)):
        m.set(k, val)
    status = m.step(t, h)
    if status != OK:
        return status
    return p.step(t, h)


def angle_error(res, ref):
    """Largest |θ − θ_ref| (rad) at the result's macro points (ref on a finer grid)."""
    ref_t, ref_th = ref.column("t"), ref.column("theta")
    err = 0.0
    for r in res.rows:
        j = min(range(len(ref_t)), key=lambda k: abs(ref_t[k] - r["t"]))
        if abs(ref_t[j] - r["t"]) < 1e-9:
            err = max(err, abs(r["theta"] - ref_th[j]))
    return err
