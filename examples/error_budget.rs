//! Error budget of the gait-like cycle: time-step error and mesh error separately.
//! Runs the scene at several (level, internal step) pairs and prints the force error of
//! each against the finest-step run on the same level and against a finer level.
//!
//! `cargo run --release --example error_budget -- [levels] [steps_ms]`
//! e.g. `-- 0,1,2 10,5,2.5,1`

use myofem::model::ModelConfig;
use myofem::scenes::{max_rel_err as max_rel, Scene, Trace};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let levels: Vec<u32> = args
        .get(1)
        .map(|s| s.split(',').map(|v| v.parse().expect("level")).collect())
        .unwrap_or(vec![0, 1, 2]);
    let steps: Vec<f64> = args
        .get(2)
        .map(|s| s.split(',').map(|v| v.parse().expect("step ms")).collect())
        .unwrap_or(vec![10.0, 5.0, 2.5, 1.0]);
    let mut runs: Vec<(u32, f64, Trace, f64)> = Vec::new();
    for &l in &levels {
        for &dt in &steps {
            let mut c = ModelConfig {
                mesh_level: l,
                ..ModelConfig::default()
            };
            c.time.max_step = dt * 1e-3;
            c.solver.abs_tol = 1e-6;
            let t0 = std::time::Instant::now();
            let tr = Scene::Gait.run(&c).expect("gait scene");
            let w = t0.elapsed().as_secs_f64();
            eprintln!(
                "level {l} dt {dt} ms: {w:.1} s, {} iterations",
                tr.work.iterations
            );
            runs.push((l, dt, tr, w));
        }
    }
    println!("level  dt_ms   wall_s   F_err(same level, finest dt)   F_err(finest level, same dt)   F_err(finest level, finest dt)");
    let fin_dt = steps.iter().cloned().fold(f64::INFINITY, f64::min);
    let fin_l = *levels.iter().max().unwrap();
    let find = |l: u32, dt: f64| runs.iter().find(|r| r.0 == l && r.1 == dt).unwrap();
    for r in &runs {
        let a = max_rel(&r.2.force, &find(r.0, fin_dt).2.force);
        let b = max_rel(&r.2.force, &find(fin_l, r.1).2.force);
        let c = max_rel(&r.2.force, &find(fin_l, fin_dt).2.force);
        println!(
            "{:>5} {:>6} {:>8.2} {:>30.3e} {:>30.3e} {:>30.3e}",
            r.0, r.1, r.3, a, b, c
        );
    }
}
