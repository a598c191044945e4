//! Full Newton with a line search on the step's potential (or a backtracking one on ‖R‖),
//! and Broyden's secant method reusing one
//! factorisation with rank-one updates of the inverse, falling back to a fresh
//! factorisation (a Newton step) when the secant direction stalls.

/// What the solvers need of a problem.
pub trait Problem {
    fn n(&self) -> usize;
    /// Residual at `u`; Err when it cannot be evaluated (inverted element, non-finite).
    fn residual(&mut self, u: &[f64], r: &mut [f64]) -> Result<(), EvalError>;
    /// Residual at `u` and factorisation of the Jacobian there.
    fn residual_and_factorize(&mut self, u: &[f64], r: &mut [f64]) -> Result<(), EvalError>;
    /// Applies the inverse of the last factorised Jacobian in place.
    fn solve(&mut self, rhs: &mut [f64]);
    /// Called with ‖R‖ after every iteration (diagnostics; default: ignored).
    fn observe(&mut self, _residual: f64) {}
    /// ‖R‖ down to which the iteration converges only linearly by construction, when its
    /// tangent is a modified one that becomes the consistent one below it (default: none).
    /// An attempt still above its start after [`Settings::diverged_after`] iterations is
    /// kept going while it contracts towards this ([`contracting`]).
    fn linear_until(&self) -> Option<f64> {
        None
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum EvalError {
    Inverted { element: usize },
    NonFinite,
    Singular,
}

#[derive(Clone, Debug, PartialEq)]
pub enum SolveError {
    /// No convergence within the iteration limit; last residual norm.
    NoConvergence { iterations: usize, residual: f64 },
    /// The line search could not find an admissible point (inverted or non-finite everywhere).
    LineSearch { residual: f64 },
    /// Evaluation failed at the starting point.
    Eval(EvalError),
}

impl std::fmt::Display for SolveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SolveError::NoConvergence {
                iterations,
                residual,
            } => write!(
                f,
                "no convergence after {iterations} iterations (|R| = {residual:.3e} N)"
            ),
            SolveError::LineSearch { residual } => {
                write!(f, "line search failed (|R| = {residual:.3e} N)")
            }
            SolveError::Eval(EvalError::Inverted { element }) => {
                write!(f, "element {element} inverted")
            }
            SolveError::Eval(EvalError::NonFinite) => write!(f, "non-finite residual"),
            SolveError::Eval(EvalError::Singular) => write!(f, "singular tangent"),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// ‖R‖ ≤ abs_tol (N) ends the iteration…
    pub abs_tol: f64,
    /// …or ‖R‖ ≤ rel_tol ‖R₀‖ together with ‖Δu‖∞ ≤ du_tol.
    pub rel_tol: f64,
    pub du_tol: f64,
    pub max_iterations: usize,
    /// Broyden: updates before a forced refactorisation.
    pub max_updates: usize,
    /// Take the first Newton step in full whenever it is admissible (no inverted
    /// element, finite residual). From a converged state it is the linearised response
    /// to the load increment, typically far better than the residual norm says (the
    /// force–velocity factor makes ‖R‖ a poor merit far from equilibrium). Only with
    /// the line search on ‖R‖: the one on the potential judges the first step too.
    pub full_first_step: bool,
    /// Give up (`NoConvergence`) when ‖R‖ is still above ‖R₀‖/10 after this many
    /// iterations: an iteration that has not gained an order of magnitude by then is
    /// wandering, and the caller has a better remedy (continuation) than more iterations.
    /// Not while an iteration on a modified tangent is contracting fast enough to get
    /// back to where its tangent becomes the consistent one within `max_iterations`
    /// ([`Problem::linear_until`], [`contracting`]): that one is converging, if linearly.
    pub diverged_after: usize,
    /// The gain in ‖R‖ that [`Settings::diverged_after`] asks for: given up when ‖R‖ is
    /// still above ‖R₀‖ / `diverged_gain` (10: an order of magnitude; 1: no net progress).
    pub diverged_gain: f64,
    /// Monotone line search (Armijo against the current ‖R‖) after the first step,
    /// instead of the non-monotone one.
    pub monotone: bool,
    /// Line search on the step's potential instead of ‖R‖ ([`energy_line_search`]):
    /// for problems whose residual is the gradient of a potential, with its symmetric
    /// Hessian as the tangent. Where the tangent is indefinite and the Newton direction
    /// is no descent direction of the potential, that iteration uses the search on ‖R‖.
    pub energy_line_search: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            abs_tol: 1e-7,
            rel_tol: 1e-8,
            du_tol: 1e-6,
            max_iterations: 25,
            max_updates: 12,
            full_first_step: true,
            diverged_after: usize::MAX,
            diverged_gain: 10.0,
            monotone: false,
            energy_line_search: true,
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Stats {
    pub iterations: usize,
    pub factorizations: usize,
    pub residuals: Vec<f64>,
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn converged(s: &Settings, rn: f64, r0: f64, du: f64) -> bool {
    rn <= s.abs_tol || (rn <= s.rel_tol * r0 && du <= s.du_tol)
}

/// Largest entry of `v` in magnitude.
fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// The Newton direction d = −K⁻¹ R on the last factorisation; returns its largest entry.
fn newton_direction<P: Problem>(p: &mut P, r: &[f64], d: &mut [f64]) -> f64 {
    for (di, ri) in d.iter_mut().zip(r) {
        *di = -ri;
    }
    p.solve(d);
    max_abs(d)
}

/// Residual norms the non-monotone line search compares against.
const NONMONOTONE_MEMORY: usize = 5;

/// Reference for the non-monotone Armijo test: the largest of the last few ‖R‖.
fn reference(history: &[f64]) -> f64 {
    history
        .iter()
        .rev()
        .take(NONMONOTONE_MEMORY)
        .fold(0.0f64, |m, &v| m.max(v))
}

/// Non-monotone backtracking line search on ‖R‖² (Grippo–Lampariello–Lucidi): accepts
/// the first α in 1, ½, ¼, … with ‖R(u + α d)‖² ≤ (1 − 10⁻⁴ α) r_ref², where r_ref is
/// the largest of the last few residual norms, or else the best point seen if it
/// decreases ‖R‖. Allowing a temporary increase lets full Newton steps through on
/// strongly nonlinear but well-posed problems (the force–velocity factor), where a
/// monotone search crawls. Inadmissible points (inverted elements, NaN) count as
/// infinitely bad. Returns (α, ‖R‖) and leaves `u` and `r` at the accepted point.
#[allow(clippy::too_many_arguments)]
fn line_search<P: Problem>(
    p: &mut P,
    u: &mut [f64],
    d: &[f64],
    r: &mut [f64],
    rn: f64,
    rref: f64,
    trial: &mut [f64],
    rt: &mut [f64],
) -> Option<(f64, f64)> {
    let mut alpha = 1.0;
    let mut best: Option<(f64, f64)> = None;
    let mut last_ok = None;
    for _ in 0..12 {
        for i in 0..u.len() {
            trial[i] = u[i] + alpha * d[i];
        }
        last_ok = None;
        if p.residual(trial, rt).is_ok() {
            let tn = norm(rt);
            if tn.is_finite() {
                last_ok = Some(alpha);
                if tn * tn <= (1.0 - 1e-4 * alpha) * rref * rref {
                    best = Some((alpha, tn));
                    break;
                }
                if best.is_none_or(|(_, bn)| tn < bn) {
                    best = Some((alpha, tn));
                }
            }
        }
        alpha *= 0.5;
    }
    let (alpha, tn) = best?;
    // No acceptable point: report failure to the caller (which may refactorise). A full
    // step that is the best point seen is taken even if ‖R‖ grew: every shorter step was
    // worse, so backtracking has nothing better to offer.
    if tn >= rn && alpha < 1.0 && tn * tn > (1.0 - 1e-4 * alpha) * rref * rref {
        return None;
    }
    for i in 0..u.len() {
        u[i] += alpha * d[i];
    }
    if last_ok == Some(alpha) {
        r.copy_from_slice(rt);
    } else {
        p.residual(u, r).ok()?;
    }
    Some((alpha, tn))
}

/// Line search on the potential Π whose gradient is the residual (Matthies & Strang
/// 1979; Crisfield 1991): along the Newton direction d, the slope of Π is
/// `s(α) = dᵀ R(u + α d)`, with `s(0) = −dᵀ K d < 0` for a positive definite tangent.
/// The full step is taken when the slope has fallen to at most half its starting size
/// (|s(1)| ≤ ½ |s(0)|) or is still negative (Π still falls: no extrapolation beyond the
/// Newton step); otherwise the zero of s in the bracket is found by safeguarded
/// regula falsi, to the same tolerance. Inadmissible points (inverted elements, NaN)
/// halve the bracket from above. ‖R‖ may grow: unlike ‖R‖, Π is a merit function whose
/// descent the Newton direction always guarantees, also where a strongly nonlinear law
/// saturates (the force–velocity factor at short steps, 1 − tanh of a large argument)
/// and ‖R‖ only creeps or cycles.
///
/// Returns (α, ‖R‖) and leaves `u` and `r` at the accepted point; `None` when d is not
/// a descent direction of Π (s(0) ≥ 0) or no admissible point was found.
fn energy_line_search<P: Problem>(
    p: &mut P,
    u: &mut [f64],
    d: &[f64],
    r: &mut [f64],
    trial: &mut [f64],
    rt: &mut [f64],
) -> Option<(f64, f64)> {
    let s0 = dot(d, r);
    if s0.is_nan() || s0 >= 0.0 {
        return None;
    }
    let (mut lo, mut s_lo) = (0.0f64, s0);
    let mut hi: Option<(f64, f64)> = None;
    let mut alpha = 1.0f64;
    let mut accepted = None;
    for _ in 0..ENERGY_SEARCH_EVALUATIONS {
        for i in 0..u.len() {
            trial[i] = u[i] + alpha * d[i];
        }
        let ok = p.residual(trial, rt).is_ok() && rt.iter().all(|v| v.is_finite());
        if !ok {
            // Too far: shrink from above (no slope known there).
            alpha = lo + 0.5 * (alpha - lo);
            continue;
        }
        let s = dot(d, rt);
        if s.abs() <= 0.5 * s0.abs() || (s < 0.0 && hi.is_none()) {
            accepted = Some(alpha);
            break;
        }
        if s < 0.0 {
            (lo, s_lo) = (alpha, s);
        } else {
            hi = Some((alpha, s));
        }
        let (a_hi, s_hi) = hi.expect("a bracket once s > 0");
        // Regula falsi, kept inside the middle 80 % of the bracket.
        let guess = lo - s_lo * (a_hi - lo) / (s_hi - s_lo);
        let w = a_hi - lo;
        alpha = guess.clamp(lo + 0.1 * w, a_hi - 0.1 * w);
    }
    let alpha = match accepted {
        Some(a) => a,
        // The budget ran out inside a bracket: the last lower end (Π below its start).
        None if lo > 0.0 => {
            for i in 0..u.len() {
                trial[i] = u[i] + lo * d[i];
            }
            p.residual(trial, rt).ok()?;
            lo
        }
        None => return None,
    };
    for i in 0..u.len() {
        u[i] += alpha * d[i];
    }
    r.copy_from_slice(rt);
    Some((alpha, norm(r)))
}

/// Residual evaluations one [`energy_line_search`] may spend.
const ENERGY_SEARCH_EVALUATIONS: usize = 10;

/// Work vectors (r, d, trial, r_trial), stats and ‖R₀‖ of a solve, or `Err(stats)` when
/// the starting point already satisfies the absolute tolerance.
type Workspace = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>, Stats, f64);

fn start<P: Problem>(
    p: &mut P,
    u: &[f64],
    s: &Settings,
) -> Result<Result<Workspace, Stats>, SolveError> {
    let n = p.n();
    let mut r = vec![0.0; n];
    p.residual(u, &mut r).map_err(SolveError::Eval)?;
    let r0 = norm(&r);
    p.observe(r0);
    let st = Stats {
        residuals: vec![r0],
        ..Stats::default()
    };
    if r0 <= s.abs_tol {
        return Ok(Err(st));
    }
    Ok(Ok((r, vec![0.0; n], vec![0.0; n], vec![0.0; n], st, r0)))
}

/// Full Newton: a fresh factorisation every iteration, line search on ‖R‖.
pub fn newton<P: Problem>(p: &mut P, u: &mut [f64], s: &Settings) -> Result<Stats, SolveError> {
    let (mut r, mut d, mut trial, mut rt, mut st, r0) = match start(p, u, s)? {
        Ok(w) => w,
        Err(done) => return Ok(done),
    };
    let mut rn = r0;
    while st.iterations < s.max_iterations {
        p.residual_and_factorize(u, &mut r)
            .map_err(SolveError::Eval)?;
        st.factorizations += 1;
        let direction = newton_direction(p, &r, &mut d);
        st.iterations += 1;
        let rref = if s.full_first_step && st.iterations == 1 {
            f64::INFINITY
        } else if s.monotone {
            rn
        } else {
            reference(&st.residuals)
        };
        let searched = if s.energy_line_search {
            energy_line_search(p, u, &d, &mut r, &mut trial, &mut rt)
        } else {
            None
        };
        let (alpha, tn) = match searched {
            Some(found) => found,
            None => line_search(p, u, &d, &mut r, rn, rref, &mut trial, &mut rt)
                .ok_or(SolveError::LineSearch { residual: rn })?,
        };
        rn = tn;
        st.residuals.push(rn);
        p.observe(rn);
        let du = alpha * direction;
        if converged(s, rn, r0, du) {
            return Ok(st);
        }
        if stagnates(&st.residuals)
            || (st.iterations >= s.diverged_after
                && rn * s.diverged_gain > r0
                && !p.linear_until().is_some_and(|goal| {
                    contracting(&st.residuals, goal, s.max_iterations - st.iterations)
                }))
        {
            break;
        }
    }
    Err(SolveError::NoConvergence {
        iterations: st.iterations,
        residual: rn,
    })
}

/// Whether the iteration is converging, if only linearly, fast enough to reach ‖R‖ ≤
/// `goal` within `left` more iterations: each of the last two iterations reduced ‖R‖, and
/// at the slower of their two rates ρ the goal is `ln(‖R‖/goal) / ln(1/ρ)` iterations
/// away, no more than `left`. `residuals[0]` is ‖R₀‖.
///
/// An iteration that [`Settings::diverged_after`] would give up for lack of gain is kept
/// going while this holds towards [`Problem::linear_until`], where its modified tangent
/// becomes the consistent one: it is not wandering but converging linearly, as Newton
/// does on a tangent that is off by a fixed amount, and quadratically from there. (Towards
/// the give-up goal ‖R₀‖/gain instead, a stage of the walk from a kept passive
/// equilibrium, on the consistent tangent, crawled on at 0.6 per iteration to the
/// iteration limit and failed there: 51 → 70 factorisations on the walk's test case.)
/// The case that showed it: `reference`, 0.9 → 0.1 at 318 mm isometric in one 10 ms step
/// (Houbolt, the start's geometric pressure in the tangent): the second half of its
/// first internal step came down from the trial point's spike by a factor 0.5–0.7 per
/// iteration (8.3·10³ → 639 N in 6 iterations), was given up, cut back and its 0.625 ms
/// sub-steps relaxed, 129 factorisations; kept going, 35 (`release_probe reference 0.9
/// 0.1 0 0.01 0.318`). The
/// only other cases of the three stability maps it changes are two `default` releases,
/// 1 → 0 at 340 mm isometric, 40 → 27 and 69 → 41. A rate threshold below 1 changes
/// nothing down to 0.8; at 0.7 the `reference` case is given up again, at 0.5 both
/// `default` ones too.
fn contracting(residuals: &[f64], goal: f64, left: usize) -> bool {
    let k = residuals.len() - 1;
    if k < 2 {
        return false;
    }
    let rate = (residuals[k] / residuals[k - 1]).max(residuals[k - 1] / residuals[k - 2]);
    if rate.is_nan() || rate >= 1.0 {
        return false;
    }
    (residuals[k] / goal).ln() / (1.0 / rate).ln() <= left as f64
}

/// Iterations a solve is given before [`stagnates`] may stop it, and the window.
const STAGNATION_START: usize = 8;
const STAGNATION_WINDOW: usize = 4;

/// No halving of ‖R‖ within the last [`STAGNATION_WINDOW`] iterations (after at least
/// [`STAGNATION_START`]): the iteration is wandering (the non-monotone line search lets
/// ‖R‖ grow) rather than converging, and a cut-back step does better than the rest of
/// the iteration budget. `residuals[0]` is ‖R₀‖.
fn stagnates(residuals: &[f64]) -> bool {
    let k = residuals.len() - 1;
    if k < STAGNATION_START {
        return false;
    }
    let best_before = residuals[..=k - STAGNATION_WINDOW]
        .iter()
        .fold(f64::INFINITY, |m, &v| m.min(v));
    residuals[k - STAGNATION_WINDOW + 1..]
        .iter()
        .all(|&v| v > 0.5 * best_before)
}

/// Broyden's ("good") method on the inverse: H₀ = K(u₀)⁻¹ from one factorisation, and
/// `H_{k+1} = H_k + (s − H_k y) sᵀ H_k / (sᵀ H_k y)` kept as a list of rank-one terms.
/// Falls back to a fresh factorisation at the current point (and drops the updates)
/// when the line search fails, the denominator degenerates or `max_updates` is reached.
/// With `reuse`, H₀ is the problem's current factorisation (e.g. the predictor's).
pub fn broyden<P: Problem>(
    p: &mut P,
    u: &mut [f64],
    s: &Settings,
    reuse: bool,
) -> Result<Stats, SolveError> {
    let (mut r, mut d, mut trial, mut rt, mut st, r0) = match start(p, u, s)? {
        Ok(w) => w,
        Err(done) => return Ok(done),
    };
    let mut rn = r0;
    // H = H0 + Σ a_j b_jᵀ
    let mut ups: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
    let mut fresh = false;
    let apply = |p: &mut P, ups: &[(Vec<f64>, Vec<f64>)], v: &mut [f64]| {
        let orig = v.to_vec();
        p.solve(v);
        for (a, b) in ups {
            let c = dot(b, &orig);
            for i in 0..v.len() {
                v[i] += c * a[i];
            }
        }
    };
    let apply_t = |p: &mut P, ups: &[(Vec<f64>, Vec<f64>)], v: &mut [f64]| {
        let orig = v.to_vec();
        p.solve(v);
        for (a, b) in ups {
            let c = dot(a, &orig);
            for i in 0..v.len() {
                v[i] += c * b[i];
            }
        }
    };
    let mut need_factor = !reuse;
    while st.iterations < s.max_iterations {
        if need_factor || ups.len() >= s.max_updates {
            p.residual_and_factorize(u, &mut r)
                .map_err(SolveError::Eval)?;
            st.factorizations += 1;
            ups.clear();
            need_factor = false;
            fresh = true;
        }
        for i in 0..d.len() {
            d[i] = -r[i];
        }
        apply(p, &ups, &mut d);
        st.iterations += 1;
        let r_old = r.clone();
        // Secant steps must decrease ‖R‖ (monotone search); steps on a fresh
        // factorisation are Newton steps and use Newton's non-monotone reference.
        let rref = if fresh { reference(&st.residuals) } else { rn };
        match line_search(p, u, &d, &mut r, rn, rref, &mut trial, &mut rt) {
            Some((alpha, tn)) => {
                let contraction = tn / rn;
                rn = tn;
                st.residuals.push(rn);
                let du = alpha * max_abs(&d);
                if converged(s, rn, r0, du) {
                    return Ok(st);
                }
                // Safeguard: a secant step that reduces ‖R‖ by less than half means the
                // model has drifted from the Jacobian; refactorise at the new point.
                if !fresh && contraction > 0.5 {
                    need_factor = true;
                    continue;
                }
                // Secant update with sₖ = α d, yₖ = R₊ − R.
                let sv: Vec<f64> = d.iter().map(|v| alpha * v).collect();
                let mut hy: Vec<f64> = r.iter().zip(&r_old).map(|(a, b)| a - b).collect();
                apply(p, &ups, &mut hy);
                let den = dot(&sv, &hy);
                if !den.is_finite() || den.abs() <= 1e-12 * norm(&sv) * norm(&hy) {
                    need_factor = true;
                    continue;
                }
                let mut hts = sv.clone();
                apply_t(p, &ups, &mut hts);
                let a: Vec<f64> = sv.iter().zip(&hy).map(|(s, h)| (s - h) / den).collect();
                ups.push((a, hts));
                fresh = false;
            }
            None => {
                if fresh {
                    // Safeguard: even a fresh factorisation made no progress; finish
                    // with full Newton from here.
                    let left = Settings {
                        max_iterations: s.max_iterations.saturating_sub(st.iterations).max(1),
                        ..s.clone()
                    };
                    let nt = newton(p, u, &left)?;
                    st.iterations += nt.iterations;
                    st.factorizations += nt.factorizations;
                    st.residuals.extend(nt.residuals.iter().skip(1));
                    return Ok(st);
                }
                need_factor = true;
            }
        }
    }
    Err(SolveError::NoConvergence {
        iterations: st.iterations,
        residual: rn,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// R(u) = u − b, solved on a modified Jacobian: the first factorisation is 10⁻³ I
    /// (its full first step overshoots a thousandfold, a trial point's spike), every later
    /// one 1.25 I (off by a fixed factor: linear convergence, ‖R‖ falling fivefold per
    /// iteration).
    struct Chord {
        b: Vec<f64>,
        factorisations: usize,
        scale: f64,
        /// Says its tangent is a modified one down to the start's ‖R‖.
        modified: bool,
    }

    impl Problem for Chord {
        fn n(&self) -> usize {
            self.b.len()
        }
        fn residual(&mut self, u: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
            for ((ri, ui), bi) in r.iter_mut().zip(u).zip(&self.b) {
                *ri = ui - bi;
            }
            Ok(())
        }
        fn residual_and_factorize(&mut self, u: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
            self.factorisations += 1;
            self.scale = if self.factorisations == 1 { 1e-3 } else { 1.25 };
            self.residual(u, r)
        }
        fn solve(&mut self, rhs: &mut [f64]) {
            for v in rhs.iter_mut() {
                *v /= self.scale;
            }
        }
        fn linear_until(&self) -> Option<f64> {
            self.modified.then(|| norm(&self.b))
        }
    }

    /// An attempt that `diverged_after` would give up (4 iterations, still above its
    /// start) is kept going while it contracts towards `linear_until`, and converges; with
    /// too few iterations left for its rate, or on a problem that has no modified tangent,
    /// it is given up as before.
    #[test]
    fn a_linearly_converging_attempt_is_kept_past_diverged_after() {
        let run_on = |max_iterations, modified| {
            let mut p = Chord {
                b: vec![1.0, -2.0],
                factorisations: 0,
                scale: 1.0,
                modified,
            };
            let mut u = vec![0.0; 2];
            let s = Settings {
                abs_tol: 1e-6,
                max_iterations,
                diverged_after: 4,
                diverged_gain: 1.0,
                // The full first step is taken, and the later ones too (‖R‖ falls).
                energy_line_search: false,
                ..Settings::default()
            };
            (newton(&mut p, &mut u, &s), u)
        };
        let run = |max_iterations| run_on(max_iterations, true);
        let (res, u) = run(25);
        let st = res.expect("kept going, it converges");
        assert!(st.iterations > 4, "{st:?}");
        assert!(
            st.residuals[1] > 100.0 * st.residuals[0],
            "no spike: {st:?}"
        );
        assert!(
            (u[0] - 1.0).abs() < 1e-6 && (u[1] + 2.0).abs() < 1e-6,
            "{u:?}"
        );
        // The spike, 2.2·10³ against the start's 2.2, is 18 after the fourth iteration; at
        // a fivefold fall per iteration it needs 1.3 more to regain the start: not within 1.
        for res in [run(5).0, run_on(25, false).0] {
            match res {
                Err(SolveError::NoConvergence { iterations, .. }) => assert_eq!(iterations, 4),
                other => panic!("given up after 4 iterations, not {other:?}"),
            }
        }
    }

    #[test]
    fn contracting_asks_for_two_falls_and_the_goal_within_the_iterations_left() {
        // Halving: 250 → 1 in ln 250 / ln 2 = 7.97 iterations.
        assert!(contracting(&[1.0, 1000.0, 500.0, 250.0], 1.0, 8));
        assert!(!contracting(&[1.0, 1000.0, 500.0, 250.0], 1.0, 7));
        // The slower of the last two rates counts.
        assert!(!contracting(&[1.0, 1000.0, 990.0, 250.0], 1.0, 8));
        // A rise in the last two is no contraction.
        assert!(!contracting(&[1.0, 1000.0, 600.0, 700.0], 1.0, 100));
        assert!(!contracting(&[1.0, 1000.0], 1.0, 100));
    }

    /// Fibres in series, node 0 held and the free end pulled by `f`: fibre i carries
    /// `N_i(e) = F_i tanh(e/ε) + c e` at elongation e, the saturating law of the
    /// force–velocity factor at short steps (ε the elongation at which it saturates).
    /// The residual is the gradient of `Π = Σ F_i ε ln cosh(e_i/ε) + ½ c e_i² − f x_n`.
    struct Chain {
        strength: Vec<f64>,
        eps: f64,
        c: f64,
        f: f64,
        factor: Option<nalgebra::linalg::Cholesky<f64, nalgebra::Dyn>>,
    }

    impl Chain {
        fn elongation(u: &[f64], i: usize) -> f64 {
            u[i] - if i == 0 { 0.0 } else { u[i - 1] }
        }
        fn force(&self, i: usize, e: f64) -> (f64, f64) {
            let t = (e / self.eps).tanh();
            (
                self.strength[i] * t + self.c * e,
                self.strength[i] * (1.0 - t * t) / self.eps + self.c,
            )
        }
        fn potential(&self, u: &[f64]) -> f64 {
            let e = |i| Self::elongation(u, i);
            (0..u.len())
                .map(|i| {
                    let x = e(i) / self.eps;
                    // ln cosh x, stable for large |x|.
                    let lc = x.abs() + (-2.0 * x.abs()).exp().ln_1p() - std::f64::consts::LN_2;
                    self.strength[i] * self.eps * lc + 0.5 * self.c * e(i) * e(i)
                })
                .sum::<f64>()
                - self.f * u[u.len() - 1]
        }
    }

    impl Problem for Chain {
        fn n(&self) -> usize {
            self.strength.len()
        }
        fn residual(&mut self, u: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
            let n = u.len();
            r.fill(0.0);
            for i in 0..n {
                let (t, _) = self.force(i, Self::elongation(u, i));
                r[i] += t;
                if i > 0 {
                    r[i - 1] -= t;
                }
            }
            r[n - 1] -= self.f;
            Ok(())
        }
        fn residual_and_factorize(&mut self, u: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
            self.residual(u, r)?;
            let n = u.len();
            let mut k = nalgebra::DMatrix::zeros(n, n);
            for i in 0..n {
                let (_, kt) = self.force(i, Self::elongation(u, i));
                k[(i, i)] += kt;
                if i > 0 {
                    k[(i - 1, i - 1)] += kt;
                    k[(i - 1, i)] -= kt;
                    k[(i, i - 1)] -= kt;
                }
            }
            self.factor = Some(k.cholesky().ok_or(EvalError::Singular)?);
            Ok(())
        }
        fn solve(&mut self, rhs: &mut [f64]) {
            let v = nalgebra::DVector::from_column_slice(rhs);
            let x = self.factor.as_ref().expect("factorised").solve(&v);
            rhs.copy_from_slice(x.as_slice());
        }
    }

    /// The chain in equilibrium under 0.95 (the weakest fibre, F = 0.9, far along its
    /// saturated branch), then unloaded to 0.5: a release, as of an activation drop.
    fn released_chain() -> (Chain, Vec<f64>) {
        let mut p = Chain {
            strength: vec![1.0, 1.3, 0.9, 1.6, 1.1, 1.2],
            eps: 0.01,
            c: 1e-3,
            f: 0.95,
            factor: None,
        };
        let mut u = vec![0.0; p.n()];
        let s = Settings {
            abs_tol: 1e-10,
            max_iterations: 100,
            ..Settings::default()
        };
        newton(&mut p, &mut u, &s).expect("the loaded chain");
        p.f = 0.5;
        (p, u)
    }

    /// On the released saturating chain, Newton with the line search on the potential
    /// converges from the loaded state, Π never rises between iterates, and the result
    /// is the equilibrium of the chain (every fibre carries f).
    #[test]
    fn the_potential_line_search_solves_a_released_saturating_chain_lowering_the_potential() {
        let (mut p, start) = released_chain();
        let settings = Settings {
            abs_tol: 1e-10,
            max_iterations: 40,
            ..Settings::default()
        };
        assert!(settings.energy_line_search, "the default");
        let mut u = start.clone();
        // The potential at each iterate: re-run the iteration one step at a time.
        let mut pis = vec![p.potential(&u)];
        let mut total = 0;
        loop {
            let one = Settings {
                max_iterations: 1,
                ..settings.clone()
            };
            match newton(&mut p, &mut u, &one) {
                Ok(_) => {
                    pis.push(p.potential(&u));
                    break;
                }
                Err(SolveError::NoConvergence { .. }) => pis.push(p.potential(&u)),
                Err(e) => panic!("{e}"),
            }
            total += 1;
            assert!(total < settings.max_iterations, "no convergence: Π {pis:?}");
        }
        for w in pis.windows(2) {
            assert!(w[1] <= w[0] + 1e-12, "Π rose: {pis:?}");
        }
        for i in 0..p.n() {
            let (t, _) = p.force(i, Chain::elongation(&u, i));
            assert!((t - p.f).abs() < 1e-9, "fibre {i} carries {t}, not {}", p.f);
        }
        // The same from the start in one call, within the iteration limit.
        let mut v = start;
        let st = newton(&mut p, &mut v, &settings).expect("converges");
        println!(
            "potential line search: {} iterations, |R| {:?}",
            st.iterations, st.residuals
        );
    }

    /// The line search on ‖R‖ on the same release and budget, for comparison (the
    /// earlier method): it reaches the equilibrium only in more iterations or not at all
    /// (here ‖R‖ creeps and the stagnation rule stops it).
    #[test]
    fn on_the_released_chain_the_residual_line_search_needs_more_iterations() {
        let budget = 40;
        let run = |energy: bool| {
            let (mut p, mut u) = released_chain();
            let s = Settings {
                abs_tol: 1e-10,
                max_iterations: budget,
                energy_line_search: energy,
                ..Settings::default()
            };
            newton(&mut p, &mut u, &s).map(|st| st.iterations)
        };
        let energy = run(true).expect("the potential line search converges");
        let residual = run(false);
        println!("iterations: potential {energy}, residual {residual:?}");
        assert!(
            residual.as_ref().map_or(true, |&k| k > energy),
            "residual line search {residual:?} vs potential {energy}"
        );
    }

    #[test]
    fn stagnation_is_no_halving_within_the_window() {
        // Converging, even slowly (×0.7 per iteration): never stagnating.
        let slow: Vec<f64> = (0..20).map(|i| 100.0 * 0.7f64.powi(i)).collect();
        assert!((1..=slow.len()).all(|n| !stagnates(&slow[..n])));
        // Wandering around 1e3 after a good start: stops once the window is full.
        let mut wander = vec![2.0e3, 2.4e1, 9.1e1, 1.6e3, 1.8e3, 9.1e1, 1.8e3, 1.7e3];
        assert!(!stagnates(&wander), "too early");
        wander.push(1.4e3);
        assert!(stagnates(&wander));
        // A temporary increase that recovers within the window is fine.
        let recover = [5.0, 4.0, 3.0, 2.5, 2.0, 1.8, 30.0, 20.0, 0.5];
        assert!(!stagnates(&recover));
    }
}
