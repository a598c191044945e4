//! Element volume errors |Θ − 1| of a reduced state lifted to the full mesh: what the full
//! model has to take out when it takes over from the reduced one (`Muscle::project_lifted`).
//!
//! ```sh
//! cargo run --release --example rom_lifted_volume -- [FILE.rom (rom/default-3.3ms.rom)] [STEPS (15)]
//! ```
//!
//! The reduced model of the configuration the file was trained for (for the shipped
//! `default` files, the preset's model on 1/300 s or 5 ms steps) is driven on the shortening of
//! `tests/python/test_reduced_fmu.py` (from 300 mm at −0.05 m/s, activation ramped to 0.5
//! over 50 ms, 10 ms steps) for STEPS steps; 15 ends where the fallback test hands over
//! (292.5 mm, just below the trained 292.6 mm). It prints how many elements exceed the full
//! model's volume tolerance (1e-3) and 1e-2, per tissue, and the worst ones, with Θ from
//! the element kernel's own volume ratio (Gauss-point J weighted by the reference volume).

use std::collections::BTreeMap;
use std::path::Path;

use myofem::model::{InputRates, Inputs, ModelConfig};
use myofem::params::ModelOrder;
use myofem::rom::{ReducedMuscle, TrainedRom};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let file = args
        .first()
        .cloned()
        .unwrap_or_else(|| "rom/default-3.3ms.rom".into());
    let steps: usize = args.get(1).map_or(Ok(15), |s| s.parse())?;
    let trained = TrainedRom::read(Path::new(&file))?;
    // The configuration the file was trained for (the `default` preset's model on the
    // file's internal step).
    let mut cfg: ModelConfig = serde_json::from_str(&trained.config)?;
    cfg.order = ModelOrder::Reduced;
    let mut red = ReducedMuscle::new(&cfg, &trained, &file)?;
    let drives = vec![1.0; red.compartment_names().len()];
    let input = |t: f64| {
        let mut u = Inputs::held(300.0 - 50.0 * t, (10.0 * (t + 0.01)).min(0.5), &drives);
        u.mtu_velocity = -0.05;
        u
    };
    red.initialize(&Inputs::held(300.0, 0.0, &drives))?;
    for k in 0..steps {
        let t = k as f64 * 0.01;
        red.step_ramped(t, 0.01, &input(t), &InputRates::default())?;
        if red.on_full_model() {
            return Err(format!("the full model took over in step {k}: fewer steps").into());
        }
    }
    let x = red.rom().positions();
    let sys = &red.muscle().simulation().sys;
    let mut rows: Vec<(f64, usize, String)> = sys
        .mesh
        .hexes
        .iter()
        .enumerate()
        .map(|(e, h)| {
            let xe: [[f64; 3]; 8] = std::array::from_fn(|a| x[h.nodes[a]]);
            (
                sys.refs[e].volume_ratio(&xe) - 1.0,
                e,
                format!("{:?}", h.tissue),
            )
        })
        .collect();
    rows.sort_by(|a, b| b.0.abs().total_cmp(&a.0.abs()));
    let over = |tol: f64| rows.iter().filter(|r| r.0.abs() > tol).count();
    println!(
        "{file}, after {steps} steps (t = {:.2} s, MTU {:.1} mm): {} of {} elements with \
         |Θ − 1| > 1e-3, {} > 1e-2; largest {:.2e}",
        steps as f64 * 0.01,
        300.0 - 50.0 * steps as f64 * 0.01,
        over(1e-3),
        rows.len(),
        over(1e-2),
        rows.first().map_or(0.0, |r| r.0.abs())
    );
    let mut by: BTreeMap<&str, (usize, usize, f64)> = BTreeMap::new();
    for (d, _, tissue) in &rows {
        let t = by.entry(tissue).or_default();
        t.0 += 1;
        t.1 += usize::from(d.abs() > 1e-3);
        t.2 = t.2.max(d.abs());
    }
    println!(
        "{:<24} {:>8} {:>10} {:>10}",
        "tissue", "elements", "> 1e-3", "largest"
    );
    for (tissue, (n, above, worst)) in &by {
        println!("{tissue:<24} {n:>8} {above:>10} {worst:>10.2e}");
    }
    println!("worst elements:");
    for (d, e, tissue) in rows.iter().take(6) {
        println!("  element {e:>4} ({tissue}): Θ − 1 = {d:+.3e}");
    }
    Ok(())
}
