//! The first step after initialisation on `fast` (quasi-static, 10 ms) with an activation
//! jump 0 → 0.5 while shortening at 0.05 m/s from 300 mm: the full model in one step
//! (with and without its within-step continuation), in 10 and 100 sub-steps, and the
//! shipped reduced model in one step. The rate-dependent fibres make this one step's
//! answer depend on how it is taken (86 N in one step, 113 N in 100): a time-
//! discretisation error of the quasi-static preset, which the reduced model shares.
//!
//!     cargo run --release --example qs_jump_step
use myofem::model::{InputRates, Inputs, ModelConfig, Muscle};
use myofem::params::Fidelity;
use myofem::rom::ReducedMuscle;

fn main() {
    let cfg = ModelConfig::preset(Fidelity::Fast);
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rom");
    let mut u0 = Inputs::held(300.0, 0.0, &[1.0, 1.0]);
    u0.mtu_velocity = 0.0;
    let mut u = Inputs::held(300.0, 0.5, &[1.0, 1.0]);
    u.mtu_velocity = -0.05;
    let none = InputRates::default();
    for (name, cont, beta) in [
        ("full", None, None),
        ("full no continuation", Some(0), Some(0.0)),
    ] {
        let mut m = Muscle::new(&cfg).unwrap();
        if let Some(c) = cont {
            m.set_continuation_stages(c);
        }
        if let Some(b) = beta {
            m.set_pseudo_transient(b);
        }
        m.initialize(&u0).unwrap();
        let r = m.step_ramped(0.0, 0.01, &u, &none);
        println!(
            "{name}: {:?} F = {:.3} N, report {:?}",
            r.err(),
            m.tendon_force(),
            m.last_report()
        );
    }
    for sub in [10usize, 100] {
        let mut m = Muscle::new(&cfg).unwrap();
        m.initialize(&u0).unwrap();
        for k in 0..sub {
            let mut v = u.clone();
            v.mtu_length = 0.300 - 0.05 * 0.01 * k as f64 / sub as f64;
            m.step(0.01 * k as f64 / sub as f64, 0.01 / sub as f64, &v)
                .unwrap();
        }
        println!("full in {sub} sub-steps: F = {:.3} N", m.tendon_force());
    }
    let mut r = ReducedMuscle::from_dir(&cfg, &dir).unwrap();
    r.initialize(&u0).unwrap();
    r.step_ramped(0.0, 0.01, &u, &none).unwrap();
    println!(
        "reduced: F = {:.3} N",
        r.outputs_selected(Default::default()).tendon_force
    );
}
