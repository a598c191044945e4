//! The full model's sensitivity to its internal step on the reduced-model study's
//! held-out random scenes (issue 13): runs them at `--max-step S` (level `--level`) and
//! prints, per scene, the largest difference of the tendon force from the study's cached
//! full-model run at the preset's step (OUT/heldout.bin), relative to the scene's max
//! |F|, and how many steps cut back. With `--rom-steps CSV --model KIND --k K` it also
//! compares that reduced run of a study's per-step CSV (OUT/rom_steps.csv) with the run
//! at S. Writes OUT/full_max_step_S.csv (scene, step, force, sub-steps).
//!
//! ```sh
//! cargo run --release --example full_time_step -- --level 1 --max-step 0.0025 \
//!     --out results/rom1 [--rom-steps results/rom1g/rom_steps.csv --model mixed --k 30]
//! ```

use myofem::model::{ModelConfig, Muscle};
use myofem::rom::train::{random_trajectory, read_cache};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let level: u32 = get("--level").map_or(1, |v| v.parse().expect("--level"));
    let max_step: f64 = get("--max-step").map_or(0.0025, |v| v.parse().expect("--max-step"));
    let out = std::path::PathBuf::from(get("--out").unwrap_or_else(|| "results/rom1".into()));
    let mut cfg = ModelConfig {
        mesh_level: level,
        ..ModelConfig::default()
    };
    let preset_step = cfg.time.max_step;
    cfg.time.max_step = max_step;
    let cached = read_cache(&out.join("heldout.bin")).map(|(_, t)| t);
    // The reduced run to compare, per scene and step.
    let rom: Option<Vec<Vec<f64>>> = get("--rom-steps").map(|path| {
        let text = std::fs::read_to_string(&path).expect("--rom-steps");
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
        let col = |n: &str| head.iter().position(|h| *h == n).expect("column");
        let (cm, ck, cs, cf) = (col("model"), col("k"), col("scene"), col("force"));
        let cv = head.iter().position(|h| *h == "substeps");
        let (model, k) = (
            get("--model").unwrap_or("mixed".into()),
            get("--k").unwrap_or("30".into()),
        );
        let mut per = vec![Vec::new(); 2];
        for l in lines {
            let v: Vec<&str> = l.split(',').collect();
            let own = cv.is_none_or(|c| v[c] == "own");
            if v[cm] == model && v[ck] == k && own {
                let s: usize = v[cs].parse().unwrap();
                if s < 2 {
                    per[s].push(v[cf].parse().unwrap());
                }
            }
        }
        per
    });
    let mut csv = String::from("scene,step,force,substeps\n");
    for s in 0..2u64 {
        let t = random_trajectory(
            &format!("held-out {s}"),
            9000 + s,
            1.0,
            0.01,
            (0.296, 0.330),
            2,
        );
        let mut m = Muscle::new(&cfg).expect("model");
        m.initialize(&t.inputs[0]).expect("initial equilibrium");
        let mut force = Vec::new();
        let nominal = ((0.01 / max_step) * (1.0 - 1e-9)).ceil() as usize;
        let mut cut = 0;
        for (k, u) in t.inputs.iter().enumerate() {
            m.step(k as f64 * 0.01, 0.01, u).expect("full step");
            let ns = m.last_report().substeps;
            cut += usize::from(ns > nominal);
            force.push(m.tendon_force());
            csv.push_str(&format!("{s},{k},{},{ns}\n", force[k]));
        }
        let diff = |a: &[f64], b: &[f64]| {
            let fmax = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            a.iter()
                .zip(b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
                / fmax
        };
        let mut line = format!(
            "held-out {s}: full model at {:.2} ms, {cut} of {} steps cut back",
            max_step * 1e3,
            force.len()
        );
        if let Some(c) = cached.as_ref().and_then(|c| c.get(s as usize)) {
            line.push_str(&format!(
                "; against the full model at {:.2} ms (cached): {:.2} %",
                preset_step * 1e3,
                100.0 * diff(&force, &c.force)
            ));
        }
        if let Some(r) = rom
            .as_ref()
            .map(|r| &r[s as usize])
            .filter(|r| r.len() == force.len())
        {
            line.push_str(&format!(
                "; the reduced run against this one: {:.2} %",
                100.0 * diff(r, &force)
            ));
        }
        println!("{line}");
    }
    let path = out.join(format!("full_max_step_{max_step}.csv"));
    std::fs::write(&path, csv).expect("csv");
    println!("wrote {}", path.display());
}
