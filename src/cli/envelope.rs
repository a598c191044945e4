//! The stability envelope as a measured map (`myofem envelope`): for each preset, one
//! communication step with an activation change (0 → a, a → 0, partial drops) at lengths
//! over the whole declared range, MTU velocities from −1 to 1 m/s and communication
//! steps of 1, 10 and 20 ms, driven the way an importer drives the FMU: a step that
//! returns `NotConverged` (fmi2Discard) is retried as two halves, recursively.
//!
//! Each case starts from a state that is already moving: the MTU is initialised at
//! L − v·T, activation brought to its start value by a 50 ms ramp (isometric), then the
//! tendon end moved at v for T (≤ 20 ms, ≤ 5 mm) so that the case step begins at L
//! with the history and fibre rates of steady motion. The same state also gives the
//! cost of an ordinary step (activation held).

use serde::{Deserialize, Serialize};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

use super::drive::inputs;
use myofem::model::{ModelConfig, ModelError, Muscle, MTU_LENGTH_RANGE};
use myofem::params::Fidelity;

/// How a case's step ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Converged in the communication step, no internal cut-back, no continuation.
    Direct,
    /// Converged in the step by a within-step method after a sub-step's direct solve
    /// failed (the passive start, the relaxation or the continuation in λ), no cut-back.
    Continuation,
    /// Converged in the step after internal cut-backs.
    Cutback,
    /// Returned `NotConverged` (fmi2Discard); a master halving the step got through.
    Discard,
    /// Returned `NotConverged` and halving (3 levels) did not get through.
    DeadEnd,
    /// The start state could not be reached (reported, not a case result).
    Setup,
}

impl Outcome {
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Direct => "direct",
            Outcome::Continuation => "continuation",
            Outcome::Cutback => "cut-back",
            Outcome::Discard => "discard",
            Outcome::DeadEnd => "dead end",
            Outcome::Setup => "setup failed",
        }
    }
}

/// The grid of one sweep.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Grid {
    /// Activation changes (from, to).
    pub jumps: Vec<(f64, f64)>,
    /// MTU lengths at the start of the case step (m).
    pub lengths: Vec<f64>,
    /// MTU velocities (m/s).
    pub velocities: Vec<f64>,
    /// Communication steps (s).
    pub steps: Vec<f64>,
}

// 0.318 m is a length, not 1/π.
#[allow(clippy::approx_constant)]
impl Grid {
    /// The full grid: jumps 0 → a, a → 0 for a ∈ {0.25, 0.5, 1} and 0.9 → 0.1; four
    /// lengths over the declared range (5 mm from its ends, room for the lead-in: slack
    /// tendon, neutral ankle, the 317 mm of the reported dead end, fibres near r = 1.6);
    /// velocities {−1, −0.3, −0.05, 0, 0.05, 0.3, 1} m/s; steps {1, 10, 20} ms.
    pub fn full() -> Grid {
        Grid {
            jumps: vec![
                (0.0, 0.25),
                (0.0, 0.5),
                (0.0, 1.0),
                (0.25, 0.0),
                (0.5, 0.0),
                (1.0, 0.0),
                (0.9, 0.1),
            ],
            lengths: vec![0.285, 0.304, 0.318, 0.340],
            velocities: vec![-1.0, -0.3, -0.05, 0.0, 0.05, 0.3, 1.0],
            steps: vec![0.001, 0.01, 0.02],
        }
    }

    /// A reduced grid for the costly preset: the releases and partial drop and the full
    /// rise, three lengths, five velocities, the 10 and 20 ms steps.
    pub fn reduced() -> Grid {
        Grid {
            jumps: vec![(0.0, 1.0), (0.5, 0.0), (1.0, 0.0), (0.9, 0.1)],
            lengths: vec![0.296, 0.318, 0.340],
            velocities: vec![-0.3, -0.05, 0.0, 0.05, 0.3],
            steps: vec![0.01, 0.02],
        }
    }

    /// The smallest grid: the reported release (1 → 0 and 0.9 → 0.1 near 317 mm while
    /// lengthening) at 10 ms.
    pub fn tiny() -> Grid {
        Grid {
            jumps: vec![(1.0, 0.0), (0.9, 0.1)],
            lengths: vec![0.318],
            velocities: vec![0.0, 0.05, 0.3],
            steps: vec![0.01],
        }
    }
}

