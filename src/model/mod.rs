//! The tibialis anterior muscle as a co-simulation model: inputs → state → outputs.
//! SI units at this interface (m, m/s, N, rad); the solver inside works in mm, N, MPa.
//!
//! The muscle is the parametric TA mesh of [`crate::ta`] solved by
//! [`crate::simulation::Simulation`]. Boundary conditions: the bone surface of the deep
//! half and the proximal end of the superficial aponeurosis are fixed; the distal tendon
//! end is moved along the line of action by ΔL = L_MT − L_MT,ref (its transverse motion
//! held). Inside a communication step `[t, t + h]` the tendon end follows
//! `L(τ) = L_MT(t) + v_MT(t)(τ − t)`, the first-order extrapolation of the inputs set at t.

mod config;
mod error;
mod io;
mod state;

pub use config::ModelConfig;
pub use error::{ModelError, StiffnessError};
pub use io::{InputRates, Inputs, OutputSet, Outputs, MTU_LENGTH_RANGE, MTU_SPEED_MAX};

use crate::assembly::FeSystem;
use crate::mesh::LineKind;
use crate::params::NonlinearSolver;
use crate::simulation::{BodyState, Mode, Simulation, StepReport};
use crate::solver::nonlinear::Settings;
use crate::ta::build_ta;
use crate::ta::geometry::fascicle_geometry;
use crate::ta::geometry::Confinement;

/// One muscle instance (`Send`: instances may live on different threads).
pub struct Muscle {
    cfg: ModelConfig,
    sim: Simulation,
    l_mt_ref_mm: f64,
    tendon_end: Vec<usize>,
    /// Central-aponeurosis node lines at mid-width, superficial and deep face, proximal →
    /// distal (their last nodes are the aponeurosis–tendon junction).
    apo_lines: [Vec<usize>; 2],
    compartments: Vec<String>,
    /// Simulation time (s) and the tendon-end displacement (mm) of the converged state.
    time: f64,
    bc_mm: f64,
    inputs: Option<Inputs>,
    last: StepReport,
    /// The work of a take-over (`Muscle::take_over`), counted in the next step's report.
    pending_work: Option<StepReport>,
    initial: BodyState,
    cache: Option<Outputs>,
    /// Initial equilibria solved so far, by the bits of `mtu.length`, with the report of
    /// the solve (at most [`INIT_CACHE`]): initialising at a length seen before restores
    /// the state instead of solving again (the solve is deterministic, so the state is
    /// the same bit for bit). Not part of the FMU state.
    init_cache: Vec<InitialEquilibrium>,
    init_from_cache: bool,
}

/// Initial equilibria kept per instance.
const INIT_CACHE: usize = 8;

/// Step (s) of the Houbolt projection of a lifted state ([`Muscle::project_lifted`]): a
/// numerical choice, measured at the hand-over of `tests/python/test_reduced_fmu.py`
/// (largest force gap to a full instance after it, factorisations of the projection):
/// 50 µs over 0.5 ms: 0.049 %, 50; 50 µs over 0.1 ms: 0.10 %, 26; 0.1 ms over 2 ms:
/// 0.11 %, 128; 1 ms over 10 ms: 0.55 %, 1181 (longer holds relax the body away from
/// the moving state it is to go on from; none: 1.58 %, 1053 in the step).
const PROJECTION_STEP: f64 = 5e-5;
/// Span (s) of the Houbolt projection: ten steps of [`PROJECTION_STEP`].
const PROJECTION_SPAN: f64 = 5e-4;

/// What [`Muscle::project_lifted`] did.
enum Projection {
    /// The lifted state meets the volume tolerance: left as it is.
    NotNeeded,
    /// Moved onto the volume constraints, by these steps.
    Projected(StepReport),
    /// The steps failed: the lifted state is kept.
    Failed,
}

/// A solved initial equilibrium: the state, and what the last evaluation left behind
/// that outputs read (internal forces for the reaction, element volume ratios).
struct InitialEquilibrium {
    length_bits: u64,
    state: BodyState,
    f_int: Vec<f64>,
    elem_state: Vec<crate::assembly::ElemState>,
    report: StepReport,
    /// ∂u/∂L there, once [`Muscle::start_moving`] has solved for it.
    rate: Option<Vec<f64>>,
}

fn finite_in(name: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), ModelError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ModelError::InvalidInput(format!(
            "{name} = {v} {unit} is outside [{lo}, {hi}] {unit}"
        )))
    }
}

