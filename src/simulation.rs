//! One finite-element body in time: the converged state, the history the integrator
//! needs, the fibre memories, and the step driver (predictor, Newton or Broyden,
//! augmented-Lagrangian volume updates, automatic cut-back).

use serde::{Deserialize, Serialize};

use crate::assembly::{AssemblyError, FeSystem, Load};
use crate::integrator::{History, Houbolt};
use crate::material::active::Memory;
use crate::mesh::LineKind;
use crate::params::{IntegratorKind, SolverKind};
use crate::solver::linear::{LinearError, SparseCholesky};
use crate::solver::nonlinear::{self, EvalError, Problem, Settings, SolveError, Stats};

/// How a step treats time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// Equilibrium without rates: no inertia, force–velocity factor 1.
    Static,
    /// Equilibrium with fibre rates by backward difference over `dt`.
    QuasiStatic { dt: f64 },
    /// Houbolt with inertia, step `dt`.
    Houbolt { dt: f64 },
}

impl Mode {
    pub fn new(kind: IntegratorKind, dt: f64) -> Self {
        match kind {
            IntegratorKind::Houbolt => Mode::Houbolt { dt },
            IntegratorKind::QuasiStatic => Mode::QuasiStatic { dt },
        }
    }
    fn with_dt(self, dt: f64) -> Self {
        match self {
            Mode::Static => Mode::Static,
            Mode::QuasiStatic { .. } => Mode::QuasiStatic { dt },
            Mode::Houbolt { .. } => Mode::Houbolt { dt },
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    Solve(SolveError),
    /// The factorisation for the predictor failed.
    Linear(LinearError),
}

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepError::Solve(e) => write!(f, "{e}"),
            StepError::Linear(e) => write!(f, "linear solver: {e}"),
        }
    }
}

impl std::error::Error for StepError {}

/// A [`BodyState`] whose sizes are not those of this body's mesh.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StateMismatch {
    /// The part that does not fit: "u", "history", "memory", "lambda" or "activation".
    pub part: &'static str,
    pub expected: usize,
    pub got: usize,
}

impl std::fmt::Display for StateMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "state does not match this mesh ({}: {} values, the mesh needs {})",
            self.part, self.got, self.expected
        )
    }
}

impl std::error::Error for StateMismatch {}

/// Totals over a step (or a sequence of sub-steps).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    /// Nonlinear iterations of the accepted sub-steps.
    pub iterations: usize,
    /// Numeric factorisations; over an [`Simulation::advance`] those of every attempt,
    /// failed sub-steps before a cut-back included.
    pub factorizations: usize,
    pub substeps: usize,
    pub cutbacks: usize,
    pub volume_updates: usize,
    /// Residual evaluations, with or without tangent (line-search trials included; over
    /// an advance, failed attempts too).
    pub residual_evaluations: usize,
    pub max_volume_error: f64,
    /// Residual norms of the last nonlinear solve.
    pub residuals: Vec<f64>,
    /// Continuation stages of sub-steps whose direct solve failed (0: none needed).
    pub continuation_stages: usize,
    /// Sub-steps solved by the pseudo-transient fallback.
    #[serde(default)]
    pub pseudo_transient: usize,
    /// Sub-steps (releases) solved from a kept passive equilibrium.
    #[serde(default)]
    pub passive_start: usize,
    /// Converged sub-steps rejected by the error control (their local error estimate
    /// was above the tolerance) and repeated with a shorter step.
    #[serde(default)]
    pub rejected: usize,
    /// Intervals whose error-controlled steps failed and that were solved again from
    /// their start on fixed steps.
    #[serde(default)]
    pub fixed_fallback: usize,
}

impl StepReport {
    /// Adds the counts of the accepted report `r` (a sub-step's or an interval's), keeps
    /// the larger volume error and `r`'s residual history. [`Simulation::advance`]
    /// then sets its work counters from the solver objects, failed attempts included.
    pub fn accumulate(&mut self, r: StepReport) {
        self.iterations += r.iterations;
        self.factorizations += r.factorizations;
        self.substeps += r.substeps;
        self.cutbacks += r.cutbacks;
        self.volume_updates += r.volume_updates;
        self.residual_evaluations += r.residual_evaluations;
        self.continuation_stages += r.continuation_stages;
        self.pseudo_transient += r.pseudo_transient;
        self.passive_start += r.passive_start;
        self.rejected += r.rejected;
        self.fixed_fallback += r.fixed_fallback;
        self.max_volume_error = self.max_volume_error.max(r.max_volume_error);
        self.residuals = r.residuals;
    }

    fn add(&mut self, s: &Stats) {
        self.iterations += s.iterations;
        self.residuals = s.residuals.clone();
    }
}

/// The dynamic state of a body (what an FMU state must capture).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BodyState {
    pub u: Vec<f64>,
    pub hist: History,
    pub memory: Vec<Option<f64>>,
    pub lambda: Vec<f64>,
    /// Per-line activation of the converged state.
    pub activation: Vec<f64>,
    /// The step the error control proposes for the next internal step (s; 0: none yet,
    /// the first one is the largest step). Part of the state, so that a restored state
    /// repeats the same internal steps.
    #[serde(default)]
    pub next_step: f64,
}

pub struct Simulation {
    pub sys: FeSystem,
    pub chol: SparseCholesky,
    /// Converged displacement (all dofs).
    pub u: Vec<f64>,
    pub hist: History,
    pub memory: Vec<Memory>,
    pub settings: Settings,
    pub solver: SolverKind,
    /// Largest |Θ − 1| accepted at convergence.
    pub volume_tol: f64,
    pub max_volume_updates: usize,
    pub max_cutbacks: usize,
    /// Per-line activation of the last converged step.
    pub activation: Vec<f64>,
    /// When `Some`, every step attempt appends one line: its step, the residual norms of
    /// each nonlinear solve and the outcome (diagnostics of hard steps).
    pub trace: Option<Vec<String>>,
    /// Most continuation stages per sub-step before it counts as failed (0: none, a
    /// failed direct solve goes straight to a cut-back). Used by the steps without
    /// inertia (quasi-static and static); Houbolt steps cut back.
    pub continuation_stages: usize,
    /// Shift scale β of the pseudo-transient relaxation ([`Simulation::relax`]) that
    /// steps without inertia try when their direct solve fails, before the continuation
    /// in λ: the first pseudo-inertia is c₀ M with c₀ = β · mean diag K / mean nodal
    /// mass. 0: off.
    pub pseudo_transient: f64,
    /// Whether Newton's tangent takes the initial-stress pressure of the state each solve
    /// starts from until an iterate is as well balanced (see [`Simulation::solve_from`];
    /// `true` unless switched off to measure the consistent tangent, the method before).
    pub frozen_geometric_pressure: bool,
    /// Whether, on steps without inertia, the tangent at an iterate less balanced than the
    /// start takes the pressure linearised from the last tangent's point instead of the
    /// start's (see [`Simulation::solve_from`]; `true` unless switched off to measure the
    /// start's pressure, the method before).
    pub linearised_geometric_pressure: bool,
    /// Whether an interval whose activation jumps (by more than [`ACTIVATION_JUMP`] on
    /// some line) takes its first fixed Houbolt step as two halves (`true` unless
    /// switched off to measure without).
    pub halve_at_jumps: bool,
    /// Passive equilibria of recent steps without inertia (all activations exactly 0),
    /// one per tendon-end position ([`PASSIVE_STARTS`] at most): the start a release
    /// tries when its direct solve fails ([`Simulation::solve_with_load`]). A solver aid,
    /// not part of the state: a step started from one ends on the same equations.
    passive: Vec<PassiveStart>,
    /// Whether a release whose direct solve failed tries the kept passive equilibria
    /// (`true` unless switched off to measure the method without them).
    pub passive_starts: bool,
    /// Local error tolerance of the internal (Houbolt or quasi-static) steps (mm; 0: fixed
    /// steps), see [`Simulation::advance`].
    pub step_tol: f64,
    /// The step proposed for the next internal step (s; 0: none, start at the largest).
    pub next_step: f64,
}

/// A converged passive equilibrium: the prescribed values it was solved for, its
/// displacement and its volume multipliers.
#[derive(Clone, Debug)]
struct PassiveStart {
    prescribed: Vec<f64>,
    u: Vec<f64>,
    lambda: Vec<f64>,
}

/// Most passive equilibria kept, and the spacing (mm, largest prescribed-value
/// difference) below which a new one replaces the nearest instead of being added.
const PASSIVE_STARTS: usize = 16;
const PASSIVE_SPACING: f64 = 0.5;

/// A stage of the walk from a kept passive equilibrium solved in at most this many
/// Newton iterations doubles the next stage. On the `fast` map (`myofem envelope
/// --presets fast`) the walk's five cases went from 69 / 69 / 69 / 126 / 139 to
/// 51 / 51 / 51 / 59 / 69 factorisations (the dearest release inside the ranges 23× →
/// 17× an ordinary step), no other case changed; at 4, 5 or 6 the dearest took 48, 48
/// and 46 (`examples/release_probe.rs -- fast 1 0 -1 0.001 0.285`).
const WALK_GROW_ITERATIONS: usize = 3;

