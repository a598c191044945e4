"""The reduced-order model through the packaged FMU (`model.order = reduced`), with fmpy.

It must give the full model's outputs on a gait-like cycle it was not trained on, at a
fraction of the factorisations; its FMU state must round-trip exactly; a basis that does
not match the configuration, a missing one and a corrupted one must each be refused with
an error that says what to do, and leave the instance usable.

Build first: cargo build --release && target/release/myofem fmu
"""

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

ROOT = Path(__file__).resolve().parents[2]
FMU = ROOT / "target" / "fmu" / "MyoFEM.fmu"
REDUCED = 2  # model.order item value
FIDELITY = {"fast": 1, "default": 2}


@pytest.fixture(scope="module")
def md():
    if not FMU.is_file():
        pytest.fail(f"{FMU} missing: run `cargo build --release && target/release/myofem fmu`")
    return read_model_description(str(FMU))


@pytest.fixture(scope="module")
def vr(md):
    return {v.name: v.valueReference for v in md.modelVariables}


def unzip(tmp_path):
    d = tmp_path / "MyoFEM"
    with zipfile.ZipFile(FMU) as z:
        z.extractall(d)
    return d


def gait_signal(stop, h=0.01):
    """A gait-like cycle (1 s): MTU length 306 ± 10 mm with its rate (inside the training
    envelope), and two activation bursts (swing and loading), both compartments driven."""
    t = np.arange(0.0, stop + 1e-9, h)
    length = 0.306 + 0.010 * np.sin(2 * np.pi * t)
    speed = 0.010 * 2 * np.pi * np.cos(2 * np.pi * t)
    burst = lambda c, w: np.where(np.abs(t - c) < w, 0.5 * (1 + np.cos(np.pi * (t - c) / w)), 0.0)
    act = np.clip(0.8 * burst(0.15, 0.12) + 0.5 * burst(0.65, 0.15), 0.0, 1.0)
    return np.array(
        list(zip(t, length, speed, act)),
        dtype=[("time", float), ("mtu.length", float), ("mtu.velocity", float), ("activation", float)],
    )


OUT = ["tendon.force", "fascicle.superficial.length", "fascicle.deep.pennation",
       "tendon.stiffness", "solver.factorizations"]


def run(md, vr, folder, fidelity, order, stop):
    """The gait signal through an FMU2Slave of `folder` (the inputs of row k set before the
    step from t_k, as simulate_fmu applies them): the outputs after initialisation and
    after every step, and the FMU's messages. (Not simulate_fmu with its `logger`
    argument: that leaves fmpy's logger proxy on a freed callback, and a later
    simulate_fmu in the same process that gets a message then crashes.)"""
    sig = gait_signal(stop)
    fmu = instance(md, folder, f"gait_{fidelity}_{order}")
    inputs = [vr["mtu.length"], vr["mtu.velocity"], vr["activation"]]
    reals, ints = [vr[n] for n in OUT[:-1]], [vr[OUT[-1]]]
    rows = []

    def record():
        rows.append(fmu.getReal(reals) + fmu.getInteger(ints))

    def set_row(k):
        fmu.setReal(inputs, [float(sig[n][k]) for n in ("mtu.length", "mtu.velocity", "activation")])

    fmu.setupExperiment(startTime=0.0)
    fmu.setInteger([vr["fidelity"], vr["model.order"]], [FIDELITY[fidelity], order])
    fmu.enterInitializationMode()
    set_row(0)
    fmu.exitInitializationMode()
    record()
    for k in range(len(sig) - 1):
        set_row(k)
        fmu.doStep(float(sig["time"][k]), 0.01)
        record()
    text = fmu.log.text()
    fmu.terminate()
    fmu.freeInstance()
    data = np.array(rows)
    out = {name: data[:, i] for i, name in enumerate(OUT)}
    out["time"] = sig["time"]
    return out, text


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return unzip(tmp_path_factory.mktemp("reduced"))


