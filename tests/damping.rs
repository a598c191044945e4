//! The passive fibre damper (`materials.fibre_damping`) on the whole muscle: it dissipates
//! the ringing of a released muscle on its tendon, and leaves static equilibria alone.

use myofem::model::{Inputs, ModelConfig, Muscle};
use myofem::params::IntegratorKind;

/// Level 0, Houbolt on 1 ms steps at 313 mm: the passive equilibrium, then activation 0.9
/// for 100 ms and a release to 0; returns the passive force and the force after every
/// 1 ms step from the release on (N).
fn release(beta: f64) -> (f64, Vec<f64>) {
    let mut cfg = ModelConfig {
        mesh_level: 0,
        ..ModelConfig::default()
    };
    cfg.time.integrator = IntegratorKind::Houbolt;
    cfg.time.max_step = 1e-3;
    cfg.time.tolerance = 0.0;
    cfg.materials.fibre_damping = beta;
    let mut m = Muscle::new(&cfg).unwrap();
    let drives = vec![1.0; m.compartment_names().len()];
    let inputs = |a: f64| Inputs::held(313.0, a, &drives);
    m.initialize(&inputs(0.0)).unwrap();
    let passive = m.outputs().tendon_force;
    let h = 1e-3;
    let mut t = 0.0;
    for _ in 0..100 {
        m.step(t, h, &inputs(0.9)).unwrap();
        t += h;
    }
    let mut after = Vec::new();
    for _ in 0..150 {
        m.step(t, h, &inputs(0.0)).unwrap();
        t += h;
        after.push(m.outputs().tendon_force);
    }
    (passive, after)
}

fn peak_to_peak(v: &[f64]) -> f64 {
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    hi - lo
}

#[test]
fn fibre_damping_dissipates_the_ringing_after_a_release_and_keeps_the_passive_state() {
    let (p0, f0) = release(0.0);
    let (p1, f1) = release(0.1);
    // The passive equilibrium is static: no rates, so the damper does not enter.
    assert!(
        (p1 - p0).abs() <= 1e-9 * p0.abs(),
        "passive {p0} against {p1} N"
    );
    // From 50 to 150 ms after the release: the undamped muscle still rings, the damped one
    // has settled on its passive force (isometric: the damper's force is gone with the
    // motion).
    let (w0, w1) = (&f0[50..], &f1[50..]);
    let (r0, r1) = (peak_to_peak(w0), peak_to_peak(w1));
    println!("peak to peak 50-150 ms after the release: {r0:.3} N undamped, {r1:.3} N damped; passive {p0:.3} N, last {:.3} / {:.3} N", f0[149], f1[149]);
    assert!(r0 > 1.0, "the undamped release rings: {r0} N peak to peak");
    assert!(r1 < 0.05 * r0, "damped {r1} N against undamped {r0} N");
    assert!(
        (f1[149] - p0).abs() < 0.01 * p0,
        "the damped muscle ends at its passive force: {} against {p0} N",
        f1[149]
    );
}
