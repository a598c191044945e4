//! A trained reduced model on the gait-like cycle at fixed and error-controlled internal
//! steps, against the converged reference (`reference` preset, the bench's): run time and
//! force / fascicle-length error for each `MAX_STEP_MS[:TOL_MM]`.
//!
//! ```sh
//! cargo run --release --example rom_steps -- rom/default.rom 5 2.5 10:0.03 10:0.1 [--runs 3] [--ref-step-ms 1] [--full] [--csv FILE]
//! ```
//!
//! `--full` also runs the full model of the file's configuration on the same steps and
//! prints its errors against the reference (`full_force_%`, `full_fasc_%`): the reduced
//! model's error split into its full model's and the reduction's (a level-1 full run
//! takes 5–15 s).
//!
//! `--csv FILE` appends one row per case to FILE (its header first if the file is new) in
//! the columns of `myofem bench`'s `bench.csv` that `examples/plot_bench.py` reads, so
//! that the cases of several files can be drawn against the goals in one Pareto plot.
//!
//! `--ref-step-ms` runs the reference on other internal steps than its preset's 2.5 ms
//! (its own time error: the reference against itself on shorter steps).
//!
//! `TOL_MM` sets `time.tolerance` (the local error tolerance of the internal steps, mm;
//! 0 or absent: fixed steps of `MAX_STEP_MS`). The reference trace (about a minute) is
//! kept in `results/rom_steps/reference.json` and read back on later runs; delete it after
//! a change of the full model. Wall times are the median of `--runs` runs (default 3) of
//! the reduced model alone (initial equilibrium included, as the bench's rows); `setup_s`
//! is the part of it spent before the first step (the model built from the file and its
//! initial equilibrium).

use std::time::Instant;

use myofem::model::ModelConfig;
use myofem::params::Fidelity;
use myofem::rom::TrainedRom;
use myofem::scenes::{gait_inputs, max_rel_err, max_rel_err_from, Scene, Trace};

/// The output index of the largest |a − r|.
fn worst_at(a: &[f64], r: &[f64]) -> usize {
    (0..a.len().min(r.len()))
        .max_by(|&i, &j| (a[i] - r[i]).abs().total_cmp(&(a[j] - r[j]).abs()))
        .unwrap_or(0)
}

/// Outputs left out of the `force_%_30ms` column: the first three (10, 20 and 30 ms), the
/// start-up transient of a muscle initialised at rest while the cycle's MTU already moves
/// at its fastest.
const SETTLE: usize = 3;

