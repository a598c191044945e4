"""Closed-loop ankle scene: MyoFEM.fmu + the pythonfmu helper FMUs of examples/gait.

Needs target/fmu/MyoFEM.fmu (cargo build --release && target/release/myofem fmu); the
helper FMUs and the .ssp are built here into a temporary directory.  MyoFEM runs on
mesh.level 0 over a shortened part of the gait cycle to keep the tests fast.
"""

import json
import math
import zipfile
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "examples" / "gait"))
import build_fmus  # noqa: E402
import cosim  # noqa: E402
import gait_lib as gl  # noqa: E402
import ssp_run  # noqa: E402

T_END, H = 0.25, 0.005
# A starved solver that discards one 50 ms step at the heel-strike burst and converges on
# 2.5 ms ones: 4 Newton iterations to 1e-5 N, no cut-backs. (Since Newton's tangent takes
# the geometric pressure of the step's start, 8 iterations at 1e-3 N, the earlier setting,
# converge every step up to 100 ms, and 3 iterations discard the 2.5 ms steps too.)
DISCARD_PARAMS = {"solver.max_iterations": 4, "solver.abs_tol": 1e-5, "solver.max_cutbacks": 0,
                  "time.max_step": 0.05}
DISCARD_H = 0.05


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    if not cosim.MYOFEM.is_file():
        pytest.fail(f"{cosim.MYOFEM} missing: run `cargo build --release && target/release/myofem fmu`")
    d = tmp_path_factory.mktemp("gait")
    build_fmus.build_helpers(d)
    return d


@pytest.fixture(scope="module")
def scene(out):
    return cosim.run(T_END, H, level=0, out=out)


def arrays(res):
    return {k: np.array(res.column(k)) for k in res.rows[0]}


def fmu_ankle_table():
    """The ankle table in MyoFEM.fmu's resources, read directly (not through gait_lib)."""
    with zipfile.ZipFile(cosim.MYOFEM) as z:
        return json.loads(z.read("resources/ankle_mtu_length.json"))


def linear_arm(theta):
    """TA moment arm (m) by linear interpolation of the FMU's table (independent of gait_lib)."""
    t = fmu_ankle_table()
    return np.interp(np.degrees(theta), t["theta_deg"], t["moment_arm_mm"]) * 1e-3


def test_the_python_side_reads_the_fmus_ankle_table(out):
    t = fmu_ankle_table()
    assert len(t["theta_deg"]) == len(t["l_mt_mm"]) == len(t["moment_arm_mm"]) >= 6
    assert gl.THETA_DEG == tuple(t["theta_deg"])
    assert gl.L_MT_MM == tuple(t["l_mt_mm"])
    assert gl.MOMENT_ARM_MM == tuple(t["moment_arm_mm"])
    # the helper FMUs carry the same table next to their copy of gait_lib
    for fmu in out.glob("*.fmu"):
        with zipfile.ZipFile(fmu) as z:
            names = [n for n in z.namelist() if n.endswith("ankle_mtu_length.json")]
            assert names, fmu
            assert json.loads(z.read(names[0])) == t


def test_spec_table_mapping():
    for th, l_mm, r_mm in zip(gl.THETA_DEG, gl.L_MT_MM, gl.MOMENT_ARM_MM):
        assert gl.mtu_length(math.radians(th))[0] == pytest.approx(l_mm * 1e-3, abs=1e-12)
        assert gl.moment_arm(math.radians(th)) == pytest.approx(r_mm * 1e-3, abs=1e-12)
    thetas = np.radians(np.linspace(-20, 35, 221))
    lengths = [gl.mtu_length(t)[0] for t in thetas]
    assert np.all(np.diff(lengths) > 0)
    eps = 1e-6
    for t in thetas:
        fd = (gl.mtu_length(t + eps)[0] - gl.mtu_length(t - eps)[0]) / (2 * eps)
        assert gl.mtu_length(t)[1] == pytest.approx(fd, rel=1e-5)
        assert gl.theta_of_length(gl.mtu_length(t)[0]) == pytest.approx(t, abs=1e-9)


