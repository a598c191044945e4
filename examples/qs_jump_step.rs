//! An activation jump 0 → 0.5 at the first step after initialisation, while the MTU
//! shortens at 0.05 m/s from 300 mm, on the shipped reduced models against their full
//! models (10 ms steps): the force of each step and the gap as a share of the full
//! model's peak. Then, on `fast` (quasi-static, 10 ms), the full model's first step taken
//! in one step with and without its within-step continuation and in 10 and 100
//! sub-steps: the rate-dependent fibres make that one step's answer depend on how it is
//! taken, a time-discretisation error of the preset that the reduced model shares. And
//! `default` on 0.5 and 0.25 ms steps (full and reduced): the time-converged answer.
//!
//!     cargo run --release --example qs_jump_step

use myofem::model::{InputRates, Inputs, ModelConfig, Muscle, OutputSet};
use myofem::params::Fidelity;
use myofem::rom::ReducedMuscle;

fn inputs(k: usize) -> Inputs {
    let t = 0.01 * k as f64;
    let mut u = Inputs::held(300.0 - 50.0 * t, 0.5, &[1.0, 1.0]);
    u.mtu_velocity = -0.05;
    u
}

fn main() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rom");
    let start = Inputs::held(300.0, 0.0, &[1.0, 1.0]);
    let none = InputRates::default();
    // The presets (fixed steps), and `default` with error-controlled steps of 0.03 mm.
    let mut controlled = ModelConfig::preset(Fidelity::Default);
    controlled.time.tolerance = 0.03;
    let cases = [
        ("fast".to_string(), ModelConfig::preset(Fidelity::Fast)),
        (
            "default".to_string(),
            ModelConfig::preset(Fidelity::Default),
        ),
        ("default, time.tolerance 0.03 mm".to_string(), controlled),
    ];
    for (f, cfg) in cases {
        let mut full = Muscle::new(&cfg).expect("full model");
        let mut red = ReducedMuscle::from_dir(&cfg, &dir).expect("shipped reduced model");
        full.initialize(&start).expect("full initial equilibrium");
        red.initialize(&start).expect("reduced initial equilibrium");
        let mut rows = Vec::new();
        for k in 0..8 {
            let u = inputs(k);
            full.step_ramped(0.01 * k as f64, 0.01, &u, &none)
                .expect("full step");
            red.step_ramped(0.01 * k as f64, 0.01, &u, &none)
                .expect("reduced step");
            rows.push((
                full.tendon_force(),
                red.outputs_selected(OutputSet::default()).tendon_force,
            ));
        }
        let peak = rows.iter().fold(0.0f64, |m, r| m.max(r.0.abs()));
        println!("{f}: step, full F (N), reduced F (N), gap (% of peak)");
        for (k, (a, b)) in rows.iter().enumerate() {
            println!(
                "  {:>2}  {a:9.3}  {b:9.3}  {:7.3}",
                k + 1,
                100.0 * (b - a).abs() / peak
            );
        }
    }
    // The time-converged answer of the default preset's jump: the full model on 0.5 ms
    // and 0.25 ms internal steps.
    for dt in [0.0005, 0.00025] {
        let mut cfg = ModelConfig::preset(Fidelity::Default);
        cfg.time.max_step = dt;
        let mut m = Muscle::new(&cfg).expect("full model");
        m.initialize(&start).expect("initial equilibrium");
        let f: Vec<String> = (0..4)
            .map(|k| {
                m.step(0.01 * k as f64, 0.01, &inputs(k)).expect("step");
                format!("{:.3}", m.tendon_force())
            })
            .collect();
        println!(
            "default, full model on {} ms steps, steps 1-4: {}",
            dt * 1e3,
            f.join(", ")
        );
        let mut r = ReducedMuscle::from_dir(&cfg, &dir).expect("shipped reduced model");
        r.initialize(&start).expect("reduced initial equilibrium");
        let f: Vec<String> = (0..4)
            .map(|k| {
                r.step_ramped(0.01 * k as f64, 0.01, &inputs(k), &none)
                    .expect("reduced step");
                format!(
                    "{:.3}",
                    r.outputs_selected(OutputSet::default()).tendon_force
                )
            })
            .collect();
        println!(
            "default, reduced model on {} ms steps, steps 1-4: {}",
            dt * 1e3,
            f.join(", ")
        );
    }
    let cfg = ModelConfig::preset(Fidelity::Fast);
    println!("fast, the first step of the full model:");
    for (name, continuation) in [("one step", true), ("one step, no continuation", false)] {
        let mut m = Muscle::new(&cfg).expect("full model");
        if !continuation {
            m.set_continuation_stages(0);
            m.set_pseudo_transient(0.0);
        }
        m.initialize(&start).expect("initial equilibrium");
        m.step(0.0, 0.01, &inputs(0)).expect("step");
        println!("  {name}: {:.3} N", m.tendon_force());
    }
    for sub in [10usize, 100] {
        let mut m = Muscle::new(&cfg).expect("full model");
        m.initialize(&start).expect("initial equilibrium");
        for k in 0..sub {
            let mut u = inputs(0);
            u.mtu_length -= 0.05 * 0.01 * k as f64 / sub as f64;
            m.step(0.01 * k as f64 / sub as f64, 0.01 / sub as f64, &u)
                .expect("sub-step");
        }
        println!("  in {sub} sub-steps: {:.3} N", m.tendon_force());
    }
}