/// One case's result.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CaseRow {
    pub preset: String,
    pub a_from: f64,
    pub a_to: f64,
    pub length_m: f64,
    pub velocity: f64,
    pub step_s: f64,
    /// The MTU stays inside the declared length range over the case step.
    pub inside: bool,
    pub outcome: Outcome,
    /// Internal cut-backs and continuation stages of the accepted step(s).
    pub cutbacks: u64,
    pub continuation_stages: u64,
    /// Sub-steps solved by the pseudo-transient relaxation, and from a kept passive
    /// equilibrium.
    #[serde(default)]
    pub pseudo_transient: u64,
    #[serde(default)]
    pub passive_starts: u64,
    /// Steps rejected by the local error control, and intervals that fell back from it to
    /// fixed steps.
    #[serde(default)]
    pub rejected: u64,
    #[serde(default)]
    pub fixed_fallback: u64,
    /// Discards the master saw before the interval was done.
    pub discards: u64,
    /// Factorisations and wall time of the whole interval, failed attempts included.
    pub factorizations: u64,
    pub wall_s: f64,
    /// The same of an ordinary step (activation held) from the same start state.
    pub ordinary_factorizations: u64,
    pub ordinary_wall_s: f64,
    /// Tendon force at the start and the end of the case step (N).
    pub force_start: f64,
    pub force_end: f64,
    pub message: Option<String>,
}

/// Most halvings a master tries before the interval counts as a dead end (1/8 of the
/// step, on top of the model's own cut-backs to 1/64 of each internal step).
const MAX_HALVINGS: u32 = 3;

/// Steps `[t, t + h]` like a master; returns (completed, discards).
fn master_step(m: &mut Muscle, t: f64, h: f64, l: f64, v: f64, a: f64, depth: u32) -> (bool, u64) {
    let u = inputs(m, l, v, a);
    match catch_unwind(AssertUnwindSafe(|| m.step(t, h, &u))) {
        Ok(Ok(())) => (true, 0),
        Ok(Err(ModelError::NotConverged(_))) if depth < MAX_HALVINGS => {
            let (ok1, d1) = master_step(m, t, 0.5 * h, l, v, a, depth + 1);
            if !ok1 {
                return (false, 1 + d1);
            }
            let (ok2, d2) = master_step(m, t + 0.5 * h, 0.5 * h, l + 0.5 * v * h, v, a, depth + 1);
            (ok2, 1 + d1 + d2)
        }
        _ => (false, 1),
    }
}

/// Steady motion at `v` into `l` with activation `a` (see the module doc); returns the
/// time reached.
pub fn lead_in(m: &mut Muscle, l: f64, v: f64, a: f64) -> Result<f64, String> {
    let t_move = if v == 0.0 {
        0.0
    } else {
        (0.005 / v.abs()).min(0.02)
    };
    // The start length stays inside the declared range (l − v·t can round past its end:
    // 0.340 + 0.3 · 0.005/0.3 = 0.34500000000000003 m).
    let (lo, hi) = MTU_LENGTH_RANGE;
    let l0 = (l - v * t_move).clamp(lo, hi);
    let t_move = if v == 0.0 { 0.0 } else { (l - l0) / v };
    m.initialize(&inputs(m, l0, 0.0, 0.0))
        .map_err(|e| e.to_string())?;
    let mut t = 0.0;
    if a > 0.0 {
        for k in 1..=5 {
            if !master_step(m, t, 0.01, l0, 0.0, a * k as f64 / 5.0, 0).0 {
                return Err(format!("activation ramp to {a} at {l0} m"));
            }
            t += 0.01;
        }
    }
    if t_move > 0.0 {
        let n = (t_move / 0.005).ceil() as usize;
        let h = t_move / n as f64;
        for k in 0..n {
            if !master_step(m, t, h, l0 + v * h * k as f64, v, a, 0).0 {
                return Err(format!("lead-in at {v} m/s"));
            }
            t += h;
        }
    }
    Ok(t)
}

fn factorizations(m: &Muscle) -> u64 {
    m.simulation().chol.factorizations
}

/// Changes of a preset's configuration for a map (None: the preset's value).
#[derive(Clone, Copy, Debug, Default)]
pub struct Edits {
    /// `materials.fibre_damping` β.
    pub fibre_damping: Option<f64>,
    /// `time.tolerance`, the local error tolerance of the internal steps (mm).
    pub step_tol: Option<f64>,
    /// Steps without inertia keep the start's geometric pressure in the tangent (the
    /// method before `Simulation::linearised_geometric_pressure`).
    pub start_pressure: bool,
}

