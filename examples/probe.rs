use myofem::model::{Inputs, ModelConfig, Muscle};
use myofem::ta::ankle::mtu_length_mm;
fn main() {
    let mut cfg = ModelConfig::default();
    if let Some(l) = std::env::args().nth(1) {
        cfg.mesh_level = l.parse().unwrap();
    }
    if let Ok(v) = std::env::var("LOPT") {
        cfg.geometry.l_opt_mm = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("KMIN") {
        cfg.materials.k_min = v.parse().unwrap();
    }
    let t0 = std::time::Instant::now();
    let mut m = Muscle::new(&cfg).unwrap();
    println!("build {:?}", t0.elapsed());
    let drives = vec![1.0; m.compartment_names().len()];
    for th in [-10.0, 0.0, 10.0, 20.0, 30.0] {
        let t0 = std::time::Instant::now();
        let u = Inputs {
            mtu_length: mtu_length_mm(th) * 1e-3,
            mtu_velocity: 0.0,
            activation: 0.0,
            drives: drives.clone(),
        };
        m.initialize(&u).unwrap();
        let o = m.outputs();
        println!("{th:5.1} F={:8.3} Ls={:6.2} Ld={:6.2} ps={:5.2} pd={:5.2} k={:8.1} verr={:.1e} it={} t={:?}", o.tendon_force, o.fascicle_superficial_length*1e3, o.fascicle_deep_length*1e3, o.fascicle_superficial_pennation.to_degrees(), o.fascicle_deep_pennation.to_degrees(), o.tendon_stiffness, o.volume_error, o.iterations, t0.elapsed());
    }
    {
        use myofem::mesh::LineKind;
        let sim = m.simulation();
        let mut rs = vec![];
        let mut fsum = 0.0;
        for (i, l) in sim.sys.mesh.lines.iter().enumerate() {
            if let LineKind::Active { l_opt, area, .. } = l.kind {
                let r = sim.sys.line_length(i, &sim.u) / l_opt;
                rs.push(r);
                fsum += myofem::material::active::force_length(r) * area;
            }
        }
        let mut v: Vec<(f64, [f64; 3])> = vec![];
        for (i, l) in sim.sys.mesh.lines.iter().enumerate() {
            if let LineKind::Active { l_opt, .. } = l.kind {
                let h = &sim.sys.mesh.hexes[l.host];
                let mut c = [0.0; 3];
                for &n in &h.nodes {
                    for k in 0..3 {
                        c[k] += sim.sys.mesh.nodes[n][k] / 8.0;
                    }
                }
                v.push((sim.sys.line_length(i, &sim.u) / l_opt, c));
            }
        }
        v.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
        for (r, c) in v.iter().take(6).chain(v.iter().rev().take(10)) {
            println!("  r {r:.3} at x {:.1} y {:.1} z {:.1}", c[0], c[1], c[2]);
        }
        rs.sort_by(|a, b| a.partial_cmp(b).unwrap());
        println!(
            "r at 30: min {:.3} p10 {:.3} med {:.3} p90 {:.3} max {:.3}; sum f(r) A = {fsum:.1} N",
            rs[0],
            rs[rs.len() / 10],
            rs[rs.len() / 2],
            rs[9 * rs.len() / 10],
            rs[rs.len() - 1]
        );
    }
    for a in [0.2, 0.6, 1.0] {
        let u0 = Inputs {
            mtu_length: mtu_length_mm(30.0) * 1e-3,
            mtu_velocity: 0.0,
            activation: 0.0,
            drives: drives.clone(),
        };
        m.initialize(&u0).unwrap();
        let t0 = std::time::Instant::now();
        let mut t = 0.0;
        let mut it = 0;
        for k in 0..30 {
            let act = (a * (k + 1) as f64 / 10.0).min(a);
            let u = Inputs {
                activation: act,
                ..u0.clone()
            };
            m.step(t, 0.01, &u).unwrap();
            it += m.last_report().iterations;
            if a == 1.0 && std::env::var("VERBOSE").is_ok() {
                let r = m.last_report();
                println!(
                    "  step {k}: it {} fac {} sub {} cut {} vol {} res {:?}",
                    r.iterations,
                    r.factorizations,
                    r.substeps,
                    r.cutbacks,
                    r.volume_updates,
                    r.residuals
                );
            }
            t += 0.01;
        }
        println!(
            "indefinite {} of {}",
            m.simulation().chol.indefinite,
            m.simulation().chol.factorizations
        );
        let o = m.outputs();
        println!(
            "a={a} F={:8.3} Ls={:6.2} Ld={:6.2} ps={:5.2} pd={:5.2} verr={:.1e} it={it} t={:?}",
            o.tendon_force,
            o.fascicle_superficial_length * 1e3,
            o.fascicle_deep_length * 1e3,
            o.fascicle_superficial_pennation.to_degrees(),
            o.fascicle_deep_pennation.to_degrees(),
            o.volume_error,
            t0.elapsed()
        );
    }
}
#[allow(dead_code)]
fn dummy() {}
