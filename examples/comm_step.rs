//! Communication-step dependence of the gait cycle, split into its two causes: the
//! importer's sampling of the inputs, and the internal time step.
//!
//! `cargo run --release --example comm_step -- [PRESET[-reduced]] [MAX_STEP_MS[:TOL_MM] ...]
//!     [--damping B] [--resources DIR]`
//!
//! `PRESET-reduced` (e.g. `default-reduced`) runs the reduced-order model shipped in
//! `rom/` (`model.order = reduced`) instead of the full model. `--damping` sets
//! `materials.fibre_damping`; `--resources` a folder whose `rom/` holds the reduced model
//! trained for that configuration (default: this repository, whose `rom/` is shipped).
//!
//! `TOL_MM` sets `time.tolerance` (the local error tolerance of the internal steps, mm;
//! 0 or absent: fixed steps of at most `MAX_STEP_MS`).
//!
//! For each internal step it runs the gait-like cycle (1 s) three ways and compares the
//! tendon force on the 10 ms grid:
//! - `10 ms`: communication every 10 ms, inputs sampled there (activation held, the tendon
//!   end moved at the sampled velocity);
//! - `1 ms, same signal`: communication every 1 ms with exactly the 10 ms run's input signal
//!   (the activation of the last 10 ms sample, the length on its ramp): any difference is
//!   the internal stepping;
//! - `1 ms, resampled`: communication every 1 ms with the inputs sampled every 1 ms: the
//!   difference adds the importer's input sampling.
//!
//! Errors are the largest difference over the cycle relative to the peak force.

use myofem::fmi::body::Body;
use myofem::model::{InputRates, Inputs, ModelConfig, OutputSet};
use myofem::params::{Fidelity, ModelOrder};
use myofem::scenes::gait_inputs;

fn run(
    cfg: &ModelConfig,
    root: &std::path::Path,
    h: f64,
    n: usize,
    u: &dyn Fn(f64) -> Inputs,
) -> (Vec<f64>, f64, u64) {
    let mut m = Body::build(cfg, Some(root)).expect("model");
    m.initialize(&u(0.0)).expect("initial equilibrium");
    let mut f = Vec::with_capacity(n);
    let mut facts = 0u64;
    let mut counts = [0usize; 3];
    let t0 = std::time::Instant::now();
    for k in 0..n {
        let t = k as f64 * h;
        m.step_ramped(t, h, &u(t), &InputRates::default())
            .expect("step");
        if let Some(n) = m.take_notice() {
            eprintln!("  {n}");
        }
        if let Body::Full(full) = &m {
            let r = full.last_report();
            counts[0] += r.substeps;
            counts[1] += r.rejected;
            counts[2] += r.cutbacks;
        }
        if let Body::Reduced(red) = &m {
            let w = &red.rom().work;
            counts = [w.steps, w.rejected, w.cutbacks];
        }
        let o = m.outputs_selected(OutputSet::default());
        facts += o.factorizations;
        f.push(o.tendon_force);
    }
    if std::env::var_os("COMM_STEP_COUNTS").is_some() {
        eprintln!(
            "  h = {h} s: {} internal steps, {} rejected, {} cut-backs, {facts} factorisations \
             (the reduced model's: since its initialisation)",
            counts[0], counts[1], counts[2]
        );
    }
    (f, t0.elapsed().as_secs_f64(), facts)
}

fn main() {
    let mut a: Vec<String> = std::env::args().skip(1).collect();
    let mut take = |name: &str| {
        a.iter().position(|x| x == name).map(|i| {
            let v = a
                .get(i + 1)
                .unwrap_or_else(|| panic!("{name}: a value"))
                .clone();
            a.drain(i..i + 2);
            v
        })
    };
    let damping: Option<f64> = take("--damping").map(|v| v.parse().expect("--damping: beta"));
    let root = take("--resources").map_or_else(
        || std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")),
        std::path::PathBuf::from,
    );
    let preset = a.first().map(|s| s.as_str()).unwrap_or("default");
    let (name, reduced) = match preset.strip_suffix("-reduced") {
        Some(p) => (p, true),
        None => (preset, false),
    };
    let fid: Fidelity = name.parse().expect("preset: fast, default or reference");
    let mut base = ModelConfig::preset(fid);
    if reduced {
        base.order = ModelOrder::Reduced;
    }
    if let Some(b) = damping {
        base.materials.fibre_damping = b;
    }
    let steps: Vec<(f64, f64)> = if a.len() > 1 {
        a[1..]
            .iter()
            .map(|s| {
                let (h, tol) = s.split_once(':').unwrap_or((s, "0"));
                (
                    h.parse::<f64>().expect("max step (ms)") * 1e-3,
                    tol.parse::<f64>().expect("tolerance (mm)"),
                )
            })
            .collect()
    } else {
        vec![(base.time.max_step, base.time.tolerance)]
    };
    let held = |t: f64| {
        let k = (t / 0.01 + 1e-9).floor();
        let tk = k * 0.01;
        let mut u = gait_inputs(tk);
        u.mtu_length += u.mtu_velocity * (t - tk);
        u
    };
    println!(
        "preset {preset}: gait cycle 1 s, tendon force; differences relative to the peak force{}",
        damping.map_or(String::new(), |b| format!("; fibre damping {b}"))
    );
    println!(
        "{:>12} {:>9} {:>10} {:>10} {:>8} {:>16} {:>12} {:>16} {:>10}",
        "max_step_ms",
        "tol_mm",
        "peak_N",
        "wall10_s",
        "facts10",
        "1ms_same_signal",
        "from_30ms",
        "1ms_resampled",
        "wall1_s"
    );
    for &(ms, tol) in &steps {
        let mut cfg = base.clone();
        cfg.time.max_step = ms;
        cfg.time.tolerance = tol;
        let (f10, w10, n10) = run(&cfg, &root, 0.01, 100, &gait_inputs);
        let (f1s, w1, _) = run(&cfg, &root, 0.001, 1000, &held);
        let (f1r, _, _) = run(&cfg, &root, 0.001, 1000, &gait_inputs);
        let peak = f10.iter().cloned().fold(0.0, f64::max);
        // From output `from` on; `from_30ms` leaves out the first three outputs, the
        // start-up transient of a muscle initialised at rest while the MTU already moves.
        let d_from = |g: &[f64], from: usize| {
            (from..100)
                .map(|k| (f10[k] - g[10 * k + 9]).abs())
                .fold(0.0, f64::max)
                / peak
        };
        let d = |g: &[f64]| d_from(g, 0);
        if std::env::var_os("COMM_STEP_COUNTS").is_some() {
            let (mut worst, mut at) = (0.0, 0);
            for k in 0..100 {
                let e = (f10[k] - f1s[10 * k + 9]).abs();
                if e > worst {
                    (worst, at) = (e, k);
                }
            }
            eprintln!(
                "  largest same-signal difference at t = {:.2} s: {:.3} N ({:.2} N on 10 ms, \
                 {:.2} N on 1 ms)",
                0.01 * (at + 1) as f64,
                worst,
                f10[at],
                f1s[10 * at + 9]
            );
        }
        println!(
            "{:>12.3} {:>9.0e} {:>10.2} {:>10.2} {:>8} {:>15.3}% {:>11.3}% {:>15.3}% {:>10.2}",
            ms * 1e3,
            tol,
            peak,
            w10,
            n10,
            100.0 * d(&f1s),
            100.0 * d_from(&f1s, 3),
            100.0 * d(&f1r),
            w1
        );
    }
}
