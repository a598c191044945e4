//! Numerical-stability stress tests of the `Muscle` co-simulation model, mostly on the
//! coarse mesh (level 0; the release cases of issue 14 also on the `default` and
//! `reference` presets): activation jumps, fast stretch and shortening, communication steps
//! over four decades, the whole accepted length range, random input sequences, and the
//! discard-and-retry contract (on `Err` the state is exactly that at the start).
//!
//! Run with `cargo test --release --test stress -- --nocapture` to see the measured
//! envelope numbers.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

use myofem::model::{Inputs, ModelConfig, ModelError, Muscle, MTU_LENGTH_RANGE, MTU_SPEED_MAX};
use myofem::params::IntegratorKind;
use myofem::simulation::StepReport;
use myofem::ta::ankle::mtu_length_mm;

use cli::drive::{inputs, Rng};

/// The binary's stress and envelope tools, whose runners some of these tests check.
#[allow(dead_code)]
#[path = "../src/cli"]
mod cli {
    pub mod drive;
    pub mod envelope;
    pub mod stress;
}

fn config() -> ModelConfig {
    ModelConfig {
        mesh_level: 0,
        ..ModelConfig::default()
    }
}

fn muscle(cfg: &ModelConfig) -> Muscle {
    Muscle::new(cfg).expect("level-0 muscle builds")
}

/// Tendon force (N) of an independent passive initialisation of `cfg` at `l` m.
fn passive_force(cfg: &ModelConfig, l: f64) -> f64 {
    let mut p = muscle(cfg);
    p.initialize(&inputs(&p, l, 0.0, 0.0)).unwrap();
    p.tendon_force()
}

/// Whether a force `f` (N) after a release is the passive force `passive` to the
/// solver's tolerance (10⁻³ of it, plus 0.05 N).
fn on_passive_force(f: f64, passive: f64) -> bool {
    (f - passive).abs() <= 1e-3 * passive.abs() + 0.05
}

/// MTU length (m) at ankle angle `theta` (deg).
fn l_at(theta: f64) -> f64 {
    mtu_length_mm(theta) * 1e-3
}

/// Every output field of the current state is finite.
fn assert_finite_outputs(m: &mut Muscle, what: &str) {
    let o = m.outputs();
    let fields = [
        ("tendon_force", o.tendon_force),
        ("fascicle_superficial_length", o.fascicle_superficial_length),
        ("fascicle_deep_length", o.fascicle_deep_length),
        (
            "fascicle_superficial_pennation",
            o.fascicle_superficial_pennation,
        ),
        ("fascicle_deep_pennation", o.fascicle_deep_pennation),
        ("tendon_stiffness", o.tendon_stiffness),
        ("volume_error", o.volume_error),
    ];
    for (name, v) in fields {
        assert!(v.is_finite(), "{what}: output {name} = {v} is not finite");
    }
}

