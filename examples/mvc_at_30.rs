//! The MVC at +30° (quasi-static protocol of `myofem convergence`) on one mesh level:
//! tendon force, passive force and the fascicle geometry at rest and at MVC. The cheap
//! check of the finest level when the whole study is too dear:
//! `cargo run --release --example mvc_at_30 -- 3`.
use myofem::convergence::{mvc, quasi_static, study_muscle, Fascicles};
use myofem::model::ModelConfig;
use myofem::ta::ankle::mtu_length_mm;

fn main() {
    let level: u32 = std::env::args()
        .nth(1)
        .map_or(3, |s| s.parse().expect("a mesh level"));
    let cfg = quasi_static(&ModelConfig {
        mesh_level: level,
        ..ModelConfig::default()
    });
    let t0 = std::time::Instant::now();
    let mut m = study_muscle(&cfg).expect("model");
    let (rest, act) = mvc(&mut m, mtu_length_mm(30.0), &[1.0, 1.0]).expect("MVC");
    let (r, a) = (Fascicles::from(&rest), Fascicles::from(&act));
    println!(
        "level {level}: F_MVC +30° = {:.2} N, passive {:.2} N; rest L_sup/L_deep {:.2}/{:.2} mm, \
         MVC {:.2}/{:.2} mm; pennation rest {:.2}/{:.2}°, MVC {:.2}/{:.2}°; {:.0} s",
        act.tendon_force,
        rest.tendon_force,
        r.superficial_length_mm,
        r.deep_length_mm,
        a.superficial_length_mm,
        a.deep_length_mm,
        r.superficial_pennation_deg,
        r.deep_pennation_deg,
        a.superficial_pennation_deg,
        a.deep_pennation_deg,
        t0.elapsed().as_secs_f64()
    );
}
