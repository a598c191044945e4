//! What the relaxation of Houbolt cut-back attempts changes on a bench scene: the scene
//! run with it (the default) and without (`Muscle::set_pseudo_transient(0.0)`: the
//! cut-back attempts have the continuation alone, as before the relaxation), each
//! against a run on finer fixed steps (the time reference).
//!
//!     cargo run --release --example relaxation_effect -- [PRESET] [gait|step] [--check-step S]
//!
//! (defaults: default gait, check step = the preset's internal step / 4). Prints, per
//! run, the internal cut-backs, the factorisations and the largest force and fascicle
//! differences from the check run (relative to its peak force and longest fascicle).
use myofem::model::{Inputs, ModelConfig, Muscle, OutputSet};
use myofem::params::Fidelity;
use myofem::rom::train::max_rel_err;
use myofem::scenes::gait_inputs;
use myofem::ta::ankle::mtu_length_mm;

struct Run {
    force: Vec<f64>,
    fascicle: Vec<f64>,
    cutbacks: usize,
    factorizations: usize,
}

fn run(cfg: &ModelConfig, relax: bool, n: usize, u: &dyn Fn(f64) -> Inputs) -> Run {
    let mut m = Muscle::new(cfg).expect("model");
    if !relax {
        m.set_pseudo_transient(0.0);
    }
    m.initialize(&u(0.0)).expect("initial equilibrium");
    let mut r = Run {
        force: Vec::new(),
        fascicle: Vec::new(),
        cutbacks: 0,
        factorizations: 0,
    };
    for k in 0..n {
        let t = k as f64 * 0.01;
        m.step(t, 0.01, &u(t)).expect("step");
        let rep = m.last_report();
        r.cutbacks += rep.cutbacks;
        r.factorizations += rep.factorizations;
        let o = m.outputs_selected(OutputSet {
            geometry: true,
            stiffness: false,
        });
        r.force.push(o.tendon_force);
        r.fascicle.push(o.fascicle_superficial_length);
    }
    r
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let preset: Fidelity = args
        .get(1)
        .filter(|s| !s.starts_with("--"))
        .map_or(Fidelity::Default, |s| s.parse().expect("a preset"));
    let scene = args
        .get(2)
        .filter(|s| !s.starts_with("--"))
        .map_or("gait", |s| s.as_str())
        .to_string();
    let cfg = ModelConfig::preset(preset);
    let check = args
        .iter()
        .position(|a| a == "--check-step")
        .map_or(cfg.time.max_step / 4.0, |i| {
            args[i + 1].parse().expect("--check-step: seconds")
        });
    let l_step = mtu_length_mm(10.0) * 1e-3;
    let step_inputs = move |t: f64| Inputs {
        mtu_length: l_step,
        mtu_velocity: 0.0,
        activation: if t > 0.0 { 1.0 } else { 0.0 },
        drives: vec![1.0, 1.0],
    };
    let (n, u): (usize, Box<dyn Fn(f64) -> Inputs>) = match scene.as_str() {
        "gait" => (100, Box::new(gait_inputs)),
        "step" => (30, Box::new(step_inputs)),
        s => panic!("unknown scene {s} (gait or step)"),
    };
    let mut fine = cfg.clone();
    fine.time.max_step = check;
    let reference = run(&fine, true, n, &*u);
    println!(
        "{} {scene}: check run on {:.3} ms steps ({} cut-backs, {} factorisations)",
        preset.name(),
        check * 1e3,
        reference.cutbacks,
        reference.factorizations
    );
    println!(
        "run                    cut-backs  factorisations  force err (% of peak)  fascicle err (%)"
    );
    for (name, relax) in [
        ("relaxed retries (now)", true),
        ("continuation only", false),
    ] {
        let r = run(&cfg, relax, n, &*u);
        println!(
            "{name:<22} {:>9}  {:>14}  {:>21.3}  {:>16.3}",
            r.cutbacks,
            r.factorizations,
            100.0 * max_rel_err(&r.force, &reference.force),
            100.0 * max_rel_err(&r.fascicle, &reference.fascicle)
        );
    }
}
