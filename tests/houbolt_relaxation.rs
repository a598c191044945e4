//! The pseudo-transient relaxation of Houbolt steps: on the dearest release of the
//! `default` stability map (1 → 0 at 318 mm, isometric, one 10 ms communication step
//! on level 1) the first 5 ms attempt is the plain solve, fails and is cut back, as
//! without the relaxation; the cut-back attempts are then relaxed before any
//! continuation in λ, at a fraction of the continuation's cost. The muscle takes 5 ms
//! internal steps, the `default` preset's step when the map was made (it is 1/300 s now;
//! the figures below are those of 5 ms), and Newton's tangent is the consistent one, the
//! method of that map: with the initial-stress pressure of the solve's start (the
//! default now, `Muscle::set_frozen_geometric_pressure`) the release converges at the
//! nominal step and never reaches the relaxation (tests/geometric_pressure.rs). The
//! halved steps of an interval whose activation jumps are off too, as then.

use myofem::model::{Inputs, ModelConfig, Muscle};
use myofem::params::Fidelity;

/// The muscle at 318 mm with activation ramped to 1 over 50 ms (5 steps of 10 ms).
fn activated(beta: f64) -> (Muscle, f64) {
    let mut cfg = ModelConfig::preset(Fidelity::Default);
    cfg.time.max_step = 0.005;
    let mut m = Muscle::new(&cfg).unwrap();
    m.set_frozen_geometric_pressure(false);
    m.set_halve_at_jumps(false);
    m.set_pseudo_transient(beta);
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

/// The default shift scale β of the relaxation (`Simulation::pseudo_transient`).
const BETA: f64 = 1e-5;

#[test]
fn the_cut_back_attempts_of_a_houbolt_release_are_relaxed() {
    let (mut relaxed, t) = activated(BETA);
    let (mut plain, _) = activated(0.0);
    let drives = vec![1.0; relaxed.compartment_names().len()];
    let released = Inputs::held(318.0, 0.0, &drives);
    let f_active = relaxed.tendon_force();

    relaxed.set_trace(true);
    relaxed.step(t, 0.01, &released).unwrap();
    let r = relaxed.last_report().clone();
    let trace = relaxed.simulation().trace.clone().expect("trace");
    relaxed.set_trace(false);
    // The plain first attempt fails and is cut back; cut-back attempts are relaxed.
    assert!(r.cutbacks >= 1, "the release did not cut back: {r:?}");
    assert!(r.pseudo_transient >= 1, "no relaxation ran: {r:?}");

    // One cut-back, and the rest of the interval stays at the shorter step (four
    // 2.5 ms sub-steps): growing back to 5 ms retried what had just failed (measured:
    // 153 factorisations and 4 cut-backs that way, 116 and 1 this way, before the
    // sub-steps after a relaxed one went straight to the relaxation).
    assert_eq!(
        (r.cutbacks, r.substeps),
        (1, 4),
        "not one cut-back and four half steps: {r:?}"
    );

    // Every half step is relaxed: the first and third after their direct solves fail,
    // the second and fourth straight away (`Remedies::Relaxed`, after a failed direct
    // solve; measured: 116 → 108 factorisations, 47.64 N both).
    assert_eq!(
        r.pseudo_transient, r.substeps,
        "not every sub-step after the cut-back relaxed: {r:?}"
    );
    let count = |what: &str| trace.iter().filter(|l| l.contains(what)).count();
    assert_eq!(
        (
            count("previous sub-step relaxed"),
            count("direct solve failed")
        ),
        (2, 2),
        "not two half steps straight to the relaxation and two relaxed after a failed \
         direct solve: {trace:#?}"
    );

    // Without the relaxation the same step cuts back too, and the continuation alone
    // costs far more (measured: 645 against 108 factorisations).
    plain.step(t, 0.01, &released).unwrap();
    let p = plain.last_report().clone();
    assert!(p.cutbacks >= 1, "no cut-back without the relaxation: {p:?}");
    assert_eq!(p.pseudo_transient, 0, "{p:?}");
    assert!(
        2 * r.factorizations < p.factorizations,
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
        "released: {f:.2} N ({} factorisations, {} cut-backs; without the relaxation \
         {:.2} N, {}, {})",
        r.factorizations,
        r.cutbacks,
        plain.tendon_force(),
        p.factorizations,
        p.cutbacks
    );
}

/// A relaxed attempt ends on the solution of its step's equations, whatever the
/// relaxation's path: the same release with the shift scale β 3.3× lower (other
/// stages) takes the same sub-steps and ends on the same force.
#[test]
fn the_relaxed_release_does_not_depend_on_the_relaxation_path() {
    let (mut a, t) = activated(BETA);
    let (mut b, _) = activated(BETA / 3.3);
    let drives = vec![1.0; a.compartment_names().len()];
    let released = Inputs::held(318.0, 0.0, &drives);
    a.step(t, 0.01, &released).unwrap();
    b.step(t, 0.01, &released).unwrap();
    let (ra, rb) = (a.last_report().clone(), b.last_report().clone());
    assert!(ra.pseudo_transient >= 1 && rb.pseudo_transient >= 1);
    assert_eq!(
        (ra.substeps, ra.cutbacks),
        (rb.substeps, rb.cutbacks),
        "{ra:?}\n{rb:?}"
    );
    let (fa, fb) = (a.tendon_force(), b.tendon_force());
    // The solver tolerance (1e-3 N on the residual) bounds the difference.
    assert!(
        (fa - fb).abs() < 1e-2,
        "beta {BETA}: {fa} N, beta / 3.3: {fb} N"
    );
    println!(
        "beta {BETA}: {fa:.4} N ({} factorisations), beta / 3.3: {fb:.4} N ({})",
        ra.factorizations, rb.factorizations
    );
}
