use myofem::model::{ModelConfig, Muscle};
use std::time::Instant;
fn main() {
    for level in [1u32, 3] {
        let mut cfg = ModelConfig::default();
        cfg.mesh_level = level;
        let m = Muscle::new(&cfg).unwrap();
        let sim = m.simulation();
        let mut sys_u = sim.u.clone();
        for v in sys_u.iter_mut() {
            *v += 0.0;
        }
        drop(m);
        let mut m = Muscle::new(&cfg).unwrap();
        let ne = m.simulation().sys.mesh.hexes.len();
        let nf = m.simulation().sys.n_free();
        let sim = m.simulation_mut();
        let load = sim.static_load();
        let mut r = vec![0.0; nf];
        let n = 20;
        let t = Instant::now();
        for _ in 0..n {
            sim.sys.evaluate(&sys_u, &load, &mut r, true, None).unwrap();
        }
        let ta = t.elapsed().as_secs_f64() / n as f64;
        let t = Instant::now();
        for _ in 0..n {
            sim.sys
                .evaluate(&sys_u, &load, &mut r, false, None)
                .unwrap();
        }
        let tr = t.elapsed().as_secs_f64() / n as f64;
        let t = Instant::now();
        for _ in 0..n {
            sim.chol.factorize(&sim.sys.values).unwrap();
        }
        let tf = t.elapsed().as_secs_f64() / n as f64;
        let t = Instant::now();
        for _ in 0..n {
            let mut b = r.clone();
            sim.chol.solve(&mut b);
        }
        let ts = t.elapsed().as_secs_f64() / n as f64;
        println!("level {level}: {ne} hex, {nf} dofs, nnz {} L {}: assemble K {:.2} ms, residual {:.2} ms, factor {:.2} ms, solve {:.3} ms", sim.sys.pattern.nnz(), sim.chol.factor_nnz(), ta*1e3, tr*1e3, tf*1e3, ts*1e3);
    }
}
