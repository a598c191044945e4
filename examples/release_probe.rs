//! One hard step with the Newton residual history of every attempt printed:
//! `cargo run --release --example release_probe -- PRESET A_FROM A_TO V H L`
//! (defaults: fast 0.9 0 0.04 0.01 0.317; the start state as in `myofem envelope`);
//! `--no-continuation` switches off the continuation in λ, `--no-relaxation` the
//! pseudo-transient relaxation, `--no-passive-start` the start of a failed release
//! from the nearest kept passive equilibrium; `--beta B` sets the relaxation's shift
//! scale β; `--max-step S` the largest internal step (s); `--step-tol T` the local error
//! tolerance of the internal steps (mm, `time.tolerance`); `--v0 V` the maximal
//! shortening velocity (optimal lengths per second: a large one makes the force–velocity
//! factor ≈ 1, a diagnostic of how much the factor is behind a failure); `--damping B` the
//! passive fibre damping β (`materials.fibre_damping`); `--confinement C`
//! what holds the belly besides its origins (`geometry.confinement`: none, fascia,
//! compartment); `--no-tendon-bed` the free tendon off its bed (`geometry.tendon_bed`
//! false); `--residual-ls` Newton's line search on ‖R‖ instead of the step's
//! potential (the earlier method); `--consistent-tangent` the tangent's initial-stress
//! term at each trial point's own pressure (the method before
//! `Simulation::frozen_geometric_pressure`); `--start-pressure` the start's pressure on
//! steps without inertia too (the method before
//! `Simulation::linearised_geometric_pressure`); `--level N` the mesh level,
//! `--quasi-static` and `--houbolt` the integrator, in place of the preset's.
use myofem::model::{ModelConfig, Muscle};
use myofem::params::Fidelity;

use cli::drive::inputs;

/// The binary's stress and envelope tools (this example starts from their states).
#[allow(dead_code)]
#[path = "../src/cli"]
mod cli {
    pub mod drive;
    pub mod envelope;
    pub mod stress;
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let num = |i: usize, d: f64| args.get(i).map_or(d, |s| s.parse().expect("a number"));
    let f: Fidelity = args
        .get(1)
        .map_or(Fidelity::Fast, |s| s.parse().expect("a preset"));
    let (a0, a1, v, h, l) = (
        num(2, 0.9),
        num(3, 0.0),
        num(4, 0.04),
        num(5, 0.01),
        num(6, 0.317),
    );
    let continuation = !args.iter().any(|a| a == "--no-continuation");
    let mut cfg = ModelConfig::preset(f);
    if let Some(i) = args.iter().position(|a| a == "--level") {
        cfg.mesh_level = args[i + 1].parse().expect("--level: 0..3");
    }
    if args.iter().any(|a| a == "--quasi-static") {
        cfg.time.integrator = myofem::params::IntegratorKind::QuasiStatic;
    }
    if args.iter().any(|a| a == "--houbolt") {
        cfg.time.integrator = myofem::params::IntegratorKind::Houbolt;
    }
    if let Some(i) = args.iter().position(|a| a == "--max-step") {
        cfg.time.max_step = args[i + 1].parse().expect("--max-step: seconds");
    }
    if let Some(i) = args.iter().position(|a| a == "--v0") {
        cfg.materials.v0_per_lopt = args[i + 1].parse().expect("--v0: l_opt/s");
    }
    if let Some(i) = args.iter().position(|a| a == "--confinement") {
        cfg.geometry.confinement =
            serde_json::from_value(serde_json::Value::String(args[i + 1].clone()))
                .expect("--confinement: none, fascia or compartment");
    }
    if let Some(i) = args.iter().position(|a| a == "--damping") {
        cfg.materials.fibre_damping = args[i + 1].parse().expect("--damping: beta");
    }
    if let Some(i) = args.iter().position(|a| a == "--step-tol") {
        cfg.time.tolerance = args[i + 1].parse().expect("--step-tol: mm");
    }
    if args.iter().any(|a| a == "--no-tendon-bed") {
        cfg.geometry.tendon_bed = false;
    }
    let mut m = Muscle::new(&cfg).expect("model");
    if !continuation {
        m.set_continuation_stages(0);
    }
    if args.iter().any(|a| a == "--no-relaxation") {
        m.set_pseudo_transient(0.0);
    }
    if let Some(i) = args.iter().position(|a| a == "--beta") {
        m.set_pseudo_transient(args[i + 1].parse().expect("--beta: a number"));
    }
    if args.iter().any(|a| a == "--residual-ls") {
        m.set_energy_line_search(false);
    }
    if args.iter().any(|a| a == "--consistent-tangent") {
        m.set_frozen_geometric_pressure(false);
    }
    if args.iter().any(|a| a == "--start-pressure") {
        m.set_linearised_geometric_pressure(false);
    }
    if args.iter().any(|a| a == "--no-passive-start") {
        m.set_passive_starts(false);
    }
    let t = cli::envelope::lead_in(&mut m, l, v, a0).expect("start state");
    println!(
        "start: F = {:.2} N at L = {l} m, a = {a0}, v = {v} m/s",
        m.tendon_force()
    );
    m.set_trace(true);
    let t0 = std::time::Instant::now();
    let f0 = m.simulation().chol.factorizations;
    let r = m.step(t, h, &inputs(&m, l, v, a1));
    for line in m.simulation().trace.as_ref().expect("trace") {
        println!("{line}");
    }
    println!(
        "{r:?}: {} factorisations, {:.1} ms",
        m.simulation().chol.factorizations - f0,
        t0.elapsed().as_secs_f64() * 1e3
    );
    if r.is_ok() {
        println!("end: F = {:.2} N", m.tendon_force());
    }
}
