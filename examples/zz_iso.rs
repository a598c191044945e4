use myofem::fmi::body::Body;
use myofem::model::{InputRates, Inputs, ModelConfig, OutputSet};
use myofem::params::{Fidelity, ModelOrder};
fn main() {
    let mut cfg = ModelConfig::preset(Fidelity::Fast);
    cfg.order = ModelOrder::Reduced;
    println!("fast: level {} integ {:?} max_step {}", cfg.mesh_level, cfg.time.integrator, cfg.time.max_step);
    let mut m = Body::build(&cfg, Some(std::path::Path::new("."))).unwrap();
    let dr = vec![1.0; m.compartment_names().len()];
    let reps: usize = std::env::args().nth(1).map_or(20, |s| s.parse().unwrap());
    let t0 = std::time::Instant::now();
    let mut tsteps = 0.0;
    for _ in 0..reps {
        m.reset();
        m.initialize(&Inputs::held(324.0, 0.0, &dr)).unwrap();
        let a = std::time::Instant::now();
        for k in 0..60 {
            let t = k as f64 * 0.01;
            let act = (t / 0.1).min(1.0);
            m.step_ramped(t, 0.01, &Inputs::held(324.0, act, &dr), &InputRates::default()).unwrap();
            let _ = m.outputs_selected(OutputSet::default());
        }
        tsteps += a.elapsed().as_secs_f64();
    }
    println!("{:.2} ms per run, steps {:.2} ms", t0.elapsed().as_secs_f64() * 1e3 / reps as f64, tsteps * 1e3 / reps as f64);
}
