//! How well the reduced model's a-posteriori indicator, ‖R‖₂ of the full model's residual
//! at the lifted reduced state ([`Rom::full_residual_norm`]), tells a reduced model that
//! is off from one that is not.
//!
//! For the shipped reduced model of a preset and for the same file cut down to the first
//! half and quarter of its displacement basis (POD modes, then supremizers; the same
//! sampling and weights: models that are meant to be worse),
//! on the gait-like cycle and on held-out random trajectories (seeds 2000–2003, 1 s, not
//! the training seeds), against the full model on the same steps: per window of
//! [`INDICATOR_EVERY`] communication steps, the indicator at the window's end and the
//! largest force difference within the window (of the full model's peak over the run).
//!
//! ```sh
//! cargo run --release --example rom_indicator [-- default|fast [MODES,...] [SEEDS]]
//! .venv/bin/python examples/plot_rom_indicator.py docs/rom/indicator.png results/rom_indicator/default.csv results/rom_indicator/fast.csv
//! ```
//!
//! Writes `results/rom_indicator/PRESET.csv` (one row per window) and prints, per model,
//! the largest indicator and the largest window error.

use std::io::Write;

use myofem::model::ModelConfig;
use myofem::params::Fidelity;
use myofem::rom::train::{
    gait_trajectory, random_trajectory, run_full, run_rom, Trajectory, INDICATOR_EVERY,
};
use myofem::rom::{find_trained, TrainedRom};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let preset = args.first().map_or("default", String::as_str);
    let fidelity = match preset {
        "default" => Fidelity::Default,
        "fast" => Fidelity::Fast,
        other => return Err(format!("preset {other}: default or fast").into()),
    };
    let cfg = ModelConfig::preset(fidelity);
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rom");
    let (trained, path) = find_trained(&cfg, &dir)?;
    let k = trained.basis.k();
    let modes: Vec<usize> = match args.get(1) {
        Some(s) => s.split(',').map(str::parse).collect::<Result<_, _>>()?,
        None => vec![k, k / 2, k / 4],
    };
    let seeds: Vec<u64> = match args.get(2) {
        Some(s) => s.split(',').map(str::parse).collect::<Result<_, _>>()?,
        None => vec![2000, 2001, 2002, 2003],
    };
    let h = 0.01;
    let mut trajs: Vec<(String, Trajectory)> = vec![("gait".into(), gait_trajectory(h))];
    for &s in &seeds {
        trajs.push((
            format!("random {s}"),
            random_trajectory("held out", s, 1.0, h, (0.296, 0.330), 2),
        ));
    }
    let out_dir = std::path::Path::new("results/rom_indicator");
    std::fs::create_dir_all(out_dir)?;
    let csv_path = out_dir.join(format!("{preset}.csv"));
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&csv_path)?);
    writeln!(
        csv,
        "modes,trajectory,window_end_s,indicator_n,window_force_err"
    )?;
    println!(
        "{} ({} displacement vectors, POD modes and supremizers, + {} pressure modes; {} \
         sampled elements); windows of {} steps of {} s",
        path,
        k,
        trained.basis.kp(),
        trained.sampling.elements.len(),
        INDICATOR_EVERY,
        h
    );
    println!("vectors  trajectory    max_indicator_N  max_window_err_%  run_err_%");
    for (name, traj) in &trajs {
        let full = run_full(&cfg, traj, None)?;
        if let Some(f) = &full.failure {
            println!("         {name:12}  full model failed: {f}");
            continue;
        }
        let peak = full.force.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for &m in &modes {
            let cut = TrainedRom {
                basis: trained.basis.truncated(m),
                ..trained.clone()
            };
            let mut rom = cut.rom(&cfg)?;
            let red = run_rom(&mut rom, traj)?;
            let n = red.force.len().min(full.force.len());
            let err: Vec<f64> = (0..n)
                .map(|i| (red.force[i] - full.force[i]).abs() / peak)
                .collect();
            let (mut max_ind, mut max_win) = (0.0f64, 0.0f64);
            for (w, &ind) in red.indicator.iter().enumerate() {
                let a = w * INDICATOR_EVERY;
                let b = (a + INDICATOR_EVERY).min(n);
                if a >= b {
                    break;
                }
                let e = err[a..b].iter().fold(0.0f64, |x, &y| x.max(y));
                writeln!(csv, "{m},{name},{:.3},{ind:.6e},{e:.6e}", b as f64 * h)?;
                max_ind = max_ind.max(ind);
                max_win = max_win.max(e);
            }
            let run = err.iter().fold(0.0f64, |x, &y| x.max(y));
            let failed = red
                .failure
                .as_ref()
                .map_or(String::new(), |f| format!("  (failed at step {n}: {f})"));
            println!(
                "{m:7}  {name:12}  {max_ind:15.3e}  {:16.2}  {:9.2}{failed}",
                100.0 * max_win,
                100.0 * run
            );
        }
    }
    csv.flush()?;
    println!("wrote {}", csv_path.display());
    Ok(())
}
