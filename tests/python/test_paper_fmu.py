"""The paper protocol through the FMU (examples/paper_fmu.py) against the native
`myofem paper --json`, and the same isometric run through fmpy.simulate_fmu.

Build first: cargo build --release && target/release/myofem fmu

Both protocol runs (native and FMU) start once per module, in parallel, with the same
explicit configuration; MYOFEM_PAPER_TEST_LEVEL=N selects a coarser mesh level for a
quicker run (default: the FMU's mesh.level start value).
"""

import importlib.util
import json
import math
import os
import subprocess

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from conftest import EXAMPLES, PYTHON, ROOT

REL_TOL = 1e-3  # 0.1 %
PLOTS = ("passive_fascicles.png", "isometric_fascicles.png", "isometric_force.png",
         "compartments.png")
OUTPUT_KEYS = {"tendon_force_n", "fascicle_superficial_length_m", "fascicle_deep_length_m",
               "fascicle_superficial_pennation_rad", "fascicle_deep_pennation_rad",
               "volume_error", "tendon_elongation_m", "aponeurosis_central_strain"}


def _load_script():
    spec = importlib.util.spec_from_file_location("paper_fmu", EXAMPLES / "paper_fmu.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


paper = _load_script()


def close(a, b, rel=REL_TOL):
    return math.isclose(a, b, rel_tol=rel, abs_tol=1e-12)


@pytest.fixture(scope="module")
def paper_fmu(tmp_path_factory, myofem_bin):
    """An FMU packed by the same build as the native binary (`myofem fmu --out DIR`).

    target/fmu/MyoFEM.fmu can lag behind target/release after a rebuild; comparing
    native against FMU only makes sense for one build, so this module packs its own.
    """
    d = tmp_path_factory.mktemp("fmu_pack")
    r = subprocess.run([str(myofem_bin), "fmu", "--out", str(d)], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"myofem fmu failed:\n{r.stdout}\n{r.stderr}"
    path = d / "MyoFEM.fmu"
    assert path.is_file(), r.stdout
    return path


@pytest.fixture(scope="module")
def config(paper_fmu):
    md = read_model_description(str(paper_fmu))
    level = int(next(v.start for v in md.modelVariables if v.name == "mesh.level"))
    # a coarser level for quick runs, e.g. MYOFEM_PAPER_TEST_LEVEL=0 (same protocol)
    level = int(os.environ.get("MYOFEM_PAPER_TEST_LEVEL", level))
    return {"mesh_level": level, "solver": "newton", "integrator": "houbolt"}


def _native_has_paper(myofem_bin):
    r = subprocess.run([str(myofem_bin)], capture_output=True, text=True, timeout=60)
    return any(line.strip().startswith("paper") for line in (r.stdout + r.stderr).splitlines())


@pytest.fixture(scope="module")
def runs(tmp_path_factory, paper_fmu, myofem_bin, config):
    """Runs the FMU protocol script and the native protocol concurrently, once."""
    d = tmp_path_factory.mktemp("paper")
    opts = ["--level", str(config["mesh_level"]), "--solver", config["solver"],
            "--integrator", config["integrator"]]
    fmu_cmd = [str(PYTHON), str(EXAMPLES / "paper_fmu.py"), "--fmu", str(paper_fmu),
               "--out", str(d / "fmu"), *opts]
    fmu_proc = subprocess.Popen(fmu_cmd, cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
    native_proc = None
    if _native_has_paper(myofem_bin):
        native_proc = subprocess.Popen(
            [str(myofem_bin), "paper", *opts, "--json", str(d / "native.json")], cwd=ROOT,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    fmu_out, fmu_err = fmu_proc.communicate(timeout=1800)
    native = {"available": native_proc is not None}
    if native_proc is not None:
        n_out, n_err = native_proc.communicate(timeout=1800)
        native.update(returncode=native_proc.returncode, stdout=n_out, stderr=n_err,
                      json=d / "native.json")
    return {"dir": d / "fmu", "returncode": fmu_proc.returncode, "stdout": fmu_out,
            "stderr": fmu_err, "native": native}


@pytest.fixture(scope="module")
def fmu_result(runs):
    assert runs["returncode"] == 0, f"paper_fmu.py failed:\n{runs['stdout']}\n{runs['stderr']}"
    return json.loads((runs["dir"] / "paper_fmu.json").read_text())


@pytest.fixture(scope="module")
def native_result(runs):
    n = runs["native"]
    if not n["available"]:
        pytest.skip("target/release/myofem has no `paper` subcommand yet "
                    "(rebuild with `cargo build --release`)")
    assert n["returncode"] == 0, f"myofem paper failed:\n{n['stdout']}\n{n['stderr']}"
    return json.loads(n["json"].read_text())


# ------------------------------------------------------------------ the script itself


def test_script_exit_code_table_and_progress(runs, fmu_result):
    out = runs["stdout"]
    assert runs["returncode"] == 0, runs["stderr"]
    # The table shows the results of this run: the F_AB row carries the JSON's value and
    # the verdict that value earns against 281.42 N ± 10 %.
    row = next(line for line in out.splitlines() if line.startswith("tendon force +30°, a=1 (N)"))
    f = fmu_result["compartments"]["both"]["tendon_force_n"]
    assert f"{f:.2f}" in row, (row, f)
    verdict = "PASS" if abs(f - 281.42) <= 28.142 else "MISS"
    assert row.rstrip().endswith(verdict), row
    # progress bar on stderr reaches the last run
    n_runs = len(paper.PASSIVE_ANGLES) + len(paper.ACTIVATIONS) + 2
    assert f"run {n_runs}/{n_runs}" in runs["stderr"]


def test_json_schema(fmu_result, config):
    r = fmu_result
    assert set(r) == {"source", "config", "model_order", "passive", "isometric", "compartments",
                      "wall_time_s", "fmpy_import_s", "fmu_warnings"}
    assert r["source"] == "fmu"
    assert (r["model_order"], r["fmu_warnings"]) == ("full", [])
    assert r["config"] == config
    assert [p["theta_deg"] for p in r["passive"]] == [-10.0, 0.0, 10.0, 20.0, 30.0]
    for p in r["passive"]:
        assert set(p) == {"theta_deg", "mtu_length_m"} | OUTPUT_KEYS
        assert p["mtu_length_m"] == pytest.approx(paper.mtu_length_m(p["theta_deg"]))
    assert [i["activation"] for i in r["isometric"]] == [0.2, 0.4, 0.6, 0.8, 1.0]
    for i in r["isometric"]:
        assert set(i) == {"activation"} | OUTPUT_KEYS
    c = r["compartments"]
    assert set(c) == {"both", "deep_only", "superficial_only", "passive_force_n",
                      "f_nl_total_n", "f_nl_active_n"}
    for k in ("both", "deep_only", "superficial_only"):
        assert set(c[k]) == OUTPUT_KEYS
    p30 = r["passive"][-1]["tendon_force_n"]
    f_ab, f_a, f_b = (c[k]["tendon_force_n"] for k in ("both", "deep_only", "superficial_only"))
    assert c["passive_force_n"] == p30
    assert c["f_nl_total_n"] == pytest.approx(f_ab - f_a - f_b)
    assert c["f_nl_active_n"] == pytest.approx((f_ab - p30) - (f_a - p30) - (f_b - p30))
    assert c["both"] == {k: v for k, v in r["isometric"][-1].items() if k != "activation"}
    assert r["wall_time_s"] > 0 and r["fmpy_import_s"] >= 0
    values = [v for p in [*r["passive"], *r["isometric"]] for v in p.values()]
    assert all(math.isfinite(v) for v in values)


# ------------------------------------------------------------------ (a) FMU vs native


def test_native_json_schema(native_result, config):
    assert native_result["source"] == "native"
    assert native_result["config"] == config
    assert {"source", "config", "passive", "isometric", "compartments",
            "wall_time_s"} <= set(native_result)


def test_force_30deg_a1_matches_native(fmu_result, native_result):
    f_fmu = fmu_result["compartments"]["both"]["tendon_force_n"]
    f_nat = native_result["compartments"]["both"]["tendon_force_n"]
    assert close(f_fmu, f_nat), (f_fmu, f_nat)
    iso_fmu = fmu_result["isometric"][-1]
    iso_nat = next(i for i in native_result["isometric"] if i["activation"] == 1.0)
    assert close(iso_fmu["tendon_force_n"], iso_nat["tendon_force_n"])


def test_passive_outputs_match_native(fmu_result, native_result):
    nat = {p["theta_deg"]: p for p in native_result["passive"]}
    assert sorted(nat) == [p["theta_deg"] for p in fmu_result["passive"]]
    for p in fmu_result["passive"]:
        q = nat[p["theta_deg"]]
        assert close(p["mtu_length_m"], q["mtu_length_m"], 1e-12)
        for k in OUTPUT_KEYS:
            assert close(p[k], q[k]), (p["theta_deg"], k, p[k], q[k])


def test_isometric_and_compartments_match_native(fmu_result, native_result):
    nat = {i["activation"]: i for i in native_result["isometric"]}
    for i in fmu_result["isometric"]:
        for k in OUTPUT_KEYS - {"volume_error"}:
            assert close(i[k], nat[i["activation"]][k]), (i["activation"], k)
    for part in ("deep_only", "superficial_only"):
        for k in OUTPUT_KEYS - {"volume_error"}:
            assert close(fmu_result["compartments"][part][k],
                         native_result["compartments"][part][k]), (part, k)
    assert close(fmu_result["compartments"]["passive_force_n"],
                 native_result["compartments"]["passive_force_n"])


# ------------------------------------------------------------------ (b) simulate_fmu


@pytest.fixture(scope="module")
def simulated(paper_fmu, config):
    """+30 deg, a = 1 isometric run through fmpy.simulate_fmu.

    fmpy 0.3.32 (FMI 2 CS) applies the input array in initialisation mode at t = 0 and then
    before every doStep(t_k, h) at the communication point t_k = start + k*h, linearly
    interpolated in the table (no derivatives, set_input_derivatives=False). Sampling the
    ramp at exactly t_k = k*h (no repeated time rows, which fmpy would treat as input
    events and cut the step at) makes the value set before step k the protocol's
    a*min(1, t_k/0.1); the ramp is piecewise linear with its kink on the grid, so the
    interpolation is exact everywhere anyway.
    """
    times = np.arange(paper.N_STEPS + 1) * paper.STEP
    length = paper.mtu_length_m(paper.ISO_ANGLE)
    signals = np.array(
        [(t, length, 0.0, paper.activation_at(1.0, t)) for t in times],
        dtype=[("time", np.float64), ("mtu.length", np.float64), ("mtu.velocity", np.float64),
               ("activation", np.float64)])
    res = simulate_fmu(
        str(paper_fmu), start_time=0.0, stop_time=paper.N_STEPS * paper.STEP,
        output_interval=paper.STEP, input=signals,
        start_values={"mesh.level": config["mesh_level"],
                      "solver.method": paper.SOLVERS[config["solver"]],
                      "integrator": paper.INTEGRATORS[config["integrator"]]},
        output=["tendon.force", "activation", "mtu.length"])
    return times, res


def test_simulate_fmu_applies_protocol_inputs(simulated):
    times, res = simulated
    assert len(res) == len(times)
    np.testing.assert_allclose(res["time"], times, rtol=0, atol=1e-12)
    # The recorder samples after doStep(t_k, h) at t_{k+1}, before the input for the next
    # step is set: row k+1 shows the activation held during step k.
    ramp = np.array([paper.activation_at(1.0, t) for t in times[:-1]])
    np.testing.assert_allclose(res["activation"][1:], ramp, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["mtu.length"], paper.mtu_length_m(30), rtol=0, atol=0)


def test_simulate_fmu_matches_protocol(simulated, fmu_result):
    f = float(simulated[1]["tendon.force"][-1])
    ref = fmu_result["isometric"][-1]["tendon_force_n"]
    assert close(f, ref), (f, ref)


def test_simulate_fmu_matches_native(simulated, native_result):
    f = float(simulated[1]["tendon.force"][-1])
    ref = native_result["compartments"]["both"]["tendon_force_n"]
    assert close(f, ref), (f, ref)


# ------------------------------------------------------------------ (c) plots


@pytest.mark.parametrize("name", PLOTS)
def test_plot_is_a_real_png(runs, fmu_result, name):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg

    path = runs["dir"] / name
    assert path.is_file(), f"{path} missing"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(str(path))
    assert img.ndim == 3 and img.shape[0] >= 300 and img.shape[1] >= 400, img.shape
    assert float(np.std(img[..., :3])) > 0.01, "blank image"