/// Runs the grid on one preset. With `continuation = false` the within-step
/// continuation is switched off (the method before it, for comparison); with
/// `potential_search = false` Newton's line search works on ‖R‖ on every step (the
/// earlier method, see `Settings::energy_line_search`). `edits` changes the preset's
/// configuration.
pub fn sweep(
    preset: Fidelity,
    grid: &Grid,
    continuation: bool,
    potential_search: bool,
    edits: &Edits,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<CaseRow>, ModelError> {
    let mut cfg = ModelConfig::preset(preset);
    if let Some(b) = edits.fibre_damping {
        cfg.materials.fibre_damping = b;
    }
    if let Some(t) = edits.step_tol {
        cfg.time.tolerance = t;
    }
    let mut m = Muscle::new(&cfg)?;
    if edits.start_pressure {
        m.set_linearised_geometric_pressure(false);
    }
    if !potential_search {
        m.set_energy_line_search(false);
    }
    if !continuation {
        m.set_continuation_stages(0);
        m.set_pseudo_transient(0.0);
        m.set_passive_starts(false);
    }
    let mut froms: Vec<f64> = Vec::new();
    for &(a, _) in &grid.jumps {
        if !froms.contains(&a) {
            froms.push(a);
        }
    }
    let (lo, hi) = MTU_LENGTH_RANGE;
    let total = froms.len() * grid.lengths.len() * grid.velocities.len();
    let mut done = 0;
    let mut rows = Vec::new();
    for &a_from in &froms {
        for &l in &grid.lengths {
            for &v in &grid.velocities {
                progress(done, total);
                done += 1;
                let start = lead_in(&mut m, l, v, a_from);
                let row0 = |a_to: f64, h: f64| CaseRow {
                    preset: preset.name().into(),
                    a_from,
                    a_to,
                    length_m: l,
                    velocity: v,
                    step_s: h,
                    inside: (lo..=hi).contains(&(l + v * h)),
                    outcome: Outcome::Setup,
                    cutbacks: 0,
                    continuation_stages: 0,
                    pseudo_transient: 0,
                    passive_starts: 0,
                    rejected: 0,
                    fixed_fallback: 0,
                    discards: 0,
                    factorizations: 0,
                    wall_s: 0.0,
                    ordinary_factorizations: 0,
                    ordinary_wall_s: 0.0,
                    force_start: f64::NAN,
                    force_end: f64::NAN,
                    message: None,
                };
                let t = match start {
                    Ok(t) => t,
                    Err(e) => {
                        for &(af, at) in &grid.jumps {
                            if af == a_from {
                                for &h in &grid.steps {
                                    let mut r = row0(at, h);
                                    r.message = Some(e.clone());
                                    rows.push(r);
                                }
                            }
                        }
                        continue;
                    }
                };
                let saved = m.save_state();
                let force_start = m.tendon_force();
                for &h in &grid.steps {
                    // An ordinary step from the same state: activation held.
                    m.load_state(&saved)?;
                    let (f0, w0) = (factorizations(&m), Instant::now());
                    let (ok, _) = master_step(&mut m, t, h, l, v, a_from, 0);
                    let ord = (factorizations(&m) - f0, w0.elapsed().as_secs_f64(), ok);
                    for &(af, a_to) in &grid.jumps {
                        if af != a_from {
                            continue;
                        }
                        m.load_state(&saved)?;
                        let mut r = row0(a_to, h);
                        r.force_start = force_start;
                        r.ordinary_factorizations = ord.0;
                        r.ordinary_wall_s = ord.1;
                        if !ord.2 {
                            r.message = Some("ordinary step failed".into());
                        }
                        let (f0, w0) = (factorizations(&m), Instant::now());
                        let u = inputs(&m, l, v, a_to);
                        let first = catch_unwind(AssertUnwindSafe(|| m.step(t, h, &u)));
                        let (ok, discards) = match first {
                            Ok(Ok(())) => {
                                let rep = m.last_report();
                                r.cutbacks = rep.cutbacks as u64;
                                r.continuation_stages = rep.continuation_stages as u64;
                                r.pseudo_transient = rep.pseudo_transient as u64;
                                r.passive_starts = rep.passive_start as u64;
                                r.rejected = rep.rejected as u64;
                                r.fixed_fallback = rep.fixed_fallback as u64;
                                r.outcome = if rep.cutbacks > 0 {
                                    Outcome::Cutback
                                } else if rep.continuation_stages > 0
                                    || rep.pseudo_transient > 0
                                    || rep.passive_start > 0
                                {
                                    Outcome::Continuation
                                } else {
                                    Outcome::Direct
                                };
                                (true, 0)
                            }
                            Ok(Err(ModelError::NotConverged(msg))) => {
                                r.message = Some(msg);
                                let (a, d1) = master_step(&mut m, t, 0.5 * h, l, v, a_to, 1);
                                let (ok, d2) = if a {
                                    master_step(
                                        &mut m,
                                        t + 0.5 * h,
                                        0.5 * h,
                                        l + 0.5 * v * h,
                                        v,
                                        a_to,
                                        1,
                                    )
                                } else {
                                    (false, 0)
                                };
                                r.outcome = if ok {
                                    Outcome::Discard
                                } else {
                                    Outcome::DeadEnd
                                };
                                (ok, 1 + d1 + d2)
                            }
                            Ok(Err(e)) => {
                                r.message = Some(e.to_string());
                                r.outcome = Outcome::DeadEnd;
                                (false, 0)
                            }
                            Err(_) => {
                                r.message = Some("panic".into());
                                r.outcome = Outcome::DeadEnd;
                                (false, 0)
                            }
                        };
                        r.discards = discards;
                        r.factorizations = factorizations(&m) - f0;
                        r.wall_s = w0.elapsed().as_secs_f64();
                        if ok {
                            r.force_end = m.tendon_force();
                        }
                        rows.push(r);
                    }
                }
            }
        }
    }
    progress(total, total);
    Ok(rows)
}

/// Counts of one preset's rows: (cases, direct, continuation, cut-back, discard, dead
/// end, setup failures), inside the declared range only or all.
pub fn counts(rows: &[CaseRow], inside_only: bool) -> [usize; 7] {
    let mut c = [0usize; 7];
    for r in rows.iter().filter(|r| !inside_only || r.inside) {
        c[0] += 1;
        c[1 + r.outcome as usize] += 1;
    }
    c
}

/// Median of a list (NaN for an empty one).
fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Cost of the hardest step against an ordinary one, per step size: the ordinary cost is
/// the median over the moving start states of the held-activation step.
pub struct CostLine {
    pub step_s: f64,
    pub ordinary_factorizations: f64,
    pub ordinary_wall_s: f64,
    /// Median factorisations of the cases inside the ranges that were not direct.
    pub hard_median_factorizations: f64,
    /// Median and 90th percentile over the cases inside the ranges of a case's
    /// factorisations against the preset's ordinary step.
    pub ratio_median: f64,
    pub ratio_p90: f64,
    pub hardest_factorizations: u64,
    pub hardest_wall_s: f64,
    pub hardest_case: String,
}

pub fn costs(rows: &[CaseRow]) -> Vec<CostLine> {
    let mut steps: Vec<f64> = rows.iter().map(|r| r.step_s).collect();
    steps.sort_by(|a, b| a.total_cmp(b));
    steps.dedup();
    steps
        .into_iter()
        .map(|h| {
            let rs: Vec<&CaseRow> = rows.iter().filter(|r| r.step_s == h).collect();
            let moving = || rs.iter().filter(|r| r.velocity != 0.0);
            let hardest = rs
                .iter()
                .filter(|r| r.outcome != Outcome::Setup)
                .max_by_key(|r| r.factorizations);
            let ordinary = median(moving().map(|r| r.ordinary_factorizations as f64).collect());
            let solved = || {
                rs.iter()
                    .filter(|r| r.inside && !matches!(r.outcome, Outcome::Setup))
            };
            let mut ratios: Vec<f64> = solved()
                .map(|r| r.factorizations as f64 / ordinary.max(1.0))
                .collect();
            ratios.sort_by(|a, b| a.total_cmp(b));
            let p90 = ratios
                .get((0.9 * ratios.len() as f64) as usize)
                .or(ratios.last())
                .copied()
                .unwrap_or(f64::NAN);
            CostLine {
                step_s: h,
                ordinary_factorizations: ordinary,
                hard_median_factorizations: median(
                    solved()
                        .filter(|r| r.outcome != Outcome::Direct)
                        .map(|r| r.factorizations as f64)
                        .collect(),
                ),
                ratio_median: median(ratios.clone()),
                ratio_p90: p90,
                ordinary_wall_s: median(moving().map(|r| r.ordinary_wall_s).collect()),
                hardest_factorizations: hardest.map_or(0, |r| r.factorizations),
                hardest_wall_s: hardest.map_or(f64::NAN, |r| r.wall_s),
                hardest_case: hardest.map_or(String::new(), |r| {
                    format!(
                        "{} → {} at {:.3} m, {:+} m/s ({})",
                        r.a_from,
                        r.a_to,
                        r.length_m,
                        r.velocity,
                        r.outcome.name()
                    )
                }),
            }
        })
        .collect()
}

/// The summary table of a sweep (one block per preset).
pub fn render(rows: &[CaseRow]) -> String {
    let mut presets: Vec<&str> = Vec::new();
    for r in rows {
        if !presets.contains(&r.preset.as_str()) {
            presets.push(&r.preset);
        }
    }
    let mut s = String::new();
    s += &format!(
        "{:<10} {:<8} {:>6} {:>7} {:>7} {:>8} {:>8} {:>8} {:>6}\n",
        "preset", "range", "cases", "direct", "contin", "cut-back", "discard", "dead_end", "setup"
    );
    for p in &presets {
        let rs: Vec<CaseRow> = rows.iter().filter(|r| r.preset == *p).cloned().collect();
        for (label, inside) in [("inside", true), ("all", false)] {
            let c = counts(&rs, inside);
            s += &format!(
                "{:<10} {:<8} {:>6} {:>7} {:>7} {:>8} {:>8} {:>8} {:>6}\n",
                p, label, c[0], c[1], c[2], c[3], c[4], c[5], c[6]
            );
        }
    }
    s += "\ncost against an ordinary step (ord: median of held-activation steps, moving MTU; hard_med: median of the\n\
          cases inside the ranges that were not direct; ratio median / p90: a case's factorisations over ord, cases\n\
          inside the ranges; hardest: the dearest case)\n";
    s += &format!(
        "{:<10} {:>6} {:>9} {:>10} {:>9} {:>9} {:>6} {:>9} {:>10} {:>7}  {}\n",
        "preset",
        "h_ms",
        "ord_fact",
        "ord_ms",
        "hard_med",
        "ratio_med",
        "p90",
        "hard_fact",
        "hard_ms",
        "ratio",
        "hardest case"
    );
    for p in &presets {
        let rs: Vec<CaseRow> = rows.iter().filter(|r| r.preset == *p).cloned().collect();
        for c in costs(&rs) {
            // No case inside the ranges needed a remedy: no median to give.
            let hard_med = if c.hard_median_factorizations.is_nan() {
                "none".to_string()
            } else {
                format!("{:.1}", c.hard_median_factorizations)
            };
            s += &format!(
                "{:<10} {:>6.0} {:>9.1} {:>10.2} {:>9} {:>9.2} {:>6.1} {:>9} {:>10.2} {:>7.1}  {}\n",
                p,
                c.step_s * 1e3,
                c.ordinary_factorizations,
                c.ordinary_wall_s * 1e3,
                hard_med,
                c.ratio_median,
                c.ratio_p90,
                c.hardest_factorizations,
                c.hardest_wall_s * 1e3,
                c.hardest_factorizations as f64 / c.ordinary_factorizations.max(1.0),
                c.hardest_case
            );
        }
    }
    let bad: Vec<&CaseRow> = rows
        .iter()
        .filter(|r| {
            matches!(
                r.outcome,
                Outcome::Discard | Outcome::DeadEnd | Outcome::Setup
            )
        })
        .collect();
    if !bad.is_empty() {
        s += "\ncases that returned Discard or worse\n";
        for r in bad {
            s += &format!(
                "{:<10} {:>4} → {:<4} L = {:.3} m  v = {:+5} m/s  h = {:>4.0} ms  {:<8} {:<13} {}\n",
                r.preset,
                r.a_from,
                r.a_to,
                r.length_m,
                r.velocity,
                r.step_s * 1e3,
                if r.inside { "inside" } else { "outside" },
                r.outcome.name(),
                r.message.as_deref().unwrap_or("")
            );
        }
    }
    s
}

/// CSV of all rows (read by `examples/plot_envelope.py`).
pub fn csv(rows: &[CaseRow]) -> String {
    let mut s = String::from(
        "preset,a_from,a_to,length_m,velocity,step_s,inside,outcome,cutbacks,continuation_stages,discards,factorizations,wall_s,ordinary_factorizations,ordinary_wall_s,force_start,force_end\n",
    );
    for r in rows {
        s += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{:.6},{},{:.6},{:.4},{:.4}\n",
            r.preset,
            r.a_from,
            r.a_to,
            r.length_m,
            r.velocity,
            r.step_s,
            r.inside,
            r.outcome.name(),
            r.cutbacks,
            r.continuation_stages,
            r.discards,
            r.factorizations,
            r.wall_s,
            r.ordinary_factorizations,
            r.ordinary_wall_s,
            r.force_start,
            r.force_end
        );
    }
    s
}