/// The reference trace on internal steps of `step` s (`None`: the preset's 2.5 ms).
fn reference(step: Option<f64>) -> Result<Trace, Box<dyn std::error::Error>> {
    let dir = std::path::Path::new("results/rom_steps");
    let mut cfg = ModelConfig::preset(Fidelity::Reference);
    let path = match step {
        None => dir.join("reference.json"),
        Some(h) => {
            cfg.time.max_step = h;
            dir.join(format!("reference-{}ms.json", h * 1e3))
        }
    };
    if let Ok(s) = std::fs::read_to_string(&path) {
        eprintln!("reference trace read from {}", path.display());
        return Ok(serde_json::from_str(&s)?);
    }
    eprintln!(
        "reference run (level 2, {} ms, 1e-6 N) on the gait cycle ...",
        cfg.time.max_step * 1e3
    );
    let t0 = Instant::now();
    let tr = Scene::Gait.run(&cfg)?;
    eprintln!("  {:.1} s", t0.elapsed().as_secs_f64());
    std::fs::create_dir_all(dir)?;
    std::fs::write(&path, serde_json::to_string(&tr)?)?;
    Ok(tr)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut runs = 3usize;
    if let Some(i) = args.iter().position(|a| a == "--runs") {
        runs = args.get(i + 1).ok_or("--runs needs a count")?.parse()?;
        args.drain(i..i + 2);
    }
    let mut csv: Option<std::path::PathBuf> = None;
    if let Some(i) = args.iter().position(|a| a == "--csv") {
        csv = Some(args.get(i + 1).ok_or("--csv needs a file")?.into());
        args.drain(i..i + 2);
    }
    let full = if let Some(i) = args.iter().position(|a| a == "--full") {
        args.remove(i);
        true
    } else {
        false
    };
    let mut ref_step = None;
    if let Some(i) = args.iter().position(|a| a == "--ref-step-ms") {
        let ms: f64 = args
            .get(i + 1)
            .ok_or("--ref-step-ms needs a step")?
            .parse()?;
        ref_step = Some(ms * 1e-3);
        args.drain(i..i + 2);
    }
    let path = args
        .first()
        .ok_or("usage: rom_steps FILE.rom [MAX_STEP_MS[:TOL_MM] ...] [--runs N]")?
        .clone();
    let trained = TrainedRom::read(std::path::Path::new(&path))?;
    let base: ModelConfig = serde_json::from_str(&trained.config)?;
    let cases: Vec<(f64, f64)> = if args.len() > 1 {
        args[1..]
            .iter()
            .map(|s| {
                let (h, tol) = s.split_once(':').unwrap_or((s, "0"));
                Ok((h.parse::<f64>()? * 1e-3, tol.parse::<f64>()?))
            })
            .collect::<Result<_, std::num::ParseFloatError>>()?
    } else {
        vec![(base.time.max_step, base.time.tolerance)]
    };
    let r = reference(ref_step)?;
    println!(
        "{path}: trained on {} ms steps ({}); gait cycle 1 s, communication 10 ms; \
         errors against `reference` (level 2, {} ms steps) relative to its peak",
        base.time.max_step * 1e3,
        base.time.integrator,
        ref_step.unwrap_or(Fidelity::Reference.preset().max_step) * 1e3
    );
    print!(
        "{:>12} {:>7} {:>10} {:>9} {:>8} {:>10} {:>9} {:>9} {:>9} {:>9} {:>12}",
        "max_step_ms",
        "tol_mm",
        "wall_s",
        "setup_s",
        "rt_x",
        "int_steps",
        "evals",
        "force_%",
        "fasc_%",
        "worst_ms",
        "force_%_30ms"
    );
    if full {
        print!(" {:>13} {:>12}", "full_force_%", "full_fasc_%");
    }
    println!();
    let h = 0.01;
    for (ms, tol) in cases {
        let mut cfg = base.clone();
        cfg.time.max_step = ms;
        cfg.time.tolerance = tol;
        let mut times = Vec::new();
        let mut setups = Vec::new();
        let mut last = None;
        for _ in 0..runs {
            let t0 = Instant::now();
            let mut rom = trained.rom(&cfg)?;
            rom.initialize(&gait_inputs(0.0))?;
            setups.push(t0.elapsed().as_secs_f64());
            let mut tr = Trace::default();
            for k in 0..100 {
                let t = k as f64 * h;
                rom.step(t, h, &gait_inputs(t))?;
                tr.force.push(rom.tendon_force());
                tr.fascicle.push(rom.fascicle_lengths().0);
            }
            times.push(t0.elapsed().as_secs_f64());
            last = Some((tr, rom.work.steps, rom.work.evaluations));
        }
        times.sort_by(f64::total_cmp);
        setups.sort_by(f64::total_cmp);
        let wall = times[times.len() / 2];
        let setup = setups[setups.len() / 2];
        let (tr, steps, evals) = last.expect("at least one run");
        print!(
            "{:>12.2} {:>7} {:>10.4} {:>9.4} {:>8.2} {:>10} {:>9} {:>9.3} {:>9.3} {:>9.0} {:>12.3}",
            ms * 1e3,
            tol,
            wall,
            setup,
            1.0 / wall,
            steps,
            evals,
            100.0 * max_rel_err(&tr.force, &r.force),
            100.0 * max_rel_err(&tr.fascicle, &r.fascicle),
            1e3 * h * (worst_at(&tr.force, &r.force) + 1) as f64,
            100.0 * max_rel_err_from(&tr.force, &r.force, SETTLE),
        );
        if full {
            let tf = Scene::Gait.run(&cfg)?;
            print!(
                " {:>13.3} {:>12.3}",
                100.0 * max_rel_err(&tf.force, &r.force),
                100.0 * max_rel_err(&tf.fascicle, &r.fascicle)
            );
        }
        println!();
        if let Some(file) = &csv {
            use std::io::Write;
            let new = !file.exists();
            let mut w = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(file)?;
            if new {
                writeln!(
                    w,
                    "scene,setting,mesh_level,solver,integrator,max_step_s,abs_tol_n,wall_median_s,runs,realtime_factor,iterations,factorizations,force_error,fascicle_error"
                )?;
            }
            let name = std::path::Path::new(&path)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let setting = if tol > 0.0 {
                format!("{name} {:.3} ms tol {tol} mm", ms * 1e3)
            } else {
                format!("{name} {:.3} ms", ms * 1e3)
            };
            writeln!(
                w,
                "gait cycle 1 s,{setting},{},rom,{},{ms},{},{wall},{runs},{},,,{},{}",
                cfg.mesh_level,
                cfg.time.integrator,
                cfg.solver.reduced_abs_tol,
                1.0 / wall,
                max_rel_err(&tr.force, &r.force),
                max_rel_err(&tr.fascicle, &r.fascicle),
            )?;
        }
    }
    Ok(())
}
