"""Host-side tests of target/fmu/MyoFEM.fmu with fmpy and fmu-manipulation-toolbox.

Build first: cargo build --release && target/release/myofem fmu (or `cargo run --release -- fmu`).
The assertions concern the FMI contract (statuses, states, logging, resources), not the
muscle's numbers, which are tested with the model itself.
"""

import json
import math
import shutil
import statistics
import subprocess
import sys
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2LastSuccessfulTime,
    fmi2Terminated,
)

ROOT = Path(__file__).resolve().parents[2]
FMU = ROOT / "target" / "fmu" / "MyoFEM.fmu"
BIN = Path(sys.executable).parent

DISCARD, ERROR = 2, 3


@pytest.fixture(scope="session", autouse=True)
def fmu_file():
    if not FMU.is_file():
        pytest.fail(f"{FMU} missing: run `cargo build --release && target/release/myofem fmu`")
    return FMU


@pytest.fixture(scope="session")
def md(fmu_file):
    return read_model_description(str(fmu_file))


@pytest.fixture(scope="session")
def vr(md):
    return {v.name: v.valueReference for v in md.modelVariables}


@pytest.fixture(scope="session")
def unzipped(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmu") / "MyoFEM unzipped"
    with zipfile.ZipFile(FMU) as z:
        z.extractall(d)
    return d


class Messages:
    """A logger callback that keeps what the FMU says (one per instance)."""

    def __init__(self):
        self.items = []
        self._fn = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._fn

    def _log(self, env, name, status, category, message):
        self.items.append((status, category.decode(), message.decode().replace("%%", "%")))

    def text(self):
        return "\n".join(m for _, _, m in self.items)

    def clear(self):
        self.items.clear()


def slave(md, unzip_dir, name="ta", logging=True):
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=str(unzip_dir),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    log = Messages()
    fmu.instantiate(callbacks=log.callbacks, loggingOn=logging)
    fmu.log = log
    return fmu


def start(fmu, stop=10.0):
    fmu.setupExperiment(startTime=0.0, stopTime=stop)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()


def outputs(fmu, md):
    reals = [u.variable.valueReference for u in md.outputs if u.variable.type == "Real"]
    ints = [u.variable.valueReference for u in md.outputs if u.variable.type == "Integer"]
    return fmu.getReal(reals) + fmu.getInteger(ints)


def drive(fmu, vr, t0, n, h=0.01):
    """A few steps with moving inputs; returns outputs after each step."""
    ys = []
    t = t0
    for _ in range(n):
        fmu.setReal(
            [vr["activation"], vr["mtu.length"], vr["mtu.velocity"]],
            [0.5 + 0.5 * math.sin(7 * t), 0.29 + 0.01 * math.sin(3 * t), 0.03 * math.cos(3 * t)],
        )
        fmu.doStep(t, h)
        t += h
        ys.append(outputs(fmu, fmu.md))
    return ys, t


def test_fmpy_validate_finds_no_problems():
    r = subprocess.run([str(BIN / "fmpy"), "validate", str(FMU)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_fmutool_check_passes():
    r = subprocess.run(
        [str(BIN / "fmutool"), "-input", str(FMU), "-check"], capture_output=True, text=True
    )
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert "compliant with FMI-2.0" in out, out
    assert "ERROR" not in out, out


def test_model_description(md):
    cs = md.coSimulation
    assert md.fmiVersion == "2.0" and md.modelName == "MyoFEM"
    assert cs.modelIdentifier == "MyoFEM"
    assert cs.canHandleVariableCommunicationStepSize
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert not cs.canBeInstantiatedOnlyOncePerProcess
    names = {v.name for v in md.modelVariables}
    for n in [
        "mtu.length", "mtu.velocity", "activation", "compartment.superficial.drive",
        "compartment.deep.drive", "tendon.force", "fascicle.superficial.length",
        "fascicle.deep.length", "fascicle.superficial.pennation", "fascicle.deep.pennation",
        "tendon.stiffness", "solver.iterations", "solver.factorizations", "volume.error",
        "fidelity", "mesh.level", "solver.method", "integrator", "material.mu_muscle",
        "time.max_step",
    ]:
        assert n in names, n
    pen = next(v for v in md.modelVariables if v.name == "fascicle.deep.pennation")
    assert pen.unit == "rad" and pen.displayUnit == "deg"
    with zipfile.ZipFile(FMU) as z:
        listing = z.namelist()
    assert "binaries/linux64/MyoFEM.so" in listing
    assert "resources/default_config.json" in listing


def test_simulate_fmu_with_an_input_signal(md):
    t = np.linspace(0.0, 0.5, 51)
    signal = np.array(
        list(zip(t, 0.29 + 0.005 * np.sin(6 * t), 0.03 * np.cos(6 * t), np.clip(2 * t, 0, 1))),
        dtype=[("time", float), ("mtu.length", float), ("mtu.velocity", float), ("activation", float)],
    )
    res = simulate_fmu(
        str(FMU),
        stop_time=0.5,
        output_interval=0.01,
        input=signal,
        start_values={"mesh.level": 1, "solver.method": 1},
        output=[v.variable.name for v in md.outputs],
    )
    assert len(res) >= 50
    for name in res.dtype.names:
        assert np.all(np.isfinite(res[name])), name
    # The inputs change in every communication step, so each step iterates at least once;
    # full Newton factorises at every iteration (plus the predictor's).
    its, facs = res["solver.iterations"][1:], res["solver.factorizations"][1:]
    assert np.all(its >= 1), its
    assert np.all(facs >= its), (facs, its)


def test_fidelity_start_value_selects_a_preset(md):
    var = next(v for v in md.modelVariables if v.name == "fidelity")
    assert (var.type, var.causality, var.variability) == ("Enumeration", "parameter", "fixed")
    items = {i.name: int(i.value) for i in var.declaredType.items}
    assert items == {"fast": 1, "default": 2, "reference": 3}
    assert int(var.start) == items["default"]
    t = np.linspace(0.0, 0.1, 11)
    signal = np.array(
        [(x, 0.30, 0.0, 0.5) for x in t],
        dtype=[("time", float), ("mtu.length", float), ("mtu.velocity", float), ("activation", float)],
    )
    recorded = ["tendon.force", "mesh.level", "integrator", "time.max_step"]

    def run(**start_values):
        # fmpy sets an Enumeration start value with fmi2SetInteger (its item value).
        return simulate_fmu(
            str(FMU), stop_time=0.1, output_interval=0.01, input=signal,
            start_values=start_values, output=recorded,
        )

    fast = run(fidelity=items["fast"])
    default = run(fidelity=items["default"])
    assert list(fast["mesh.level"]) == [0] * len(fast)
    assert list(fast["integrator"]) == [2] * len(fast)  # quasistatic
    assert np.all(fast["time.max_step"] == 0.01)
    assert list(default["mesh.level"]) == [1] * len(default)
    assert list(default["integrator"]) == [1] * len(default)  # houbolt
    assert np.all(default["time.max_step"] == pytest.approx(1.0 / 300.0))
    for res in (fast, default):
        assert np.all(np.isfinite(res["tendon.force"]))
        assert res["tendon.force"][-1] > 0.0
    gap = np.max(np.abs(fast["tendon.force"] - default["tendon.force"]))
    assert gap > 1e-3 * np.max(np.abs(default["tendon.force"])), gap
    # A parameter given next to the preset overrides it (fmpy sets fidelity first).
    mixed = run(fidelity=items["fast"], **{"mesh.level": 1})
    assert list(mixed["mesh.level"]) == [1] * len(mixed)
    assert list(mixed["integrator"]) == [2] * len(mixed)
    with pytest.raises(FMICallException):
        run(fidelity=4)


def test_fmu_state_round_trip_is_exact(md, vr, unzipped):
    fmu = slave(md, unzipped)
    fmu.md = md
    start(fmu)
    _, t = drive(fmu, vr, 0.0, 5)
    state = fmu.getFMUstate()
    reference, _ = drive(fmu, vr, t, 5)
    fmu.setFMUstate(state)
    assert drive(fmu, vr, t, 5)[0] == reference

    blob = fmu.serializeFMUstate(state)
    fmu.freeFMUstate(state)
    other = slave(md, unzipped, "other")
    other.md = md
    restored = other.deSerializeFMUstate(blob)
    assert other.serializeFMUstate(restored) == blob
    other.setFMUstate(restored)
    assert drive(other, vr, t, 5)[0] == reference

    bad = bytearray(blob)
    bad[len(bad) // 2] ^= 0xFF
    with pytest.raises(FMICallException) as e:
        other.deSerializeFMUstate(bytes(bad))
    assert e.value.status == ERROR
    assert "checksum" in other.log.text()
    with pytest.raises(FMICallException):
        other.deSerializeFMUstate(blob[:-9])
    other.freeFMUstate(restored)
    for f in (fmu, other):
        f.terminate()
        f.freeInstance()


@pytest.mark.parametrize(
    "name,value",
    [
        ("activation", 1.5),
        ("activation", -0.1),
        ("activation", float("nan")),
        ("mtu.length", float("nan")),
        ("mtu.length", float("inf")),
        ("mtu.length", 10.0),
        ("mtu.velocity", float("nan")),
        ("compartment.superficial.drive", 2.0),
    ],
)
def test_bad_input_is_an_error_and_the_instance_continues(md, vr, unzipped, name, value):
    fmu = slave(md, unzipped, logging=False)
    fmu.md = md
    start(fmu)
    _, t = drive(fmu, vr, 0.0, 3)
    state = fmu.getFMUstate()
    before = fmu.getReal([vr[name]])
    fmu.log.clear()
    with pytest.raises(FMICallException) as e:
        fmu.setReal([vr[name]], [value])
    assert e.value.status == ERROR
    assert name in fmu.log.text(), fmu.log.text()
    assert fmu.getReal([vr[name]]) == before
    fmu.setFMUstate(state)
    ys, _ = drive(fmu, vr, t, 3)
    assert all(math.isfinite(y) for y in ys[-1])
    fmu.freeFMUstate(state)
    fmu.terminate()
    fmu.freeInstance()


def test_discarded_step_keeps_the_state_and_reports_the_last_good_time(md, vr, unzipped):
    """Provokes non-convergence (one iteration, no cut-backs, a big jump in one long step)."""
    fmu = slave(md, unzipped)
    fmu.md = md
    fmu.setInteger([vr["solver.max_iterations"], vr["solver.max_cutbacks"]], [1, 0])
    start(fmu, stop=100.0)
    t = 0.0  # (ordinary steps would not converge in one iteration either)
    good = fmu.getFMUstate()
    before = outputs(fmu, md)
    fmu.setReal([vr["mtu.length"], vr["mtu.velocity"], vr["activation"]], [0.34, 4.0, 1.0])
    try:
        fmu.doStep(t, 50.0)
    except FMICallException as e:
        assert e.status == DISCARD
        assert fmu.getBooleanStatus(fmi2Terminated) is True
        assert fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(t)
        assert outputs(fmu, md) == before
        assert "did not converge" in fmu.log.text()
        fmu.setFMUstate(good)
        assert fmu.getBooleanStatus(fmi2Terminated) is False
        fmu.freeFMUstate(good)
        fmu.terminate()
        fmu.freeInstance()
        return
    fmu.freeFMUstate(good)
    fmu.terminate()
    fmu.freeInstance()
    pytest.skip("the model converged on the provocation, so no discard could be observed")


def test_illegal_call_sequence_is_an_error(md, vr, unzipped):
    fmu = slave(md, unzipped)
    with pytest.raises(FMICallException):
        fmu.doStep(0.0, 0.01)
    assert "illegal call sequence" in fmu.log.text()
    start(fmu)
    with pytest.raises(FMICallException):
        fmu.setInteger([vr["mesh.level"]], [2])
    assert "fixed parameter" in fmu.log.text()
    fmu.doStep(0.0, 0.01)
    fmu.terminate()
    fmu.freeInstance()


def test_percent_encoded_resource_path_with_a_space(md, unzipped):
    assert " " in str(unzipped)
    fmu = slave(md, unzipped)
    expected = f"resource location: {unzipped / 'resources'}"
    assert expected in fmu.log.text(), fmu.log.text()
    assert "not a directory" not in fmu.log.text()
    start(fmu)
    fmu.doStep(0.0, 0.01)
    fmu.terminate()
    fmu.freeInstance()


def test_simulate_from_a_folder_with_a_space(md, tmp_path):
    d = tmp_path / "my models"
    d.mkdir()
    copy = d / "MyoFEM copy.fmu"
    shutil.copy(FMU, copy)
    res = simulate_fmu(str(copy), stop_time=0.05, output_interval=0.01)
    assert np.all(np.isfinite(res["tendon.force"]))


def test_reset_reuses_the_instance(md, vr, unzipped):
    fmu = slave(md, unzipped)
    fmu.md = md
    runs = []
    for mu in [0.015, 0.03, 0.015]:
        fmu.reset()
        fmu.setReal([vr["material.mu_muscle"]], [mu])
        start(fmu)
        runs.append(drive(fmu, vr, 0.0, 5)[0])
        fmu.terminate()
    assert runs[0] == runs[2]
    fmu.reset()
    fmu.enterInitializationMode()
    assert fmu.getReal([vr["material.mu_muscle"]]) == [0.015]
    fmu.freeInstance()


def test_instances_in_parallel_threads_agree(md, vr, unzipped):
    results = [None] * 4
    errors = []

    def work(i):
        try:
            fmu = slave(md, unzipped, f"ta{i}", logging=False)
            fmu.md = md
            start(fmu)
            results[i] = drive(fmu, vr, 0.0, 100)[0]
            fmu.terminate()
            fmu.fmi2FreeInstance(fmu.component)
        except Exception as e:  # reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors, errors
    assert all(r == results[0] for r in results[1:])


def rss_kb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def test_instantiate_free_cycles_do_not_leak(md, unzipped):
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=str(unzipped),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="cycle",
    )
    log = Messages()

    def cycle(n):
        for i in range(n):
            fmu.instantiate(callbacks=log.callbacks)
            if i % 50 == 0:
                start(fmu)
                fmu.doStep(0.0, 0.01)
                s = fmu.getFMUstate()
                fmu.serializeFMUstate(s)
                fmu.freeFMUstate(s)
            fmu.fmi2FreeInstance(fmu.component)

    cycle(200)
    # A leak grows the resident set in every round; the allocator's arenas (one per
    # compute thread, reused once they exist) can grow it once, by how much depends on
    # what ran before in this process (9.9 MB once in a full run). So the test takes the
    # smallest growth of three rounds: a leak of 2 kB per cycle still fails it.
    grown = []
    for _ in range(3):
        before = rss_kb()
        cycle(2000)
        grown.append(rss_kb() - before)
        if grown[-1] < 4096:
            break
    assert min(grown) < 4096, f"RSS grew by {grown} kB in rounds of 2000 cycles"
    fmu.freeLibrary()



UNLOAD_SCRIPT = r"""
import json, sys
from fmpy import simulate_fmu
def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
rss_kb, mapped = [], []
for i in range(int(sys.argv[2])):
    simulate_fmu(sys.argv[1], stop_time=0.03, output_interval=0.01)
    rss_kb.append(rss())
    mapped.append(sum(1 for l in open("/proc/self/maps") if "MyoFEM.so" in l))
print(json.dumps({"rss_kb": rss_kb, "mapped": mapped}))
"""


def test_the_library_unloads_after_every_simulate_fmu(tmp_path):
    """30 runs in one fresh process: no copy of the binary stays mapped, RSS stays flat."""
    script = tmp_path / "unload.py"
    script.write_text(UNLOAD_SCRIPT)
    r = subprocess.run([sys.executable, str(script), str(FMU), "30"], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["mapped"] == [0] * 30, out["mapped"]
    # RSS sampled between runs jitters by a few MiB both ways: the interpreter's own
    # allocations raise single samples, and single ones drop (one sample of 37 MiB among
    # 45-46 MiB ones, at run 2 or 3, reproducibly; most likely the kernel reclaiming
    # pages: kdamond runs on these machines). So the median of the last ten runs against
    # that of runs 2-11, which neither kind of single sample moves. The old behaviour kept
    # ~2.2 MiB per run (64 MiB over 29 runs); the present one grows by about 0.65 MiB
    # over them.
    rss = out["rss_kb"]
    grown_kb = statistics.median(rss[-10:]) - statistics.median(rss[1:11])
    assert grown_kb < 4 * 1024, out["rss_kb"]


def test_cross_check_reference_results_validate():
    from fmpy.util import read_csv, read_ref_opt_file, validate_result
    d = FMU.parent
    opts = read_ref_opt_file(str(d / "MyoFEM_ref.opt"))
    assert opts == {"StartTime": 0.0, "StopTime": 1.0, "StepSize": 0.01, "RelTol": 1e-4}
    ref = read_csv(str(d / "MyoFEM_ref.csv"))
    inputs = read_csv(str(d / "MyoFEM_in.csv"))
    assert inputs.dtype.names == ("time", "mtu.length", "mtu.velocity", "activation")
    assert len(ref) == len(inputs) == 101
    res = simulate_fmu(str(FMU), start_time=opts["StartTime"], stop_time=opts["StopTime"],
                       output_interval=opts["StepSize"], relative_tolerance=opts["RelTol"],
                       input=inputs, output=list(ref.dtype.names[1:]))
    assert validate_result(res, ref) == 0
    # and closer than the band: the FMU is the model run natively
    f, g = res["tendon.force"], ref["tendon.force"]
    assert np.max(np.abs(f - g)) <= 1e-6 * np.max(np.abs(g))
    # the check can fail: a shifted reference does not validate
    bad = ref.copy()
    bad["tendon.force"] = bad["tendon.force"] * 1.3 + 20.0
    assert validate_result(res, bad) > 0


def test_description_metadata_structure_and_documentation(md, unzipped):
    assert md.author and md.version and md.license == "MIT" and md.copyright
    assert md.generationDateAndTime
    assert md.defaultExperiment.tolerance == "0.0001" or float(md.defaultExperiment.tolerance) == 1e-4
    cs = md.coSimulation
    assert cs.canInterpolateInputs and int(cs.maxOutputDerivativeOrder) == 1
    assert md.outputs and all(u.dependencies == [] for u in md.outputs)
    html = (unzipped / "documentation" / "index.html").read_text()
    for v in md.modelVariables:
        assert f"<code>{v.name}</code>" in html, v.name
    for preset in ("fast", "default", "reference"):
        assert f"<code>{preset}</code>" in html


def test_input_derivatives_and_the_force_derivative_through_fmpy(md, vr, unzipped):
    """The slope of mtu.length given by fmi2SetRealInputDerivatives moves the tendon end as
    the mtu.velocity input does (bit for bit); d(tendon.force)/dt is the change of the force
    over the step. (fmpy 0.3.32's own set_input_derivatives=True only works for FMUs with
    nine continuous inputs: its buffer has nine entries.)"""
    a, b = slave(md, unzipped, "a", False), slave(md, unzipped, "b", False)
    for f in (a, b):
        start(f)
    t, h, v = 0.0, 0.01, 0.1
    for k in range(8):
        length = 0.30 + v * t
        for f in (a, b):
            f.setReal([vr["mtu.length"], vr["activation"]], [length, 0.3])
        a.setReal([vr["mtu.velocity"]], [v])
        b.setRealInputDerivatives([vr["mtu.length"]], [1], [v])
        f0 = b.getReal([vr["tendon.force"]])[0]
        a.doStep(t, h)
        b.doStep(t, h)
        t += h
        ya, yb = a.getReal([vr["tendon.force"]]), b.getReal([vr["tendon.force"]])
        assert ya == yb
        (rate,) = b.getRealOutputDerivatives([vr["tendon.force"]], [1])
        assert rate == (yb[0] - f0) / h
    for f in (a, b):
        f.terminate()
        f.freeInstance()


STATE_SCRIPT = r"""
import json, math, sys
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
fmu, mode, blob = sys.argv[1], sys.argv[2], sys.argv[3]
md = read_model_description(fmu)
vr = {v.name: v.valueReference for v in md.modelVariables}
outs = [u.variable.valueReference for u in md.outputs if u.variable.type == "Real"]
f = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier="MyoFEM",
              instanceName=mode)
f.instantiate()
def steps(t, n):
    ys = []
    for _ in range(n):
        f.setReal([vr["activation"], vr["mtu.length"], vr["mtu.velocity"]],
                  [0.5 + 0.5 * math.sin(7 * t), 0.29 + 0.01 * math.sin(3 * t),
                   0.03 * math.cos(3 * t)])
        f.doStep(t, 0.01)
        t += 0.01
        ys.append([x.hex() for x in f.getReal(outs)])
    return ys
if mode == "save":
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    t = 0.0
    for _ in range(4):   # steps whose derived outputs are never read
        f.setReal([vr["activation"]], [0.7])
        f.doStep(t, 0.01)
        t += 0.01
    s = f.getFMUstate()  # right after fmi2DoStep, no output read
    open(blob, "wb").write(f.serializeFMUstate(s))
    ys = steps(t, 5)
else:
    s = f.deSerializeFMUstate(open(blob, "rb").read())
    f.setFMUstate(s)
    ys = steps(0.04, 5)
print(json.dumps(ys))
"""


def test_a_state_taken_right_after_a_step_continues_bit_for_bit_in_another_process(tmp_path):
    script, blob = tmp_path / "state.py", tmp_path / "state.bin"
    script.write_text(STATE_SCRIPT)

    def run(mode):
        r = subprocess.run([sys.executable, str(script), str(FMU), mode, str(blob)],
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout.strip().splitlines()[-1])

    saved = run("save")
    restored = run("restore")
    assert restored == saved
    assert all(math.isfinite(float.fromhex(x)) for y in saved for x in y)


@pytest.mark.parametrize("fidelity, rel", [
    (1, 1e-3),
    (2, 1e-2),
])
def test_release_while_lengthening_runs_through_and_ends_on_the_passive_force(md, fidelity, rel):
    """Activation 0.9 → 0 within one 10 ms step while the MTU lengthens at 0.04 m/s near
    317 mm (a case that used to end in fmi2Discard, for `fast` at any step size).
    simulate_fmu stops at the first discard, so reaching the stop time means none; after
    the release the force must be the passive force at the same length (a = 0 has no
    rate effects), which a separate passive run at that length gives (Houbolt: up to
    what is left of the recoil after 100 ms)."""
    t_rel, stop, v = 0.1, 0.2, 0.04
    t = np.linspace(0.0, stop, 21)
    length = 0.313 + v * t
    act = np.where(t < t_rel - 1e-9, 0.9, 0.0)
    signal = np.array(
        list(zip(t, length, np.full_like(t, v), act)),
        dtype=[("time", float), ("mtu.length", float), ("mtu.velocity", float), ("activation", float)],
    )
    res = simulate_fmu(
        str(FMU), stop_time=stop, output_interval=0.01, input=signal,
        start_values={"fidelity": fidelity}, output=["tendon.force"],
    )
    assert res["time"][-1] == pytest.approx(stop)
    f = res["tendon.force"]
    assert np.all(np.isfinite(f))
    active = f[np.searchsorted(res["time"], t_rel - 1e-9)]
    l_end = 0.313 + v * stop
    passive = simulate_fmu(
        str(FMU), stop_time=0.01, output_interval=0.01,
        start_values={"fidelity": fidelity, "mtu.length": l_end, "activation": 0.0},
        output=["tendon.force"],
    )["tendon.force"][-1]
    assert active > passive + 50.0, (active, passive)
    assert f[-1] == pytest.approx(passive, rel=rel, abs=0.05), (f[-1], passive)


def test_error_controlled_internal_steps_make_the_force_independent_of_the_communication_step():
    """`time.tolerance` through fmpy (level 0, Houbolt, internal steps of at most 5 ms):
    an activation step 0 -> 0.6 communicated every 10 ms and every 1 ms with the same
    input signal. On fixed steps the internal step follows the communication step and the
    forces at the 10 ms points differ; with the error control the steps follow the
    response, and the difference must fall below a quarter of it and below 0.5 %
    (at 320 mm: 0.80 % fixed, 0.07 % controlled; at 310 mm, where fixed steps already
    give only 0.32 %, the scene shows too little to control)."""
    t = np.array([0.0, 0.05])
    signal = np.array(
        [(x, 0.32, 0.0, 0.6) for x in t],
        dtype=[("time", float), ("mtu.length", float), ("mtu.velocity", float), ("activation", float)],
    )

    def force(tol, interval):
        res = simulate_fmu(
            str(FMU), stop_time=0.05, output_interval=interval, input=signal,
            start_values={"mesh.level": 0, "integrator": 1, "time.max_step": 0.005, "time.tolerance": tol},
            output=["tendon.force", "time.tolerance"],
        )
        assert np.all(res["time.tolerance"] == tol)
        keep = np.isclose(np.round(res["time"] / 0.01) * 0.01, res["time"], atol=1e-9)
        return res["tendon.force"][keep]

    def gap(a, b):
        assert len(a) == len(b) == 6
        return np.max(np.abs(a - b)) / np.max(np.abs(a))

    fixed = gap(force(0.0, 0.01), force(0.0, 0.001))
    controlled = gap(force(0.01, 0.01), force(0.01, 0.001))
    assert fixed > 0.005, fixed
    assert controlled < 0.25 * fixed and controlled < 0.005, (controlled, fixed)


def test_error_controlled_quasi_static_steps_follow_the_fibres_after_an_activation_step():
    """`time.tolerance` on the `fast` preset's quasi-static steps, through fmpy: an
    activation step 0 -> 0.6 at 320 mm, isometric, communicated every 10 ms. The fixed
    10 ms steps' backward-difference fibre rate misses how fast the fibres shorten
    against the tendon after the step; with the error control the steps shrink after it,
    and the force at the 10 ms points must be within a third of the fixed steps' distance
    from fixed 0.5 ms steps (and the fixed steps must be more than 1 % off, or the scene
    tests nothing)."""
    t = np.array([0.0, 0.05])
    signal = np.array(
        [(x, 0.32, 0.0, 0.6) for x in t],
        dtype=[("time", float), ("mtu.length", float), ("mtu.velocity", float), ("activation", float)],
    )

    def force(**start):
        res = simulate_fmu(
            str(FMU), stop_time=0.05, output_interval=0.01, input=signal,
            start_values={"fidelity": 1, **start}, output=["tendon.force"],
        )
        assert len(res["time"]) == 6
        return res["tendon.force"]

    fine = force(**{"time.max_step": 0.0005})
    peak = np.max(np.abs(fine))
    fixed = np.max(np.abs(force() - fine)) / peak
    controlled = np.max(np.abs(force(**{"time.tolerance": 0.1}) - fine)) / peak
    assert fixed > 0.01, fixed
    assert controlled < fixed / 3, (controlled, fixed)
