//! The held-out random trajectories of `rom_heldout` against a time-converged reference:
//! the full `default` model (its mesh, level 1) on fixed internal steps of `--ref-step`
//! (default 0.5 ms), checked against half that step (`--check-step`). Every run, full and
//! reduced, fixed and error-controlled, is then compared with that reference, which splits
//! a reduced-against-full difference into the two models' time errors and the reduced
//! model's own (space) error: the reduced model on the reference's steps against the
//! reference.
//!
//!     cargo run --release --example heldout_reference -- [SEEDS] [--ref-step H]
//!         [--check-step H2] [--damping B] [--rom-dir DIR] [--csv FILE]
//!
//! `--damping` sets `materials.fibre_damping` on every run; the reduced runs need a
//! reduced model trained for that configuration in `--rom-dir` (default: the shipped
//! ones, `rom/`) and are left out without one.
//! SEEDS e.g. 2001,2002 (default 2000–2003). `--csv` writes every run's force per
//! communication step (for `examples/plot_heldout_reference.py`). Errors: the largest
//! force difference over the trajectory relative to the reference's peak, and the same
//! from 30 ms after the last activation jump on (`away`).

use myofem::model::ModelConfig;
use myofem::params::Fidelity;
use myofem::rom::find_trained;
use myofem::rom::train::{
    max_rel_err, max_rel_err_away_from_jumps, random_trajectory, run_full, run_rom, RunTrace,
};
use std::io::Write;

#[path = "common/heldout_args.rs"]
mod heldout_args;

/// A run: label, internal step (s), local error tolerance (mm), reduced or full.
struct Run {
    label: String,
    max_step: f64,
    tol: f64,
    reduced: bool,
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let opt = |name: &str| heldout_args::option(&args, name);
    let seeds = heldout_args::seeds(&args);
    let h_ref: f64 = opt("--ref-step").map_or(5e-4, |s| s.parse().expect("--ref-step: s"));
    let h_check: Option<f64> = opt("--check-step").map(|s| s.parse().expect("--check-step: s"));
    let csv_path = opt("--csv");
    let mut base = ModelConfig::preset(Fidelity::Default);
    if let Some(b) = opt("--damping") {
        base.materials.fibre_damping = b.parse().expect("--damping: beta");
    }
    let h_nominal = base.time.max_step;
    let mut runs = vec![
        Run {
            label: format!("full, fixed {:.1} ms", h_nominal * 1e3),
            max_step: h_nominal,
            tol: 0.0,
            reduced: false,
        },
        Run {
            label: "full, 0.03 mm".into(),
            max_step: h_nominal,
            tol: 0.03,
            reduced: false,
        },
        Run {
            label: format!("reduced, fixed {:.1} ms", h_nominal * 1e3),
            max_step: h_nominal,
            tol: 0.0,
            reduced: true,
        },
        Run {
            label: "reduced, 0.03 mm".into(),
            max_step: h_nominal,
            tol: 0.03,
            reduced: true,
        },
        Run {
            label: format!("reduced, fixed {:.2} ms", h_ref * 1e3),
            max_step: h_ref,
            tol: 0.0,
            reduced: true,
        },
    ];
    if let Some(h) = h_check {
        runs.insert(
            0,
            Run {
                label: format!("full, fixed {:.3} ms", h * 1e3),
                max_step: h,
                tol: 0.0,
                reduced: false,
            },
        );
    }
    let dir = opt("--rom-dir").map_or_else(
        || std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rom"),
        std::path::PathBuf::from,
    );
    let mut csv = csv_path.as_ref().map(|p| {
        let mut f = std::fs::File::create(p).expect("--csv: a writable file");
        writeln!(f, "seed,run,k,t_s,activation,force_n").expect("write");
        f
    });
    println!(
        "reference: full `default` model, fixed {:.2} ms internal steps; errors of the force \
         relative to the reference's peak (%)",
        h_ref * 1e3
    );
    println!(
        "{:>5}  {:<24} {:>8} {:>8} {:>8}",
        "seed", "run", "F_err", "away", "wall_s"
    );
    // The worst case of every run over the seeds (None: it never ran).
    let mut worst: Vec<Option<(f64, f64)>> = vec![None; runs.len()];
    for &seed in &seeds {
        let tr = random_trajectory("held out", seed, 1.0, 0.01, (0.296, 0.330), 2);
        let mut cfg = base.clone();
        cfg.time.max_step = h_ref;
        cfg.time.tolerance = 0.0;
        let reference = run_full(&cfg, &tr, None).expect("reference run");
        if let Some(e) = &reference.failure {
            println!("{seed:>5}  reference failed: {e}");
            continue;
        }
        println!(
            "{seed:>5}  {:<24} {:>8} {:>8} {:>8.1}",
            format!("reference {:.2} ms", h_ref * 1e3),
            "-",
            "-",
            reference.step_wall_s
        );
        let mut write = |label: &str, t: &RunTrace| {
            if let Some(f) = csv.as_mut() {
                for (k, v) in t.force.iter().enumerate() {
                    writeln!(
                        f,
                        "{seed},\"{label}\",{k},{:.3},{},{v}",
                        k as f64 * tr.h,
                        tr.inputs[k].activation
                    )
                    .expect("write");
                }
            }
        };
        write(&format!("reference {:.2} ms", h_ref * 1e3), &reference);
        for (i, run) in runs.iter().enumerate() {
            let mut cfg = base.clone();
            cfg.time.max_step = run.max_step;
            cfg.time.tolerance = run.tol;
            let out = if run.reduced {
                let Ok((trained, _)) = find_trained(&cfg, &dir) else {
                    println!(
                        "{seed:>5}  {:<24} no reduced model trained for this configuration",
                        run.label
                    );
                    continue;
                };
                let mut rom = trained.rom(&cfg).expect("reduced model");
                run_rom(&mut rom, &tr)
            } else {
                run_full(&cfg, &tr, None)
            };
            let out = match out {
                Ok(o) if o.failure.is_none() => o,
                Ok(o) => {
                    println!("{seed:>5}  {:<24} failed: {:?}", run.label, o.failure);
                    continue;
                }
                Err(e) => {
                    println!("{seed:>5}  {:<24} failed: {e}", run.label);
                    continue;
                }
            };
            let fe = max_rel_err(&out.force, &reference.force);
            let away = max_rel_err_away_from_jumps(&out.force, &reference.force, &tr, 3);
            let w = worst[i].get_or_insert((0.0, 0.0));
            w.0 = w.0.max(fe);
            w.1 = w.1.max(away);
            println!(
                "{seed:>5}  {:<24} {:>8.3} {:>8.3} {:>8.1}",
                run.label,
                100.0 * fe,
                100.0 * away,
                out.step_wall_s
            );
            write(&run.label, &out);
        }
    }
    for (run, w) in runs.iter().zip(&worst) {
        match w {
            Some(w) => println!(
                "worst  {:<24} {:>8.3} {:>8.3}",
                run.label,
                100.0 * w.0,
                100.0 * w.1
            ),
            None => println!("worst  {:<24} {:>8} {:>8}", run.label, "-", "-"),
        }
    }
}