/// What a step attempt may try when its direct solve fails, before it counts as failed
/// (and its caller cuts the step back).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Remedies {
    /// Nothing, with the full iteration budget: a step that nothing retries shorter
    /// ([`Simulation::step`], a fixed sub-step when no cut-back is allowed, an
    /// error-controlled one at the smallest step).
    None,
    /// Nothing, and a solve whose ‖R‖ is still above its start after [`DIVERGED_AFTER`]
    /// iterations is given up, because the caller retries the step shorter: the first
    /// attempt of a fixed Houbolt sub-step and of an error-controlled one. (The dearest
    /// `default` release, one 10 ms step: its failing 5 ms attempts each ran 8
    /// iterations before the stagnation test stopped them, at ‖R‖ 10³× their start;
    /// given up after 4, the step takes the same sub-steps, 153 → 136 factorisations,
    /// 47.65 → 47.64 N. Asking for a tenfold gain instead, as the remedies' direct
    /// solves do, also cut back steps that were converging slowly: a jump 0 → 0.6 from
    /// rest on level 0 (the hand-over test of tests/rom.rs) was cut back, at 28
    /// factorisations, and the map's median ordinary 10 ms step rose from 9 to 10.)
    Shorter,
    /// The passive start (steps without inertia), the pseudo-transient relaxation
    /// ([`Simulation::relax`]), then the continuation in λ ([`Simulation::continuation`]).
    All,
    /// [`Remedies::All`] without the direct solve first: straight to the relaxation. A
    /// fixed Houbolt sub-step after a cut-back whose previous sub-step in the same
    /// interval was relaxed after its direct solve had failed (the ringing after a
    /// release, in which the next direct solve often fails the same way; see
    /// `advance_fixed`).
    Relaxed,
}

/// Iteration limit and absolute tolerance (N) of an intermediate continuation stage.
const CONTINUATION_ITERATIONS: usize = 8;
const CONTINUATION_TOL: f64 = 10.0;
/// Iterations after which a solve that has not reduced ‖R‖ tenfold is abandoned (when
/// a remedy can take over; a [`Remedies::Shorter`] attempt asks only for net progress).
pub(crate) const DIVERGED_AFTER: usize = 4;
/// [`DIVERGED_AFTER`] of a [`Remedies::Shorter`] attempt of the full model with the
/// geometric pressure frozen ([`Simulation::solve_from`]): its iteration through an
/// activation jump climbs to ‖R‖ 10³× its start and comes back down in 4–5 iterations
/// (the dearest `default` release, 1 → 0 at 318 mm isometric, 10 ms: |R| 38, 4·10⁴,
/// 4.7·10⁴, 4.1·10⁴, 2.7·10², converged at the 6th), which the rule of 4 gave up, cut
/// back and relaxed: 57 factorisations against 16 with 5 or 6 (`release_probe default 1
/// 0 0 0.01 0.318`). The reduced model keeps 4 (its tangent has no such term). An
/// attempt still contracting by then is kept going (`contracting`, `src/solver/nonlinear.rs`).
const FROZEN_SHORTER_AFTER: usize = 6;
/// The gain in ‖R‖ a [`Remedies::Shorter`] attempt must show after [`DIVERGED_AFTER`]
/// iterations (see there).
const SHORTER_GAIN: f64 = 1.0;

/// `s` for an attempt that a shorter one retries when it fails ([`Remedies::Shorter`];
/// the reduced model's sub-steps take the same rule): given up when ‖R‖ is still above
/// its start after `after` iterations ([`DIVERGED_AFTER`], or [`FROZEN_SHORTER_AFTER`]
/// with the start's geometric pressure).
pub(crate) fn retried_shorter(s: &mut Settings, after: usize) {
    s.diverged_after = s.diverged_after.min(after);
    s.diverged_gain = SHORTER_GAIN;
}

/// Whether the per-line activation `new` differs from `old` by more than
/// [`ACTIVATION_JUMP`] on some line: an interval that halves its first Houbolt step
/// (`Simulation::halve_at_jumps`, `Rom::halve_at_jumps`).
pub(crate) fn activation_jumps(new: &[f64], old: &[f64]) -> bool {
    new.iter()
        .zip(old)
        .any(|(a, b)| (a - b).abs() > ACTIVATION_JUMP)
}
/// A change of some line's activation by more than this within one interval takes the
/// interval's first fixed Houbolt step as two halves ([`Simulation::halve_at_jumps`]);
/// the rest of the interval runs at the nominal step. The fibres' force rises or falls
/// within a few ms of a jump, and the preset's 3.3 ms step through it is far from the
/// time-converged answer. On the bench's activation-step scene (0 → 1 at +10°,
/// `default`), against the same scene on 0.25 ms steps with the same rule: the largest
/// force error 5.3 % on plain 3.3 ms steps (the first output after the jump 213.1 N
/// against 228.6 N), 2.4 % with the whole interval on halves (222.5 N, the sub-steps the
/// cut-back of a failed first attempt used to give before the tangent's geometric
/// pressure was frozen, `Simulation::solve_from`), 0.89 % with the first step halved
/// (232.1 N), and 0.84 % on 1 ms steps. Cost, one 10 ms step at 318 mm: 1 → 0 isometric
/// 16 / 29 / 22 factorisations, 0 → 1 15 / 31 / 20. 0.2 lies above the gait cycle's
/// largest change per 10 ms (0.13, its first step from the passive start), so the
/// bench's gait steps are untouched.
const ACTIVATION_JUMP: f64 = 0.2;
/// Default shift scale β of [`Simulation::pseudo_transient`].
const PTC_BETA: f64 = 1e-5;
/// Most stages of [`Simulation::relax`], and the shift ratio c/c₀ at which it ends.
const PTC_STAGES: usize = 30;
const PTC_END: f64 = 1e-6;
/// Failed stages after which the relaxation gives up (a step it cannot relax, e.g. a
/// released muscle on a slack tendon, is left to the continuation and the cut-back).
const PTC_FAILURES: usize = 4;
/// ‖R‖ (N) of the step's equations below which the relaxation tries the plain solve.
const PTC_FINAL: f64 = 1.0;
/// A relaxation stage is solved to this fraction of the imbalance it starts from: on
/// Houbolt steps to a tenth (the dearest `default` release, with the other two cut-back
/// rules, 124 → 116 factorisations, the same force to 0.01 N; its 0.03 mm
/// error-controlled run 534 → 513 with a tenfold gain asked of the first attempt), on
/// quasi-static steps to a hundredth (the `fast` maps were measured with it; not
/// re-measured at a tenth).
const PTC_STAGE_REDUCTION: f64 = 1e-2;
const PTC_STAGE_REDUCTION_HOUBOLT: f64 = 0.1;
/// Smallest load increment of the continuation.
const CONTINUATION_MIN_DLAMBDA: f64 = 1.0 / 64.0;

struct StepProblem<'a> {
    sys: &'a mut FeSystem,
    chol: &'a mut SparseCholesky,
    load: &'a Load,
    /// Full displacement; prescribed entries hold their target values.
    full: Vec<f64>,
    /// Free displacements of the last evaluation.
    last: Vec<f64>,
    /// ‖R‖ after each iteration (filled only when tracing).
    observed: Option<Vec<f64>>,
    /// Largest entry of each Newton direction (mm; filled only when tracing).
    directions: Option<Vec<f64>>,
    /// Continuation: the residual solved for is R(u) − s·R₀ (see [`Simulation::continuation`]).
    offset: Option<(f64, &'a [f64])>,
    /// ‖R‖ of the state the solve started from (the first one observed): an iterate with
    /// ‖R‖ at most this is balanced enough for the consistent tangent (with the
    /// geometric pressure frozen, see [`Simulation::solve_from`]).
    balanced: Option<f64>,
    /// The last observed iterate was that balanced: the next tangent takes its pressure.
    refreeze: bool,
    /// On steps without inertia ([`Simulation::linearises_geometric_pressure`]): the point
    /// the last tangent was factorised at (all dofs; the start before the first), from
    /// which the next tangent's pressure is linearised when it is not balanced.
    linearised_from: Option<Vec<f64>>,
}

impl StepProblem<'_> {
    fn shift_residual(&self, r: &mut [f64]) {
        if let Some((s, r0)) = self.offset {
            for (a, b) in r.iter_mut().zip(r0) {
                *a -= s * b;
            }
        }
    }
}

impl StepProblem<'_> {
    fn scatter(&mut self, u: &[f64]) {
        for (i, &d) in self.sys.dofs.free_dofs.iter().enumerate() {
            self.full[d] = u[i];
        }
    }
}

fn eval_err(e: AssemblyError) -> EvalError {
    match e {
        AssemblyError::Inverted { element } => EvalError::Inverted { element },
        AssemblyError::NonFinite => EvalError::NonFinite,
    }
}

impl Problem for StepProblem<'_> {
    fn n(&self) -> usize {
        self.sys.n_free()
    }
    fn residual(&mut self, u: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
        self.last.clone_from_slice(u);
        self.scatter(u);
        self.sys
            .evaluate(&self.full, self.load, r, false, None)
            .map_err(eval_err)?;
        self.shift_residual(r);
        Ok(())
    }
    fn residual_and_factorize(&mut self, u: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
        self.last.clone_from_slice(u);
        self.scatter(u);
        if self.refreeze && self.sys.geometric_pressure.is_some() {
            self.sys.freeze_geometric_pressure(&self.full);
        } else if let Some(from) = self.linearised_from.as_ref() {
            self.sys.linearise_geometric_pressure(from, &self.full);
        }
        if let Some(from) = self.linearised_from.as_mut() {
            from.clone_from(&self.full);
        }
        self.sys
            .evaluate(&self.full, self.load, r, true, None)
            .map_err(eval_err)?;
        self.shift_residual(r);
        self.chol
            .factorize(&self.sys.values)
            .map_err(|_| EvalError::Singular)
    }
    fn solve(&mut self, rhs: &mut [f64]) {
        self.chol.solve(rhs);
        if let Some(d) = self.directions.as_mut() {
            d.push(rhs.iter().fold(0.0f64, |m, v| m.max(v.abs())));
        }
    }
    /// With the geometric pressure frozen (or linearised), the start's ‖R‖: below it the
    /// tangent is the consistent one.
    fn linear_until(&self) -> Option<f64> {
        self.sys.geometric_pressure.as_ref().and(self.balanced)
    }
    fn observe(&mut self, residual: f64) {
        let balanced = *self.balanced.get_or_insert(residual);
        self.refreeze = residual <= balanced;
        if let Some(o) = self.observed.as_mut() {
            o.push(residual);
        }
    }
}

