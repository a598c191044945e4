//! The shipped `default` reduced model (`rom/default.rom`) on held-out random trajectories
//! (seeds 2000–2003, 1 s, not the training seeds 1000–1003), against its full model with
//! the same time settings: on fixed 5 ms steps and on error-controlled steps
//! (`time.tolerance` 0.03 mm). Worst case over the trajectories of the largest force
//! difference relative to the full model's peak, and of the fascicle length; and the
//! force difference away from activation jumps (steps at least 30 ms after a change of
//! activation by more than 0.05 within one 10 ms step), where the largest ones sit.
//!
//!     cargo run --release --example rom_heldout [-- SEEDS]   # e.g. 2000,2001
//!     cargo run --release --example rom_heldout -- SEEDS FILE.rom   # another trained model
//!
//! With a file, its own trained configuration (mesh, integrator, internal step) is the
//! one run, for the full model too, and only on fixed steps.

use myofem::model::ModelConfig;
use myofem::params::Fidelity;
use myofem::rom::train::{
    max_rel_err, max_rel_err_away_from_jumps, random_trajectory, run_full, run_rom,
};
use myofem::rom::{find_trained, TrainedRom};

fn main() {
    let file = std::env::args().nth(2);
    let seeds: Vec<u64> = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "2000,2001,2002,2003".into())
        .split(',')
        .map(|s| s.parse().expect("seed"))
        .collect();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rom");
    println!("tol_mm  seed  F_err_%  L_err_%  F_err_away_%  full_s  reduced_s");
    let tolerances: &[f64] = if file.is_some() { &[0.0] } else { &[0.0, 0.03] };
    for &tol in tolerances {
        let (trained, cfg) = match &file {
            Some(f) => {
                let t = TrainedRom::read(std::path::Path::new(f)).expect("trained file");
                let cfg: ModelConfig =
                    serde_json::from_str(&t.config).expect("the file's configuration");
                (t, cfg)
            }
            None => {
                let mut cfg = ModelConfig::preset(Fidelity::Default);
                cfg.time.tolerance = tol;
                let (t, _) = find_trained(&cfg, &dir).expect("shipped reduced model");
                (t, cfg)
            }
        };
        let (mut worst_f, mut worst_l, mut worst_away) = (0.0f64, 0.0f64, 0.0f64);
        for &seed in &seeds {
            let tr = random_trajectory("held out", seed, 1.0, 0.01, (0.296, 0.330), 2);
            let full = run_full(&cfg, &tr, None).expect("full run");
            let mut rom = trained.rom(&cfg).expect("reduced model");
            let red = run_rom(&mut rom, &tr).expect("reduced run");
            if full.failure.is_some() || red.failure.is_some() {
                println!(
                    "{tol:6}  {seed}  failed: {:?} {:?}",
                    full.failure, red.failure
                );
                continue;
            }
            let fe = max_rel_err(&red.force, &full.force);
            let le = max_rel_err(&red.fascicle_sup, &full.fascicle_sup);
            // Steps at least 3 steps after the last activation jump.
            let away = max_rel_err_away_from_jumps(&red.force, &full.force, &tr, 3);
            worst_f = worst_f.max(fe);
            worst_l = worst_l.max(le);
            worst_away = worst_away.max(away);
            println!(
                "{tol:6}  {seed}  {:7.3}  {:7.3}  {:12.3}  {:6.1}  {:9.2}",
                100.0 * fe,
                100.0 * le,
                100.0 * away,
                full.step_wall_s,
                red.step_wall_s
            );
        }
        println!(
            "{tol:6}  worst {:7.3}  {:7.3}  {:12.3}",
            100.0 * worst_f,
            100.0 * worst_l,
            100.0 * worst_away
        );
    }
}