impl Muscle {
    /// Builds the mesh and the solver structures (symbolic factorisation) for `cfg`.
    pub fn new(cfg: &ModelConfig) -> Result<Muscle, ModelError> {
        cfg.validate()?;
        let ta = match cfg.divisions {
            Some(dv) => crate::ta::geometry::build_ta_with(dv, cfg.three_heads, &cfg.geometry),
            None => build_ta(cfg.mesh_level, cfg.three_heads, &cfg.geometry),
        }
        .map_err(|e| ModelError::InvalidParameter(e.to_string()))?;
        let mesh = ta.mesh;
        let n = mesh.nodes.len();
        let set = |name: &str| -> Result<Vec<usize>, ModelError> {
            mesh.node_set(name)
                .map(|s| s.to_vec())
                .ok_or_else(|| ModelError::InvalidParameter(format!("mesh lacks node set {name}")))
        };
        let bone = set("bone")?;
        let proximal = set("proximal_end")?;
        let tendon_end = set("tendon_end")?;
        let apo_lines = [set("central_apo_mid")?, set("central_apo_mid_deep")?];
        // The superficial aponeurosis' proximal end: proximal nodes above the muscle.
        let y_apo = ta.central_apo_thickness_mm / 2.0 + ta.superficial_thickness_mm - 1e-9;
        let mut prescribed = vec![false; 3 * n];
        for &nd in bone
            .iter()
            .chain(proximal.iter().filter(|&&nd| mesh.nodes[nd][1] >= y_apo))
        {
            prescribed[3 * nd..3 * nd + 3].fill(true);
        }
        for &nd in &tendon_end {
            prescribed[3 * nd..3 * nd + 3].fill(true);
        }
        let walls = Walls {
            y_top: ta.central_apo_thickness_mm / 2.0
                + ta.superficial_thickness_mm
                + ta.superficial_apo_thickness_mm,
            z_side: ta.width_mm / 2.0,
            x_end: ta.apo_end_x_mm,
            y_bed: -ta.central_apo_thickness_mm / 2.0,
        };
        let g = &cfg.geometry;
        confine(&mut prescribed, &mesh, walls, g.confinement, g.tendon_bed);
        let compartments = mesh.compartments.clone();
        let mut sys = FeSystem::new(mesh, &cfg.materials, &prescribed)
            .map_err(|e| ModelError::InvalidParameter(e.to_string()))?;
        // The finer meshes assemble on the rayon pool (bit-identical to serial); the
        // default and coarse ones stay serial, so that many instances stepping in
        // parallel threads do not oversubscribe the cores.
        sys.parallel = cfg.mesh_level >= 2;
        let mut sim =
            Simulation::new(sys).map_err(|e| ModelError::InvalidParameter(e.to_string()))?;
        sim.solver = cfg.solver.kind;
        sim.settings = Settings {
            abs_tol: cfg.solver.abs_tol,
            rel_tol: cfg.solver.rel_tol,
            du_tol: cfg.solver.du_tol,
            max_iterations: cfg.solver.max_iterations,
            max_updates: cfg.solver.max_broyden_updates,
            ..Settings::default()
        };
        sim.volume_tol = cfg.solver.volume_tol;
        sim.max_cutbacks = cfg.solver.max_cutbacks;
        sim.step_tol = cfg.time.tolerance;
        let initial = sim.state();
        Ok(Muscle {
            cfg: cfg.clone(),
            sim,
            l_mt_ref_mm: ta.l_mt_ref_mm,
            tendon_end,
            apo_lines,
            compartments,
            time: 0.0,
            bc_mm: 0.0,
            inputs: None,
            last: StepReport::default(),
            pending_work: None,
            initial,
            cache: None,
            init_cache: Vec::new(),
            init_from_cache: false,
        })
    }

    pub fn config(&self) -> &ModelConfig {
        &self.cfg
    }

    /// The central-aponeurosis face lines and the tendon-end nodes (for
    /// [`geometry_outputs`]).
    pub(crate) fn series_nodes(&self) -> (&[Vec<usize>; 2], &[usize]) {
        (&self.apo_lines, &self.tendon_end)
    }

    /// The finite-element body (mesh, state) for exports and diagnostics.
    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    /// Mutable access to the body, inside the crate only: the reduced-order model
    /// evaluates its residuals on the muscle's own system and state (`crate::rom`).
    /// Changing the state here bypasses the model's bookkeeping of time and boundary
    /// conditions, so the cached equilibria and outputs are dropped.
    pub(crate) fn simulation_mut(&mut self) -> &mut Simulation {
        self.init_cache.clear();
        self.cache = None;
        &mut self.sim
    }

    /// Most continuation stages per sub-step of a step without inertia (12 unless set;
    /// 0 switches the continuation off, which the stress and envelope tools compare
    /// against). The cached initial equilibria were found with the old setting and are
    /// dropped.
    pub fn set_continuation_stages(&mut self, stages: usize) {
        self.init_cache.clear();
        self.cache = None;
        self.sim.continuation_stages = stages;
    }

    /// Scale β of the pseudo-transient relaxation of a step whose direct solve failed
    /// (see `Simulation::pseudo_transient`; quasi-static and Houbolt steps; 0 switches it
    /// off, which the stress and envelope tools compare against). The cached initial
    /// equilibria are dropped.
    pub fn set_pseudo_transient(&mut self, beta: f64) {
        self.init_cache.clear();
        self.cache = None;
        self.sim.pseudo_transient = beta;
    }

    /// Whether Newton's tangent takes the initial-stress pressure of the state each solve
    /// starts from (see `Simulation::frozen_geometric_pressure`; on unless switched off,
    /// which the envelope tool and `release_probe` compare against). Converged states
    /// are the same either way; the path to them, and so the internal steps a hard step
    /// takes, are not. The cached initial equilibria are dropped.
    pub fn set_frozen_geometric_pressure(&mut self, on: bool) {
        self.init_cache.clear();
        self.cache = None;
        self.sim.frozen_geometric_pressure = on;
    }

    /// Whether, on steps without inertia, Newton's tangent takes the geometric pressure
    /// linearised from the last tangent's point instead of the start's (see
    /// `Simulation::linearised_geometric_pressure`; on unless switched off, which the
    /// envelope tool and `release_probe` compare against). Converged states are the same
    /// either way. The cached initial equilibria are dropped.
    pub fn set_linearised_geometric_pressure(&mut self, on: bool) {
        self.init_cache.clear();
        self.cache = None;
        self.sim.linearised_geometric_pressure = on;
    }

    /// Whether a communication step whose activation jumps takes its first fixed Houbolt
    /// step as two halves (see `Simulation::halve_at_jumps`; on unless switched off, to
    /// measure without). The cached initial equilibria are dropped.
    pub fn set_halve_at_jumps(&mut self, on: bool) {
        self.init_cache.clear();
        self.cache = None;
        self.sim.halve_at_jumps = on;
    }

    /// Whether a release whose direct solve failed (a step without inertia) is solved
    /// again from the nearest kept passive equilibrium before the relaxation (see
    /// `Simulation::passive_starts`; on unless switched off, which the stress and
    /// envelope tools compare against). The cached initial equilibria are dropped.
    pub fn set_passive_starts(&mut self, on: bool) {
        self.init_cache.clear();
        self.cache = None;
        self.sim.passive_starts = on;
    }

    /// Whether Newton's line search works on the step's potential (`true`) or on ‖R‖
    /// (see `Settings::energy_line_search`). The cached initial equilibria are dropped.
    pub fn set_energy_line_search(&mut self, on: bool) {
        self.init_cache.clear();
        self.cache = None;
        self.sim.settings.energy_line_search = on;
    }

    /// Starts (`true`, with an empty log) or stops recording every step attempt's
    /// residual norms and outcome in `simulation().trace` (diagnostics of hard steps).
    pub fn set_trace(&mut self, on: bool) {
        self.sim.trace = on.then(Vec::new);
    }

