//! A trained reduced model (`myofem train-rom`) on the gait-like cycle, repeated: wall time
//! per communication step and the work counters, for profiling the reduced model alone.
//!
//! ```sh
//! cargo run --release --example rom_gait -- results/rom/default.rom [repeats (5)] [--evaluated-predictor]
//! ```
//!
//! `--evaluated-predictor` evaluates every predictor residual instead of taking it from the
//! converged one (`Rom::incremental_predictor` off), for the comparison. `--abs-tol N`
//! sets the reduced solves' residual tolerance (`solver.reduced_abs_tol`, N; default
//! 2e-2), for the sensitivity of the cost and the force to it: the force is then also
//! compared, step by step, with a run at the full model's tolerance (`solver.abs_tol`).

use std::time::Instant;

use myofem::model::ModelConfig;
use myofem::rom::TrainedRom;
use myofem::scenes::gait_inputs;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let evaluated = args.iter().any(|a| a == "--evaluated-predictor");
    args.retain(|a| a != "--evaluated-predictor");
    let mut abs_tol = None;
    if let Some(i) = args.iter().position(|a| a == "--abs-tol") {
        let v: f64 = args
            .get(i + 1)
            .ok_or("--abs-tol needs a value in N")?
            .parse()?;
        abs_tol = Some(v);
        args.drain(i..i + 2);
    }
    let path = args.first().ok_or("usage: rom_gait FILE.rom [repeats]")?;
    let repeats: usize = args.get(1).map_or(Ok(5), |s| s.parse())?;
    let t_read = Instant::now();
    let trained = TrainedRom::read(std::path::Path::new(path))?;
    println!(
        "read and checked the file in {:.2} ms",
        t_read.elapsed().as_secs_f64() * 1e3
    );
    let mut cfg: ModelConfig = serde_json::from_str(&trained.config)?;
    if let Some(t) = abs_tol {
        cfg.solver.reduced_abs_tol = t;
    }
    let h = 0.01;
    // The force trace at the trained tolerance, when another one is asked for.
    let baseline = match abs_tol {
        Some(_) => {
            let mut cfg0: ModelConfig = serde_json::from_str(&trained.config)?;
            cfg0.solver.reduced_abs_tol = cfg0.solver.abs_tol;
            let mut rom = trained.rom(&cfg0)?;
            rom.initialize(&gait_inputs(0.0))?;
            let mut f = Vec::with_capacity(100);
            for k in 0..100 {
                let t = k as f64 * h;
                rom.step(t, h, &gait_inputs(t))?;
                f.push(rom.tendon_force());
            }
            Some((cfg0.solver.abs_tol, f))
        }
        None => None,
    };
    for r in 0..repeats {
        let t_build = Instant::now();
        let mut rom = trained.rom(&cfg)?;
        rom.incremental_predictor = !evaluated;
        let t_init = Instant::now();
        rom.initialize(&gait_inputs(0.0))?;
        let (build_ms, init_ms) = (
            (t_init - t_build).as_secs_f64() * 1e3,
            t_init.elapsed().as_secs_f64() * 1e3,
        );
        let (init_ev, init_tg) = (rom.work.evaluations, rom.work.tangents);
        let (mut step_s, mut out_s, mut fmax, mut dmax) = (0.0, 0.0, 0.0f64, 0.0f64);
        for k in 0..100 {
            let t = k as f64 * h;
            let t0 = Instant::now();
            rom.step(t, h, &gait_inputs(t))?;
            let f = rom.tendon_force();
            let t1 = Instant::now();
            let _ = rom.fascicle_lengths();
            step_s += (t1 - t0).as_secs_f64();
            out_s += t1.elapsed().as_secs_f64();
            fmax = fmax.max(f);
            if let Some((_, f0)) = &baseline {
                dmax = dmax.max((f - f0[k]).abs());
            }
        }
        let w = &rom.work;
        println!(
            "run {}: built in {build_ms:.1} ms, initial equilibrium {init_ms:.1} ms \
             ({init_ev} evaluations, {init_tg} tangents); \
             {:.3} ms per step + {:.3} ms for the fascicle geometry ({:.2}x real time); \
             per internal step {:.2} evaluations, {:.2} tangents, {:.2} iterations; {} cut-backs; \
             max force {fmax:.6} N",
            r + 1,
            step_s * 10.0,
            out_s * 10.0,
            1.0 / (step_s + out_s),
            w.evaluations as f64 / w.steps.max(1) as f64,
            w.tangents as f64 / w.steps.max(1) as f64,
            w.iterations as f64 / w.steps.max(1) as f64,
            w.cutbacks
        );
        if let Some((t0, _)) = &baseline {
            println!("  max |F - F(abs_tol {t0:e} N)| = {dmax:.3e} N over the 100 steps");
        }
    }
    Ok(())
}