impl Simulation {
    pub fn new(sys: FeSystem) -> Result<Self, LinearError> {
        let chol = SparseCholesky::new(&sys.pattern)?;
        let n = 3 * sys.mesh.nodes.len();
        let nl = sys.mesh.lines.len();
        Ok(Simulation {
            chol,
            u: vec![0.0; n],
            hist: History::at_rest(&vec![0.0; n], 1.0),
            memory: vec![Memory::default(); nl],
            settings: Settings::default(),
            solver: SolverKind::Newton,
            volume_tol: 1e-3,
            max_volume_updates: 8,
            max_cutbacks: 6,
            activation: vec![0.0; nl],
            trace: None,
            continuation_stages: 12,
            pseudo_transient: PTC_BETA,
            frozen_geometric_pressure: true,
            linearised_geometric_pressure: true,
            halve_at_jumps: true,
            passive: Vec::new(),
            passive_starts: true,
            step_tol: 0.0,
            next_step: 0.0,
            sys,
        })
    }

    pub fn state(&self) -> BodyState {
        BodyState {
            u: self.u.clone(),
            hist: self.hist.clone(),
            memory: self.memory.iter().map(|m| m.0).collect(),
            lambda: self.sys.lambda.clone(),
            activation: self.activation.clone(),
            next_step: self.next_step,
        }
    }

    pub fn set_state(&mut self, s: &BodyState) -> Result<(), StateMismatch> {
        let n = self.u.len();
        let hist = s.hist.levels.iter().map(Vec::len).find(|&l| l != n);
        let parts = [
            ("u", n, s.u.len()),
            ("history", n, hist.unwrap_or(n)),
            ("memory", self.memory.len(), s.memory.len()),
            ("lambda", self.sys.lambda.len(), s.lambda.len()),
            ("activation", self.activation.len(), s.activation.len()),
        ];
        if let Some((part, expected, got)) = parts.into_iter().find(|(_, e, g)| e != g) {
            return Err(StateMismatch {
                part,
                expected,
                got,
            });
        }
        self.u.clone_from(&s.u);
        self.hist = s.hist.clone();
        for (m, v) in self.memory.iter_mut().zip(&s.memory) {
            m.0 = *v;
        }
        self.sys.lambda.clone_from(&s.lambda);
        self.activation.clone_from(&s.activation);
        self.next_step = s.next_step;
        Ok(())
    }

    /// Current nodal positions x = X + u.
    pub fn positions(&self) -> Vec<[f64; 3]> {
        self.sys
            .mesh
            .nodes
            .iter()
            .enumerate()
            .map(|(n, p)| {
                [
                    p[0] + self.u[3 * n],
                    p[1] + self.u[3 * n + 1],
                    p[2] + self.u[3 * n + 2],
                ]
            })
            .collect()
    }

    /// Largest |Θ − 1| of the last evaluation.
    pub fn max_volume_error(&self) -> f64 {
        self.sys
            .elem_state
            .iter()
            .fold(0.0f64, |m, s| m.max((s.theta - 1.0).abs()))
    }

    /// Load of the converged state without rates or inertia (activation and memory kept).
    pub fn static_load(&self) -> Load {
        Load {
            activation: self.activation.clone(),
            r0: self.memory.iter().map(|m| m.r0()).collect(),
            rate: None,
            inertia: None,
        }
    }

    /// Marks the present state as at rest (history = current displacement).
    pub fn settle(&mut self) {
        self.hist = History::at_rest(&self.u, self.hist.dt);
    }

    /// Fibre ratio r = ℓ/ℓ_opt of an active line at displacement u.
    fn line_ratio(&self, i: usize, u: &[f64]) -> Option<f64> {
        match self.sys.mesh.lines[i].kind {
            LineKind::Active { l_opt, .. } => Some(self.sys.line_length(i, u) / l_opt),
            LineKind::Tendon { .. } => None,
        }
    }

    fn build_load(&mut self, act: &[f64], mode: Mode) -> (Load, Vec<Memory>) {
        let old_mem = self.memory.clone();
        let nl = self.sys.mesh.lines.len();
        for i in 0..nl {
            if let Some(r) = self.line_ratio(i, &self.u) {
                self.memory[i].update(act[i], r);
            }
        }
        let mut load = Load {
            activation: act.to_vec(),
            r0: self.memory.iter().map(|m| m.r0()).collect(),
            rate: None,
            inertia: None,
        };
        match mode {
            Mode::Static => {}
            Mode::QuasiStatic { dt } => {
                // The rates are backward differences from u; the history is kept for the
                // error control's predictor (`advance_controlled`) and follows the step as
                // Houbolt's does (a no-op on fixed steps).
                self.hist.resample(dt);
                let hist = (0..nl)
                    .map(|i| -self.sys.line_length(i, &self.u) / dt)
                    .collect();
                load.rate = Some((1.0 / dt, hist));
            }
            Mode::Houbolt { dt } => {
                self.hist.resample(dt);
                let h = &self.hist;
                let rate_hist = (0..nl)
                    .map(|i| {
                        let q = [0, 1, 2].map(|k| self.sys.line_length(i, &h.levels[k]));
                        Houbolt::vel_hist_of(q, dt)
                    })
                    .collect();
                load.rate = Some((Houbolt::vel_coef(dt), rate_hist));
                let acc = (0..self.u.len()).map(|d| Houbolt::acc_hist(h, d)).collect();
                load.inertia = Some((Houbolt::acc_coef(dt), acc));
            }
        }
        (load, old_mem)
    }

    /// One step to prescribed values `target` (full-length; only prescribed dofs read)
    /// with per-line activation `act`. On error the state is unchanged.
    pub fn step(
        &mut self,
        target: &[f64],
        act: &[f64],
        mode: Mode,
    ) -> Result<StepReport, StepError> {
        // With inertia the first attempt is the plain solve: when it fails, the step is
        // cut back (`advance_fixed`), which keeps short steps where the response is
        // fast (an activation jump), and the cut-back attempts have the remedies.
        // Without inertia a cut-back is no help (see `continuation`).
        let remedies = if matches!(mode, Mode::Houbolt { .. }) {
            Remedies::None
        } else {
            Remedies::All
        };
        self.step_with(target, act, mode, remedies)
    }

    /// [`Simulation::step`] with the given remedies for a failed direct solve.
    fn step_with(
        &mut self,
        target: &[f64],
        act: &[f64],
        mode: Mode,
        remedies: Remedies,
    ) -> Result<StepReport, StepError> {
        let hist_backup = self.hist.clone();
        let lambda_backup = self.sys.lambda.clone();
        let (load, old_mem) = self.build_load(act, mode);
        let res = self.solve_with_load(target, &load, &old_mem, remedies);
        match res {
            Ok((u, rep)) => {
                if !matches!(mode, Mode::Static) {
                    self.hist.push(&u);
                } else {
                    self.hist = History::at_rest(&u, self.hist.dt);
                }
                if load.inertia.is_none() && act.iter().all(|&a| a == 0.0) {
                    self.remember_passive(&u);
                }
                self.u = u;
                self.activation = act.to_vec();
                Ok(rep)
            }
            Err(e) => {
                self.memory = old_mem;
                self.hist = hist_backup;
                self.sys.lambda = lambda_backup;
                Err(e)
            }
        }
    }

    /// Solves the step's equations from the converged state. First directly (predictor,
    /// then Newton or Broyden); when that fails and `continuation` is set, for a step
    /// without inertia by the pseudo-transient relaxation ([`Simulation::relax`]), then
    /// by continuation in a load parameter λ ∈ [0, 1] within the step
    /// ([`Simulation::continuation`]). All end on the same equations with the same
    /// tolerances, so a step that converges directly is solved exactly as before and a
    /// relaxed or continued one agrees within solver tolerance.
    fn solve_with_load(
        &mut self,
        target: &[f64],
        load: &Load,
        old_mem: &[Memory],
        remedies: Remedies,
    ) -> Result<(Vec<f64>, StepReport), StepError> {
        // The line search on the potential is used on steps with inertia (Houbolt), where
        // it removed the `reference` dead end and cut the dearest `default` releases ≈ 3×.
        // On steps without (quasi-static, static) the one on ‖R‖ is kept: over the `fast`
        // envelope map the potential's was dearer in total (38 047 against 33 326
        // factorisations), the dearer cases all on the slack tendon at 285 mm: there its
        // first step lands at a lower Π but a 10³× larger ‖R‖ (stiff volumetric modes),
        // and the relaxation's stages, whose 8-iteration limit was set for the ‖R‖
        // search, are stopped while converging (`release_probe fast 0 0.5 0 0.01 0.285`).
        // (The relaxation's pseudo-inertia does not count: the step's own load decides.)
        let keep = self.settings.energy_line_search;
        self.settings.energy_line_search &= load.inertia.is_some();
        let res = self.solve_with_load_searched(target, load, old_mem, remedies);
        self.settings.energy_line_search = keep;
        res
    }