    /// Reference (stress-free) muscle–tendon length (m).
    pub fn reference_length(&self) -> f64 {
        self.l_mt_ref_mm * 1e-3
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    /// Report of the last step or initialisation.
    pub fn last_report(&self) -> &StepReport {
        &self.last
    }

    /// Whether the last [`Muscle::initialize`] restored an equilibrium solved before
    /// (same `mtu.length`) instead of solving.
    pub fn initialized_from_cache(&self) -> bool {
        self.init_from_cache
    }

    /// Compartment names in input order ("superficial", "deep"; or "A", "B", "C").
    pub fn compartment_names(&self) -> Vec<String> {
        self.compartments.clone()
    }

    /// Checks inputs: finite, activation and drives in [0, 1], length and speed in range.
    pub fn check_inputs(&self, u: &Inputs) -> Result<(), ModelError> {
        let (lo, hi) = MTU_LENGTH_RANGE;
        finite_in("mtu.length", u.mtu_length, lo, hi, "m")?;
        finite_in(
            "mtu.velocity",
            u.mtu_velocity,
            -MTU_SPEED_MAX,
            MTU_SPEED_MAX,
            "m/s",
        )?;
        finite_in("activation", u.activation, 0.0, 1.0, "")?;
        if u.drives.len() != self.compartments.len() {
            return Err(ModelError::InvalidInput(format!(
                "{} compartment drives given, the model has {}",
                u.drives.len(),
                self.compartments.len()
            )));
        }
        for (d, name) in u.drives.iter().zip(&self.compartments) {
            finite_in(&format!("compartment.{name}.drive"), *d, 0.0, 1.0, "")?;
        }
        Ok(())
    }

    /// Per-line activation: activation × the drive of the fibre's compartment.
    fn line_activation(&self, u: &Inputs) -> Vec<f64> {
        self.sim
            .sys
            .mesh
            .lines
            .iter()
            .map(|l| match l.kind {
                LineKind::Active { compartment, .. } => u.activation * u.drives[compartment],
                LineKind::Tendon { .. } => 0.0,
            })
            .collect()
    }

    /// Quasi-static passive equilibrium at `u.mtu_length` (the muscle starts relaxed
    /// whatever `u.activation` says; activation acts from the first step on), reached
    /// from the reference state in increments of at most 2 mm; time reset to 0. A length
    /// initialised before on this instance restores that equilibrium instead.
    pub fn initialize(&mut self, u: &Inputs) -> Result<(), ModelError> {
        self.check_inputs(u)?;
        let key = u.mtu_length.to_bits();
        let target = u.mtu_length * 1e3 - self.l_mt_ref_mm;
        if let Some(c) = self.init_cache.iter().find(|c| c.length_bits == key) {
            self.sim
                .set_state(&c.state)
                .map_err(|e| ModelError::BadState(e.to_string()))?;
            self.sim.sys.f_int.clone_from(&c.f_int);
            self.sim.sys.elem_state.clone_from(&c.elem_state);
            let rep = c.report.clone();
            self.initialized(rep, target, u, true);
            return Ok(());
        }
        self.init_from_cache = false;
        self.sim
            .set_state(&self.initial)
            .map_err(|e| ModelError::BadState(e.to_string()))?;
        let zero = vec![0.0; self.sim.sys.mesh.lines.len()];
        let n = (target.abs() / 2.0).ceil().max(1.0);
        let ends = &self.tendon_end;
        let bc = |t: f64, out: &mut [f64]| set_tendon_end(ends, t * target, out);
        // The initial equilibrium is solved with at least the default iteration and
        // cut-back limits: settings meant to make steps cheap (or to provoke discards)
        // must not make the instance impossible to initialise.
        let res = with_default_limits(&mut self.sim, |sim| {
            sim.advance(0.0, 1.0, &bc, &zero, Mode::Static, 1.0 / n)
        });
        match res {
            Ok(rep) => {
                self.sim.settle();
                if self.init_cache.len() >= INIT_CACHE {
                    self.init_cache.remove(0);
                }
                self.init_cache.push(InitialEquilibrium {
                    length_bits: key,
                    state: self.sim.state(),
                    f_int: self.sim.sys.f_int.clone(),
                    elem_state: self.sim.sys.elem_state.clone(),
                    report: rep.clone(),
                    rate: None,
                });
                self.initialized(rep, target, u, false);
                Ok(())
            }
            Err(e) => {
                self.sim
                    .set_state(&self.initial)
                    .map_err(|e| ModelError::BadState(e.to_string()))?;
                Err(ModelError::NotConverged(format!(
                    "initial equilibrium at mtu.length = {} m: {e}",
                    u.mtu_length
                )))
            }
        }
    }

    /// Bookkeeping of a reached initial equilibrium (solved, or restored from the cache).
    fn initialized(&mut self, rep: StepReport, target_mm: f64, u: &Inputs, from_cache: bool) {
        self.last = rep;
        self.pending_work = None;
        self.time = 0.0;
        self.bc_mm = target_mm;
        self.inputs = Some(u.clone());
        self.cache = None;
        self.init_from_cache = from_cache;
        self.start_moving(u.mtu_length.to_bits(), u.mtu_velocity * 1e3);
    }

    /// ∂u/∂L (mm/mm) at the present state under the static load: the response of the
    /// body to a unit tendon-end displacement, K_ff ∂u_f = −K_fp e, 1 on the tendon end's
    /// x dofs and 0 on the other fixed ones. At the reference state it is the reduced
    /// model's affine lifting (`rom::train::linear_lifting`). The state's own evaluation
    /// (what outputs read) is kept.
    pub(crate) fn length_rate(&mut self) -> Result<Vec<f64>, ModelError> {
        let sim = &mut self.sim;
        let u0 = sim.u.clone();
        let mut du = vec![0.0; u0.len()];
        for &nd in &self.tendon_end {
            du[3 * nd] = 1.0;
        }
        let load = sim.static_load();
        let mut r = vec![0.0; sim.sys.n_free()];
        let (f_int, elem_state) = (sim.sys.f_int.clone(), sim.sys.elem_state.clone());
        let solved = sim
            .sys
            .evaluate(&u0, &load, &mut r, true, Some(&du))
            .map_err(|e| ModelError::NotConverged(e.to_string()))
            .and_then(|_| {
                sim.chol
                    .factorize(&sim.sys.values)
                    .map_err(|e| ModelError::NotConverged(e.to_string()))
            });
        (sim.sys.f_int, sim.sys.elem_state) = (f_int, elem_state);
        solved?;
        let mut df: Vec<f64> = sim.sys.kfp_du.iter().map(|v| -v).collect();
        sim.chol.solve(&mut df);
        for (i, &g) in sim.sys.dofs.free_dofs.iter().enumerate() {
            du[g] = df[i];
        }
        Ok(du)
    }

    /// A Houbolt start consistent with the MTU velocity `v` (mm/s) of the initial inputs:
    /// the history levels u₋ₖ = u₀ − k h v ∂u/∂L of a body in steady motion through the
    /// initial equilibrium (h = `time.max_step`), with ∂u/∂L the equilibrium's response
    /// to a unit tendon-end displacement (one tangent, one solve: K_ff ∂u_f = −K_fp e).
    /// Without it the body starts at rest while its tendon end moves: Houbolt's velocity
    /// formula then makes the first sub-steps' fibre velocities 11/6 and 2/3 of the
    /// motion's, an artificial start-up transient whose size grows with h. At rest
    /// (v = 0), on quasi-static steps, or if the solve fails, the history stays at rest.
    /// ∂u/∂L is kept with the cached initial equilibrium of `length_bits`, so that a
    /// restored one costs no evaluation.
    fn start_moving(&mut self, length_bits: u64, v: f64) {
        if v == 0.0 || self.cfg.time.integrator != crate::params::IntegratorKind::Houbolt {
            return;
        }
        let entry = self
            .init_cache
            .iter()
            .position(|c| c.length_bits == length_bits);
        let du = match entry.and_then(|i| self.init_cache[i].rate.clone()) {
            // Kept with the initial equilibrium: a restored one needs no evaluation.
            Some(du) => du,
            None => match self.length_rate() {
                Ok(du) if du.iter().all(|v| v.is_finite()) => {
                    // The initialisation's report counts the tangent and its factorisation.
                    self.last.factorizations += 1;
                    self.last.residual_evaluations += 1;
                    if let Some(i) = entry {
                        self.init_cache[i].rate = Some(du.clone());
                    }
                    du
                }
                _ => return,
            },
        };
        let rate: Vec<f64> = du.iter().map(|b| v * b).collect();
        self.sim.hist =
            crate::integrator::History::moving(&self.sim.u, &rate, self.cfg.time.max_step);
    }

    /// Advances from `t` to `t + h`: activation held, the tendon end moved along
    /// `L_MT(t) + v_MT(t)(τ − t)` (plus the blend of any mismatch at t, see below), so
    /// that it ends at `L_MT(t) + v_MT(t) h`. On `Err` the state is exactly that at `t`.
    pub fn step(&mut self, t: f64, h: f64, u: &Inputs) -> Result<(), ModelError> {
        self.check_inputs(u)?;
        if !(h.is_finite() && h > 0.0) {
            return Err(ModelError::InvalidInput(format!(
                "step size h = {h} s must be finite and > 0"
            )));
        }
        if !t.is_finite() {
            return Err(ModelError::InvalidInput(format!(
                "time t = {t} s must be finite"
            )));
        }
        self.hold_outputs();
        let act = self.line_activation(u);
        let (l0, v) = (u.mtu_length * 1e3 - self.l_mt_ref_mm, u.mtu_velocity * 1e3);
        // A mismatch between the tendon end and the input at t (an importer that sets a
        // new length, or Jacobi coupling) is blended out linearly over the step rather
        // than applied as a jump, so that a cut-back sub-step sees a smaller change.
        let gap = self.bc_mm - l0;
        let ends = &self.tendon_end;
        let bc = |tau: f64, out: &mut [f64]| {
            let s = (tau - t) / h;
            set_tendon_end(ends, l0 + v * (tau - t) + gap * (1.0 - s), out)
        };
        let mode = Mode::new(self.cfg.time.integrator, self.cfg.time.max_step);
        match self
            .sim
            .advance(t, t + h, &bc, &act, mode, self.cfg.time.max_step)
        {
            Ok(rep) => {
                self.last = self.with_pending_work(rep);
                self.time = t + h;
                self.bc_mm = l0 + v * h;
                self.inputs = Some(u.clone());
                self.cache = None;
                Ok(())
            }
            Err(e) => Err(ModelError::NotConverged(format!(
                "step t = {t} s, h = {h} s: {e}"
            ))),
        }
    }

    /// [`Muscle::step`] with activation and drives on linear ramps inside the step:
    /// `a(τ) = a(t) + ȧ (τ − t)` and `d_i(τ) = d_i(t) + ḋ_i (τ − t)`, each clamped to
    /// [0, 1]. Every internal step takes the inputs at its end time (the implicit schemes
    /// are evaluated there); cut-backs inside one keep its value. Zero rates are `step`
    /// exactly. On `Err` the state is exactly that at `t`.
    pub fn step_ramped(
        &mut self,
        t: f64,
        h: f64,
        u: &Inputs,
        rates: &InputRates,
    ) -> Result<(), ModelError> {
        let drive_rate = |i: usize| rates.drives.get(i).copied().unwrap_or(0.0);
        let ramps = rates.activation != 0.0 || (0..u.drives.len()).any(|i| drive_rate(i) != 0.0);
        if !ramps {
            return self.step(t, h, u);
        }
        self.check_inputs(u)?;
        if !(rates.activation.is_finite() && rates.drives.iter().all(|r| r.is_finite())) {
            return Err(ModelError::InvalidInput(
                "activation and drive rates must be finite".into(),
            ));
        }
        if !(h.is_finite() && h > 0.0 && t.is_finite()) {
            return Err(ModelError::InvalidInput(format!(
                "step t = {t} s, h = {h} s: t must be finite and h finite and > 0"
            )));
        }
        let max_step = self.cfg.time.max_step;
        let n = ((h / max_step) * (1.0 - 1e-9)).ceil().max(1.0) as usize;
        let (l0, v) = (u.mtu_length * 1e3 - self.l_mt_ref_mm, u.mtu_velocity * 1e3);
        let gap = self.bc_mm - l0;
        let ends = self.tendon_end.clone();
        let bc = |tau: f64, out: &mut [f64]| {
            let s = (tau - t) / h;
            set_tendon_end(&ends, l0 + v * (tau - t) + gap * (1.0 - s), out)
        };
        let mode = Mode::new(self.cfg.time.integrator, max_step);
        let backup = self.sim.state();
        self.hold_outputs();
        let mut rep = StepReport::default();
        for k in 0..n {
            let (ta, tb) = (
                t + h * k as f64 / n as f64,
                t + h * (k + 1) as f64 / n as f64,
            );
            let mut at = u.clone();
            at.activation = (u.activation + rates.activation * (tb - t)).clamp(0.0, 1.0);
            for (i, d) in at.drives.iter_mut().enumerate() {
                *d = (*d + drive_rate(i) * (tb - t)).clamp(0.0, 1.0);
            }
            let act = self.line_activation(&at);
            match self.sim.advance(ta, tb, &bc, &act, mode, max_step) {
                Ok(r) => rep.accumulate(r),
                Err(e) => {
                    self.sim
                        .set_state(&backup)
                        .map_err(|e| ModelError::BadState(e.to_string()))?;
                    return Err(ModelError::NotConverged(format!(
                        "step t = {t} s, h = {h} s (ramped inputs): {e}"
                    )));
                }
            }
        }
        self.last = self.with_pending_work(rep);
        self.time = t + h;
        self.bc_mm = l0 + v * h;
        let mut end = u.clone();
        end.activation = (u.activation + rates.activation * h).clamp(0.0, 1.0);
        for (i, d) in end.drives.iter_mut().enumerate() {
            *d = (*d + drive_rate(i) * h).clamp(0.0, 1.0);
        }
        self.inputs = Some(end);
        self.cache = None;
        Ok(())
    }

    /// Fills the output cache with the basic outputs of the present (converged) state
    /// before a step: a failed step leaves the system's internal forces and element
    /// states at its last attempt, and the outputs must still be those of the state the
    /// step kept.
    fn hold_outputs(&mut self) {
        self.outputs_selected(OutputSet::default());
    }

    /// Tendon force (N): the reaction the tendon end needs along the line of action.
    pub fn tendon_force(&mut self) -> f64 {
        self.outputs_selected(OutputSet::default()).tendon_force
    }

    /// Tendon stiffness dF/dL_MT of the converged state (N/mm): the elastic tangent
    /// with the tendon end moved by a unit amount and the rest of the body following
    /// linearly (K_ff Δu_f = −K_fp Δu_p), evaluated as a central difference of the
    /// reaction along that direction (one-sided where one side cannot be evaluated).
    /// Rate effects are left out (force–velocity factor 1): this is the elastic stiffness
    /// of the current state, activation and memory included. The state is left as it was.
    pub fn tendon_stiffness_n_per_mm(&mut self) -> Result<f64, StiffnessError> {
        let sim = &mut self.sim;
        let saved = (sim.sys.f_int.clone(), sim.sys.elem_state.clone());
        let nd = sim.u.len();
        let mut dp = vec![0.0; nd];
        set_tendon_end(&self.tendon_end, 1.0, &mut dp);
        let load = sim.static_load();
        let nf = sim.sys.n_free();
        let mut r = vec![0.0; nf];
        let tangent = sim
            .sys
            .evaluate(&sim.u, &load, &mut r, true, Some(&dp))
            .map_err(StiffnessError::Assembly)
            .and_then(|_| {
                sim.chol
                    .factorize(&sim.sys.values)
                    .map_err(StiffnessError::Linear)
            });
        let k = tangent.and_then(|()| {
            let f0 = sim.sys.reaction(&self.tendon_end, [1.0, 0.0, 0.0]);
            let mut df: Vec<f64> = sim.sys.kfp_du.iter().map(|v| -v).collect();
            sim.chol.solve(&mut df);
            for (i, &g) in sim.sys.dofs.free_dofs.iter().enumerate() {
                dp[g] = df[i];
            }
            let eps = 1e-4;
            let mut force = |s: f64| {
                let u: Vec<f64> = sim.u.iter().zip(&dp).map(|(a, b)| a + s * b).collect();
                sim.sys.evaluate(&u, &load, &mut r, false, None)?;
                Ok(sim.sys.reaction(&self.tendon_end, [1.0, 0.0, 0.0]))
            };
            let (plus, minus) = (force(eps), force(-eps));
            difference(plus, minus, f0, eps).map_err(StiffnessError::Perturbed)
        });
        (sim.sys.f_int, sim.sys.elem_state) = saved;
        k
    }

    /// All outputs of the current converged state (each computed once per state).
    pub fn outputs(&mut self) -> Outputs {
        self.outputs_selected(OutputSet::ALL)
    }

    /// The outputs with only the selected derived quantities evaluated: the tendon force,
    /// volume error and solver counters always (they come with the converged state),
    /// fascicle geometry and tendon stiffness only when asked for (the stiffness costs
    /// one assembly and factorisation). Unselected, not yet computed fields are NaN.
    pub fn outputs_selected(&mut self, sel: OutputSet) -> Outputs {
        let cache = self.cache.get_or_insert_with(|| {
            Outputs::basic(
                self.sim.sys.reaction(&self.tendon_end, [1.0, 0.0, 0.0]),
                self.sim.max_volume_error(),
                self.last.iterations as u64,
                self.last.factorizations as u64,
            )
        });
        if sel.geometry && cache.fascicle_superficial_length.is_nan() {
            let x = self.sim.positions();
            geometry_outputs(
                &self.sim.sys.mesh,
                &self.apo_lines,
                &self.tendon_end,
                &x,
                cache,
            );
        }
        let mut o = cache.clone();
        if sel.stiffness && o.tendon_stiffness.is_nan() {
            // The documented fallback of `Outputs::tendon_stiffness`.
            o.tendon_stiffness = self.tendon_stiffness_n_per_mm().map_or(0.0, |k| k * 1e3);
            if let Some(c) = self.cache.as_mut() {
                c.tendon_stiffness = o.tendon_stiffness;
            }
        }
        o
    }

    /// Takes over a state computed elsewhere (the reduced model's, lifted to the full
    /// mesh, when the FMU falls back to the full model): displacements, Houbolt history,
    /// fibre memories and activation from `st`; the time, the tendon-end displacement
    /// (mm) and the inputs of that state. With `pressures` (the mixed reduced form's
    /// element pressures), the multipliers are set so that the full model's element
    /// pressures λ_e + κ_e(Θ_e − 1) at this state are those pressures.
    ///
    /// Both integrators go on from that state once it is moved onto the full model's
    /// volume constraints ([`Muscle::project_lifted`]; on Houbolt steps with the lifted
    /// velocities kept): the reduced space leaves element volume errors of ≈ 1e-2 (the
    /// full model's are ≈ 1e-5), and neither a Houbolt step nor a static solve takes them
    /// out directly (a static solve stalls, |R| ≈ 5e4 N on the shipped `fast` model).
    /// Quasi-static steps go on from the projected state directly, not from a static
    /// equilibrium at fv = 1, whose jump the next step's backward-difference fibre rate
    /// would see. If the projection fails, a quasi-static take-over equilibrates the
    /// lifted state at the same tendon end, activation and memories: statically;
    /// failing that, after 10 ms of Houbolt relaxation at rest (1 ms steps: the inertia
    /// regularises the first iterations); failing that, the full model restarts from its
    /// passive equilibrium at that length with the lifted memories, and the next step
    /// takes the activation on as an activation step. If the passive equilibrium fails
    /// too, the take-over fails with `NotConverged` and nothing changes.
    ///
    /// The work of the take-over (iterations of the projection, factorisations and
    /// residual evaluations of all of it) is counted in the next step's report, so that
    /// the hand-over step's `solver.factorizations` output shows it.
    pub(crate) fn take_over(
        &mut self,
        st: &BodyState,
        time: f64,
        bc_mm: f64,
        inputs: &Inputs,
        pressures: Option<&[f64]>,
    ) -> Result<(), ModelError> {
        self.check_inputs(inputs)?;
        let backup = self.sim.state();
        let work0 = (self.sim.chol.factorizations, self.sim.sys.evaluations);
        let mut iterations = 0;
        let bad = |e: &dyn std::fmt::Display| ModelError::BadState(format!("take-over: {e}"));
        self.sim.set_state(st).map_err(|e| bad(&e))?;
        let mut r = vec![0.0; self.sim.sys.n_free()];
        let load = self.sim.static_load();
        let u = self.sim.u.clone();
        let mut eval = |sim: &mut Simulation| sim.sys.evaluate(&u, &load, &mut r, false, None);
        let done = eval(&mut self.sim).and_then(|_| {
            if let Some(p) = pressures {
                let sys = &mut self.sim.sys;
                for (e, &pe) in p.iter().enumerate().take(sys.lambda.len()) {
                    sys.lambda[e] = pe - sys.vol[e].kappa * (sys.elem_state[e].theta - 1.0);
                }
                eval(&mut self.sim)?;
            }
            Ok(())
        });
        if let Err(e) = done {
            self.sim.set_state(&backup).map_err(|e| bad(&e))?;
            return Err(bad(&e));
        }
        if self.cfg.time.integrator == crate::params::IntegratorKind::QuasiStatic {
            let lifted = self.sim.state();
            // The projected state (or a lifted one within the volume tolerance) is a state
            // the quasi-static steps go on from directly: a static solve there (fv = 1)
            // would drop the fibres' motion, and the next step's backward-difference rate
            // would see that jump (measured: 1.8 % off a full instance at the hand-over,
            // decaying over 50 ms, against 0.11 % without it).
            let projected = match self.project_lifted(time, bc_mm)? {
                Projection::NotNeeded => Ok(()),
                Projection::Projected(rep) => {
                    iterations = rep.iterations;
                    Ok(())
                }
                Projection::Failed => Err(ModelError::NotConverged("projection failed".into())),
            };
            let from_lifted = projected
                .or_else(|_| {
                    self.sim.set_state(&lifted).map_err(|e| bad(&e))?;
                    self.equilibrate(time, bc_mm)
                })
                .or_else(|_| {
                    self.sim.set_state(&lifted).map_err(|e| bad(&e))?;
                    self.relax(time, bc_mm)
                });
            let res = from_lifted.or_else(|_| {
                // From the passive equilibrium at this length, with the lifted memories.
                let mut passive = inputs.clone();
                passive.mtu_length = (bc_mm + self.l_mt_ref_mm) * 1e-3;
                passive.activation = 0.0;
                self.initialize(&passive)?;
                let mut s = self.sim.state();
                s.memory.clone_from(&lifted.memory);
                self.sim.set_state(&s).map_err(|e| bad(&e))
            });
            if let Err(e) = res {
                self.sim.set_state(&backup).map_err(|e| bad(&e))?;
                return Err(ModelError::NotConverged(format!(
                    "the full model's equilibrium at the reduced state: {e}"
                )));
            }
        } else if let Projection::Projected(rep) = self.project_lifted(time, bc_mm)? {
            iterations = rep.iterations;
        }
        self.time = time;
        self.bc_mm = bc_mm;
        self.inputs = Some(inputs.clone());
        self.last = StepReport::default();
        self.pending_work = Some(StepReport {
            iterations,
            factorizations: (self.sim.chol.factorizations - work0.0) as usize,
            residual_evaluations: (self.sim.sys.evaluations - work0.1) as usize,
            ..StepReport::default()
        });
        self.cache = None;
        Ok(())
    }

    /// `rep` with the work of a take-over before it added (iterations, factorisations and
    /// residual evaluations), which is then cleared.
    fn with_pending_work(&mut self, mut rep: StepReport) -> StepReport {
        if let Some(w) = self.pending_work.take() {
            rep.iterations += w.iterations;
            rep.factorizations += w.factorizations;
            rep.residual_evaluations += w.residual_evaluations;
        }
        rep
    }

    /// Moves a lifted state that Houbolt steps go on from onto the full model's volume
    /// constraints, keeping its velocities and accelerations: Houbolt steps of
    /// [`PROJECTION_STEP`] over [`PROJECTION_SPAN`] with everything held (tendon end,
    /// activation), from the state at rest, at frozen model time. On steps that short the
    /// inertia M/h² dominates the tangent, so the steps move the body by about the least
    /// change in the mass norm that brings it to equilibrium and its element volumes to
    /// the tolerance; the multipliers converge with it. The change Δu is then added to
    /// every level of the lifted history (so the differences, the velocity and
    /// acceleration the reduced model had, are kept) and the lifted memories and
    /// activation are restored. `None`, with the lifted state kept, if the steps fail,
    /// or if the lifted state meets the volume tolerance already (then the steps would
    /// only move it: they start at rest, where the force–velocity factor is 1).
    ///
    /// Why: the reduced state leaves element volume errors of up to ≈ 3e-2 (the 20 + 5
    /// mode `default-3.3ms.rom` trained on 0.2–1.5 Hz, 596 of 824 elements above the 1e-3
    /// tolerance at the hand-over of `tests/python/test_reduced_fmu.py`). A Houbolt step
    /// straight from it must make that correction inside one step: 6 cut-backs, 192
    /// sub-steps and 1053 factorisations, and the correction is left in the history as a
    /// velocity, so the next step's tendon force dips 1.6 % below a full instance's. A static solve from
    /// it fails at the first multiplier update (|R| 11 N → 4e-6 N at the lifted
    /// multipliers, then 2.9e5 N).
    fn project_lifted(&mut self, time: f64, bc_mm: f64) -> Result<Projection, ModelError> {
        let bad = |e: &dyn std::fmt::Display| ModelError::BadState(format!("take-over: {e}"));
        if self.sim.max_volume_error() <= self.sim.volume_tol {
            return Ok(Projection::NotNeeded);
        }
        let lifted = self.sim.state();
        self.sim.settle();
        let act = self.sim.activation.clone();
        let ends = &self.tendon_end;
        let bc = |_: f64, out: &mut [f64]| set_tendon_end(ends, bc_mm, out);
        let dt = PROJECTION_STEP;
        // Fixed steps: the error control would take them long.
        let step_tol = std::mem::replace(&mut self.sim.step_tol, 0.0);
        let held = self.sim.advance(
            time,
            time + PROJECTION_SPAN,
            &bc,
            &act,
            Mode::Houbolt { dt },
            dt,
        );
        self.sim.step_tol = step_tol;
        match held {
            Ok(rep) => {
                let mut s = self.sim.state();
                let du: Vec<f64> = s.u.iter().zip(&lifted.u).map(|(a, b)| a - b).collect();
                s.hist = lifted.hist.clone();
                for level in s.hist.levels.iter_mut() {
                    for (x, d) in level.iter_mut().zip(&du) {
                        *x += d;
                    }
                }
                s.memory.clone_from(&lifted.memory);
                s.activation.clone_from(&lifted.activation);
                s.next_step = lifted.next_step;
                self.sim.set_state(&s).map_err(|e| bad(&e))?;
                Ok(Projection::Projected(rep))
            }
            Err(_) => {
                self.sim.set_state(&lifted).map_err(|e| bad(&e))?;
                Ok(Projection::Failed)
            }
        }
    }

    /// Relaxes the present state at rest towards equilibrium with Houbolt steps of 1 ms
    /// over 10 ms at the tendon end `bc_mm` (inertia regularises the first iterations),
    /// then a static step from there; the history is then at rest.
    fn relax(&mut self, time: f64, bc_mm: f64) -> Result<(), ModelError> {
        self.sim.settle();
        let dt = 1e-3;
        let houbolt = Mode::Houbolt { dt };
        hold_tendon_end(
            &mut self.sim,
            &self.tendon_end,
            time,
            0.01,
            bc_mm,
            houbolt,
            dt,
        )?;
        self.equilibrate(time, bc_mm)
    }

    /// A static step (no rates, no inertia) to the tendon end at `bc_mm` with the present
    /// activation and memories, with at least the default iteration and cut-back limits.
    fn equilibrate(&mut self, time: f64, bc_mm: f64) -> Result<(), ModelError> {
        let ends = &self.tendon_end;
        with_default_limits(&mut self.sim, |sim| {
            hold_tendon_end(sim, ends, time, 1.0, bc_mm, Mode::Static, 1.0)
        })
    }

    /// Back to the state right after `new` (for sweeps through `fmi2Reset`).
    pub fn reset(&mut self) {
        self.sim
            .set_state(&self.initial)
            .expect("own initial state");
        self.time = 0.0;
        self.bc_mm = 0.0;
        self.inputs = None;
        self.last = StepReport::default();
        self.pending_work = None;
        self.cache = None;
    }
}

/// dF/dx from F(x + h) and F(x − h): the central difference, or the one-sided one with
/// F(x) = `f0` where one side could not be evaluated; the error of `plus` if neither
/// could. Shared by the full and the reduced model's tendon stiffness.
pub(crate) fn difference<E>(
    plus: Result<f64, E>,
    minus: Result<f64, E>,
    f0: f64,
    h: f64,
) -> Result<f64, E> {
    match (plus, minus) {
        (Ok(a), Ok(b)) => Ok((a - b) / (2.0 * h)),
        (Ok(a), Err(_)) => Ok((a - f0) / h),
        (Err(_), Ok(b)) => Ok((f0 - b) / h),
        (Err(e), Err(_)) => Err(e),
    }
}

/// Runs `f` with at least the default nonlinear-iteration and cut-back limits on `sim`,
/// and puts the configured ones back afterwards.
fn with_default_limits<R>(sim: &mut Simulation, f: impl FnOnce(&mut Simulation) -> R) -> R {
    let (settings, cutbacks) = (sim.settings.clone(), sim.max_cutbacks);
    let d = NonlinearSolver::default();
    sim.settings.max_iterations = settings.max_iterations.max(d.max_iterations);
    sim.max_cutbacks = cutbacks.max(d.max_cutbacks);
    let r = f(sim);
    sim.settings = settings;
    sim.max_cutbacks = cutbacks;
    r
}

/// Advances `sim` for `span` s from `time` with the tendon end (`ends`) held at `bc_mm`
/// (mm) and the present activation, in `mode` on internal steps of at most `max_step`.
fn hold_tendon_end(
    sim: &mut Simulation,
    ends: &[usize],
    time: f64,
    span: f64,
    bc_mm: f64,
    mode: Mode,
    max_step: f64,
) -> Result<(), ModelError> {
    let act = sim.activation.clone();
    let bc = |_: f64, out: &mut [f64]| set_tendon_end(ends, bc_mm, out);
    sim.advance(time, time + span, &bc, &act, mode, max_step)
        .map(|_| ())
        .map_err(|e| ModelError::NotConverged(e.to_string()))
}

/// The geometry outputs of the body at positions `x` (fascicle lengths and pennation,
/// free-tendon elongation, central-aponeurosis strain) into `o`; `apo` are the two
/// central-aponeurosis face lines, `end` the tendon-end nodes. Shared with the reduced
/// model, which evaluates them on its lifted state.
pub(crate) fn geometry_outputs(
    mesh: &crate::mesh::Mesh,
    apo: &[Vec<usize>; 2],
    end: &[usize],
    x: &[[f64; 3]],
    o: &mut Outputs,
) {
    let (elong, strain) = series_geometry(apo, end, &mesh.nodes, x);
    o.tendon_elongation = elong * 1e-3;
    o.aponeurosis_central_strain = strain;
    let geo = |name: &str| {
        mesh.chains
            .iter()
            .position(|c| c.name == name)
            .map(|c| fascicle_geometry(mesh, x, c))
    };
    let (sup, deep) = (geo("superficial"), geo("deep"));
    o.fascicle_superficial_length = sup.map_or(f64::NAN, |g| g.length_mm * 1e-3);
    o.fascicle_deep_length = deep.map_or(f64::NAN, |g| g.length_mm * 1e-3);
    o.fascicle_superficial_pennation = sup.map_or(f64::NAN, |g| g.pennation_rad);
    o.fascicle_deep_pennation = deep.map_or(f64::NAN, |g| g.pennation_rad);
}

/// Free-tendon elongation (mm) and mean central-aponeurosis strain at positions `x`
/// against the reference positions `x0`: the aponeurosis mid-line is the midpoint of its
/// two face lines `apo`, the tendon end the mean of the `end` nodes.
fn series_geometry(
    apo: &[Vec<usize>; 2],
    end: &[usize],
    x0: &[[f64; 3]],
    x: &[[f64; 3]],
) -> (f64, f64) {
    let mid = |p: &[[f64; 3]], i: usize| -> [f64; 3] {
        let (a, b) = (p[apo[0][i]], p[apo[1][i]]);
        std::array::from_fn(|c| 0.5 * (a[c] + b[c]))
    };
    let dist = |a: [f64; 3], b: [f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let mean = |p: &[[f64; 3]]| -> [f64; 3] {
        let n = end.len().max(1) as f64;
        std::array::from_fn(|c| end.iter().map(|&e| p[e][c]).sum::<f64>() / n)
    };
    let n = apo[0].len().min(apo[1].len());
    let arc = |p: &[[f64; 3]]| (1..n).map(|i| dist(mid(p, i), mid(p, i - 1))).sum::<f64>();
    let tendon = |p: &[[f64; 3]]| dist(mean(p), mid(p, n - 1));
    (tendon(x) - tendon(x0), arc(x) / arc(x0) - 1.0)
}

fn set_tendon_end(ends: &[usize], d_mm: f64, out: &mut [f64]) {
    for &nd in ends {
        out[3 * nd] = d_mm;
    }
}

/// Where the belly's faces are in the reference state (mm): the superficial face y, the
/// sides ±z, the end x of the central aponeurosis (the belly's distal end) and the free
/// tendon's deep face y.
#[derive(Clone, Copy)]
struct Walls {
    y_top: f64,
    z_side: f64,
    x_end: f64,
    /// y of the free tendon's deep face.
    y_bed: f64,
}

/// Marks the displacement components the sliding walls hold: those of `c` (see
/// [`Confinement`]), y on the superficial face and z on the two sides, for the belly's
/// nodes (x up to the end of the central aponeurosis); and with `bed` y on the free
/// tendon's deep face beyond it ([`crate::ta::TaParams::tendon_bed`]).
fn confine(prescribed: &mut [bool], mesh: &crate::mesh::Mesh, w: Walls, c: Confinement, bed: bool) {
    let eps = 1e-6;
    for (nd, x) in mesh.nodes.iter().enumerate() {
        if x[0] > w.x_end + eps {
            if bed && x[1] <= w.y_bed + eps {
                prescribed[3 * nd + 1] = true;
            }
            continue;
        }
        if matches!(c, Confinement::Fascia | Confinement::Compartment) && x[1] >= w.y_top - eps {
            prescribed[3 * nd + 1] = true;
        }
        if matches!(c, Confinement::Compartment) && x[2].abs() >= w.z_side - eps {
            prescribed[3 * nd + 2] = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assembly::AssemblyError;

    /// When the tangent cannot be evaluated (here: every element inverted, a state no
    /// input reaches, so it is written into the body directly), the stiffness says why,
    /// and the output is the documented fallback 0 N/m, not NaN.
    #[test]
    fn tendon_stiffness_reports_why_it_failed_and_the_output_falls_back_to_zero() {
        let cfg = ModelConfig {
            mesh_level: 0,
            ..ModelConfig::default()
        };
        let mut m = Muscle::new(&cfg).unwrap();
        let drives = vec![1.0; m.compartment_names().len()];
        m.initialize(&Inputs::held(300.0, 0.0, &drives)).unwrap();
        assert!(m.tendon_stiffness_n_per_mm().unwrap() > 0.0);
        // x = −X: the mirror image, det F = −1 everywhere.
        for (n, p) in m.sim.sys.mesh.nodes.clone().iter().enumerate() {
            for c in 0..3 {
                m.sim.u[3 * n + c] = -2.0 * p[c];
            }
        }
        m.cache = None;
        match m.tendon_stiffness_n_per_mm() {
            Err(StiffnessError::Assembly(AssemblyError::Inverted { .. })) => {}
            other => panic!("expected an inverted-element error, got {other:?}"),
        }
        assert_eq!(m.outputs().tendon_stiffness, 0.0);
    }
}
