//! Newton's tangent with the initial-stress pressure of the state each solve starts from
//! (`Simulation::frozen_geometric_pressure`, the default) against the consistent tangent,
//! on the `default` preset (level 1, Houbolt, 1/300 s internal steps): an activation
//! release while the MTU lengthens at 0.3 m/s near 318 mm, one 10 ms communication step,
//! a case of the stability map. With the consistent tangent the first full Newton step of
//! a sub-step linearises the volume of the thin superficial aponeurosis, whose
//! second-order error at the trial point is a pressure of tens of MPa; the next
//! directions run millimetres along soft modes, the sub-step fails and is cut back, and
//! the halves are relaxed. With the start's pressure the same step converges at the
//! preset's step, at the cost of an ordinary one. Both solve the same equations, so a
//! step that converges either way ends on the same state.

use myofem::model::{Inputs, ModelConfig, Muscle};
use myofem::params::Fidelity;

const V: f64 = 0.3;

fn inputs(m: &Muscle, l_m: f64, v: f64, a: f64) -> Inputs {
    Inputs {
        mtu_length: l_m,
        mtu_velocity: v,
        activation: a,
        drives: vec![1.0; m.compartment_names().len()],
    }
}

/// The muscle activated to 1 at 312 mm (a ramp over 50 ms), then lengthened at 0.3 m/s
/// for 20 ms to 318 mm; the time and length reached. The halved steps of an interval
/// whose activation jumps are switched off (`Muscle::set_halve_at_jumps`), so that the
/// release runs at the preset's own step.
fn lengthening(frozen: bool) -> (Muscle, f64, f64) {
    let cfg = ModelConfig::preset(Fidelity::Default);
    let mut m = Muscle::new(&cfg).unwrap();
    m.set_frozen_geometric_pressure(frozen);
    m.set_halve_at_jumps(false);
    let l0 = 0.312;
    m.initialize(&inputs(&m, l0, 0.0, 0.0)).unwrap();
    let mut t = 0.0;
    for k in 1..=5 {
        m.step(t, 0.01, &inputs(&m, l0, 0.0, k as f64 / 5.0))
            .unwrap();
        t += 0.01;
    }
    let mut l = l0;
    for _ in 0..2 {
        m.step(t, 0.01, &inputs(&m, l, V, 1.0)).unwrap();
        t += 0.01;
        l += V * 0.01;
    }
    (m, t, l)
}

#[test]
fn a_release_while_lengthening_converges_at_the_presets_step_with_the_starts_pressure() {
    let (mut frozen, t, l) = lengthening(true);
    let (mut consistent, _, _) = lengthening(false);
    // The lead-in's steps converge either way, on the same equations: the same states to
    // the solver's tolerances (measured 1.8·10⁻⁵ of the force; a different sub-step or
    // a wrong equation would be 10⁻³ or more).
    let (f0, c0) = (frozen.tendon_force(), consistent.tendon_force());
    assert!(
        (f0 - c0).abs() <= 1e-4 * f0,
        "the same equations ended apart: {f0} against {c0} N"
    );

    // An ordinary step from the same state (activation held), for the cost.
    let saved = frozen.save_state();
    frozen.step(t, 0.01, &inputs(&frozen, l, V, 1.0)).unwrap();
    let ordinary = frozen.last_report().factorizations;
    frozen.load_state(&saved).unwrap();

    frozen.step(t, 0.01, &inputs(&frozen, l, V, 0.0)).unwrap();
    let r = frozen.last_report().clone();
    assert_eq!(
        (r.cutbacks, r.pseudo_transient, r.continuation_stages),
        (0, 0, 0),
        "the release needed a remedy: {r:?}"
    );
    assert!(
        r.factorizations <= 2 * ordinary,
        "the release cost {} factorisations against an ordinary step's {ordinary}",
        r.factorizations
    );

    // The cause: with the trial points' own pressure the same step fails and is cut back.
    consistent
        .step(t, 0.01, &inputs(&consistent, l, V, 0.0))
        .unwrap();
    let c = consistent.last_report().clone();
    assert!(
        c.cutbacks >= 1,
        "the consistent tangent converged directly too: {c:?}"
    );
    assert!(
        c.factorizations > 3 * r.factorizations,
        "consistent {} against frozen {} factorisations",
        c.factorizations,
        r.factorizations
    );

    // With the halved first step of a jump (the default) the release takes one sub-step
    // more than the preset's, still with no remedy, at no more than three times an
    // ordinary step's cost.
    frozen.set_halve_at_jumps(true);
    frozen.load_state(&saved).unwrap();
    frozen.step(t, 0.01, &inputs(&frozen, l, V, 0.0)).unwrap();
    let h = frozen.last_report().clone();
    assert_eq!(
        (
            h.substeps,
            h.cutbacks,
            h.pseudo_transient,
            h.continuation_stages
        ),
        (r.substeps + 1, 0, 0, 0),
        "{h:?}"
    );
    assert!(
        h.factorizations <= 3 * ordinary,
        "the halved release cost {} factorisations against an ordinary step's {ordinary}",
        h.factorizations
    );
}
