//! The quasi-static local error tolerance (`time.tolerance` on `fast`'s quasi-static
//! steps) against the time error it leaves, on the held-out random trajectories of
//! `rom_heldout` (seeds 2000–2003 by default), not on the bench's scenes.
//!
//! For each seed the reference is the full `fast` model (its mesh and integrator) on
//! fixed internal steps of `--ref-step` (default 0.5 ms), checked against half that step;
//! every run is then compared with it: the full model on the preset's fixed steps and at
//! each tolerance, and the shipped reduced `fast` model at the same settings. The error
//! is the time error of the setting alone (the mesh is the reference's), the largest
//! tendon-force difference over the trajectory relative to the reference's peak; `steps`
//! and `factor` are the internal steps and factorisations (reduced: tangents) per
//! trajectory, `wall_s` the stepping's wall time.
//!
//! ```sh
//! cargo run --release --example qs_tolerance -- [SEEDS] [--tols 0.5,0.4,0.3,0.2,0.1]
//!     [--ref-step H]
//! ```

use std::time::Instant;

use myofem::model::{ModelConfig, Muscle};
use myofem::params::Fidelity;
use myofem::rom::find_trained;
use myofem::rom::train::{max_rel_err, random_trajectory, Trajectory};

#[path = "common/heldout_args.rs"]
mod heldout_args;

/// One run's outcome: force per communication step, internal steps, factorisations and
/// the stepping's wall time.
struct Outcome {
    force: Vec<f64>,
    steps: usize,
    factorizations: usize,
    wall_s: f64,
}

fn full(cfg: &ModelConfig, tr: &Trajectory) -> Result<Outcome, String> {
    let mut m = Muscle::new(cfg).map_err(|e| e.to_string())?;
    m.initialize(&tr.inputs[0]).map_err(|e| e.to_string())?;
    let (mut steps, mut factorizations) = (0, 0);
    let mut force = Vec::with_capacity(tr.inputs.len());
    let t0 = Instant::now();
    for (k, u) in tr.inputs.iter().enumerate() {
        m.step(k as f64 * tr.h, tr.h, u)
            .map_err(|e| format!("step {k}: {e}"))?;
        let r = m.last_report();
        steps += r.substeps;
        factorizations += r.factorizations;
        force.push(m.tendon_force());
    }
    Ok(Outcome {
        force,
        steps,
        factorizations,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

fn reduced(cfg: &ModelConfig, tr: &Trajectory) -> Result<Outcome, String> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rom");
    let (trained, _) = find_trained(cfg, &dir).map_err(|e| e.to_string())?;
    let mut rom = trained.rom(cfg).map_err(|e| e.to_string())?;
    rom.initialize(&tr.inputs[0]).map_err(|e| e.to_string())?;
    rom.work = Default::default();
    let mut force = Vec::with_capacity(tr.inputs.len());
    let t0 = Instant::now();
    for (k, u) in tr.inputs.iter().enumerate() {
        rom.step(k as f64 * tr.h, tr.h, u)
            .map_err(|e| format!("step {k}: {e}"))?;
        force.push(rom.tendon_force());
    }
    Ok(Outcome {
        force,
        steps: rom.work.steps,
        factorizations: rom.work.tangents,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let opt = |name: &str| heldout_args::option(&args, name);
    let seeds = heldout_args::seeds(&args);
    let tols: Vec<f64> = opt("--tols")
        .unwrap_or_else(|| "0.5,0.4,0.3,0.2,0.1".into())
        .split(',')
        .map(|s| s.parse().expect("--tols: mm"))
        .collect();
    let h_ref: f64 = opt("--ref-step").map_or(5e-4, |s| s.parse().expect("--ref-step: s"));
    let base = ModelConfig::preset(Fidelity::Fast);
    let with = |h: f64, tol: f64| {
        let mut c = base.clone();
        c.time.max_step = h;
        c.time.tolerance = tol;
        c
    };
    // (label, configuration, reduced)
    let mut runs: Vec<(String, ModelConfig, bool)> = Vec::new();
    for reduced in [false, true] {
        let who = if reduced { "reduced" } else { "full" };
        runs.push((
            format!("{who}, fixed {:.0} ms", base.time.max_step * 1e3),
            with(base.time.max_step, 0.0),
            reduced,
        ));
        for &tol in &tols {
            runs.push((
                format!("{who}, {tol} mm"),
                with(base.time.max_step, tol),
                reduced,
            ));
        }
    }
    println!(
        "reference: full `fast` model, fixed {:.2} ms internal steps (checked against {:.3} ms); \
         force error relative to the reference's peak (%)",
        h_ref * 1e3,
        h_ref * 0.5e3
    );
    println!(
        "{:>5}  {:<22} {:>8} {:>7} {:>7} {:>8}",
        "seed", "run", "F_err_%", "steps", "factor", "wall_s"
    );
    // Per run: worst error, total steps, total factorisations, total wall time.
    let mut sums: Vec<Option<(f64, usize, usize, f64)>> = vec![Some((0.0, 0, 0, 0.0)); runs.len()];
    for &seed in &seeds {
        let tr = random_trajectory("held out", seed, 1.0, 0.01, (0.296, 0.330), 2);
        let reference = full(&with(h_ref, 0.0), &tr).expect("reference run");
        let check = full(&with(0.5 * h_ref, 0.0), &tr).expect("check run");
        println!(
            "{seed:>5}  {:<22} {:>8.3} {:>7} {:>7} {:>8.2}",
            format!("check {:.3} ms", h_ref * 0.5e3),
            100.0 * max_rel_err(&check.force, &reference.force),
            check.steps,
            check.factorizations,
            check.wall_s
        );
        for (i, (label, cfg, red)) in runs.iter().enumerate() {
            let r = if *red {
                reduced(cfg, &tr)
            } else {
                full(cfg, &tr)
            };
            match r {
                Ok(o) => {
                    let e = 100.0 * max_rel_err(&o.force, &reference.force);
                    println!(
                        "{seed:>5}  {label:<22} {e:>8.3} {:>7} {:>7} {:>8.3}",
                        o.steps, o.factorizations, o.wall_s
                    );
                    if let Some(s) = sums[i].as_mut() {
                        s.0 = s.0.max(e);
                        s.1 += o.steps;
                        s.2 += o.factorizations;
                        s.3 += o.wall_s;
                    }
                }
                Err(e) => {
                    println!("{seed:>5}  {label:<22} failed: {e}");
                    sums[i] = None;
                }
            }
        }
    }
    println!(
        "\nover the {} seeds (worst error; steps, factorisations and wall time summed)",
        seeds.len()
    );
    println!(
        "{:<22} {:>8} {:>7} {:>7} {:>8}",
        "run", "worst_%", "steps", "factor", "wall_s"
    );
    for ((label, _, _), s) in runs.iter().zip(&sums) {
        match s {
            Some((e, st, f, w)) => {
                println!("{label:<22} {e:>8.3} {st:>7} {f:>7} {w:>8.3}")
            }
            None => println!("{label:<22} failed on some seed"),
        }
    }
}
