//! Error-controlled internal steps (`time.tolerance`), Houbolt and quasi-static, on the
//! level-0 muscle: the internal steps follow the dynamics, not the communication step.

use myofem::model::{Inputs, ModelConfig, Muscle};
use myofem::params::IntegratorKind;
use myofem::ta::ankle::mtu_length_mm;

mod common;
use common::inputs;

/// Level 0 with Houbolt steps of at most 5 ms and local error tolerance `tol` (mm).
fn config(tol: f64) -> ModelConfig {
    let mut c = ModelConfig {
        mesh_level: 0,
        ..ModelConfig::default()
    };
    c.time.integrator = IntegratorKind::Houbolt;
    c.time.max_step = 0.005;
    c.time.tolerance = tol;
    c
}

/// The activation of the scene: 0 → 0.6 at t = 0, 0.6 → 0.2 at 40 ms (held in between),
/// at +10° isometric.
fn scene(m: &Muscle, t: f64) -> Inputs {
    let a = if t < 0.04 - 1e-12 { 0.6 } else { 0.2 };
    inputs(m, mtu_length_mm(10.0) * 1e-3, 0.0, a)
}

/// Tendon force at the 10 ms points over 80 ms, communicated every `h`, and the internal
/// steps of each communication step.
fn run(cfg: &ModelConfig, h: f64) -> (Vec<f64>, Vec<usize>) {
    let mut m = Muscle::new(cfg).unwrap();
    m.initialize(&scene(&m, -1.0)).unwrap();
    let per = (0.01 / h).round() as usize;
    let (mut f, mut steps) = (Vec::new(), Vec::new());
    for k in 0..8 * per {
        let t = k as f64 * h;
        m.step(t, h, &scene(&m, t)).unwrap();
        steps.push(m.last_report().substeps);
        if (k + 1) % per == 0 {
            f.push(m.tendon_force());
        }
    }
    (f, steps)
}

fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let peak = a.iter().cloned().fold(0.0, f64::max);
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / peak
}

/// With fixed steps the internal step is the communication step's (two of 5 ms per 10 ms,
/// one of 1 ms per 1 ms), and the force after an activation jump depends on it. With the
/// error control both take the steps the response needs: the 10 ms and 1 ms runs of the
/// same input signal agree far better, the steps shrink after each jump and grow back to
/// the largest step when the response has settled.
#[test]
fn error_controlled_steps_make_the_force_independent_of_the_communication_step() {
    let (f10, s10) = run(&config(0.0), 0.01);
    let (f1, _) = run(&config(0.0), 0.001);
    let fixed = max_rel_diff(&f10, &f1);
    eprintln!("fixed steps {s10:?}");
    let tol = 0.01;
    let (g10, c10) = run(&config(tol), 0.01);
    let (g1, _) = run(&config(tol), 0.001);
    let controlled = max_rel_diff(&g10, &g1);
    eprintln!("fixed {fixed:.4} controlled {controlled:.4} steps {c10:?}");
    assert!(
        fixed > 0.01,
        "the fixed-step difference is {fixed}: no test"
    );
    assert!(controlled < 0.25 * fixed, "{controlled} vs {fixed}");
    assert!(controlled < 0.005, "{controlled}");
    // More steps right after each jump than in the settled part before the next one.
    assert!(c10[0] > 2 && c10[4] > 2, "{c10:?}");
    assert!(c10[3] < c10[0] && c10[7] < c10[4], "{c10:?}");
}

/// The step the error control proposes is part of the saved state: a state saved in the
/// middle of a response and restored repeats the same internal steps and the same
/// forces bit for bit, whatever the instance did in between.
#[test]
fn a_restored_state_repeats_the_error_controlled_steps_exactly() {
    restored_state_repeats(&config(0.01), 3);
}

/// The same on quasi-static steps, whose history (kept for the estimate alone) and
/// proposed step are part of the state as well.
#[test]
fn a_restored_state_repeats_the_error_controlled_quasi_static_steps_exactly() {
    restored_state_repeats(&quasi_static(0.01, 0.1), 1);
}

