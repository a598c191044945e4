use myofem::experiments::isometric;
use myofem::mesh::LineKind;
use myofem::model::{ModelConfig, Muscle};
fn main() {
    let mut cfg = ModelConfig::default();
    if let Ok(v) = std::env::var("LOPT") {
        cfg.geometry.l_opt_mm = v.parse().unwrap();
    }
    let mut m = Muscle::new(&cfg).unwrap();
    let mut w = Default::default();
    let o = isometric(&mut m, 324.0, 1.0, &[1.0, 1.0], &mut w).unwrap();
    let sim = m.simulation();
    let load = sim.static_load();
    let mut tot = 0.0;
    let mut pot = 0.0;
    let mut dead = 0;
    let mut n = 0;
    for (i, l) in sim.sys.mesh.lines.iter().enumerate() {
        if let LineKind::Active { area, l_opt, .. } = l.kind {
            let len = sim.sys.line_length(i, &sim.u);
            let (f, _) = sim.sys.line_force(i, len, &load);
            tot += f;
            n += 1;
            let r0 = load.r0[i].unwrap();
            pot += myofem::material::active::force_length(r0) * area;
            if f < 1e-9 {
                dead += 1;
                if dead < 12 {
                    println!(
                        "dead: r0 {:.3} r {:.3} a {}",
                        r0,
                        len / l_opt,
                        load.activation[i]
                    );
                }
            }
        }
    }
    println!(
        "F = {:.1} N; sum active line forces / 3 = {:.1}; sum f(r0)A/3 = {:.1}; dead {dead}/{n}",
        o.tendon_force,
        tot / 3.0,
        pot / 3.0
    );
}
