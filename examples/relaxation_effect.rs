//! What the relaxation of Houbolt cut-back attempts changes on a bench scene: the scene
//! run with it (the default) and without (`Muscle::set_pseudo_transient(0.0)`: the
//! cut-back attempts have the continuation alone, as before the relaxation), each
//! against a run on finer fixed steps (the time reference).
//!
//!     cargo run --release --example relaxation_effect -- [PRESET] [gait|step] [--check-step S]
//!
//! (defaults: default gait, check step = the preset's internal step / 4). Prints, per
//! run, the factorisations (initial equilibrium included) and the largest force and
//! fascicle differences from the check run (relative to its peak force and longest
//! fascicle).
use myofem::model::{ModelConfig, Muscle};
use myofem::params::Fidelity;
use myofem::rom::train::max_rel_err;
use myofem::scenes::{run_trace_with, Scene};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let preset: Fidelity = args
        .get(1)
        .filter(|s| !s.starts_with("--"))
        .map_or(Fidelity::Default, |s| s.parse().expect("a preset"));
    let scene = match args
        .get(2)
        .filter(|s| !s.starts_with("--"))
        .map(String::as_str)
    {
        None | Some("gait") => Scene::Gait,
        Some("step") => Scene::ActivationStep,
        Some(s) => panic!("unknown scene {s} (gait or step)"),
    };
    let cfg = ModelConfig::preset(preset);
    let check = args
        .iter()
        .position(|a| a == "--check-step")
        .map_or(cfg.time.max_step / 4.0, |i| {
            args[i + 1].parse().expect("--check-step: seconds")
        });
    let (n, u) = scene.trace_inputs().expect("a scene driven step by step");
    let run = |cfg: &ModelConfig, relax: bool| {
        let prepare = |m: &mut Muscle| {
            if !relax {
                m.set_pseudo_transient(0.0);
            }
        };
        run_trace_with(cfg, 0.01, n, &*u, &prepare).expect("the scene")
    };
    let mut fine = cfg.clone();
    fine.time.max_step = check;
    let reference = run(&fine, true);
    println!(
        "{} {}: check run on {:.3} ms steps ({} factorisations)",
        preset.name(),
        scene.name(),
        check * 1e3,
        reference.work.factorizations
    );
    println!("run                    factorisations  force err (% of peak)  fascicle err (%)");
    for (name, relax) in [
        ("relaxed retries (now)", true),
        ("continuation only", false),
    ] {
        let r = run(&cfg, relax);
        println!(
            "{name:<22} {:>14}  {:>21.3}  {:>16.3}",
            r.work.factorizations,
            100.0 * max_rel_err(&r.force, &reference.force),
            100.0 * max_rel_err(&r.fascicle, &reference.fascicle)
        );
    }
}
