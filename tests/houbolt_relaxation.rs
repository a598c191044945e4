//! The pseudo-transient relaxation of Houbolt steps: the dearest release of the
//! `default` stability map (1 → 0 at 318 mm, isometric, one 10 ms communication step
//! on level 1) is solved at the preset's own 5 ms internal step, without a cut-back,
//! where without the relaxation every attempt of 5 ms fails and the step is cut back.

use myofem::model::{Inputs, ModelConfig, Muscle};
use myofem::params::Fidelity;

/// The muscle at 318 mm with activation ramped to 1 over 50 ms (5 steps of 10 ms).
fn activated(relaxation: bool) -> (Muscle, f64) {
    let mut m = Muscle::new(&ModelConfig::preset(Fidelity::Default)).unwrap();
    if !relaxation {
        m.set_pseudo_transient(0.0);
    }
    let drives = vec![1.0; m.compartment_names().len()];
    m.initialize(&Inputs::held(318.0, 0.0, &drives)).unwrap();
    let mut t = 0.0;
    for k in 1..=5 {
        m.step(t, 0.01, &Inputs::held(318.0, k as f64 / 5.0, &drives))
            .unwrap();
        t += 0.01;
    }
    (m, t)
}

#[test]
fn a_houbolt_release_is_relaxed_at_the_full_internal_step() {
    let (mut relaxed, t) = activated(true);
    let (mut plain, _) = activated(false);
    let drives = vec![1.0; relaxed.compartment_names().len()];
    let released = Inputs::held(318.0, 0.0, &drives);
    let f_active = relaxed.tendon_force();

    relaxed.step(t, 0.01, &released).unwrap();
    let r = relaxed.last_report().clone();
    // Two internal steps of the preset's 5 ms, at least one of them relaxed, none cut.
    assert_eq!(r.cutbacks, 0, "relaxed release cut back: {r:?}");
    assert_eq!(r.substeps, 2, "{r:?}");
    assert!(r.pseudo_transient >= 1, "no relaxation ran: {r:?}");

    // Without the relaxation the same step needs cut-backs (so the above is the
    // relaxation's doing, not an easy case).
    plain.step(t, 0.01, &released).unwrap();
    let p = plain.last_report().clone();
    assert!(
        p.cutbacks >= 1,
        "the plain solve did not need a cut-back: {p:?}"
    );
    assert!(
        r.factorizations < p.factorizations,
        "relaxed {} against {} factorisations",
        r.factorizations,
        p.factorizations
    );

    // The released force has fallen from the active one and is still a pull.
    let f = relaxed.tendon_force();
    assert!(
        f > 0.0 && f < 0.5 * f_active,
        "{f} N after release from {f_active} N"
    );
    println!(
        "released: {f:.2} N ({} factorisations; without the relaxation {:.2} N, {})",
        r.factorizations,
        plain.tendon_force(),
        p.factorizations
    );
}

/// The relaxation's path does not decide its answer: with shift scales β 3.3× apart
/// (`Simulation::pseudo_transient`, c₀ ∝ β) the stages differ, and both end on the same
/// solution of the two 5 ms Houbolt steps, without a cut-back.
#[test]
fn the_relaxed_release_does_not_depend_on_the_relaxation_path() {
    let (mut a, t) = activated(true);
    let (mut b, _) = activated(true);
    b.set_pseudo_transient(3e-6);
    let drives = vec![1.0; a.compartment_names().len()];
    let released = Inputs::held(318.0, 0.0, &drives);
    a.step(t, 0.01, &released).unwrap();
    b.step(t, 0.01, &released).unwrap();
    let (ra, rb) = (a.last_report().clone(), b.last_report().clone());
    assert_eq!((ra.cutbacks, rb.cutbacks), (0, 0), "{ra:?}\n{rb:?}");
    assert!(ra.pseudo_transient >= 1 && rb.pseudo_transient >= 1);
    let (fa, fb) = (a.tendon_force(), b.tendon_force());
    // The solver tolerance (1e-3 N on the residual) bounds the difference.
    assert!(
        (fa - fb).abs() < 1e-2,
        "beta 1e-5: {fa} N, beta 3e-6: {fb} N"
    );
    println!(
        "beta 1e-5: {fa:.4} N ({} factorisations), 3e-6: {fb:.4} N ({})",
        ra.factorizations, rb.factorizations
    );
}