@pytest.mark.parametrize("fidelity,stop", [("fast", 1.0), ("default", 0.3)])
def test_reduced_model_gives_the_full_models_outputs_on_a_gait_cycle(md, vr, folder, fidelity, stop):
    """Held out (the cycle is not a training trajectory): force within 1 % of the full
    model's peak, fascicle length within 0.5 %, pennation within 0.3 degrees (a local
    angle: 0.16 deg measured on `fast`, well under the resolution of ultrasound pennation
    measurements), stiffness within 5 %, with under a fifth of the full model's
    factorisations."""
    full, _ = run(md, vr, folder, fidelity, 1, stop)
    red, text = run(md, vr, folder, fidelity, REDUCED, stop)
    assert red["time"][-1] == pytest.approx(stop)
    # Of the files trained for the preset's model, the one trained on its internal steps.
    shipped = {"fast": "fast.rom", "default": "default-3.3ms.rom"}[fidelity]
    assert f"reduced model from resources/rom/{shipped}" in text, text
    assert "full model takes over" not in text, text
    for name in OUT[:4]:
        assert np.all(np.isfinite(red[name])), name
    peak = np.max(np.abs(full["tendon.force"]))
    assert peak > 50.0, peak
    err = np.max(np.abs(red["tendon.force"] - full["tendon.force"])) / peak
    assert err < 0.01, err
    e = np.max(np.abs(red["fascicle.superficial.length"] / full["fascicle.superficial.length"] - 1))
    assert e < 0.005, e
    e = np.degrees(np.max(np.abs(red["fascicle.deep.pennation"] - full["fascicle.deep.pennation"])))
    assert e < 0.3, e
    k = np.max(np.abs(red["tendon.stiffness"] - full["tendon.stiffness"]) / full["tendon.stiffness"])
    assert k < 0.05, k
    assert red["solver.factorizations"].sum() < 0.2 * full["solver.factorizations"].sum()


class Log:
    def __init__(self):
        self.items = []
        self._fn = fmi2CallbackLoggerTYPE(
            lambda env, name, status, cat, msg: self.items.append((status, msg.decode()))
        )
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._fn

    def text(self):
        return "\n".join(m for _, m in self.items)


def instance(md, folder, name="ta"):
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(folder),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.log = Log()
    fmu.instantiate(callbacks=fmu.log.callbacks, loggingOn=True)
    return fmu


def initialise(fmu, vr, order=REDUCED, fidelity="fast", reals=None):
    fmu.setupExperiment(startTime=0.0)
    fmu.setInteger([vr["fidelity"], vr["model.order"]], [FIDELITY[fidelity], order])
    for k, v in (reals or {}).items():
        fmu.setReal([vr[k]], [v])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()


def steps(fmu, vr, t0, n):
    ys = []
    for i in range(n):
        t = t0 + 0.01 * i
        fmu.setReal([vr["mtu.length"], vr["mtu.velocity"], vr["activation"]],
                    [0.30 + 0.01 * np.sin(5 * t), 0.05 * np.cos(5 * t), 0.5 + 0.4 * np.sin(9 * t)])
        fmu.doStep(t, 0.01)
        ys.append(fmu.getReal([vr["tendon.force"], vr["fascicle.deep.length"]]))
    return ys


def test_reduced_fmu_state_round_trips_exactly(md, vr, tmp_path):
    folder = unzip(tmp_path)
    a = instance(md, folder)
    initialise(a, vr)
    assert "reduced model from resources/rom/fast.rom" in a.log.text()
    steps(a, vr, 0.0, 5)
    state = a.getFMUstate()
    blob = a.serializeFMUstate(state)
    reference = steps(a, vr, 0.05, 5)
    a.setFMUstate(state)
    assert steps(a, vr, 0.05, 5) == reference
    b = instance(md, folder, "other")
    initialise(b, vr)
    restored = b.deSerializeFMUstate(blob)
    b.setFMUstate(restored)
    assert steps(b, vr, 0.05, 5) == reference
    for f in (a, b):
        f.terminate()
        f.freeInstance()


