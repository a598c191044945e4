#!/usr/bin/env python3
"""The paper's experiments (SPEC §3) run through MyoFEM.fmu with fmpy.

    python examples/paper_fmu.py [--fmu target/fmu/MyoFEM.fmu] [--out results/paper]
                                 [--level N] [--solver newton|broyden]
                                 [--integrator houbolt|quasistatic]
                                 [--model-order full|reduced] [--max-step S]

The protocol is the one `myofem paper --json FILE` runs natively, so the two JSON files
can be compared key by key:

- passive: for θ in (-10, 0, 10, 20, 30) deg a fresh initialisation at L_MT(θ) with
  activation 0; outputs read right after initialisation (no step);
- isometric at +30 deg: for a in (0.2 .. 1.0) initialise at L_MT(30), then 60
  communication steps of 0.01 s with activation a·min(1, t_k/0.1) set before step k;
- compartments at +30 deg, a = 1: both halves (the a = 1 isometric run), deep only,
  superficial only, and the non-linear summation F_nl = F_AB - F_A - F_B on total and on active forces.

`--model-order reduced` runs the protocol on the reduced-order model shipped in the FMU
(`model.order`; a run whose inputs leave its training envelope is handed to the full
model, and the JSON records the FMU's warnings saying so).

Writes <out>/paper_fmu.json and PNG plots, prints a table of every reported quantity
next to its target and the paper's value. The exit code is 0 when the protocol ran,
whether or not the targets were met (the table says MISS); non-zero on real errors.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import shutil
import sys
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

DEFAULT_FMU = ROOT / "target" / "fmu" / "MyoFEM.fmu"
PASSIVE_ANGLES = (-10, 0, 10, 20, 30)
ISO_ANGLE = 30
ACTIVATIONS = (0.2, 0.4, 0.6, 0.8, 1.0)
STEP = 0.01  # communication step (s)
N_STEPS = 60  # t_end = 0.6 s
RAMP = 0.1  # activation ramp duration (s)

SOLVERS = {"newton": 1, "broyden": 2}
INTEGRATORS = {"houbolt": 1, "quasistatic": 2}
ORDERS = {"full": 1, "reduced": 2}  # Enumeration ModelOrder

# JSON key -> FMU output variable
OUTPUTS = {
    "tendon_force_n": "tendon.force",
    "fascicle_superficial_length_m": "fascicle.superficial.length",
    "fascicle_deep_length_m": "fascicle.deep.length",
    "fascicle_superficial_pennation_rad": "fascicle.superficial.pennation",
    "fascicle_deep_pennation_rad": "fascicle.deep.pennation",
    "volume_error": "volume.error",
    "tendon_elongation_m": "tendon.elongation",
    "aponeurosis_central_strain": "aponeurosis.central.strain",
}

# SPEC §3 targets and the paper's (Lemos et al. 2005) model values
IN_VIVO_FORCE_N = 281.42
PAPER_FORCE_N = 270.16
PAPER_DEEP_N = 175.70
PAPER_SUPERFICIAL_N = 170.98
REST_LENGTH_MM, REST_LENGTH_TOL_MM = 90.0, 7.0
REST_PENNATION_DEG, REST_PENNATION_TOL_DEG = 10.0, 1.0
STROKE_MM, STROKE_TOL_MM = 28.0, 2.0
VOLUME_ERROR_MAX = 1e-3


@functools.lru_cache(maxsize=None)
def ankle_table(fmu_path: Path = DEFAULT_FMU) -> dict:
    """Ankle angle (deg, plantarflexion positive) -> muscle-tendon length (mm): the table
    the model uses, read from the FMU's resources/ankle_mtu_length.json. Only its points
    are used here."""
    with zipfile.ZipFile(fmu_path) as z:
        t = json.loads(z.read("resources/ankle_mtu_length.json"))
    return {round(th): l for th, l in zip(t["theta_deg"], t["l_mt_mm"])}


def mtu_length_m(theta_deg: float, fmu_path: Path = DEFAULT_FMU) -> float:
    return ankle_table(Path(fmu_path))[round(theta_deg)] / 1000.0


def activation_at(a: float, t: float) -> float:
    """Protocol activation at communication point t: linear ramp over RAMP seconds."""
    return a * min(1.0, t / RAMP)


class Progress:
    """A one-line text progress bar on stderr: run i/n, elapsed time."""

    def __init__(self, total: int, enabled: bool = True, width: int = 30):
        self.total, self.enabled, self.width = total, enabled, width
        self.done = 0
        self.t0 = time.perf_counter()

    def show(self, label: str) -> None:
        if not self.enabled:
            return
        filled = int(self.width * self.done / self.total)
        bar = "#" * filled + "-" * (self.width - filled)
        elapsed = time.perf_counter() - self.t0
        sys.stderr.write(f"\r[{bar}] run {min(self.done + 1, self.total)}/{self.total} "
                         f"{elapsed:7.1f} s  {label:<32}")
        sys.stderr.flush()

    def advance(self) -> None:
        self.done += 1

    def finish(self) -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.t0
        sys.stderr.write(f"\r[{'#' * self.width}] run {self.total}/{self.total} "
                         f"{elapsed:7.1f} s  done{' ' * 28}\n")
        sys.stderr.flush()


class PaperRunner:
    """One FMU2Slave instance, reset before every run of the protocol."""

    def __init__(self, fmu_path: Path, level: int | None, solver: str, integrator: str,
                 order: str = "full", max_step: float | None = None):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.fmu_path = Path(fmu_path)
        if not self.fmu_path.is_file():
            raise FileNotFoundError(
                f"{self.fmu_path} missing: run `cargo build --release && target/release/myofem fmu`")
        self.md = read_model_description(str(self.fmu_path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        missing = [n for n in [*OUTPUTS.values(), "mtu.length", "mtu.velocity", "activation",
                               "compartment.superficial.drive", "compartment.deep.drive",
                               "mesh.level", "solver.method", "integrator", "model.order"] if n not in self.vr]
        if missing:
            raise KeyError(f"FMU lacks variables {missing}")
        if level is None:
            start = next(v.start for v in self.md.modelVariables if v.name == "mesh.level")
            level = int(start)
        self.config = {"mesh_level": int(level), "solver": solver, "integrator": integrator}
        if max_step is not None:
            if not (math.isfinite(max_step) and max_step > 0.0):
                raise ValueError(f"max step {max_step} s must be finite and > 0")
            self.config["max_step"] = float(max_step)
        self.order = order
        self.warnings: list[str] = []
        self.unzipdir = extract(str(self.fmu_path))
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName="paper")
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        def logger(env, name, status, category, message):
            if status == 1:  # fmi2Warning: e.g. the reduced model handing over to the full one
                self.warnings.append(message.decode())

        self._logger = fmi2CallbackLoggerTYPE(logger)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        self.slave.instantiate(callbacks=callbacks)
        self.out_vrs = [self.vr[n] for n in OUTPUTS.values()]

    def close(self) -> None:
        try:
            self.slave.terminate()
        except Exception:
            pass
        try:
            self.slave.freeInstance()
        finally:
            shutil.rmtree(self.unzipdir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _set(self, **values: float) -> None:
        names = {"mtu_length": "mtu.length", "mtu_velocity": "mtu.velocity",
                 "activation": "activation", "superficial": "compartment.superficial.drive",
                 "deep": "compartment.deep.drive"}
        vrs = [self.vr[names[k]] for k in values]
        self.slave.setReal(vrs, [float(v) for v in values.values()])

    def _outputs(self) -> dict:
        values = self.slave.getReal(self.out_vrs)
        return {key: float(v) for key, v in zip(OUTPUTS, values)}

    def initialise(self, length_m: float, superficial: float = 1.0, deep: float = 1.0) -> None:
        s = self.slave
        s.reset()
        s.setupExperiment(startTime=0.0)
        s.setInteger([self.vr["mesh.level"], self.vr["solver.method"], self.vr["integrator"]],
                     [self.config["mesh_level"], SOLVERS[self.config["solver"]],
                      INTEGRATORS[self.config["integrator"]]])
        s.setInteger([self.vr["model.order"]], [ORDERS[self.order]])
        if "max_step" in self.config:
            s.setReal([self.vr["time.max_step"]], [self.config["max_step"]])
        s.enterInitializationMode()
        self._set(mtu_length=length_m, mtu_velocity=0.0, activation=0.0,
                  superficial=superficial, deep=deep)
        s.exitInitializationMode()

    def passive(self, theta_deg: float) -> dict:
        self.initialise(mtu_length_m(theta_deg, self.fmu_path))
        return self._outputs()

    def isometric(self, a: float, superficial: float = 1.0, deep: float = 1.0) -> dict:
        self.initialise(mtu_length_m(ISO_ANGLE, self.fmu_path), superficial, deep)
        for k in range(N_STEPS):
            t = k * STEP
            self._set(activation=activation_at(a, t), mtu_velocity=0.0)
            self.slave.doStep(currentCommunicationPoint=t, communicationStepSize=STEP)
        return self._outputs()


def run_protocol(fmu_path: Path, level: int | None = None, solver: str = "newton",
                 integrator: str = "houbolt", progress: bool = True,
                 order: str = "full", max_step: float | None = None) -> dict:
    # fmpy is imported before the clock starts (about 0.3 s, once per Python process): the
    # protocol's time runs from reading and extracting the FMU to the last run's outputs.
    t_import = time.perf_counter()
    import fmpy.fmi2  # noqa: F401
    import_s = time.perf_counter() - t_import
    t0 = time.perf_counter()
    runs = ([("passive", th) for th in PASSIVE_ANGLES]
            + [("isometric", a) for a in ACTIVATIONS]
            + [("compartment", c) for c in ("deep_only", "superficial_only")])
    bar = Progress(len(runs), enabled=progress)
    result = {"source": "fmu", "config": None, "model_order": order, "passive": [],
              "isometric": [], "compartments": {}}
    drives = {"deep_only": (0.0, 1.0), "superficial_only": (1.0, 0.0)}
    with PaperRunner(fmu_path, level, solver, integrator, order, max_step) as runner:
        result["config"] = runner.config
        for kind, x in runs:
            if kind == "passive":
                bar.show(f"passive {x:+d} deg")
                out = runner.passive(x)
                result["passive"].append({"theta_deg": float(x),
                                          "mtu_length_m": mtu_length_m(x, fmu_path), **out})
            elif kind == "isometric":
                bar.show(f"isometric +30 deg a={x:.1f}")
                out = runner.isometric(x)
                result["isometric"].append({"activation": float(x), **out})
                if x == 1.0:
                    # "both halves" is exactly the a = 1 isometric run (drives 1, 1)
                    result["compartments"]["both"] = dict(out)
            else:
                bar.show(f"compartments {x}")
                sup, deep = drives[x]
                result["compartments"][x] = runner.isometric(1.0, superficial=sup, deep=deep)
            bar.advance()
        result["fmu_warnings"] = list(runner.warnings)
    bar.finish()
    c = result["compartments"]
    p = next(r["tendon_force_n"] for r in result["passive"] if r["theta_deg"] == ISO_ANGLE)
    f_ab, f_a, f_b = (c[k]["tendon_force_n"] for k in ("both", "deep_only", "superficial_only"))
    c["passive_force_n"] = p
    c["f_nl_total_n"] = f_ab - f_a - f_b
    c["f_nl_active_n"] = (f_ab - p) - (f_a - p) - (f_b - p)
    result["wall_time_s"] = time.perf_counter() - t0
    result["fmpy_import_s"] = import_s
    return result


# ---------------------------------------------------------------- report


def _within(value: float, target: float, tol: float) -> bool:
    return math.isfinite(value) and abs(value - target) <= tol


def report_rows(res: dict) -> list[tuple[str, str, str, str, str]]:
    """(quantity, model, target, paper, status) for every reported quantity."""
    rows = []
    passive = {r["theta_deg"]: r for r in res["passive"]}
    comp = res["compartments"]
    iso = {r["activation"]: r for r in res["isometric"]}
    deg = math.degrees

    def row(name, model, target="—", paper="—", ok=None):
        rows.append((name, model, target, paper, "" if ok is None else ("PASS" if ok else "MISS")))

    # targets first
    f = comp["both"]["tendon_force_n"]
    row("tendon force +30°, a=1 (N)", f"{f:.2f}",
        f"{IN_VIVO_FORCE_N:.2f} ± 10 % (in vivo)", f"{PAPER_FORCE_N:.2f}",
        _within(f, IN_VIVO_FORCE_N, 0.10 * IN_VIVO_FORCE_N))
    fa = comp["deep_only"]["tendon_force_n"]
    row("deep only F_A, +30°, a=1 (N)", f"{fa:.2f}", f"{PAPER_DEEP_N:.2f} ± 15 %",
        f"{PAPER_DEEP_N:.2f}", _within(fa, PAPER_DEEP_N, 0.15 * PAPER_DEEP_N))
    fb = comp["superficial_only"]["tendon_force_n"]
    row("superficial only F_B, +30°, a=1 (N)", f"{fb:.2f}", f"{PAPER_SUPERFICIAL_N:.2f} ± 15 %",
        f"{PAPER_SUPERFICIAL_N:.2f}", _within(fb, PAPER_SUPERFICIAL_N, 0.15 * PAPER_SUPERFICIAL_N))
    p = comp["passive_force_n"]
    row("passive force P at +30° (N)", f"{p:.2f}")
    row("F_A + F_B (total) (N)", f"{fa + fb:.2f}", "—", f"{PAPER_DEEP_N + PAPER_SUPERFICIAL_N:.2f}")
    row("F_nl total = F_AB - F_A - F_B (N)", f"{comp['f_nl_total_n']:.2f}", "< 0",
        f"{PAPER_FORCE_N - PAPER_DEEP_N - PAPER_SUPERFICIAL_N:.2f}",
        comp["f_nl_total_n"] < 0)
    row("F_nl active (F_AB < F_A + F_B) (N)", f"{comp['f_nl_active_n']:.2f}", "< 0", "—",
        comp["f_nl_active_n"] < 0)
    r20 = passive[20.0]
    for half in ("superficial", "deep"):
        length_mm = 1000.0 * r20[f"fascicle_{half}_length_m"]
        row(f"rest fascicle length 20°, {half} (mm)", f"{length_mm:.1f}",
            f"{REST_LENGTH_MM:.0f} ± {REST_LENGTH_TOL_MM:.0f}", "—",
            _within(length_mm, REST_LENGTH_MM, REST_LENGTH_TOL_MM))
    for half in ("superficial", "deep"):
        pen = deg(r20[f"fascicle_{half}_pennation_rad"])
        row(f"rest pennation 20°, {half} (deg)", f"{pen:.2f}",
            f"{REST_PENNATION_DEG:.0f} ± {REST_PENNATION_TOL_DEG:.0f}", "—",
            _within(pen, REST_PENNATION_DEG, REST_PENNATION_TOL_DEG))
    stroke = 1000.0 * (passive[30.0]["mtu_length_m"] - passive[-10.0]["mtu_length_m"])
    row("passive MTU stroke -10° → +30° (mm)", f"{stroke:.1f}",
        f"≈ {STROKE_MM:.0f} ± {STROKE_TOL_MM:.0f}", "—", _within(stroke, STROKE_MM, STROKE_TOL_MM))
    all_runs = [*res["passive"], *res["isometric"],
                *(comp[k] for k in ("both", "deep_only", "superficial_only"))]
    vmax = max(r["volume_error"] for r in all_runs)
    row("max volume error, all runs", f"{vmax:.2e}", f"≤ {VOLUME_ERROR_MAX:.0e}", "—",
        math.isfinite(vmax) and vmax <= VOLUME_ERROR_MAX)

    # everything else that is reported
    for th in PASSIVE_ANGLES:
        r = passive[float(th)]
        tag = f"passive {th:+d}°"
        row(f"{tag}: L_MT (mm)", f"{1000 * r['mtu_length_m']:.1f}")
        row(f"{tag}: tendon force (N)", f"{r['tendon_force_n']:.2f}")
        row(f"{tag}: fascicle sup / deep (mm)",
            f"{1000 * r['fascicle_superficial_length_m']:.1f} / {1000 * r['fascicle_deep_length_m']:.1f}")
        row(f"{tag}: pennation sup / deep (deg)",
            f"{deg(r['fascicle_superficial_pennation_rad']):.2f} / {deg(r['fascicle_deep_pennation_rad']):.2f}")
    for a in ACTIVATIONS:
        r = iso[a]
        tag = f"isometric +30°, a={a:.1f}"
        paper = f"{PAPER_FORCE_N:.2f}" if a == 1.0 else "—"
        target = f"{IN_VIVO_FORCE_N:.2f} (in vivo)" if a == 1.0 else "—"
        row(f"{tag}: tendon force (N)", f"{r['tendon_force_n']:.2f}", target, paper)
        row(f"{tag}: fascicle sup / deep (mm)",
            f"{1000 * r['fascicle_superficial_length_m']:.1f} / {1000 * r['fascicle_deep_length_m']:.1f}")
        row(f"{tag}: pennation sup / deep (deg)",
            f"{deg(r['fascicle_superficial_pennation_rad']):.2f} / {deg(r['fascicle_deep_pennation_rad']):.2f}")
    return rows


def format_table(res: dict) -> str:
    rows = report_rows(res)
    head = ("quantity", "model", "target", "paper", "")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(5)]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()
    cfg = res["config"]
    out = [f"MyoFEM paper protocol via FMU (mesh level {cfg['mesh_level']}, {cfg['solver']}, "
           f"{cfg['integrator']}"
           + (f", internal steps of {cfg['max_step'] * 1e3:g} ms" if "max_step" in cfg else "")
           + (", reduced-order model" if res.get("model_order") == "reduced" else "")
           + f"; {res['wall_time_s']:.2f} s, FMU read to the last output)",
           line(head), line(tuple("-" * w for w in widths))]
    out += [line(r) for r in rows]
    n_pass = sum(r[4] == "PASS" for r in rows)
    n_miss = sum(r[4] == "MISS" for r in rows)
    out.append(f"{n_pass} PASS, {n_miss} MISS")
    return "\n".join(out)


# ---------------------------------------------------------------- plots


def write_plots(res: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out = Path(out)
    files = []
    deg = np.degrees

    def fascicle_panels(x, rows, xlabel, title, fname, rest_band):
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
        for half, marker in (("superficial", "o"), ("deep", "s")):
            ax1.plot(x, [1000 * r[f"fascicle_{half}_length_m"] for r in rows], marker=marker,
                     label=half)
            ax2.plot(x, [deg(r[f"fascicle_{half}_pennation_rad"]) for r in rows], marker=marker,
                     label=half)
        if rest_band:
            ax1.errorbar([20], [REST_LENGTH_MM], yerr=[REST_LENGTH_TOL_MM], fmt="k_", capsize=6,
                         label="rest target (Ito 1998)")
            ax2.errorbar([20], [REST_PENNATION_DEG], yerr=[REST_PENNATION_TOL_DEG], fmt="k_",
                         capsize=6, label="rest target (Ito 1998)")
            ax1.axhspan(REST_LENGTH_MM - REST_LENGTH_TOL_MM, REST_LENGTH_MM + REST_LENGTH_TOL_MM,
                        color="0.9", zorder=0)
            ax2.axhspan(REST_PENNATION_DEG - REST_PENNATION_TOL_DEG,
                        REST_PENNATION_DEG + REST_PENNATION_TOL_DEG, color="0.9", zorder=0)
        ax1.set(xlabel=xlabel, ylabel="fascicle length (mm)")
        ax2.set(xlabel=xlabel, ylabel="pennation angle (deg)")
        for ax in (ax1, ax2):
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        fig.suptitle(title)
        fig.tight_layout()
        path = out / fname
        fig.savefig(path, dpi=120)
        plt.close(fig)
        files.append(path)

    passive = res["passive"]
    fascicle_panels([r["theta_deg"] for r in passive], passive, "ankle angle (deg, PF +)",
                    "Passive: fascicles vs ankle angle", "passive_fascicles.png", True)
    iso = res["isometric"]
    fascicle_panels([r["activation"] for r in iso], iso, "activation",
                    "Isometric at +30°: fascicles vs activation", "isometric_fascicles.png", False)

    fig, ax = plt.subplots(figsize=(6, 4))
    acts = [0.0] + [r["activation"] for r in iso]
    forces = [res["compartments"]["passive_force_n"]] + [r["tendon_force_n"] for r in iso]
    ax.plot(acts, forces, "o-", label="model (FMU)")
    ax.plot([1.0], [IN_VIVO_FORCE_N], "k*", ms=12, label=f"in vivo {IN_VIVO_FORCE_N} N")
    ax.plot([1.0], [PAPER_FORCE_N], "rD", ms=8, label=f"paper model {PAPER_FORCE_N} N")
    ax.set(xlabel="activation", ylabel="tendon force (N)",
           title="Isometric at +30°: tendon force vs activation")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = out / "isometric_force.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    files.append(path)

    c = res["compartments"]
    p = c["passive_force_n"]
    total = [c["both"]["tendon_force_n"], c["deep_only"]["tendon_force_n"],
             c["superficial_only"]["tendon_force_n"]]
    total.append(total[1] + total[2])
    active = [total[0] - p, total[1] - p, total[2] - p, (total[1] - p) + (total[2] - p)]
    paper = [PAPER_FORCE_N, PAPER_DEEP_N, PAPER_SUPERFICIAL_N, PAPER_DEEP_N + PAPER_SUPERFICIAL_N]
    labels = ["F_AB (both)", "F_A (deep)", "F_B (superficial)", "F_A + F_B"]
    x = np.arange(len(labels))
    w = 0.27
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for off, vals, lab in ((-w, total, "model, total"), (0, active, "model, active (− P)"),
                           (w, paper, "paper model")):
        bars = ax.bar(x + off, vals, w, label=lab)
        ax.bar_label(bars, fmt="%.0f", fontsize=7)
    ax.set_xticks(x, labels)
    ax.set(ylabel="tendon force (N)",
           title=f"Compartments at +30°, a = 1 (P = {p:.1f} N; "
                 f"F_nl active = {c['f_nl_active_n']:.1f} N)")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "compartments.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    files.append(path)
    return files


# ---------------------------------------------------------------- main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu", type=Path, default=DEFAULT_FMU)
    ap.add_argument("--out", type=Path, default=Path("results/paper"))
    ap.add_argument("--level", type=int, default=None,
                    help="mesh level (default: the FMU's start value)")
    ap.add_argument("--solver", choices=sorted(SOLVERS), default="newton")
    ap.add_argument("--integrator", choices=sorted(INTEGRATORS), default="houbolt")
    ap.add_argument("--model-order", choices=sorted(ORDERS), default="full",
                    help="full finite-element model or the reduced-order model (model.order)")
    ap.add_argument("--max-step", type=float, default=None,
                    help="time.max_step, s (default: the preset's)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)

    try:
        res = run_protocol(args.fmu, args.level, args.solver, args.integrator,
                           progress=not args.quiet, order=args.model_order,
                           max_step=args.max_step)
    except Exception as e:  # a real error: FMU missing, a call failed, ...
        sys.stderr.write(f"\npaper_fmu: {type(e).__name__}: {e}\n")
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    json_path = args.out / "paper_fmu.json"
    json_path.write_text(json.dumps(res, indent=2) + "\n")
    files = write_plots(res, args.out)
    print(format_table(res))
    print(f"wrote {json_path}")
    for f in files:
        print(f"wrote {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
