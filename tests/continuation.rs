//! The within-step continuation never repeats an attempt that has already failed from
//! the same state: the dearest release of the `default` stability map (1 → 0 at 318 mm,
//! isometric, one 10 ms step), whose continuation stages below the stages' tolerance
//! are accepted without an iteration, traced. The pseudo-transient relaxation, which
//! solves that release before any continuation (`tests/houbolt_relaxation.rs`), is
//! switched off here so that the continuation is what runs, and Newton's tangent is the
//! consistent one: with the initial-stress pressure of the solve's start (the default)
//! the release converges at the nominal step and needs no remedy at all
//! (`tests/geometric_pressure.rs`).

use myofem::model::{Inputs, ModelConfig, Muscle};
use myofem::params::Fidelity;

#[test]
fn a_failed_continuation_attempt_is_not_repeated_from_the_same_state() {
    let mut m = Muscle::new(&ModelConfig::preset(Fidelity::Default)).unwrap();
    m.set_frozen_geometric_pressure(false);
    m.set_halve_at_jumps(false);
    let drives = vec![1.0; m.compartment_names().len()];
    let inputs = |a: f64| Inputs::held(318.0, a, &drives);
    m.initialize(&inputs(0.0)).unwrap();
    // Activation ramped to 1 over 50 ms, then released within one 10 ms step.
    let mut t = 0.0;
    for k in 1..=5 {
        m.step(t, 0.01, &inputs(k as f64 / 5.0)).unwrap();
        t += 0.01;
    }
    m.set_pseudo_transient(0.0);
    m.set_trace(true);
    m.step(t, 0.01, &inputs(0.0)).unwrap();
    let trace = m.simulation().trace.clone().unwrap();
    // Within one internal step attempt, a failed solve (the text of its residual
    // history) must not appear twice: a repeat would start from the same state with the
    // same equations and fail the same way.
    let mut block: Vec<&str> = Vec::new();
    let mut continuations = 0;
    for line in &trace {
        if line.starts_with("sub-step") {
            block.clear();
        }
        if line.contains("): continuation") {
            continuations += 1;
        }
        let failed = line.trim_start().starts_with("round") && line.contains("no convergence");
        if failed {
            assert!(
                !block.contains(&line.as_str()),
                "a failed attempt repeated:\n{line}\n(trace:\n{})",
                trace.join("\n")
            );
            block.push(line);
        }
    }
    // The case exercises the continuation (else the test checks nothing).
    assert!(continuations >= 1, "no continuation in the trace");
    assert!(m.tendon_force() > 0.0);
}