def refused(md, vr, folder, reals=None):
    """Initialises the reduced model in `folder`: must fail; returns the log. The same
    instance then runs the full model after fmi2Reset."""
    fmu = instance(md, folder)
    with pytest.raises(FMICallException):
        initialise(fmu, vr, reals=reals)
    text = fmu.log.text()
    fmu.reset()
    initialise(fmu, vr, order=1)
    fmu.doStep(0.0, 0.01)
    assert np.isfinite(fmu.getReal([vr["tendon.force"]])[0])
    fmu.terminate()
    fmu.freeInstance()
    return text


def test_a_basis_for_another_model_is_refused_with_the_training_command(md, vr, tmp_path):
    text = refused(md, vr, unzip(tmp_path), reals={"material.mu_muscle": 0.02})
    assert "none of the trained reduced models" in text, text
    assert "model hash" in text and "train-rom" in text, text
    for name in ("fast.rom", "default.rom", "default-3.3ms.rom"):
        assert name in text, (name, text)


def test_a_missing_or_corrupted_basis_is_refused(md, vr, tmp_path):
    folder = unzip(tmp_path)
    rom = folder / "resources" / "rom"
    data = bytearray((rom / "fast.rom").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (rom / "fast.rom").write_bytes(bytes(data))
    text = refused(md, vr, folder)
    assert "fast.rom (unreadable" in text, text
    shutil.rmtree(rom)
    text = refused(md, vr, folder)
    assert "no trained reduced models" in text, text


@pytest.mark.parametrize("fidelity", ["default", "fast"])
def test_leaving_the_training_envelope_hands_over_to_the_full_model(md, vr, tmp_path, fidelity):
    """A shortening below the shortest trained MTU length (292.6 mm) while active: the
    reduced model hands the muscle to the full model with a Warning naming the length,
    and no step is discarded. The forces stay within 1 % of an instance on the full model
    up to the hand-over. The lifted state carries the reduced model's element volume
    errors (up to 4.6e-2 on `default`); the full model first moves it onto its volume
    constraints (`Muscle::project_lifted`: ten held Houbolt steps of 50 us), and the
    work of that is counted in the hand-over step's `solver.factorizations`. On `default`
    (Houbolt) the velocities are kept through it, and the forces stay within 0.5 % of the
    full instance's after the hand-over (measured 0.030 % on the shipped file, 0.049 % on
    the file before; 1.58 % without the projection) and 0.1 % from the third step after it
    on (measured 0.008 %), with at most 200 factorisations in the hand-over step (measured
    153 on the shipped file, 60 on the file before; 1053 without). On `fast`
    (quasi-static) the steps go on from the projected state directly: within 0.5 % after
    the hand-over (measured 0.100 %; 1.8 %, decaying over 50 ms, when the projected state
    was first solved statically at fv = 1) and 0.1 % from the third step on (measured
    0.035 %; 0.007 % on the 30 + 10 mode file before), with at most 200 factorisations
    (measured 41, 30 before; 797 through the static solves without the projection)."""
    folder = unzip(tmp_path)
    red, full = instance(md, folder, "reduced"), instance(md, folder, "full")
    start = {"mtu.length": 0.300}  # no length gap to blend out in the first step
    initialise(red, vr, fidelity=fidelity, reals=start)
    initialise(full, vr, order=1, fidelity=fidelity, reals=start)
    forces, facts = [], []
    for k in range(30):
        t = 0.01 * k
        for f in (red, full):
            # activation ramped to 0.5 over 50 ms (a jump is a harder test of the reduced
            # model itself: docs/rom/README.md), then held
            f.setReal([vr["mtu.length"], vr["mtu.velocity"], vr["activation"]],
                      [0.300 - 0.05 * t, -0.05, min(0.5, 10.0 * (t + 0.01))])
            f.doStep(t, 0.01)
        forces.append([f.getReal([vr["tendon.force"]])[0] for f in (red, full)])
        facts.append(red.getInteger([vr["solver.factorizations"]])[0])
    warnings = [m for s, m in red.log.items if s == 1]
    assert any("full model takes over" in m and "mtu.length" in m for m in warnings), red.log.text()
    f = np.array(forces)
    gap = np.abs(f[:, 0] - f[:, 1]) / np.max(np.abs(f[:, 1]))
    handed = 15  # the first step starting below 292.6 mm
    # The figures the docs quote (`pytest ... -k leaving -s` prints them).
    print(f"\n{fidelity}: before the hand-over {100 * np.max(gap[:handed]):.3f} %, from it "
          f"{100 * np.max(gap[handed:]):.3f} %, from the third step after it "
          f"{100 * np.max(gap[handed + 3:]):.3f} % (of the full run's peak); "
          f"{facts[handed]} factorisations in the hand-over step")
    assert np.max(gap[:handed]) < 0.01, gap
    assert 0 < facts[handed] < 200, facts
    assert np.max(gap[handed:]) < 0.005, gap
    assert np.max(gap[handed + 3:]) < 0.001, gap
    for x in (red, full):
        x.terminate()
        x.freeInstance()


@pytest.mark.parametrize("fidelity", ["fast", "default"])
def test_the_guard_hands_over_when_the_full_residual_is_above_its_limit(md, vr, tmp_path, fidelity):
    """`solver.reduced_residual_limit` (N, default 200): every 0.1 s of simulated time the
    FMU evaluates the full model's residual at the reduced state and, above the limit,
    hands the muscle to the full model with a Warning naming the residual and the limit.
    The shipped models stay far below the default (at most 30 N on the gait cycle and on
    held-out trajectories, examples/rom_indicator.rs), so at the default nothing is
    handed over; at 1e-6 N the first check, on the initial equilibrium, hands over, and
    the forces then stay within 0.5 % of an instance on the full model. A negative limit
    is refused."""
    folder = unzip(tmp_path)
    var = next(v for v in md.modelVariables if v.name == "solver.reduced_residual_limit")
    assert float(var.start) == 200.0 and var.unit == "N", (var.start, var.unit)
    probe = instance(md, folder, "probe")
    with pytest.raises(FMICallException):
        probe.setReal([vr["solver.reduced_residual_limit"]], [-1.0])
    assert "solver.reduced_residual_limit" in probe.log.text(), probe.log.text()
    probe.freeInstance()
    start = {"mtu.length": 0.300}
    runs = {}
    for name, order, reals in (("default limit", REDUCED, start),
                               ("tiny limit", REDUCED, {**start, "solver.reduced_residual_limit": 1e-6}),
                               ("full", 1, start)):
        f = instance(md, folder, name)
        initialise(f, vr, order=order, fidelity=fidelity, reals=reals)
        limit = reals.get("solver.reduced_residual_limit", 200.0)
        assert f.getReal([vr["solver.reduced_residual_limit"]]) == [limit]
        forces = []
        for k in range(25):
            t = 0.01 * k
            f.setReal([vr["mtu.length"], vr["mtu.velocity"], vr["activation"]],
                      [0.300 + 0.01 * np.sin(4 * t), 0.04 * np.cos(4 * t), min(0.5, 10.0 * (t + 0.01))])
            f.doStep(t, 0.01)
            forces.append(f.getReal([vr["tendon.force"]])[0])
        runs[name] = (np.array(forces), [m for s, m in f.log.items if s == 1])
        f.terminate()
        f.freeInstance()
    assert not runs["default limit"][1], runs["default limit"][1]
    warnings = runs["tiny limit"][1]
    assert len(warnings) == 1, warnings
    assert "t = 0 s" in warnings[0] and "reduced_residual_limit = 0.000001 N" in warnings[0], warnings
    full = runs["full"][0]
    gap = np.max(np.abs(runs["tiny limit"][0] - full)) / np.max(np.abs(full))
    assert gap < 0.005, gap