    /// [`Simulation::solve_with_load`] with the line search already chosen.
    fn solve_with_load_searched(
        &mut self,
        target: &[f64],
        load: &Load,
        old_mem: &[Memory],
        remedies: Remedies,
    ) -> Result<(Vec<f64>, StepReport), StepError> {
        let all = matches!(remedies, Remedies::All | Remedies::Relaxed);
        let relax = all && self.pseudo_transient > 0.0;
        // Straight to the relaxation only when there is one (else the direct solve).
        let skip_direct = relax && remedies == Remedies::Relaxed;
        let passive_start = all && self.passive_starts && load.inertia.is_none();
        let continuation = all && self.continuation_stages > 0;
        // Work is counted on the solver objects: every factorisation and evaluation.
        let work = self.work();
        let start = self.u.clone();
        let mut settings = self.settings.clone();
        // With a continuation to fall back on, a wandering iteration is stopped early.
        // With the start's geometric pressure the iteration may climb before it converges
        // (see FROZEN_SHORTER_AFTER): given up after as many iterations, here as on a
        // first attempt. (The remedies' solves: 1 → 0 at 340 mm isometric, one 10 ms
        // step, 60 → 40 factorisations, the same force; a `fast` partial drop 0.9 → 0.1
        // at 285 mm 37 → 7.)
        let after = if self.freezes_geometric_pressure(load) {
            FROZEN_SHORTER_AFTER
        } else {
            DIVERGED_AFTER
        };
        if continuation || relax || passive_start {
            settings.diverged_after = settings.diverged_after.min(after);
        } else if remedies == Remedies::Shorter {
            retried_shorter(&mut settings, after);
        }
        let lambda_backup = self.sys.lambda.clone();
        // `None`: the direct solve was skipped.
        let direct =
            (!skip_direct).then(|| self.solve_from(&start, target, load, &settings, true, None));
        let direct = match direct {
            Some(Err(e)) if passive_start && self.is_release(load) => {
                self.sys.lambda = lambda_backup.clone();
                Some(self.solve_from_passive(target, load, &settings).ok_or(e))
            }
            other => other,
        };
        let direct = match direct {
            Some(Ok(done)) => Ok(done),
            // Failed, or skipped (only ever with a relaxation to go to).
            failed if relax => {
                self.sys.lambda = lambda_backup.clone();
                if let Some(tr) = self.trace.as_mut() {
                    tr.push(match &failed {
                        Some(Err(e)) => format!("  direct solve failed ({e}): pseudo-transient"),
                        _ => "  previous sub-step relaxed: pseudo-transient".to_string(),
                    });
                }
                let held = self.held_load(load, old_mem);
                self.relax(target, load, &held).map(|(u, mut r)| {
                    r.pseudo_transient = 1;
                    (u, r)
                })
            }
            Some(failed) => failed,
            None => unreachable!("the direct solve is skipped only for the relaxation"),
        };
        let res = match direct {
            Err(e) if continuation => {
                self.sys.lambda = lambda_backup;
                if let Some(tr) = self.trace.as_mut() {
                    tr.push(format!("  direct solve failed ({e}): continuation"));
                }
                self.continuation(target, load, old_mem)
            }
            other => other,
        };
        let (full, mut rep) = res?;
        self.count_work_since(work, &mut rep);
        Ok((full, rep))
    }

    /// Continuation within one step: the load is carried from that of the converged
    /// state (λ = 0: its activation and memories, the prescribed dofs where they are) to
    /// the step's (λ = 1) along
    ///
    /// ```text
    /// a(λ) = (1 − λ) a_old + λ a_new,   u_p(λ) = u_p,old + λ (u_p,new − u_p,old),
    /// ```
    ///
    /// with the step's rate and inertia terms throughout and each fibre's memory r₀ the
    /// new one where it has one, else the old one (a released fibre keeps its r₀ while
    /// its activation fades). The stages solve R(u; λ) − (1 − λ) R₀ = 0, R₀ the residual
    /// of the converged state at λ = 0 (a Newton homotopy on top of the load path: with
    /// inertia the old state is not an equilibrium of the new step's equations). Each
    /// stage is the usual predictor and Newton solve with a loose tolerance; a stage that
    /// fails halves Δλ, one that converges quickly doubles it. The last stage (λ = 1) is
    /// the full solve.
    ///
    /// Why: an activation change is a step load that cutting the time step does not
    /// shrink. When activation is released, the tangent at the start loses the fibres'
    /// stiffness a·k(r₀) at once (and with it the force–velocity damping), and what is
    /// left along the fascicles is the very soft passive matrix. The predictor and the
    /// first Newton steps, linearised there, move the muscle far beyond the release
    /// (‖R‖ from 10⁴ to 10⁵–10⁶ N, the volumetric penalty of distorted elements) and the
    /// iteration wanders. Without inertia (quasi-static) the imbalance does not scale
    /// with the step, so no cut-back helps; with Houbolt the mass term 2M/Δt² helps only
    /// at sub-millisecond steps. Along λ the fibres keep part of their stiffness and each
    /// stage starts in the basin of its solution.
    fn continuation(
        &mut self,
        target: &[f64],
        load: &Load,
        old_mem: &[Memory],
    ) -> Result<(Vec<f64>, StepReport), StepError> {
        let a_old = self.activation.clone();
        let r0 = Self::path_memory(load, old_mem);
        let stage_load = |lam: f64| Load {
            activation: a_old
                .iter()
                .zip(&load.activation)
                .map(|(o, n)| (1.0 - lam) * o + lam * n)
                .collect(),
            r0: r0.clone(),
            rate: load.rate.clone(),
            inertia: load.inertia.clone(),
        };
        // R₀: what the step's equations at λ = 0 leave unbalanced at the converged state
        // (inertia and rate terms of the new step); subtracting (1 − λ) R₀ makes that
        // state the exact solution at λ = 0.
        let mut r_start = vec![0.0; self.sys.n_free()];
        self.sys
            .evaluate(&self.u, &stage_load(0.0), &mut r_start, false, None)
            .map_err(|e| StepError::Solve(SolveError::Eval(eval_err(e))))?;
        let mut stage_target = target.to_vec();
        let free = self.sys.dofs.free_index.clone();
        let mut u = self.u.clone();
        let base = self.u.clone();
        let mut loose = self.settings.clone();
        loose.max_iterations = loose.max_iterations.min(CONTINUATION_ITERATIONS);
        // Along the path each stage starts close to its solution: a monotone search
        // keeps the iteration from jumping between the basins of nearby states.
        loose.monotone = true;
        loose.full_first_step = false;
        let mut rep = StepReport::default();
        let (mut lam, mut dlam) = (0.0f64, 0.5f64);
        let mut stages = 0usize;
        let mut last_err = None;
        // The λ of the attempts that failed from the present u (an attempt depends only on
        // u and its λ). A stage accepted without an iteration leaves u where it was, and
        // the attempt after it can be one that already failed from there; it would fail
        // again the same way (the solve is deterministic), so it is not repeated.
        let mut failed: Vec<f64> = Vec::new();
        while stages < self.continuation_stages {
            let next = (lam + dlam).min(1.0);
            let last = next >= 1.0;
            if failed.contains(&next) {
                dlam = 0.5 * (next - lam);
                if dlam < CONTINUATION_MIN_DLAMBDA {
                    break;
                }
                continue;
            }
            for d in 0..u.len() {
                if free[d] == u32::MAX {
                    stage_target[d] = base[d] + next * (target[d] - base[d]);
                }
            }
            let l = if last { load.clone() } else { stage_load(next) };
            let offset = (!last).then_some((1.0 - next, &r_start[..]));
            // Intermediate stages only need to stay in the basin of the next one.
            let s = if last {
                self.settings.clone()
            } else {
                let mut s = loose.clone();
                s.abs_tol = s.abs_tol.max(CONTINUATION_TOL);
                s
            };
            stages += 1;
            let lambda_backup = self.sys.lambda.clone();
            match self.solve_from(&u, &stage_target, &l, &s, last, offset) {
                Ok((full, r)) => {
                    if let Some(tr) = self.trace.as_mut() {
                        tr.push(format!(
                            "  stage λ = {next:.4}: {} iterations",
                            r.iterations
                        ));
                    }
                    rep.iterations += r.iterations;
                    rep.volume_updates += r.volume_updates;
                    rep.max_volume_error = r.max_volume_error;
                    rep.residuals = r.residuals;
                    // Where u did not move, the failures from it still stand.
                    if full != u {
                        failed.clear();
                    }
                    u = full;
                    dlam = next - lam;
                    lam = next;
                    if last {
                        rep.continuation_stages = stages;
                        return Ok((u, rep));
                    }
                    if r.iterations <= 3 {
                        dlam *= 2.0;
                    }
                }
                Err(e) => {
                    if let Some(tr) = self.trace.as_mut() {
                        tr.push(format!("  stage λ = {next:.4} failed: {e}"));
                    }
                    self.sys.lambda = lambda_backup;
                    last_err = Some(e);
                    failed.push(next);
                    dlam = 0.5 * (next - lam);
                    if dlam < CONTINUATION_MIN_DLAMBDA {
                        break;
                    }
                }
            }
        }
        Err(
            last_err.unwrap_or(StepError::Solve(SolveError::NoConvergence {
                iterations: rep.iterations,
                residual: f64::NAN,
            })),
        )
    }