/// Steps over `[t, t + h]` in `2^k` equal sub-steps, the length advanced consistently
/// with `velocity`. On failure the state is restored to the one at `t`.
fn step_split(
    m: &mut Muscle,
    t: f64,
    h: f64,
    length: f64,
    velocity: f64,
    activation: f64,
    k: u32,
) -> Result<(), ModelError> {
    let saved = m.save_state();
    let n = 1usize << k;
    let hs = h / n as f64;
    for i in 0..n {
        let u = inputs(m, length + velocity * hs * i as f64, velocity, activation);
        if let Err(e) = m.step(t + hs * i as f64, hs, &u) {
            m.load_state(&saved).expect("own state");
            return Err(e);
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------
// 1. Activation jump 0 → 1 within one communication step.
// ---------------------------------------------------------------------------------

fn activation_jump(integrator: IntegratorKind) {
    let mut cfg = config();
    cfg.time.integrator = integrator;
    let mut m = muscle(&cfg);
    let l = l_at(30.0);
    m.initialize(&inputs(&m, l, 0.0, 0.0))
        .expect("passive equilibrium at +30°");
    let passive = m.tendon_force();
    assert!(passive.is_finite(), "passive force {passive}");
    let t0 = Instant::now();
    let r = m.step(0.0, 0.01, &inputs(&m, l, 0.0, 1.0));
    let dt = t0.elapsed();
    let rep = m.last_report().clone();
    assert!(
        r.is_ok(),
        "{integrator:?}: 0 → 1 in h = 10 ms at +30° did not converge: {r:?}"
    );
    assert_finite_outputs(&mut m, "after the activation jump");
    let f = m.tendon_force();
    println!(
        "{integrator:?}: passive {passive:.2} N → {f:.2} N after a 0→1 jump in 10 ms \
         ({} sub-steps, {} cut-backs, {} iterations, {:.1} ms)",
        rep.substeps,
        rep.cutbacks,
        rep.iterations,
        dt.as_secs_f64() * 1e3
    );
    // Full activation for 10 ms must add a clearly measurable active force.
    assert!(
        f > passive + 5.0 && f > 1.05 * passive,
        "{integrator:?}: force {f} N did not rise above the passive {passive} N"
    );
}

#[test]
fn activation_jump_0_to_1_in_one_10ms_step_at_plus30_converges_and_raises_force() {
    activation_jump(IntegratorKind::Houbolt);
}

#[test]
fn activation_jump_0_to_1_in_one_10ms_step_converges_with_quasi_static_integrator() {
    activation_jump(IntegratorKind::QuasiStatic);
}

// ---------------------------------------------------------------------------------
// 2. Stretch and shortening at 1 m/s.
// ---------------------------------------------------------------------------------

/// From L(−10°) lengthen at `speed` up to L(+30°), then shorten back, activation 0.5,
/// communication step 1 ms; NotConverged steps are retried in up to 6 halvings.
fn stretch_shorten(speed: f64) {
    let mut m = muscle(&config());
    let (lo, hi) = (l_at(-10.0), l_at(30.0));
    let act = 0.5;
    m.initialize(&inputs(&m, lo, 0.0, act))
        .expect("initial equilibrium");
    let h: f64 = 1e-3;
    let mut t = 0.0;
    let mut l = lo;
    let (mut retries, mut max_halvings, mut steps) = (0, 0, 0);
    let (mut f_min, mut f_max) = (f64::INFINITY, f64::NEG_INFINITY);
    let start = Instant::now();
    for (v, end) in [(speed, hi), (-speed, lo)] {
        loop {
            let remaining = (end - l) / v;
            if remaining <= 1e-12 {
                break;
            }
            let hh = h.min(remaining);
            let before = m.save_state();
            match m.step(t, hh, &inputs(&m, l, v, act)) {
                Ok(()) => {}
                Err(ModelError::NotConverged(msg)) => {
                    assert_eq!(
                        m.save_state(),
                        before,
                        "state changed by a NotConverged step at t = {t}: {msg}"
                    );
                    retries += 1;
                    let k = (1..=6)
                        .find(|&k| step_split(&mut m, t, hh, l, v, act, k).is_ok())
                        .unwrap_or_else(|| {
                            panic!("step t = {t}, v = {v} did not converge even at h/64: {msg}")
                        });
                    max_halvings = max_halvings.max(k);
                }
                Err(e) => panic!("unexpected error at t = {t}, L = {l}, v = {v}: {e}"),
            }
            steps += 1;
            t += hh;
            l += v * hh;
            let f = m.tendon_force();
            assert!(f.is_finite(), "NaN force at t = {t}, L = {l}");
            f_min = f_min.min(f);
            f_max = f_max.max(f);
        }
    }
    assert_finite_outputs(&mut m, "after the stretch–shortening cycle");
    println!(
        "±{speed} m/s between {:.1} and {:.1} mm at a = 0.5: {steps} steps, {retries} retried \
         (at most {max_halvings} halvings), force {f_min:.1} … {f_max:.1} N, {:.2} s",
        lo * 1e3,
        hi * 1e3,
        start.elapsed().as_secs_f64()
    );
}

#[test]
fn stretch_and_shortening_at_1_m_per_s_between_minus10_and_plus30_deg_stay_finite() {
    stretch_shorten(1.0);
}

#[test]
fn stretch_and_shortening_at_the_largest_accepted_speed_stay_finite() {
    stretch_shorten(MTU_SPEED_MAX);
}

// ---------------------------------------------------------------------------------
// 3. Communication steps over four decades.
// ---------------------------------------------------------------------------------

/// Activation ramp 0 → 0.8 over the first 0.1 s, held afterwards.
fn ramp(t: f64) -> f64 {
    0.8 * (t / 0.1).clamp(0.0, 1.0)
}

/// Runs the ramp to `t_end` with communication step `h` from the passive state at
/// +10°; returns the final force and the largest number of cut-backs any step needed.
fn run_ramp(h: f64, t_end: f64) -> (f64, usize) {
    let mut m = muscle(&config());
    let l = l_at(10.0);
    m.initialize(&inputs(&m, l, 0.0, 0.0))
        .expect("initial equilibrium");
    let n = (t_end / h).round() as usize;
    let mut cut = 0;
    for i in 0..n {
        let t = i as f64 * h;
        let r = m.step(t, h, &inputs(&m, l, 0.0, ramp(t)));
        assert!(r.is_ok(), "h = {h}: step {i} at t = {t} failed: {r:?}");
        cut = cut.max(m.last_report().cutbacks);
    }
    assert_finite_outputs(&mut m, &format!("h = {h}"));
    (m.tendon_force(), cut)
}

fn max_rel_dev(forces: &[f64]) -> f64 {
    let reference = forces[0];
    forces
        .iter()
        .map(|f| (f - reference).abs() / reference.abs())
        .fold(0.0, f64::max)
}

#[test]
fn communication_steps_from_1e3_to_0p1_s_converge_and_agree_on_final_force_after_ramp() {
    // The ramp is sampled at the start of each communication step and held over it, so
    // with h = 0.1 s the muscle sees activation 0 on [0, 0.1] and 0.8 on [0.1, 0.3]; the
    // finer steps see the ramp. After a hold of 0.2 s at 0.8 the isometric muscle is back
    // in (quasi-)equilibrium, so the final force may differ only by what is left of the
    // rate and memory effects of the different activation histories: 2 % bound.
    let t_end = 0.3;
    let mut forces = Vec::new();
    for h in [1e-3, 1e-2, 1e-1] {
        let start = Instant::now();
        let (f, cut) = run_ramp(h, t_end);
        println!(
            "ramp, h = {h:e} s: force at {t_end} s {f:.4} N (max cut-backs {cut}, {:.2} s)",
            start.elapsed().as_secs_f64()
        );
        forces.push(f);
    }
    let worst = max_rel_dev(&forces);
    println!("largest relative deviation from h = 1e-3: {worst:.3e}");
    assert!(
        worst < 0.02,
        "final force depends on h by {:.2} %: {forces:?}",
        worst * 100.0
    );
}

#[test]
fn communication_steps_of_1e5_and_1e4_s_converge_and_agree_with_1e3_s() {
    // Steps of 10 and 100 µs cost as much per step as a millisecond one, so they run
    // over a 4 ms window: from the isometric state after 50 ms at activation 0.4 (+10°)
    // the activation rises by 0.4 over the window. It is sampled at each step start and
    // held (zero-order hold), so a step h lags the ramp by 0.1 · h / 1 ms in activation:
    // 0.001 for 10 µs, 0.01 for 100 µs, 0.1 for 1 ms. The stable solution therefore
    // converges to the continuous ramp at first order in h: 1e-4 agrees with 1e-5 within
    // 1.5 %, and the deviation of 1e-3 is 8–16 times that of 1e-4 (first order gives
    // (1e-3 − 1e-5) / (1e-4 − 1e-5) = 11; measured 11.9).
    let l = l_at(10.0);
    let mut m = muscle(&config());
    m.initialize(&inputs(&m, l, 0.0, 0.0)).unwrap();
    for i in 0..10 {
        m.step(i as f64 * 0.005, 0.005, &inputs(&m, l, 0.0, 0.4))
            .expect("hold at 0.4");
    }
    let start_state = m.save_state();
    let t0 = m.time();
    let window = 0.004;
    let a = |t: f64| 0.4 + 0.4 * ((t - t0) / window).clamp(0.0, 1.0);
    let mut forces = Vec::new();
    for h in [1e-5, 1e-4, 1e-3] {
        let mut m = muscle(&config());
        m.load_state(&start_state).unwrap();
        let n = (window / h).round() as usize;
        let start = Instant::now();
        for i in 0..n {
            let t = t0 + i as f64 * h;
            let r = m.step(t, h, &inputs(&m, l, 0.0, a(t)));
            assert!(r.is_ok(), "h = {h}: step {i} at t = {t} failed: {r:?}");
        }
        assert_finite_outputs(&mut m, &format!("h = {h}"));
        let f = m.tendon_force();
        println!(
            "window, h = {h:e} s: {n} steps, force {f:.4} N ({:.2} s)",
            start.elapsed().as_secs_f64()
        );
        forces.push(f);
    }
    let d4 = (forces[1] - forces[0]).abs() / forces[0];
    let d3 = (forces[2] - forces[0]).abs() / forces[0];
    println!(
        "relative deviation from h = 1e-5: h = 1e-4 {d4:.3e}, h = 1e-3 {d3:.3e} (ratio {:.1})",
        d3 / d4
    );
    assert!(
        d4 < 0.015,
        "h = 1e-4 deviates by {:.2} %: {forces:?}",
        d4 * 100.0
    );
    assert!(
        (8.0..16.0).contains(&(d3 / d4)),
        "deviation is not first order in h (ratio {:.1}): {forces:?}",
        d3 / d4
    );
}

// ---------------------------------------------------------------------------------
// 4. The accepted length range.
// ---------------------------------------------------------------------------------

#[test]
fn slack_to_longest_accepted_length_at_full_activation_converges_or_discards_cleanly() {
    let mut m = muscle(&config());
    let (l_min, l_max) = (0.285, MTU_LENGTH_RANGE.1);
    assert!(l_min < mtu_length_mm(-15.0) * 1e-3);
    m.initialize(&inputs(&m, l_min, 0.0, 1.0))
        .expect("slack-tendon equilibrium at 0.285 m");
    // Isometric activation at the slack length.
    for i in 0..5 {
        let t = i as f64 * 0.01;
        m.step(t, 0.01, &inputs(&m, l_min, 0.0, 1.0))
            .expect("isometric full activation at the slack length");
    }
    let f_slack = m.tendon_force();
    assert!(f_slack.is_finite());
    // Stretch to the longest accepted length at 0.2 m/s in 10 ms communication steps.
    let (h, v): (f64, f64) = (0.01, 0.2);
    let mut t = 0.05;
    let mut l = l_min;
    let (mut ok, mut discarded) = (0, 0);
    let mut longest_ok = l_min;
    while l < l_max - 1e-12 {
        let hh = h.min((l_max - l) / v);
        let before = m.save_state();
        match m.step(t, hh, &inputs(&m, l, v, 1.0)) {
            Ok(()) => {
                ok += 1;
                assert!(m.tendon_force().is_finite(), "NaN force at L = {l}");
            }
            Err(ModelError::NotConverged(msg)) => {
                discarded += 1;
                assert_eq!(m.save_state(), before, "state changed on discard: {msg}");
                let k = (1..=6)
                    .find(|&k| step_split(&mut m, t, hh, l, v, 1.0, k).is_ok())
                    .unwrap_or_else(|| panic!("no split of the step at L = {l} converged: {msg}"));
                println!(
                    "L = {:.1} mm: discarded, converged with h/{}",
                    l * 1e3,
                    1 << k
                );
            }
            Err(e) => panic!("unexpected error at L = {l}: {e}"),
        }
        t += hh;
        l += v * hh;
        longest_ok = l;
    }
    assert_finite_outputs(&mut m, "at the longest accepted length");
    println!(
        "a = 1 from {:.1} mm ({f_slack:.1} N) to {:.1} mm ({:.1} N): {ok} steps ok, \
         {discarded} discarded and retried",
        l_min * 1e3,
        longest_ok * 1e3,
        m.tendon_force()
    );
}

fn expect_invalid(m: &mut Muscle, u: &Inputs, h: f64, name: &str) {
    let before = m.save_state();
    match m.step(m.time(), h, u) {
        Err(ModelError::InvalidInput(msg)) => assert!(
            msg.contains(name),
            "message {msg:?} does not name the variable {name}"
        ),
        other => panic!("{name}: expected InvalidInput, got {other:?}"),
    }
    assert_eq!(
        m.save_state(),
        before,
        "{name}: state changed by a rejected step"
    );
}

#[test]
fn length_outside_range_or_nan_input_is_invalid_input_naming_the_variable_state_unchanged() {
    let mut m = muscle(&config());
    let l = l_at(0.0);
    m.initialize(&inputs(&m, l, 0.0, 0.0)).unwrap();
    m.step(0.0, 0.01, &inputs(&m, l, 0.0, 0.3)).unwrap();
    let (lo, hi) = MTU_LENGTH_RANGE;
    for bad in [lo - 1e-4, hi + 1e-4, 0.0, -0.3, f64::NAN, f64::INFINITY] {
        let u = inputs(&m, bad, 0.0, 0.3);
        expect_invalid(&mut m, &u, 0.01, "mtu.length");
    }
    for bad in [f64::NAN, MTU_SPEED_MAX * 1.01, -MTU_SPEED_MAX * 1.01] {
        let u = inputs(&m, l, bad, 0.3);
        expect_invalid(&mut m, &u, 0.01, "mtu.velocity");
    }
    for bad in [f64::NAN, -0.1, 2.0] {
        let u = inputs(&m, l, 0.0, bad);
        expect_invalid(&mut m, &u, 0.01, "activation");
    }
    let mut u = inputs(&m, l, 0.0, 0.3);
    let name = format!("compartment.{}.drive", m.compartment_names()[0]);
    u.drives[0] = f64::NAN;
    expect_invalid(&mut m, &u, 0.01, &name);
    for bad in [f64::NAN, 0.0, -0.01] {
        let u = inputs(&m, l, 0.0, 0.3);
        expect_invalid(&mut m, &u, bad, "h");
    }
    // The instance still steps normally afterwards.
    let t = m.time();
    m.step(t, 0.01, &inputs(&m, l, 0.0, 0.3)).unwrap();
    assert_finite_outputs(&mut m, "after the rejected inputs");
}

#[test]
fn initialize_outside_length_range_is_invalid_input_naming_mtu_length() {
    let mut m = muscle(&config());
    m.initialize(&inputs(&m, l_at(0.0), 0.0, 0.0)).unwrap();
    let before = m.save_state();
    for bad in [
        MTU_LENGTH_RANGE.0 - 1e-3,
        MTU_LENGTH_RANGE.1 + 1e-3,
        f64::NAN,
    ] {
        match m.initialize(&inputs(&m, bad, 0.0, 0.0)) {
            Err(ModelError::InvalidInput(msg)) => assert!(msg.contains("mtu.length"), "{msg}"),
            other => panic!("initialize({bad}): expected InvalidInput, got {other:?}"),
        }
        assert_eq!(
            m.save_state(),
            before,
            "initialize({bad}) changed the state"
        );
    }
}

// ---------------------------------------------------------------------------------
// 5. Random input sequences.
// ---------------------------------------------------------------------------------

#[test]
fn random_input_sequences_never_panic_nor_nan_and_errors_leave_state_unchanged() {
    let mut m = muscle(&config());
    let nc = m.compartment_names().len();
    let (lo, hi) = MTU_LENGTH_RANGE;
    // Stay a little inside the range so that L + v h never leaves it.
    let (l_lo, l_hi) = (lo + 0.002, hi - 0.002);
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut l = l_at(0.0);
    m.initialize(&Inputs {
        mtu_length: l,
        mtu_velocity: 0.0,
        activation: 0.0,
        drives: vec![1.0; nc],
    })
    .unwrap();
    let mut t = 0.0;
    let (mut n_ok, mut n_nc, mut n_inv) = (0, 0, 0);
    let mut largest_ok_h = 0.0f64;
    let (mut cutbacks, mut max_cutbacks, mut substeps) = (0usize, 0usize, 0usize);
    let mut fastest_ok_v = 0.0f64;
    let start = Instant::now();
    for i in 0..300 {
        let h = rng.range(1e-4, 0.03);
        let activation = if rng.chance(0.1) { 0.0 } else { rng.unit() };
        // Bounded speed, consistent with where the length goes.
        let mut v = rng.range(-0.5, 0.5);
        if !(l_lo..=l_hi).contains(&(l + v * h)) {
            v = -v;
        }
        let drives: Vec<f64> = (0..nc).map(|_| rng.unit()).collect();
        let mut u = Inputs {
            mtu_length: l,
            mtu_velocity: v,
            activation,
            drives,
        };
        let mut expect_invalid = false;
        if rng.chance(0.08) {
            expect_invalid = true;
            let bad = [f64::NAN, -0.1, 2.0][(rng.next_u64() % 3) as usize];
            match rng.next_u64() % 4 {
                0 => u.activation = bad,
                1 => u.drives[(rng.next_u64() % nc as u64) as usize] = bad,
                2 => u.mtu_length = bad,
                _ => u.mtu_velocity = if bad.is_nan() { bad } else { bad * 10.0 },
            }
        }
        let before = m.save_state();
        let r = catch_unwind(AssertUnwindSafe(|| m.step(t, h, &u)));
        let r = match r {
            Ok(r) => r,
            Err(_) => panic!("step {i} panicked: t = {t}, h = {h}, inputs {u:?}"),
        };
        match r {
            Ok(()) => {
                assert!(!expect_invalid, "step {i}: invalid inputs {u:?} accepted");
                n_ok += 1;
                let o = catch_unwind(AssertUnwindSafe(|| m.outputs()))
                    .unwrap_or_else(|_| panic!("outputs after step {i} panicked"));
                for (name, x) in [
                    ("tendon_force", o.tendon_force),
                    ("fascicle_superficial_length", o.fascicle_superficial_length),
                    ("fascicle_deep_length", o.fascicle_deep_length),
                    ("tendon_stiffness", o.tendon_stiffness),
                    ("volume_error", o.volume_error),
                ] {
                    assert!(
                        x.is_finite(),
                        "step {i}: {name} = {x} after Ok (t = {t}, h = {h}, {u:?})"
                    );
                }
                largest_ok_h = largest_ok_h.max(h);
                let rep = m.last_report();
                cutbacks += rep.cutbacks;
                max_cutbacks = max_cutbacks.max(rep.cutbacks);
                substeps += rep.substeps;
                fastest_ok_v = fastest_ok_v.max(v.abs());
                t += h;
                l += v * h;
            }
            Err(ModelError::NotConverged(msg)) => {
                assert!(
                    !expect_invalid,
                    "step {i}: invalid inputs gave NotConverged"
                );
                n_nc += 1;
                assert_eq!(
                    m.save_state(),
                    before,
                    "step {i}: NotConverged changed state: {msg}"
                );
                // The importer would discard and move on with the inputs reset: keep the
                // length where the state is.
            }
            Err(ModelError::InvalidInput(msg)) => {
                assert!(
                    expect_invalid,
                    "step {i}: valid inputs {u:?} rejected: {msg}"
                );
                n_inv += 1;
                assert_eq!(
                    m.save_state(),
                    before,
                    "step {i}: InvalidInput changed state"
                );
            }
            Err(e) => panic!("step {i}: unexpected error kind {e:?}"),
        }
    }
    println!(
        "300 random steps: {n_ok} ok, {n_nc} not converged, {n_inv} invalid; largest h ok \
         {largest_ok_h:.4} s, fastest |v| ok {fastest_ok_v:.3} m/s; {substeps} sub-steps, \
         {cutbacks} cut-backs (at most {max_cutbacks} in one step); {:.2} s",
        start.elapsed().as_secs_f64()
    );
    assert!(n_ok > 200, "too few accepted steps: {n_ok}");
}

// ---------------------------------------------------------------------------------
// 6. Non-convergence → discard → retry.
// ---------------------------------------------------------------------------------

#[test]
fn starved_solver_reports_not_converged_keeps_state_and_the_interval_succeeds_on_retry() {
    let mut starved = config();
    starved.solver.max_iterations = 1;
    starved.solver.max_cutbacks = 0;
    let l0 = l_at(0.0);
    // The starting equilibrium comes from a default instance (one iteration does not
    // reach it), handed over as a saved state.
    let mut init = muscle(&config());
    init.initialize(&inputs(&init, l0, 0.0, 0.0)).unwrap();
    let mut m = muscle(&starved);
    m.load_state(&init.save_state()).unwrap();
    let before = m.save_state();
    // Activation 0 → 1 and a 10 mm length jump over one 20 ms step.
    let (h, v) = (0.02, 0.010 / 0.02);
    let r = m.step(0.0, h, &inputs(&m, l0, v, 1.0));
    match &r {
        Err(ModelError::NotConverged(msg)) => println!("starved solver: {msg}"),
        other => panic!("expected NotConverged with one iteration and no cut-back, got {other:?}"),
    }
    assert_eq!(
        m.save_state(),
        before,
        "NotConverged changed the state bytes"
    );

    // Retry 1: a second instance with default solver settings restored from the state.
    let mut fresh = muscle(&config());
    fresh
        .load_state(&before)
        .expect("state of the same mesh loads");
    fresh
        .step(0.0, h, &inputs(&fresh, l0, v, 1.0))
        .expect("default settings converge on the same interval");
    assert_finite_outputs(&mut fresh, "retry with default settings");
    let f_default = fresh.tendon_force();

    // Retry 2: the same interval in smaller communication steps, without internal
    // cut-backs (the importer's own step reduction). One Newton iteration cannot absorb
    // the activation jump at any step size (the jump is the same in the first sub-step),
    // so this retry runs with the default iteration limit.
    let mut no_cut = config();
    no_cut.solver.max_cutbacks = 0;
    let mut m = muscle(&no_cut);
    m.load_state(&before).unwrap();
    let k = (0..=8)
        .find(|&k| step_split(&mut m, 0.0, h, l0, v, 1.0, k).is_ok())
        .expect("the interval converges in small enough communication steps");
    assert_finite_outputs(&mut m, "retry in smaller steps");
    let f_small = m.tendon_force();
    let dev = (f_default - f_small).abs() / f_small;
    println!(
        "retry: default settings {f_default:.2} N; no cut-backs, {} communication steps \
         {f_small:.2} N ({:.2} % apart)",
        1 << k,
        dev * 100.0
    );
    assert!((m.time() - h).abs() < 1e-12 && (fresh.time() - h).abs() < 1e-12);
    // Both retries solve the same interval; they differ by the time-discretisation error
    // of the activation jump at 5 ms internal steps against 20 ms / 2^k ones (measured
    // 1.4 %, 428.5 N against 434.7 N).
    assert!(
        dev < 0.025,
        "the two retries disagree: {f_default} N vs {f_small} N"
    );
}

/// On fixed internal steps, a communication step of exactly k internal steps takes k
/// sub-steps, whatever the rounding of t + h − t (0.07 + 0.01 − 0.07 ≠ 0.01 in floating
/// point).
#[test]
fn a_step_of_two_internal_steps_takes_two_sub_steps() {
    let mut cfg = config();
    cfg.time.tolerance = 0.0;
    let mut m = muscle(&cfg);
    let l = l_at(10.0);
    m.initialize(&inputs(&m, l, 0.0, 0.0)).unwrap();
    let h = 2.0 * cfg.time.max_step;
    for k in 0..8 {
        let t = 0.07 + k as f64 * h;
        m.step(t, h, &inputs(&m, l, 0.0, 0.1)).unwrap();
        let r = m.last_report();
        assert_eq!((r.substeps, r.cutbacks), (2, 0), "step at t = {t}");
    }
}

/// Re-initialising at a length solved before restores that equilibrium bit for bit
/// (no solve), and it equals a fresh instance's.
#[test]
fn repeated_initialisation_restores_the_same_equilibrium() {
    let cfg = config();
    let mut m = muscle(&cfg);
    let (a, b) = (l_at(30.0), l_at(0.0));
    m.initialize(&inputs(&m, a, 0.0, 0.0)).unwrap();
    assert!(!m.initialized_from_cache());
    let first = m.save_state();
    let f_first = m.tendon_force();
    m.step(0.0, 0.01, &inputs(&m, a, 0.0, 1.0)).unwrap();
    m.initialize(&inputs(&m, b, 0.0, 0.0)).unwrap();
    assert!(!m.initialized_from_cache());
    assert!(
        (m.tendon_force() - f_first).abs() > 1.0,
        "other length, other force"
    );
    m.initialize(&inputs(&m, a, 0.0, 0.0)).unwrap();
    assert!(m.initialized_from_cache());
    assert!(m.save_state() == first, "restored state differs");
    assert_eq!(m.tendon_force().to_bits(), f_first.to_bits());
    let mut fresh = muscle(&cfg);
    fresh.initialize(&inputs(&fresh, a, 0.0, 0.0)).unwrap();
    assert!(
        fresh.save_state() == first,
        "fresh instance's state differs"
    );
}

/// The long-version runner of `myofem stress` on a short random sequence: every attempted
/// step is accounted for, and the properties hold.
#[test]
fn the_long_stress_runner_accounts_for_every_step() {
    let row = cli::stress::random_sequence(&config(), 40, 7).unwrap();
    assert_eq!(row.steps, row.ok + row.discarded + row.invalid, "{row:?}");
    assert!(row.invalid > 0 && row.ok > 20, "{row:?}");
    assert!(row.failure.is_none(), "{row:?}");
}

// ---------------------------------------------------------------------------------
// 7. Release while moving and partial drops (issue 14).
// ---------------------------------------------------------------------------------

/// The reported dead end: `fast`, activation 0.9 → 0 within one 10 ms step while the MTU
/// lengthens at 0.04 m/s near 317 mm. It must converge in the communication step (no
/// discard), and end on the passive force at that length: at a = 0 the quasi-static
/// equilibrium has no rate effects, so a passive instance initialised at the same length
/// gives the same force up to the solver and volume tolerances.
#[test]
fn fast_preset_releases_while_lengthening_in_one_10ms_step_onto_the_passive_force() {
    use myofem::params::Fidelity;
    // The shipped model, and the unconfined one on which the dead end was measured.
    release_in_one_step(
        &ModelConfig::preset(Fidelity::Fast),
        |_| {},
        0.9,
        0.317,
        0.04,
    );
    release_onto_the_passive_force(|_| {});
}

/// With the initial-stress pressure of the solve's start in Newton's tangent (the
/// default, `Muscle::set_frozen_geometric_pressure`) the reported release needs none of
/// the remedies: no relaxation, no continuation in λ, no passive start, no cut-back,
/// onto the same passive force. The tests below switch it off to show each remedy on
/// the consistent tangent, the method they were built for.
#[test]
fn the_starts_geometric_pressure_solves_the_reported_release_without_a_remedy() {
    let rep = release_in_one_step(
        &fast_unconfined(),
        |m| {
            m.set_continuation_stages(0);
            m.set_pseudo_transient(0.0);
            m.set_passive_starts(false);
        },
        0.9,
        0.317,
        0.04,
    );
    assert_eq!(
        (
            rep.pseudo_transient,
            rep.continuation_stages,
            rep.passive_start
        ),
        (0, 0, 0),
        "{rep:?}"
    );
}

/// The pseudo-transient relaxation alone (no continuation in λ, no passive start) gets
/// through the reported release on the consistent tangent, onto the same passive force.
#[test]
fn the_pseudo_transient_relaxation_alone_solves_the_reported_release() {
    release_onto_the_passive_force(|m| {
        m.set_frozen_geometric_pressure(false);
        m.set_continuation_stages(0);
        m.set_passive_starts(false);
    });
}

/// The start from the kept passive equilibrium alone (no relaxation, no continuation)
/// gets through the reported release on the consistent tangent, onto the same passive
/// force.
#[test]
fn the_passive_start_alone_solves_the_reported_release() {
    release_onto_the_passive_force(|m| {
        m.set_frozen_geometric_pressure(false);
        m.set_continuation_stages(0);
        m.set_pseudo_transient(0.0);
    });
}

/// `fast` on the earlier geometry: nothing but the origins holding the belly
/// (`geometry.confinement` none) and the free tendon (`geometry.tendon_bed` false),
/// mirror-image halves and that model's passive
/// calibration: the model on which the release dead ends below were measured. On the
/// default model (superficial face on the fascia, deep half more pennate) the reported
/// release gets through on the continuation in λ alone, without the relaxation and the
/// passive start, so the remedies are shown on the case that needs them.
fn fast_unconfined() -> ModelConfig {
    use myofem::params::Fidelity;
    let mut cfg = ModelConfig::preset(Fidelity::Fast);
    let g = &mut cfg.geometry;
    g.confinement = myofem::ta::Confinement::None;
    g.tendon_bed = false;
    g.deep_pennation_excess_deg = 0.0;
    (g.l0_mm, g.alpha0_deg, g.l_opt_mm) = (69.0136, 13.7340, 85.52);
    cfg
}

/// Full activation released at the short end of the range (285 mm, slack: the passive
/// muscle there pushes on its tendon) while the MTU stands still or moves at ±0.05 m/s,
/// on the unconfined model, with the consistent tangent: without the passive start every
/// method fails at every step size a halving master tries (the measured dead ends of the
/// envelope map); with it the step converges within the step onto the passive force of
/// the new length. With the start's geometric pressure in the tangent the same releases
/// converge within the step as well. (With the pressure linearised from the last tangent,
/// the default, the release at −0.05 m/s converges directly, in 6 factorisations, onto
/// another of this unsupported model's passive equilibria: −12.4 N against −8.6 N.)
#[test]
fn a_release_on_the_slack_tendon_is_solved_from_the_kept_passive_equilibrium() {
    let cfg = fast_unconfined();
    let (l, h) = (0.285, 0.01);
    // The dead end, once (isometric: the cheapest of the three).
    let mut m = muscle(&cfg);
    m.set_frozen_geometric_pressure(false);
    m.set_passive_starts(false);
    let t = cli::envelope::lead_in(&mut m, l, 0.0, 1.0).expect("active start state");
    let before = m.save_state();
    for k in [0, 3] {
        let r = step_split(&mut m, t, h, l, 0.0, 0.0, k);
        assert!(
            matches!(r, Err(ModelError::NotConverged(_))),
            "h/{}: {r:?}",
            1 << k
        );
        assert!(m.save_state() == before, "state changed by a discard");
    }
    for v in [-0.05, 0.0, 0.05] {
        let rep = release_in_one_step(&cfg, |m| m.set_frozen_geometric_pressure(false), 1.0, l, v);
        assert!(rep.passive_start >= 1, "{rep:?}");
        release_in_one_step(
            &cfg,
            |m| m.set_linearised_geometric_pressure(false),
            1.0,
            l,
            v,
        );
    }
}

/// `fast` with the free tendon off its bed (`geometry.tendon_bed` false): an unsupported
/// band that buckles once the slack tendon is in compression.
fn fast_unsupported_tendon() -> ModelConfig {
    let mut cfg = ModelConfig::preset(myofem::params::Fidelity::Fast);
    cfg.geometry.tendon_bed = false;
    cfg
}

/// The dearest release of the `fast` map inside the declared ranges with the free tendon
/// off its bed (1 → 0 at 285 mm while the MTU shortens at 1 m/s, one 1 ms step; `myofem
/// envelope --presets fast`, docs/envelope/without-tendon-bed/), where the slack muscle
/// has two passive equilibria: the buckled band's and the straight band's.
/// - With the start's geometric pressure in the tangent (the method the walk was built
///   for: `set_linearised_geometric_pressure(false)`) the direct solve fails, and the
///   nearest kept passive equilibrium is 6 mm away (the lead-in's start). The walk from it
///   doubles a stage after one solved in few iterations (`WALK_GROW_ITERATIONS`,
///   `src/simulation.rs`): within the step, onto the passive force of the new length from
///   an independent initialisation (the buckled band), in at most 60 factorisations (51
///   measured; 69 in fixed stages of 0.5 mm).
/// - With the pressure linearised from the last tangent (the default) the direct solve
///   converges (8 measured), onto the straight band's equilibrium: the passive force on
///   the tendon's bed, where the band cannot buckle.
#[test]
fn the_walk_from_a_distant_passive_equilibrium_grows_its_stages() {
    let cfg = fast_unsupported_tendon();
    let (l, v, h) = (0.285, -1.0, 0.001);
    let release = |linearised: bool| {
        let (_, rep, force) = one_step(&cfg, (l, v, h), (1.0, 0.0), |m| {
            m.set_linearised_geometric_pressure(linearised)
        });
        println!("linearised {linearised}: {force:.3} N, {rep:?}");
        assert_eq!(rep.cutbacks, 0, "{rep:?}");
        (force, rep)
    };

    let (walked, rep) = release(false);
    assert!(rep.passive_start >= 1, "{rep:?}");
    assert!(rep.factorizations <= 60, "{rep:?}");
    let buckled = passive_force(&cfg, l + v * h);
    assert!(
        on_passive_force(walked, buckled),
        "walked to {walked} N against passive {buckled} N"
    );

    let (direct, rep) = release(true);
    assert_eq!((rep.passive_start, rep.pseudo_transient), (0, 0), "{rep:?}");
    let straight = passive_force(
        &ModelConfig::preset(myofem::params::Fidelity::Fast),
        l + v * h,
    );
    assert!(
        on_passive_force(direct, straight),
        "{direct} N against {straight} N on the bed"
    );
    assert!(
        straight < buckled - 1.0,
        "straight {straight} N, buckled {buckled} N"
    );
}

/// One `fast`-map case: the lead-in to `l` m moving at `v` m/s with activation `a.0`
/// (`setup` applied to the instance first), then one step of `h` s to activation `a.1`.
/// Returns the step's factorisations, its report and the tendon force at its end.
fn one_step(
    cfg: &ModelConfig,
    (l, v, h): (f64, f64, f64),
    a: (f64, f64),
    setup: impl Fn(&mut Muscle),
) -> (u64, StepReport, f64) {
    let mut m = muscle(cfg);
    setup(&mut m);
    let t = cli::envelope::lead_in(&mut m, l, v, a.0).expect("moving start state");
    let f0 = m.simulation().chol.factorizations;
    m.step(t, h, &inputs(&m, l, v, a.1)).expect("step");
    let rep = m.last_report().clone();
    (
        m.simulation().chol.factorizations - f0,
        rep,
        m.tendon_force(),
    )
}

/// The step converged directly (no cut-back, passive start, continuation or relaxation)
/// in at most 5× the factorisations of the ordinary step (#14's cost goal).
fn assert_direct_within_5x(rep: &StepReport, hard: u64, ordinary: u64) {
    let remedies = (
        rep.cutbacks,
        rep.passive_start,
        rep.continuation_stages,
        rep.pseudo_transient,
    );
    assert_eq!(remedies, (0, 0, 0, 0), "{rep:?}");
    assert!(
        hard <= 5 * ordinary,
        "{hard} factorisations against {ordinary}"
    );
}

/// Largest depth (y) displacement (mm) of the central band's nodes (|y| < 1 mm: the
/// central aponeurosis and the free tendon) in the distal fifth of the MTU, where the
/// free tendon is.
fn free_tendon_bow_mm(m: &Muscle) -> f64 {
    let sim = m.simulation();
    let (x, nodes) = (sim.positions(), &sim.sys.mesh.nodes);
    let x_end = nodes.iter().map(|p| p[0]).fold(0.0, f64::max);
    nodes
        .iter()
        .zip(&x)
        .filter(|(p, _)| p[1].abs() < 1.0 && p[0] > 0.8 * x_end)
        .map(|(p, q)| (q[1] - p[1]).abs())
        .fold(0.0, f64::max)
}

/// The cause of the dearest steps of the `fast` map: shorter than the reference length
/// (292.6 mm) the slack tendon is in compression, and the free tendon, a band 0.96 mm
/// thick, buckles in depth unless its bed holds it. Passive at 285 mm: off the bed it bows
/// by more than its own thickness, on it (the default) it stays straight (Poisson's
/// thickening alone, well under 0.05 mm) and carries the compression, a stiffer slack
/// MTU (more negative force than the buckled band's).
#[test]
fn the_slack_free_tendon_buckles_off_its_bed_and_stays_straight_on_it() {
    let l = 0.285;
    let passive = |cfg: &ModelConfig| {
        let mut m = muscle(cfg);
        m.initialize(&inputs(&m, l, 0.0, 0.0))
            .expect("passive slack state");
        (free_tendon_bow_mm(&m), m.tendon_force())
    };
    let (bow_off, f_off) = passive(&fast_unsupported_tendon());
    let (bow_on, f_on) = passive(&ModelConfig::preset(myofem::params::Fidelity::Fast));
    println!("285 mm passive: off the bed {bow_off:.3} mm, {f_off:.2} N; on it {bow_on:.4} mm, {f_on:.2} N");
    assert!(bow_off > 1.0, "off the bed the band bows {bow_off} mm");
    assert!(bow_on < 0.05, "on the bed the band bows {bow_on} mm");
    assert!(
        f_on < f_off && f_off < 0.0,
        "{f_on} N on the bed, {f_off} N off it"
    );
}

/// The bed holds the depth of the free tendon's deep face and nothing else: on levels 0–2
/// the components it adds are y components of nodes of tendon elements only (no muscle or
/// aponeurosis element has them), all on the band's deepest face, and at least as many as
/// there are tendon elements.
#[test]
fn the_tendon_bed_holds_only_the_depth_of_the_free_tendons_deep_face() {
    use myofem::mesh::Tissue;
    for level in 0..=2 {
        let held = |bed: bool| {
            let mut cfg = ModelConfig::preset(myofem::params::Fidelity::Fast);
            cfg.mesh_level = level;
            cfg.geometry.tendon_bed = bed;
            let m = muscle(&cfg);
            let sim = m.simulation();
            let dofs: std::collections::BTreeSet<usize> = sim.sys.dofs.prescribed_dofs().collect();
            (dofs, sim.sys.mesh.clone())
        };
        let (on, mesh) = held(true);
        let (off, _) = held(false);
        assert!(
            off.is_subset(&on),
            "level {level}: the bed released a component"
        );
        let added: Vec<usize> = on.difference(&off).copied().collect();
        let tendon_hexes = mesh
            .hexes
            .iter()
            .filter(|h| h.tissue == Tissue::Tendon)
            .count();
        assert!(
            added.len() >= tendon_hexes,
            "level {level}: {} held",
            added.len()
        );
        let other_nodes: std::collections::BTreeSet<usize> = mesh
            .hexes
            .iter()
            .filter(|h| h.tissue != Tissue::Tendon)
            .flat_map(|h| h.nodes)
            .collect();
        let deepest = mesh
            .hexes
            .iter()
            .filter(|h| h.tissue == Tissue::Tendon)
            .flat_map(|h| h.nodes)
            .map(|n| mesh.nodes[n][1])
            .fold(f64::INFINITY, f64::min);
        for d in added {
            let n = d / 3;
            assert_eq!(d % 3, 1, "level {level}: node {n} held in {}", d % 3);
            assert!(
                !other_nodes.contains(&n),
                "level {level}: node {n} is not the free tendon's"
            );
            assert!(
                (mesh.nodes[n][1] - deepest).abs() < 1e-9,
                "level {level}: node {n} at y {} above the deep face {deepest}",
                mesh.nodes[n][1]
            );
        }
    }
}

/// The same dearest release (1 → 0 at 285 mm while shortening at 1 m/s, one 1 ms step)
/// on the default model, the free tendon on its bed: the direct solve converges, without
/// the passive start, the continuation or a cut-back, within 5× the factorisations of a
/// held-activation step from the same moving state (the #14 cost goal; 8 against 4
/// measured, 51 off the bed), and onto the passive equilibrium of the new length.
#[test]
fn a_release_on_the_slack_tendon_on_its_bed_converges_directly() {
    let cfg = ModelConfig::preset(myofem::params::Fidelity::Fast);
    let (l, v, h) = (0.285, -1.0, 0.001);
    let (ordinary, _, _) = one_step(&cfg, (l, v, h), (1.0, 1.0), |_| {});
    let (hard, rep, released) = one_step(&cfg, (l, v, h), (1.0, 0.0), |_| {});
    println!("release {hard} factorisations, held {ordinary}: {rep:?}");
    assert_direct_within_5x(&rep, hard, ordinary);
    let passive = passive_force(&cfg, l + v * h);
    assert!(
        on_passive_force(released, passive),
        "released {released} N against passive {passive} N"
    );
}

/// Three hard `fast` (quasi-static) steps of the stability map, each one activation change
/// while the MTU moves: 1 → 0 at 285 mm shortening at 0.3 m/s over 10 ms, 0.9 → 0.1 at
/// 304 mm lengthening at 1 m/s over 1 ms, and 0 → 0.5 there over 10 ms. Without inertia
/// the new equilibrium's pressure differs from the start's by the active stress released
/// or added, and with the start's pressure in the tangent the first converged only
/// linearly (17 factorisations), the second wandered and was solved from a kept passive
/// equilibrium (17), and the third took a 127 mm Newton direction along a nearly singular
/// mode of that tangent and was relaxed (33). With the pressure
/// linearised from the last tangent's point (`Simulation::linearised_geometric_pressure`,
/// the default) each converges directly within 5× a held-activation step from the same
/// moving state, onto the state the start's pressure reaches.
#[test]
fn a_quasi_static_release_converges_directly_with_the_pressure_linearised_from_the_last_tangent() {
    let cfg = ModelConfig::preset(myofem::params::Fidelity::Fast);
    for (lvh, a) in [
        ((0.285, -0.3, 0.01), (1.0, 0.0)),
        ((0.304, 1.0, 0.001), (0.9, 0.1)),
        ((0.304, 1.0, 0.01), (0.0, 0.5)),
    ] {
        let (ordinary, _, _) = one_step(&cfg, lvh, (a.0, a.0), |_| {});
        let (hard, rep, force) = one_step(&cfg, lvh, a, |_| {});
        let (before, _, start) =
            one_step(&cfg, lvh, a, |m| m.set_linearised_geometric_pressure(false));
        println!(
            "{lvh:?} {a:?}: {hard} factorisations, held {ordinary}, start's pressure \
             {before}; {force:.4} N ({start:.4} N): {rep:?}"
        );
        assert_direct_within_5x(&rep, hard, ordinary);
        assert!(
            (force - start).abs() < 1e-3,
            "{force} N against {start} N with the start's pressure"
        );
    }
}

/// A `default` (Houbolt) release, 1 → 0 at 340 mm isometric in one 10 ms step: the
/// second attempt of its first internal step comes down from the trial point's spike only
/// linearly and is still above its start after 6 iterations, the rule for giving up an
/// attempt that a shorter step can retry. It was given up and cut back (40
/// factorisations); kept going while it contracts (`contracting`,
/// `src/solver/nonlinear.rs`) it converges directly, with no cut-back, within 5× the held
/// step from the same ringing state (27 against 22 measured).
#[test]
fn a_linearly_converging_houbolt_release_is_kept_going_not_cut_back() {
    let cfg = ModelConfig::preset(myofem::params::Fidelity::Default);
    let lvh = (0.34, 0.0, 0.01);
    let (ordinary, _, _) = one_step(&cfg, lvh, (1.0, 1.0), |_| {});
    let (hard, rep, force) = one_step(&cfg, lvh, (1.0, 0.0), |_| {});
    println!("{hard} factorisations, held {ordinary}, {force:.3} N: {rep:?}");
    assert_direct_within_5x(&rep, hard, ordinary);
}

/// The reported release in one step of `fast` (on the unconfined model, where it needs a
/// remedy), with `setup` applied to the instance.
fn release_onto_the_passive_force(setup: impl Fn(&mut Muscle)) {
    release_in_one_step(&fast_unconfined(), setup, 0.9, 0.317, 0.04);
}

/// Activation `a` released to 0 in one 10 ms step of `fast` at `l` m while the MTU
/// moves at `v` m/s, with `setup` applied to the instance: the step converges without a
/// cut-back onto the passive force of the new length (an independent initialisation).
/// Returns the step's report.
fn release_in_one_step(
    cfg: &ModelConfig,
    setup: impl Fn(&mut Muscle),
    a: f64,
    l: f64,
    v: f64,
) -> StepReport {
    let h = 0.01;
    let mut m = muscle(cfg);
    setup(&mut m);
    let t = cli::envelope::lead_in(&mut m, l, v, a).expect("moving active state");
    let active = m.tendon_force();
    let r = m.step(t, h, &inputs(&m, l, v, 0.0));
    assert!(r.is_ok(), "release {a} → 0 at {l} m, {v} m/s: {r:?}");
    let rep = m.last_report().clone();
    let released = m.tendon_force();
    let passive = passive_force(cfg, l + v * h);
    println!(
        "release {a} → 0 at {l} m, {v:+} m/s: {active:.1} N → {released:.2} N (passive \
         {passive:.2} N); {} cut-backs, {} continuation stages, {} passive starts, {} \
         factorisations",
        rep.cutbacks, rep.continuation_stages, rep.passive_start, rep.factorizations
    );
    assert!(active > passive + 100.0, "{active} vs {passive}");
    assert_eq!(rep.cutbacks, 0, "solved within the step: {rep:?}");
    assert!(
        on_passive_force(released, passive),
        "released {released} N against passive {passive} N"
    );
    rep
}

/// The same without the pseudo-transient relaxation and the passive start, on the
/// consistent tangent, fails at every step size the importer tries (down to 1/64 of the
/// step), with or without the continuation in λ: the measured dead end (unconfined
/// model), kept as a test so that the remedy is shown to be the relaxation and not a
/// change of the case.
#[test]
fn without_relaxation_the_reported_release_is_a_dead_end() {
    for stages in [0, 12] {
        let mut m = muscle(&fast_unconfined());
        m.set_frozen_geometric_pressure(false);
        m.set_continuation_stages(stages);
        m.set_pseudo_transient(0.0);
        m.set_passive_starts(false);
        reported_release_is_a_dead_end(&mut m);
    }
}

fn reported_release_is_a_dead_end(m: &mut Muscle) {
    let (l, v, h) = (0.317, 0.04, 0.01);
    let t = cli::envelope::lead_in(m, l, v, 0.9).expect("moving active state");
    let before = m.save_state();
    for k in [0, 3, 6] {
        let r = step_split(m, t, h, l, v, 0.0, k);
        assert!(
            matches!(r, Err(ModelError::NotConverged(_))),
            "h/{}: {r:?}",
            1 << k
        );
        assert!(m.save_state() == before, "state changed by a discard");
    }
}

/// Random release-while-moving sequences (releases to 0, partial drops to 5–30 %, rises,
/// steps of 1–20 ms, |v| ≤ 1 m/s, inputs inside the declared ranges, lengths above the
/// slack range) on the `fast` preset: no discard, no panic, no NaN. The long version
/// runs in `myofem envelope`.
#[test]
fn random_release_while_moving_sequences_never_discard() {
    use myofem::params::Fidelity;
    let cfg = ModelConfig::preset(Fidelity::Fast);
    for seed in [7, 11] {
        let row = cli::stress::release_sequence(&cfg, 30, seed, true).unwrap();
        println!("{}: {} ({:.1} s)", row.check, row.detail, row.wall_s);
        assert!(row.failure.is_none(), "{row:?}");
        assert_eq!(row.steps, row.ok, "discarded steps: {row:?}");
        assert_eq!(row.ok, 30, "{row:?}");
    }
}

/// The same on the default mesh and integrator (Houbolt), a shorter sequence.
#[test]
fn random_release_while_moving_sequences_never_discard_on_the_default_preset() {
    let row = cli::stress::release_sequence(&ModelConfig::default(), 12, 5, true).unwrap();
    println!("{}: {} ({:.1} s)", row.check, row.detail, row.wall_s);
    assert!(row.failure.is_none(), "{row:?}");
    assert_eq!(row.steps, row.ok, "discarded steps: {row:?}");
}

/// The dead end of `reference` (level 2, Houbolt, 2.5 ms internal steps) on the envelope
/// map: activation 0.9 → 0.1 within one 10 ms step, isometric at 318 mm. With Newton's
/// line search on ‖R‖ the internal cut-backs ran down to their floor (39 µs) and failed
/// there (‖R‖ 8.5 N after 1092 factorisations: the iteration crept and cycled where the
/// force–velocity factor saturates), and a master's halvings did not get through either;
/// with the line search on the step's potential it converges within the communication
/// step. The released force lies between the passive force at that
/// length and the active force it starts from, and holding a = 0.1 it stays there.
#[test]
fn reference_partial_release_at_318_mm_converges_in_one_10ms_step() {
    use myofem::params::Fidelity;
    let cfg = ModelConfig::preset(Fidelity::Reference);
    let (l, h) = (f64::from(318u32) * 1e-3, 0.01); // m, s (318 mm)
    let mut m = muscle(&cfg);
    let t = cli::envelope::lead_in(&mut m, l, 0.0, 0.9).expect("active start state");
    let active = m.tendon_force();
    let r = m.step(t, h, &inputs(&m, l, 0.0, 0.1));
    assert!(r.is_ok(), "release 0.9 → 0.1 at {l} m: {r:?}");
    let rep = m.last_report().clone();
    let released = m.tendon_force();
    assert_finite_outputs(&mut m, "after the release");
    let r = m.step(t + h, h, &inputs(&m, l, 0.0, 0.1));
    assert!(r.is_ok(), "the step after the release: {r:?}");
    let held = m.tendon_force();
    let passive = passive_force(&cfg, l);
    println!(
        "reference 0.9 → 0.1 at {l} m: {active:.1} N → {released:.1} N → {held:.1} N \
         (passive {passive:.1} N); {} cut-backs, {} factorisations",
        rep.cutbacks, rep.factorizations
    );
    for f in [released, held] {
        assert!(
            f > passive + 1.0 && f < active - 50.0,
            "{f} N outside ({passive}, {active}) N"
        );
    }
}