/// Saves the state after `lead` communication steps of 10 ms, goes on three more, and
/// repeats them from the saved state on the same instance and on a fresh one.
fn restored_state_repeats(cfg: &ModelConfig, lead: usize) {
    let mut m = Muscle::new(cfg).unwrap();
    m.initialize(&scene(&m, -1.0)).unwrap();
    let h = 0.01;
    for k in 0..lead {
        let t = k as f64 * h;
        m.step(t, h, &scene(&m, t)).unwrap();
    }
    let proposed = m.simulation().next_step;
    assert!(
        proposed > 0.0 && proposed < cfg.time.max_step,
        "after the jump the control proposes a step below the largest: {proposed}"
    );
    let saved = m.save_state();
    let go_on = |m: &mut Muscle| -> Vec<(u64, usize)> {
        (lead..lead + 3)
            .map(|k| {
                let t = k as f64 * h;
                m.step(t, h, &scene(m, t)).unwrap();
                (m.tendon_force().to_bits(), m.last_report().substeps)
            })
            .collect()
    };
    let first = go_on(&mut m);
    // In between: the instance moves on to another proposal.
    assert_ne!(m.simulation().next_step, proposed);
    m.load_state(&saved).unwrap();
    assert_eq!(m.simulation().next_step, proposed);
    assert_eq!(go_on(&mut m), first);
    // A fresh instance restores it too.
    let mut fresh = Muscle::new(cfg).unwrap();
    fresh.load_state(&saved).unwrap();
    assert_eq!(go_on(&mut fresh), first);
}

/// A tolerance out of its range is a clear configuration error.
#[test]
fn a_bad_step_tolerance_is_rejected_with_its_name_and_range() {
    for bad in [-1e-3, f64::NAN, f64::INFINITY, 11.0] {
        let e = Muscle::new(&config(bad))
            .err()
            .expect("rejected")
            .to_string();
        assert!(e.contains("time.tolerance") && e.contains("[0, 10]"), "{e}");
    }
}

/// Level 0 on quasi-static steps of at most `max_step`, tolerance `tol` (mm).
fn quasi_static(max_step: f64, tol: f64) -> ModelConfig {
    let mut c = config(tol);
    c.time.integrator = IntegratorKind::QuasiStatic;
    c.time.max_step = max_step;
    c
}

/// Quasi-static steps under the error control: after each activation jump the fibres
/// shorten against the tendon at the rate the force–velocity law allows, which one
/// backward-difference step of 10 ms follows badly. With a tolerance the steps shrink
/// after each jump, and the force at the communication points is far closer to that of
/// fixed 0.5 ms steps than the fixed 10 ms steps' is.
#[test]
fn error_controlled_quasi_static_steps_follow_the_fibres_after_a_jump() {
    let (fine, _) = run(&quasi_static(0.0005, 0.0), 0.01);
    let (fixed, s_fixed) = run(&quasi_static(0.01, 0.0), 0.01);
    let (ctrl, s_ctrl) = run(&quasi_static(0.01, 0.1), 0.01);
    let e_fixed = max_rel_diff(&fine, &fixed);
    let e_ctrl = max_rel_diff(&fine, &ctrl);
    eprintln!("fixed {e_fixed:.4} {s_fixed:?}, controlled {e_ctrl:.4} {s_ctrl:?}");
    assert!(s_fixed.iter().all(|&n| n == 1), "{s_fixed:?}");
    assert!(e_fixed > 0.01, "the fixed-step error is {e_fixed}: no test");
    assert!(e_ctrl < 0.5 * e_fixed, "{e_ctrl} vs {e_fixed}");
    // Shorter steps right after each jump than in the settled part before the next one.
    assert!(s_ctrl[0] > 1 && s_ctrl[4] > 1, "{s_ctrl:?}");
    assert!(s_ctrl[3] < s_ctrl[0] && s_ctrl[7] < s_ctrl[4], "{s_ctrl:?}");
}