def test_foot_outputs_follow_the_spec_geometry(scene):
    a = arrays(scene)
    # moment of the TA = −r(θ)·F with the SPEC moment arm (cubic vs linear table: < 1.5 %)
    assert np.allclose(a["M_ta"], -linear_arm(a["theta"]) * a["F_used"],
                       rtol=0.015, atol=1e-9)
    assert np.allclose(a["mtu_length"], [gl.mtu_length(t)[0] for t in a["theta"]], rtol=0, atol=1e-15)
    # velocity output = dL/dθ · θ̇
    assert np.allclose(a["mtu_velocity"], [gl.mtu_length(t)[1] * w for t, w in
                                           zip(a["theta"], a["omega"])], rtol=1e-12, atol=1e-15)


def test_moment_balance(scene):
    """I·dω/dt = Σ moments, checked from the outputs: over each step the change of ω
    equals the trapezoidal integral of Σ moments/I, with the moments at the start of the
    step recomputed from (θ, ω, F) at that time and those at the end taken from the foot."""
    a = arrays(scene)
    t, th, om, force = a["t"], a["theta"], a["omega"], a["tendon.force"]
    m_end = a["M_ta"] + a["M_grav"] + a["M_joint"] + a["M_ext"]
    assert np.allclose(gl.FOOT_INERTIA * a["alpha"], m_end, rtol=1e-12, atol=1e-12)
    m_start = np.array([sum(gl.moments(t[i], th[i], om[i], force[i])) for i in range(len(t))])
    h = np.diff(t)
    lhs = gl.FOOT_INERTIA * np.diff(om) / h
    rhs = 0.5 * (m_start[:-1] + m_end[1:])
    scale = np.max(np.abs(m_end))
    assert scale > 1.0  # the foot is actually driven
    assert np.max(np.abs(lhs - rhs)) < 0.03 * scale, np.max(np.abs(lhs - rhs)) / scale
    # and dθ/dt = ω
    assert np.max(np.abs(np.diff(th) / h - 0.5 * (om[:-1] + om[1:]))) < 0.03 * np.max(np.abs(om))


def test_energy_bookkeeping(scene):
    """Kinetic energy of the foot changes by the work of the moments: ½Iω² − ½Iω₀² = ∫ΣM·ω dt
    (trapezoid on the step ends; the muscle work alone −∫r F θ̇ dt is reported nonzero)."""
    a = arrays(scene)
    t, om = a["t"], a["omega"]
    m_end = a["M_ta"] + a["M_grav"] + a["M_joint"] + a["M_ext"]
    power = m_end * om
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))])
    ek = 0.5 * gl.FOOT_INERTIA * om ** 2
    gross = np.concatenate([[0.0], np.cumsum(0.5 * np.abs(power[1:] + power[:-1]) * np.diff(t))])
    assert gross[-1] > 0.05  # J
    assert np.max(np.abs(ek - ek[0] - work)) < 0.05 * gross[-1]
    muscle_work = np.sum(0.5 * (a["M_ta"][1:] * om[1:] + a["M_ta"][:-1] * om[:-1]) * np.diff(t))
    assert abs(muscle_work) > 1e-3


def test_force_follows_the_heel_strike_burst(scene):
    a = arrays(scene)
    i_peak = np.argmax(a["tendon.force"])
    assert a["t"][i_peak] < 0.08  # burst centred at 3 % of the cycle
    assert a["tendon.force"][i_peak] > a["tendon.force"][0] + 50.0
    assert np.all(a["tendon.stiffness"] > 0)
    assert np.all((a["fascicle.superficial.length"] > 0.03) & (a["fascicle.superficial.length"] < 0.15))
    # the foot is pulled into dorsiflexion by the burst
    assert a["theta"][i_peak + 5] < a["theta"][0] - 0.02


def test_ssp_equals_the_jacobi_master(out):
    """simulate_ssp on the .ssp (connections from SystemStructure.ssd) reproduces the
    master's Jacobi scheme bit for bit."""
    ssp = build_fmus.build_ssp(out, level=0, name="AnkleGait_L0.ssp")
    t_end = 0.06
    r = ssp_run.run_ssp(ssp, t_end, H)
    m = cosim.run(t_end, H, level=0, scheme="jacobi", out=out)
    n = len(m.rows) - 1
    assert len(r) >= n
    for ssp_name, key in (("foot.theta", "theta"), ("muscle.tendon.force", "tendon.force"),
                          ("muscle.mtu.length", None)):
        if key is None:  # muscle input at step start = foot output of the previous step
            assert list(r[ssp_name][:n]) == m.column("mtu_length")[1:n + 1]
        else:
            assert list(r[ssp_name][:n]) == m.column(key)[1:], ssp_name
    gs = cosim.run(t_end, H, level=0, scheme="gauss-seidel", out=out)
    assert gs.column("theta") != m.column("theta")  # the schemes really differ


