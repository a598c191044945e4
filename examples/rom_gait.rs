//! A trained reduced model (`myofem train-rom`) on the gait-like cycle, repeated: wall time
//! per communication step and the work counters, for profiling the reduced model alone.
//!
//! ```sh
//! cargo run --release --example rom_gait -- results/rom/default.rom [repeats (5)] [--evaluated-predictor]
//! ```
//!
//! `--evaluated-predictor` evaluates every predictor residual instead of taking it from the
//! converged one (`Rom::incremental_predictor` off), for the comparison.

use std::time::Instant;

use myofem::model::ModelConfig;
use myofem::rom::TrainedRom;
use myofem::scenes::gait_inputs;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let evaluated = args.iter().any(|a| a == "--evaluated-predictor");
    args.retain(|a| a != "--evaluated-predictor");
    let path = args.first().ok_or("usage: rom_gait FILE.rom [repeats]")?;
    let repeats: usize = args.get(1).map_or(Ok(5), |s| s.parse())?;
    let trained = TrainedRom::read(std::path::Path::new(path))?;
    let cfg: ModelConfig = serde_json::from_str(&trained.config)?;
    let h = 0.01;
    for r in 0..repeats {
        let mut rom = trained.rom(&cfg)?;
        rom.incremental_predictor = !evaluated;
        rom.initialize(&gait_inputs(0.0))?;
        let (mut step_s, mut out_s, mut fmax) = (0.0, 0.0, 0.0f64);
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
        }
        let w = &rom.work;
        println!(
            "run {}: {:.3} ms per step + {:.3} ms for the fascicle geometry ({:.2}x real time); \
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
    }
    Ok(())
}