    /// Pseudo-transient relaxation of a step whose direct solve failed. First the step
    /// under the held activation (`held`), which carries the prescribed increment while
    /// the fibres are still stiff (skipped on a Houbolt step whose activation has not
    /// changed); then
    /// stages that each solve the step's own equations with a pseudo-inertia about the
    /// previous stage's state,
    ///
    /// ```text
    /// R(u) + c M (u − u_k) = 0,
    /// ```
    ///
    /// where R includes the step's own inertia, if any (Houbolt: the pseudo-inertia is
    /// added to its 2M/Δt²),
    ///
    /// from c₀ = β · mean diag K / mean nodal mass (β = [`Simulation::pseudo_transient`]),
    /// c reduced after each stage by switched evolution relaxation on the step's own
    /// residual, c ← c · ‖R(u_{k+1})‖/‖R(u_k)‖ (clamped to [0.05, 0.5]), and raised
    /// tenfold after a stage that failed. Once ‖R‖ < [`PTC_FINAL`] (or c is negligible)
    /// the last stage is the plain step solve from the relaxed state with the usual
    /// tolerances and volume updates, so the result is the exact solution of the step's
    /// equations (the quasi-static equilibrium, or the Houbolt step at its full Δt); if
    /// that fails the relaxation goes on to a lower ‖R‖.
    ///
    /// Why: after a release only the very soft passive matrix resists along the
    /// fascicles, and the released equilibrium lies far along that soft mode. Newton,
    /// linearised there, overshoots into distorted elements from anywhere but very close
    /// (at |R| ≈ 9 N its first step still jumps to ~7·10⁴ N), and with no inertia a
    /// shorter time step does not change that. The pseudo-inertia bounds each stage's
    /// motion, and each stage converges in 2–6 iterations. With Houbolt the step's own
    /// mass term does not bound it: at Δt = 5 ms, 2/Δt² = 8·10⁴ s⁻² against the
    /// relaxation's c₀ ≈ 2·10⁷ s⁻² on level 1 (the mass term of a 0.3 ms step), so
    /// the first iterates of a release still jump to |R| ≈ 2·10⁴ N, and halving Δt
    /// raises the mass term only 4× per cut-back. With its cut-back attempts relaxed,
    /// the dearest `default` release (1 → 0 at 318 mm, isometric, one 10 ms step) took
    /// 153 factorisations and 4 cut-backs against 645 and 27 by the continuation alone
    /// (97 against 143 with the fibre damper; `cargo run --release --example
    /// release_probe -- default 1 0 0 0.01 0.318 [--damping 0.1]`); with the first
    /// attempt given up after 4 iterations ([`Remedies::Shorter`]), the rest of the
    /// interval kept at the cut-back step (`advance_fixed`) and Houbolt stages solved
    /// to a tenth ([`PTC_STAGE_REDUCTION_HOUBOLT`]), 116 and 1 (64 with the damper).
    /// The first attempt
    /// of a Houbolt step is not relaxed: at the full 5 ms through an activation jump
    /// the scheme is far from the time-converged answer, and the cut-back shortens it
    /// (docs/envelope/README.md).
    fn relax(
        &mut self,
        target: &[f64],
        load: &Load,
        held: &Load,
    ) -> Result<(Vec<f64>, StepReport), StepError> {
        let mut rep = StepReport::default();
        let start = self.u.clone();
        let mut s = self.settings.clone();
        s.diverged_after = DIVERGED_AFTER;
        let mut u = if load.inertia.is_some() && held.activation == load.activation {
            // Nothing to hold: the held solve would repeat the failed direct one. The
            // stages start from the converged state (the first one with the predictor
            // of the prescribed increment). (Without inertia the held solve, which has
            // no volume updates, is kept: skipping it there made the `fast` map dearer,
            // 43 219 → 48 291 factorisations, the ordinary 20 ms step 22 → 35.)
            start.clone()
        } else {
            if load.inertia.is_some() {
                // A Houbolt held solve converges, but from |R| ≈ 12 N not tenfold within
                // 4 iterations (12 → 1.9e3 → 1.5e3 → 12 → 5.4 → … → 2e-3 N): it runs
                // to the iteration limit.
                s.diverged_after = usize::MAX;
            }
            let (u, r) = self.solve_from(&start, target, held, &s, false, None)?;
            rep.iterations += r.iterations;
            u
        };
        // Shift scale: the mean tangent diagonal per unit mass (of the last factorised
        // tangent: the held step's, or the failed direct solve's), times β.
        let beta = self.pseudo_transient;
        let (mut kd, mut md) = (0.0, 0.0);
        for (i, &d) in self.sys.dofs.free_dofs.iter().enumerate() {
            kd += self.sys.values[self.sys.pattern.col_ptr[i]].abs();
            md += self.sys.mass[d / 3];
        }
        let c0 = beta * kd / md;
        if let Some(tr) = self.trace.as_mut() {
            tr.push(format!("  relaxation: c0 = {c0:.3e} (beta {beta})"));
        }
        let mut c = c0;
        let mut stage = self.settings.clone();
        stage.max_iterations = CONTINUATION_ITERATIONS;
        let reduction = if load.inertia.is_some() {
            PTC_STAGE_REDUCTION_HOUBOLT
        } else {
            PTC_STAGE_REDUCTION
        };
        let nf = self.sys.n_free();
        let mut rt = vec![0.0; nf];
        // ‖R‖ of the step's own equations at the current relaxed state.
        let mut true_norm = |sys: &mut FeSystem, u: &[f64]| -> Result<f64, StepError> {
            sys.evaluate(u, load, &mut rt, false, None)
                .map_err(|e| StepError::Solve(SolveError::Eval(eval_err(e))))?;
            Ok(rt.iter().map(|v| v * v).sum::<f64>().sqrt())
        };
        let mut rn = true_norm(&mut self.sys, &u)?;
        let mut last_err = None;
        // ‖R‖ below which the plain solve is tried; lowered after it fails.
        let mut gate = PTC_FINAL;
        let mut failures = 0usize;
        for _ in 0..PTC_STAGES {
            let last = c < c0 * PTC_END || rn < gate;
            let (l, st) = if last {
                (load.clone(), self.settings.clone())
            } else {
                // The pseudo-inertia c M (u − u_k), on top of the step's own inertia.
                let inertia = match &load.inertia {
                    None => (c, u.iter().map(|v| -c * v).collect()),
                    Some((ch, hh)) => (ch + c, hh.iter().zip(&u).map(|(h, v)| h - c * v).collect()),
                };
                // Each stage is solved well below the imbalance it relaxes.
                let mut st = stage.clone();
                st.abs_tol = st.abs_tol.max(reduction * rn);
                (
                    Load {
                        inertia: Some(inertia),
                        ..load.clone()
                    },
                    st,
                )
            };
            let lambda_backup = self.sys.lambda.clone();
            match self.solve_from(&u, target, &l, &st, last, None) {
                Ok((full, r)) => {
                    rep.iterations += r.iterations;
                    rep.continuation_stages += 1;
                    if last {
                        if let Some(tr) = self.trace.as_mut() {
                            tr.push(format!(
                                "  relaxation: final solve, {} iterations",
                                r.iterations
                            ));
                        }
                        rep.volume_updates += r.volume_updates;
                        rep.max_volume_error = r.max_volume_error;
                        rep.residuals = r.residuals;
                        return Ok((full, rep));
                    }
                    u = full;
                    let rn_new = true_norm(&mut self.sys, &u)?;
                    if let Some(tr) = self.trace.as_mut() {
                        tr.push(format!(
                            "  relaxation c = {c:.2e}: {} iterations, |R| {rn:.2e} -> {rn_new:.2e}",
                            r.iterations
                        ));
                    }
                    // Switched evolution relaxation on the step's own residual.
                    c *= (rn_new / rn).clamp(0.05, 0.5);
                    rn = rn_new;
                }
                Err(e) => {
                    if let Some(tr) = self.trace.as_mut() {
                        tr.push(format!("  relaxation c = {c:.2e} failed: {e}"));
                    }
                    self.sys.lambda = lambda_backup;
                    last_err = Some(e);
                    failures += 1;
                    if failures > PTC_FAILURES {
                        break;
                    }
                    if last {
                        // Not yet in Newton's basin: relax on at the current shift.
                        c = c.max(c0 * PTC_END * 10.0);
                        gate = 0.3 * rn.min(gate);
                    } else {
                        c *= 10.0;
                    }
                    if c > c0 * 1e4 {
                        break;
                    }
                }
            }
        }
        Err(
            last_err.unwrap_or(StepError::Solve(SolveError::NoConvergence {
                iterations: rep.iterations,
                residual: rn,
            })),
        )
    }

    /// Activation falls on some line (a release or a partial drop).
    fn is_release(&self, load: &Load) -> bool {
        load.activation
            .iter()
            .zip(&self.activation)
            .any(|(new, old)| new < old)
    }

    /// Keeps `u`, a converged passive equilibrium without inertia, as a start for later
    /// releases: it replaces the nearest kept one within [`PASSIVE_SPACING`], else the
    /// oldest once [`PASSIVE_STARTS`] are kept.
    fn remember_passive(&mut self, u: &[f64]) {
        let prescribed: Vec<f64> = self.sys.dofs.prescribed_dofs().map(|d| u[d]).collect();
        let entry = PassiveStart {
            prescribed,
            u: u.to_vec(),
            lambda: self.sys.lambda.clone(),
        };
        match self.nearest_passive(&entry.prescribed) {
            Some((i, dist)) if dist <= PASSIVE_SPACING => {
                self.passive.remove(i);
            }
            _ if self.passive.len() >= PASSIVE_STARTS => {
                self.passive.remove(0);
            }
            _ => {}
        }
        self.passive.push(entry);
    }