def test_discard_restores_every_fmu(out):
    """A real fmi2Discard from MyoFEM (the starved solver of DISCARD_PARAMS, one 50 ms step
    at a heel-strike burst): after fmi2SetFMUstate all three FMUs are back where they were,
    and a shorter step goes through."""
    c = cosim.make_scene(level=0, muscle_params=DISCARD_PARAMS, out=out)
    try:
        names = {"muscle": cosim.MUSCLE_OUT, "foot": cosim.FOOT_OUT, "pattern": ("activation", "phase")}
        before = {k: [c[k].get(n) for n in names[k]] for k in c}
        states = {k: comp.fmu.getFMUstate() for k, comp in c.items()}
        status = cosim._attempt(c["muscle"], c["foot"], c["pattern"], 0.0, DISCARD_H, "gauss-seidel", True)
        assert status == cosim.DISCARD
        assert [c["foot"].get(n) for n in names["foot"]] != before["foot"]  # the foot had moved
        for k, comp in c.items():
            comp.fmu.setFMUstate(states[k])
        after = {k: [c[k].get(n) for n in names[k]] for k in c}
        assert after == before
        status = cosim._attempt(c["muscle"], c["foot"], c["pattern"], 0.0, 0.0025, "gauss-seidel", True)
        assert status == cosim.OK
        for k, comp in c.items():
            comp.fmu.freeFMUstate(states[k])
    finally:
        for comp in c.values():
            comp.close()


def test_master_rolls_back_and_retries_with_halved_steps(out):
    res = cosim.run(0.1, DISCARD_H, level=0, muscle_params=DISCARD_PARAMS, out=out)
    assert res.rollbacks, "no discard was provoked"
    assert res.rollbacks[0] == (0.0, DISCARD_H)
    hs = [h for _, h in res.rollbacks]
    assert all(h2 == h1 / 2 or h2 == DISCARD_H for h1, h2 in zip(hs, hs[1:]))  # halving, or a new macro step
    t = np.array(res.column("t"))
    assert np.all(np.diff(t) > 0) and t[-1] == pytest.approx(0.1, abs=1e-12)
    assert np.min(np.diff(t)) <= DISCARD_H / 2 + 1e-12  # reduced steps were taken
    # the retried steps continue from the restored state: ω changes by the moments' impulse
    a = arrays(res)
    m_end = a["M_ta"] + a["M_grav"] + a["M_joint"] + a["M_ext"]
    m_start = np.array([sum(gl.moments(a["t"][i], a["theta"][i], a["omega"][i], a["tendon.force"][i]))
                        for i in range(len(t))])
    lhs = gl.FOOT_INERTIA * np.diff(a["omega"])
    rhs = 0.5 * (m_start[:-1] + m_end[1:]) * np.diff(t)
    # on the retried (shorter) steps, where the trapezoidal impulse is accurate enough
    dt = np.diff(t)
    retried = dt < DISCARD_H - 1e-12
    assert retried.any()
    assert np.all(np.abs(lhs - rhs)[retried] < 0.1 * np.max(np.abs(m_end)) * dt[retried])


def test_stiffness_coupling_keeps_the_loop_bounded_at_a_large_step(out):
    """At h = 100 ms the zero-order hold of the force lets the loop diverge (the foot drives
    mtu.length out of MyoFEM's range: fmi2Error on fmi2SetReal), the stiffness-linearised
    coupling completes the cycle with a bounded angle (examples/gait/stable_step.py)."""
    with pytest.raises(cosim.CouplingError, match="mtu.length"):
        cosim.run(1.0, 0.1, level=0, use_stiffness=False, out=out)
    res = cosim.run(1.0, 0.1, level=0, use_stiffness=True, out=out)
    assert len(res.rows) == 11 and not res.rollbacks
    assert max(abs(x) for x in res.column("theta")) < math.radians(45.0)
