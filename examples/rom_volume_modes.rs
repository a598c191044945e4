//! How the reduced model's element volume error falls with its basis: for each trained
//! file, on the bench's gait-like cycle (the file's own configuration and steps), the
//! largest element volume error |Θ_e − 1| over all elements of the reduced run's states,
//! the same for the full model's states projected on the file's displacement basis (the
//! basis' own limit, whatever the reduced solve does), the reduced run's force error
//! against the full model on the same steps, and the reduced run's wall time.
//!
//! ```sh
//! cargo run --release --example rom_volume_modes -- rom/fast.rom results/volmodes/fast-30.rom …
//! ```
//!
//! The full model holds |Θ_e − 1| ≤ 1e-3 (`solver.volume_tol`) in every element at
//! convergence; the table says how many modes a reduced one would need to do the same.

use std::time::Instant;

use myofem::model::ModelConfig;
use myofem::rom::train::{best_approximation, gait_trajectory, max_rel_err, run_full, run_rom};
use myofem::rom::TrainedRom;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let files: Vec<String> = std::env::args().skip(1).collect();
    if files.is_empty() {
        return Err("give one or more trained .rom files".into());
    }
    println!(
        "{:<34} {:>5} {:>4} {:>8} {:>12} {:>13} {:>9} {:>8}",
        "file", "k", "kp", "elements", "max|J-1|_rom", "max|J-1|_proj", "F_err_%", "wall_s"
    );
    let traj = gait_trajectory(0.01);
    // The full run of the last configuration seen (files of one mesh share it).
    let mut cached: Option<(String, myofem::rom::train::RunTrace, Vec<_>)> = None;
    for path in &files {
        let trained = TrainedRom::read(std::path::Path::new(path))?;
        let cfg: ModelConfig = serde_json::from_str(&trained.config)?;
        if cached.as_ref().is_none_or(|(c, _, _)| *c != trained.config) {
            let mut snaps = Vec::new();
            let full = run_full(&cfg, &traj, Some(&mut snaps))?;
            cached = Some((trained.config.clone(), full, snaps));
        }
        let (_, full, snaps) = cached.as_ref().expect("cached above");
        let mut rom = trained.rom(&cfg)?;
        let t0 = Instant::now();
        let red = run_rom(&mut rom, &traj)?;
        let wall = t0.elapsed().as_secs_f64();
        if let Some(e) = &red.failure {
            println!("{path:<34} failed: {e}");
            continue;
        }
        let rom_vol = red.volume_error.iter().cloned().fold(0.0, f64::max);
        let pmodes = rom.basis().pressure.clone();
        let proj_vol = snaps
            .iter()
            .skip(1)
            .map(|s| best_approximation(&rom, &pmodes, s).1.max_volume_error)
            .fold(0.0, f64::max);
        println!(
            "{path:<34} {:>5} {:>4} {:>8} {:>12.2e} {:>13.2e} {:>9.3} {:>8.4}",
            rom.basis().k(),
            rom.basis().kp(),
            rom.sampled_elements(),
            rom_vol,
            proj_vol,
            100.0 * max_rel_err(&red.force, &full.force),
            wall
        );
    }
    Ok(())
}