    /// Index of the kept passive equilibrium whose prescribed values are nearest to
    /// `prescribed` (largest difference, mm), and that distance.
    fn nearest_passive(&self, prescribed: &[f64]) -> Option<(usize, f64)> {
        self.passive
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let d = p
                    .prescribed
                    .iter()
                    .zip(prescribed)
                    .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                (i, d)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// A release whose direct solve failed, solved again from the kept passive
    /// equilibrium nearest to the step's prescribed values (with its volume
    /// multipliers): after a release the new equilibrium lies near the passive one, far
    /// along the soft passive mode from the active start. `None` (multipliers restored)
    /// when nothing is kept or this solve fails too.
    fn solve_from_passive(
        &mut self,
        target: &[f64],
        load: &Load,
        settings: &Settings,
    ) -> Option<(Vec<f64>, StepReport)> {
        let prescribed: Vec<f64> = self.sys.dofs.prescribed_dofs().map(|d| target[d]).collect();
        let (i, dist) = self.nearest_passive(&prescribed)?;
        let mut start = self.passive[i].u.clone();
        let lambda_backup = std::mem::replace(&mut self.sys.lambda, self.passive[i].lambda.clone());
        // Directly, then (when that fails) from the kept prescribed values to the step's
        // in stages that start at PASSIVE_SPACING: a slack muscle shortened further is
        // soft, and one passive increment of 1.5 mm can fail where three of 0.5 mm do
        // not. A stage solved in at most WALK_GROW_ITERATIONS iterations doubles the
        // next one, a failed one is retried at half its length (down to an eighth of the
        // first). The last solve is the step's own.
        let kept = start.clone();
        let mut res = self.solve_from(&start, target, load, settings, true, None);
        let stages = (dist / PASSIVE_SPACING).ceil() as usize;
        if res.is_err() && stages > 1 {
            self.sys.lambda.clone_from(&self.passive[i].lambda);
            let mut iterations = 0;
            let (mut w, mut dw) = (0.0f64, 1.0 / stages as f64);
            let least = dw / 8.0;
            while w < 1.0 {
                let next = (w + dw).min(1.0);
                let mut stage_target = start.clone();
                for d in self.sys.dofs.prescribed_dofs() {
                    stage_target[d] = kept[d] + next * (target[d] - kept[d]);
                }
                // A failed stage is retried from the multipliers it started with (its
                // volume rounds may have updated them).
                let stage_lambda = self.sys.lambda.clone();
                res = self.solve_from(&start, &stage_target, load, settings, true, None);
                match res.as_mut() {
                    Ok((u, r)) => {
                        if r.iterations <= WALK_GROW_ITERATIONS {
                            dw *= 2.0;
                        }
                        iterations += r.iterations;
                        r.iterations = iterations;
                        start.clone_from(u);
                        w = next;
                    }
                    Err(_) => {
                        self.sys.lambda = stage_lambda;
                        dw /= 2.0;
                        if dw < least {
                            break;
                        }
                    }
                }
            }
        }
        if let Some(tr) = self.trace.as_mut() {
            let end = match &res {
                Ok((_, r)) => format!("{} iterations", r.iterations),
                Err(e) => e.to_string(),
            };
            tr.push(format!(
                "  direct solve failed: from the passive equilibrium {dist:.2} mm away: {end}"
            ));
        }
        match res {
            Ok((u, mut r)) => {
                r.passive_start = 1;
                Some((u, r))
            }
            Err(_) => {
                self.sys.lambda = lambda_backup;
                None
            }
        }
    }

    /// Fibre memories along a path from the converged state to the step's load: the new
    /// r₀ where a fibre has one, else the old one (a released fibre keeps its r₀ while
    /// its activation fades).
    fn path_memory(load: &Load, old_mem: &[Memory]) -> Vec<Option<f64>> {
        load.r0
            .iter()
            .zip(old_mem)
            .map(|(n, o)| n.or(o.r0()))
            .collect()
    }

    /// The step's load with the activation of the converged state (and
    /// [`Simulation::path_memory`]): the equations the converged state nearly solves.
    fn held_load(&self, load: &Load, old_mem: &[Memory]) -> Load {
        Load {
            activation: self.activation.clone(),
            r0: Self::path_memory(load, old_mem),
            rate: load.rate.clone(),
            inertia: load.inertia.clone(),
        }
    }

    /// Predictor and nonlinear solve from the displacement `start` (all dofs) to the
    /// prescribed values of `target` under `load` (the residual shifted by `offset`);
    /// with `volume`, augmented-Lagrangian updates until the volume tolerance holds.
    ///
    /// With [`Simulation::frozen_geometric_pressure`] the tangent's initial-stress term
    /// `p ∂²v` takes each element's pressure at `start` instead of the trial point's
    /// ([`FeSystem::freeze_geometric_pressure`]). Each tangent at an iterate at least as
    /// well balanced as `start` (‖R‖ no larger than there) takes that iterate's own
    /// pressure, the consistent tangent, so the iteration ends quadratically; a less
    /// balanced iterate keeps the pressure of the last balanced one. Each
    /// augmented-Lagrangian round starts frozen again at its start. The equations, and so the
    /// converged state, are the same. Only on time steps (Houbolt and quasi-static, the
    /// loads with a fibre rate), whose start is the last converged state a few ms back:
    /// a static load step from rest would freeze a zero pressure and lose the
    /// initial-stress term altogether (the block of `tests/solid.rs` under a large load
    /// then no longer converged in 8 iterations), so static solves (initial equilibria,
    /// the passive starts) keep the consistent tangent. On quasi-static `fast` steps at
    /// 285–318 mm (`release_probe fast …`): 0 → 1 at −1 m/s in 20 ms 850 → 16
    /// factorisations, 0 → 0.5 at +1 m/s in 1 ms 209 → 7, 0.9 → 0.1 at +0.3 m/s 45 → 5, a
    /// held step at 0.3 m/s 6 → 3.
    ///
    /// On steps without inertia ([`Simulation::linearised_geometric_pressure`]) the
    /// tangent at an iterate less balanced than the start takes instead the pressure
    /// linearised from the point the last tangent was factorised at
    /// ([`FeSystem::linearise_geometric_pressure`]): that point's pressure plus κ Θ′·Δu,
    /// what the last linear solve predicted, without the second-order volume error. Why:
    /// without inertia the step ends on the new equilibrium, and after an activation
    /// change the pressure there differs from the start's by the order of the active
    /// stress released or added. With the start's pressure the tangent is off by that
    /// much, and the iteration converged only linearly (`fast`, 1 → 0 at 285 mm, −0.3 m/s,
    /// 10 ms: ‖R‖ falling by about 0.6 per iteration, 17 factorisations) or wandered
    /// (0.9 → 0.1 at 304 mm, +1 m/s, 1 ms: solved from a kept passive equilibrium, 17).
    /// Linearised: 7 and 8, both direct; over the `fast` map (`myofem envelope --presets
    /// fast`) 3 949 → 3 179 factorisations inside the ranges, every case direct. With
    /// inertia (Houbolt, and the relaxation's pseudo-inertia) the step's motion is bounded
    /// and the start's pressure is the better guess: linearised there, the `default` map
    /// went from 2 cut-backs to 64 and the `reference` map from 1 to 4. The split is the
    /// integrator's, not the mesh's: `release_probe default … --quasi-static` gains
    /// (0.9 → 0.1 at 304 mm, +1 m/s, 1 ms: 96 → 10; 0 → 1 at 340 mm, 10 ms: 83 → 18), and
    /// `release_probe fast … --houbolt` loses (1 → 0 at 318 mm, 10 ms: 11 → 52).
    /// Accumulating only the first-order increments from the start, instead of starting
    /// again from each tangent's own point, was far worse (17 → 91 on the first case): it
    /// never corrects the path's second-order errors.
    ///
    /// Why: an activation jump moves the central aponeurosis a millimetre or more within
    /// one 3.3 ms step, and the full Newton step that gets there linearises the volume of
    /// the thin superficial aponeurosis (κ = 3·10⁵ MPa). At the trial point its
    /// second-order volume error of ~10⁻⁴ is a pressure of tens of MPa and ‖R‖ is
    /// 10³–10⁴ N at its nodes; with that pressure in the tangent the next directions were
    /// 5–130 mm long along soft modes (the static part's curvature dᵀKd ≈ −the mass
    /// term's; `release_probe default 0 1 0 0.01 0.318 --consistent-tangent`), every such
    /// step failed and was cut back, and its halves were relaxed (`Simulation::relax`).
    fn solve_from(
        &mut self,
        start: &[f64],
        target: &[f64],
        load: &Load,
        settings: &Settings,
        volume: bool,
        offset: Option<(f64, &[f64])>,
    ) -> Result<(Vec<f64>, StepReport), StepError> {
        if self.freezes_geometric_pressure(load) {
            self.sys.freeze_geometric_pressure(start);
        }
        let res = self.solve_from_frozen(start, target, load, settings, volume, offset);
        self.sys.release_geometric_pressure();
        res
    }

    /// Whether the solves of a step under `load` take the start's geometric pressure: on
    /// time steps (a fibre rate: Houbolt, quasi-static) unless switched off.
    fn freezes_geometric_pressure(&self, load: &Load) -> bool {
        self.frozen_geometric_pressure && load.rate.is_some()
    }

    /// Whether the solves of a step under `load` linearise the geometric pressure from the
    /// last tangent's point instead of keeping the start's (see
    /// [`Simulation::solve_from`]): on steps that freeze it and have no inertia, real or
    /// the relaxation's pseudo-inertia.
    fn linearises_geometric_pressure(&self, load: &Load) -> bool {
        self.freezes_geometric_pressure(load)
            && self.linearised_geometric_pressure
            && load.inertia.is_none()
    }

    /// [`Simulation::solve_from`] with the geometric pressure frozen or not.
    fn solve_from_frozen(
        &mut self,
        start: &[f64],
        target: &[f64],
        load: &Load,
        settings: &Settings,
        volume: bool,
        offset: Option<(f64, &[f64])>,
    ) -> Result<(Vec<f64>, StepReport), StepError> {
        let nf = self.sys.n_free();
        let mut rep = StepReport::default();
        let mut du_p = vec![0.0; start.len()];
        let mut full = start.to_vec();
        for d in 0..start.len() {
            if self.sys.dofs.free_index[d] == u32::MAX {
                du_p[d] = target[d] - start[d];
                full[d] = target[d];
            }
        }
        let mut u_free: Vec<f64> = self.sys.dofs.free_dofs.iter().map(|&g| start[g]).collect();
        let settings = settings.clone();
        // With a prescribed increment: consistent predictor, the linearisation at the
        // start state, u_f += −K⁻¹ (R + K_fp Δu_p). Without one the nonlinear solver
        // starts from the start state directly, and returns at once when that is
        // still in equilibrium (no factorisation at all).
        let mut factorized = false;
        // ‖R‖ at the start state (when the predictor evaluates it).
        let mut balanced = None;
        if du_p.iter().any(|&v| v != 0.0) {
            let mut r = vec![0.0; nf];
            self.sys
                .evaluate(start, load, &mut r, true, Some(&du_p))
                .map_err(|e| StepError::Solve(SolveError::Eval(eval_err(e))))?;
            if let Some((sc, r0)) = offset {
                for (a, b) in r.iter_mut().zip(r0) {
                    *a -= sc * b;
                }
            }
            self.chol
                .factorize(&self.sys.values)
                .map_err(StepError::Linear)?;
            factorized = true;
            balanced = Some(r.iter().map(|v| v * v).sum::<f64>().sqrt());
            let mut d: Vec<f64> = r
                .iter()
                .zip(&self.sys.kfp_du)
                .map(|(a, b)| -(a + b))
                .collect();
            if let (Some(tr), Some(r_old)) = (self.trace.as_mut(), balanced) {
                let r_lin = d.iter().map(|v| v * v).sum::<f64>().sqrt();
                tr.push(format!(
                    "  predictor: |R(start)| = {r_old:.2e}, linearised after the prescribed increment {r_lin:.2e}"
                ));
            }
            self.chol.solve(&mut d);
            for (v, dv) in u_free.iter_mut().zip(&d) {
                *v += dv;
            }
        }
        let solver = self.solver;
        let max_updates = if volume { self.max_volume_updates } else { 0 };
        let vol_tol = self.volume_tol;
        let linearised = self.linearises_geometric_pressure(load);
        let mut prob = StepProblem {
            sys: &mut self.sys,
            chol: &mut self.chol,
            load,
            full,
            last: vec![f64::NAN; nf],
            observed: self.trace.as_ref().map(|_| Vec::new()),
            directions: self.trace.as_ref().map(|_| Vec::new()),
            offset,
            balanced,
            refreeze: false,
            linearised_from: linearised.then(|| start.to_vec()),
        };
        for round in 0..=max_updates {
            let stats = match solver {
                SolverKind::Newton => nonlinear::newton(&mut prob, &mut u_free, &settings),
                SolverKind::Broyden => {
                    nonlinear::broyden(&mut prob, &mut u_free, &settings, factorized && round == 0)
                }
            };
            if let (Some(o), Some(tr)) = (prob.observed.as_mut(), self.trace.as_mut()) {
                let hist: Vec<String> = o.drain(..).map(|v| format!("{v:.2e}")).collect();
                let dirs: Vec<String> = prob
                    .directions
                    .as_mut()
                    .map(|d| d.drain(..).map(|v| format!("{v:.1e}")).collect())
                    .unwrap_or_default();
                let end = match &stats {
                    Ok(_) => "ok".to_string(),
                    Err(e) => e.to_string(),
                };
                tr.push(format!(
                    "  round {round}: |R| {} -> {end}; max|Newton step| (mm) {}",
                    hist.join(" "),
                    dirs.join(" ")
                ));
                if stats.is_err() {
                    let mut r = vec![0.0; nf];
                    if prob.residual(&u_free, &mut r).is_ok() {
                        tr.push(format!("    {}", prob.sys.residual_location(&r)));
                    }
                }
            }
            let stats = stats.map_err(StepError::Solve)?;
            rep.add(&stats);
            // Volume constraint: augmented-Lagrangian update λ ← λ + κ(Θ − 1).
            let max_err = prob
                .sys
                .elem_state
                .iter()
                .fold(0.0f64, |m, s| m.max((s.theta - 1.0).abs()));
            rep.max_volume_error = max_err;
            if max_err <= vol_tol || round == max_updates {
                break;
            }
            for (e, s) in prob.sys.elem_state.iter().enumerate() {
                prob.sys.lambda[e] += prob.sys.vol[e].kappa * (s.theta - 1.0);
            }
            rep.volume_updates += 1;
            // The next round starts here, with the new multipliers, frozen again.
            if prob.sys.geometric_pressure.is_some() {
                prob.scatter(&u_free);
                prob.sys.freeze_geometric_pressure(&prob.full);
                prob.balanced = None;
                prob.refreeze = false;
                if let Some(from) = prob.linearised_from.as_mut() {
                    from.clone_from(&prob.full);
                }
            }
        }
        prob.scatter(&u_free);
        // f_int and the element states must be those of the converged point (outputs and
        // the volume check read them); the solvers end on an evaluation there, so this
        // evaluates again only if one did not.
        if prob.last != u_free {
            let mut rr = vec![0.0; nf];
            let full = prob.full.clone();
            prob.sys
                .evaluate(&full, load, &mut rr, false, None)
                .map_err(|e| StepError::Solve(SolveError::Eval(eval_err(e))))?;
        }
        Ok((prob.full.clone(), rep))
    }

    /// Advances over `[t0, t1]` in sub-steps of at most `max_dt`, prescribed values from
    /// `bc(t, out)` and per-line activation `act`; a failed sub-step is retried as two
    /// halves, up to `max_cutbacks` times. On error the state is that at `t0`.
    ///
    /// With a local error tolerance (`step_tol` > 0) Houbolt and quasi-static steps are
    /// chosen by the error control instead ([`Simulation::advance_controlled`]); if that
    /// fails, the interval is repeated from its start on fixed steps
    /// (`StepReport::fixed_fallback`).
    pub fn advance(
        &mut self,
        t0: f64,
        t1: f64,
        bc: &dyn Fn(f64, &mut [f64]),
        act: &[f64],
        mode: Mode,
        max_dt: f64,
    ) -> Result<StepReport, StepError> {
        if self.step_tol > 0.0 && !matches!(mode, Mode::Static) {
            let work = self.work();
            match self.advance_controlled(t0, t1, bc, act, mode, max_dt) {
                Ok(rep) => return Ok(rep),
                Err(e) => {
                    // The safety net: the interval again from its start on fixed steps
                    // (which take another path through a hard transient). The work of
                    // both attempts is counted.
                    if let Some(tr) = self.trace.as_mut() {
                        tr.push(format!(
                            "error-controlled steps failed ({e}): the interval on fixed steps"
                        ));
                    }
                    let mut rep = self.advance_fixed(t0, t1, bc, act, mode, max_dt)?;
                    rep.fixed_fallback = 1;
                    self.count_work_since(work, &mut rep);
                    self.next_step = 0.0;
                    return Ok(rep);
                }
            }
        }
        self.advance_fixed(t0, t1, bc, act, mode, max_dt)
    }

    /// [`Simulation::advance`] on fixed steps.
    fn advance_fixed(
        &mut self,
        t0: f64,
        t1: f64,
        bc: &dyn Fn(f64, &mut [f64]),
        act: &[f64],
        mode: Mode,
        max_dt: f64,
    ) -> Result<StepReport, StepError> {
        let backup = self.state();
        // Factorisations and evaluations are counted on the solver objects (as in
        // `solve_with_load`), so that the work of failed attempts (cut-backs) is included.
        let work = self.work();
        let mut rep = StepReport::default();
        // The tolerance keeps t1 − t0 = k·max_dt (up to rounding) at k sub-steps, not k + 1.
        let n = ((t1 - t0) / max_dt * (1.0 - 1e-9)).ceil().max(1.0) as usize;
        let dt = (t1 - t0) / n as f64;
        let mut target = vec![0.0; self.u.len()];
        let mut t = t0;
        let mut level = 0usize;
        let houbolt = matches!(mode, Mode::Houbolt { .. });
        // An activation jump halves the interval's first Houbolt step (ACTIVATION_JUMP).
        let jump = houbolt && self.halve_at_jumps && activation_jumps(act, &self.activation);
        let mut h = if jump { 0.5 * dt } else { dt };
        // The last sub-step that converged was relaxed after its direct solve had failed.
        let mut relaxed = false;
        while t < t1 - 1e-12 * (t1 - t0).max(1e-300) {
            let te = (t + h).min(t1);
            bc(te, &mut target);
            self.trace_substep(t, te);
            // A Houbolt sub-step that has failed once is retried, halved, with the
            // within-step continuation: an activation jump on a mesh with many fibre
            // segments in series can defeat every halving (the jump is not made smaller
            // by a shorter step). Not on the first attempt, where a plain solve is
            // cheaper whenever it converges. (Level-1 jump 0 → 0.5 at 0.29 m in 10 ms:
            // 141 factorisations this way, 620 with the continuation only at the last
            // cut-back, a Discard with none.)
            //
            // After a cut-back, a sub-step that follows one whose direct solve failed and
            // was relaxed goes straight to the relaxation (`Remedies::Relaxed`): in the
            // ringing after a release its direct solve often fails the same way (the
            // dearest `default` release, 1 → 0 at 318 mm: from ‖R‖ = 4.2, 1.9 and 1.2 N
            // the three after the first jump to 10²–10³ N and are given up after 4
            // iterations each), and the relaxation would start from the same state; it
            // ends on the same equations with the same tolerance. The sub-step after a
            // `Relaxed` one tries the direct solve again, for when the ringing has
            // settled: going on relaxing instead cost the damped `default` map 9 271
            // factorisations against 9 146 before (0.5 → 0 at 296 mm, −0.3 m/s, 20 ms:
            // 78 → 148, its direct solves converging again), this way 8 803; undamped
            // 13 821 and 14 063 against 14 989, the same forces in every case. (The
            // dearest release 116 → 108 factorisations, 47.64 N either way; the maps in
            // docs/envelope/README.md.)
            let last_resort = level >= 1;
            let remedies = if houbolt && last_resort && relaxed {
                Remedies::Relaxed
            } else if !houbolt || last_resort {
                Remedies::All
            } else if self.max_cutbacks > 0 {
                Remedies::Shorter
            } else {
                Remedies::None
            };
            match self.step_with(&target, act, mode.with_dt(te - t), remedies) {
                Ok(r) => {
                    // Relaxed after a failed direct solve (not straight to the relaxation).
                    relaxed = r.pseudo_transient > 0 && remedies != Remedies::Relaxed;
                    rep.accumulate(r);
                    rep.substeps += 1;
                    t = te;
                    // The halves of a jump cover the interval's first nominal step.
                    if jump && level == 0 && t >= t0 + dt * (1.0 - 1e-9) {
                        h = dt;
                    }
                    // After a cut-back the rest of the interval stays at the shorter
                    // step (as on error-controlled steps). Growing back to the nominal
                    // step after each success retried what had just failed: on the
                    // undamped `default` map (release within one 10 or 20 ms step) the
                    // regrown 5 ms attempts failed again in the ringing after a
                    // release. Growing back, but not again after a regrown attempt had
                    // failed, cost 15 310 factorisations over the map against 14 857 this
                    // way (both with a tenfold gain asked of the first attempt), and its
                    // forces were no closer to those of error-controlled steps (a median
                    // 4.60 against 4.39 N from them; docs/envelope/README.md).
                }
                Err(e) => {
                    if level >= self.max_cutbacks {
                        self.set_state(&backup).expect("own state");
                        return Err(e);
                    }
                    level += 1;
                    rep.cutbacks += 1;
                    h *= 0.5;
                }
            }
        }
        self.count_work_since(work, &mut rep);
        Ok(rep)
    }

    /// The solver objects' work counters (factorisations, residual evaluations): every
    /// attempt is counted there, failed ones included.
    fn work(&self) -> (u64, u64) {
        (self.chol.factorizations, self.sys.evaluations)
    }

    /// Sets `rep`'s work counts to the work done since `start` (a [`Simulation::work`]).
    fn count_work_since(&self, start: (u64, u64), rep: &mut StepReport) {
        rep.factorizations = (self.chol.factorizations - start.0) as usize;
        rep.residual_evaluations = (self.sys.evaluations - start.1) as usize;
    }

    /// Appends the trace line of an internal step attempt from `t` to `te` (the format
    /// the reduced model's tools read back).
    fn trace_substep(&mut self, t: f64, te: f64) {
        if let Some(tr) = self.trace.as_mut() {
            tr.push(format!(
                "sub-step {t:.5} -> {te:.5} s (h = {:.2e} s)",
                te - t
            ));
        }
    }

    /// The local error estimate of the converged step against its prediction (mm): the
    /// root mean square over the free displacements.
    fn step_error(&self, predicted: &[f64]) -> f64 {
        let free = &self.sys.dofs.free_dofs;
        let sq: f64 = free
            .iter()
            .map(|&d| (self.u[d] - predicted[d]).powi(2))
            .sum();
        (sq / free.len().max(1) as f64).sqrt()
    }

    /// [`Simulation::advance`] with error-controlled Houbolt or quasi-static steps. The
    /// predictor is the quadratic through the three history levels; its difference from
    /// the converged step, the root mean square over the n free displacements,
    ///
    /// ```text
    /// e = ( Σ_i (u₊,i − u_pred,i)² / n )^½ ≈ h³ |d³u/dt³|_rms,
    /// ```
    ///
    /// is held below `step_tol` (mm) (the largest entry instead would follow local
    /// high-frequency element modes and the displacement noise of the volume tolerance,
    /// which no step resolves): a converged step with e > tol is rejected and
    /// repeated shorter, and the next step is h · clamp(0.9 (tol/e)^(1/3), 0.2, 2), at
    /// most `max_dt` and at least `max_dt / 2^max_cutbacks` (a step at that floor is
    /// accepted whatever its estimate). Inside `[t0, t1]` the steps are equal, the fewest
    /// that are not longer than the proposed one, so that the interval ends on a step;
    /// the proposal carries over to the next interval (and is part of the state), so the
    /// internal steps do not follow the communication step. A step that does not
    /// converge is halved as in the fixed-step scheme, with the within-step continuation
    /// after its first failure, and the rest of the interval then stays below it. On
    /// error the state is that at `t0`.
    ///
    /// Quasi-static steps use the same estimate and rule. There it is not the local error
    /// of their backward-difference fibre rates (first order, ∝ h² ü) but a detector of
    /// where the displacement departs from its smooth continuation: an activation jump or
    /// release, a burst's fast rise and fall. The first-order estimate, the difference
    /// from the line through the last two levels with the factor (tol/e)^½, was tried
    /// and chose worse steps: on the gait-like cycle at 0.3 and 0.2 mm the full `fast`
    /// model stayed 5.2 / 5.3 % off the reference (the fixed 10 ms steps' error), against
    /// 3.5 / 3.2 % with this one. The tolerance of `fast` was chosen on held-out random
    /// trajectories (`examples/qs_tolerance.rs`, [`crate::params::Fidelity`]).
    pub fn advance_controlled(
        &mut self,
        t0: f64,
        t1: f64,
        bc: &dyn Fn(f64, &mut [f64]),
        act: &[f64],
        mode: Mode,
        max_dt: f64,
    ) -> Result<StepReport, StepError> {
        let backup = self.state();
        let work = self.work();
        let mut rep = StepReport::default();
        let tol = self.step_tol;
        let h_min = max_dt / (1u64 << self.max_cutbacks.min(30)) as f64;
        let mut h_ctrl = if self.next_step > 0.0 {
            self.next_step.clamp(h_min, max_dt)
        } else {
            max_dt
        };
        let mut target = vec![0.0; self.u.len()];
        let mut t = t0;
        let mut failures = 0usize;
        let houbolt = matches!(mode, Mode::Houbolt { .. });
        // After a step fails to converge, the rest of the interval stays below it.
        let mut cap = max_dt;
        let end = 1e-12 * (t1 - t0).max(1e-300);
        while t < t1 - end {
            let rest = t1 - t;
            h_ctrl = h_ctrl.min(cap);
            let n = (rest / h_ctrl * (1.0 - 1e-9)).ceil().max(1.0);
            let h = rest / n;
            let te = if n == 1.0 { t1 } else { t + h };
            bc(te, &mut target);
            let predicted = self.hist.extrapolate(h);
            let before = self.state();
            self.trace_substep(t, te);
            // The first attempt of a step has no remedy: a failure shrinks the step, which
            // the error control would often have to do anyway (a relaxed first attempt
            // took the dearest `default` release 558 → 740 factorisations at 0.03 mm).
            // A quasi-static step has them from its first attempt, as on fixed steps
            // (without inertia a shorter step is not an easier one after a release).
            let remedies = if failures >= 1 || !houbolt {
                Remedies::All
            } else if self.max_cutbacks > 0 && h > h_min * (1.0 + 1e-9) {
                Remedies::Shorter
            } else {
                Remedies::None
            };
            match self.step_with(&target, act, mode.with_dt(h), remedies) {
                Ok(r) => {
                    let e = self.step_error(&predicted);
                    let factor = crate::integrator::step_factor(tol, e);
                    if let Some(tr) = self.trace.as_mut() {
                        tr.push(format!("  error estimate {e:.2e} mm (tolerance {tol:.1e})"));
                    }
                    if e > tol && h > h_min * (1.0 + 1e-9) {
                        self.set_state(&before).expect("own state");
                        rep.rejected += 1;
                        h_ctrl = (h * factor).max(h_min);
                        continue;
                    }
                    rep.accumulate(r);
                    rep.substeps += 1;
                    t = te;
                    failures = 0;
                    h_ctrl = (h * factor).clamp(h_min, max_dt);
                }
                Err(e) => {
                    failures += 1;
                    if failures > self.max_cutbacks || h <= h_min * (1.0 + 1e-9) {
                        self.set_state(&backup).expect("own state");
                        return Err(e);
                    }
                    rep.cutbacks += 1;
                    h_ctrl = (0.5 * h).max(h_min);
                    cap = h_ctrl;
                }
            }
        }
        self.next_step = h_ctrl;
        self.count_work_since(work, &mut rep);
        Ok(rep)
    }
}
