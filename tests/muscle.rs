//! The muscle model's derived outputs against finite differences of its own solutions.

use myofem::model::{ModelConfig, Muscle};
use myofem::params::IntegratorKind;
use myofem::ta::ankle::mtu_length_mm;

mod common;
use common::inputs;

/// Quasi-static steps of `H` at length `l` and activation `a`, `n` of them. The first
/// moves the tendon end to `l`; the fibres lengthen or shorten during it, so the
/// force–velocity factor is not 1 there. The held steps after it let the fibre rate
/// decay (each one multiplies it by ≈ F_active / (v₀ H k), ≪ 1 at H = 1 s), which
/// leaves the static equilibrium at `l` with the activation and the fibre memory kept.
fn settle(m: &mut Muscle, l: f64, a: f64, n: usize) -> f64 {
    const H: f64 = 1.0;
    for _ in 0..n {
        let t = m.time();
        m.step(t, H, &inputs(m, l, 0.0, a))
            .expect("quasi-static step");
    }
    m.tendon_force()
}

/// `tendon.stiffness` (the elastic tangent dF/dL_MT of the converged state, N/m) equals
/// the central difference (F(L + δ) − F(L − δ)) / 2δ of the tendon force over MTU
/// length, each F the equilibrium reached from the state at L by quasi-static steps at
/// the held activation (so the fibre memory r₀ set at L is kept), at rest and active,
/// on the slack side and at +30°.
#[test]
fn tendon_stiffness_matches_finite_differences() {
    let mut cfg = ModelConfig {
        mesh_level: 0,
        ..ModelConfig::default()
    };
    cfg.time.integrator = IntegratorKind::QuasiStatic;
    cfg.time.max_step = 1.0;
    // Tight equilibria: the force error of each solve, over 2δ, must stay far below
    // the stiffness (abs_tol 1e-6 N over 2δ = 4e-5 m is 0.025 N/m; the residual floor
    // of the level-0 system is ≈ 1e-7 N).
    cfg.solver.abs_tol = 1e-6;
    cfg.solver.rel_tol = 1e-14;
    let mut m = Muscle::new(&cfg).unwrap();
    let delta = 2e-5; // m (0.02 mm)
    for theta in [0.0, 30.0] {
        let l = mtu_length_mm(theta) * 1e-3;
        for a in [0.0, 0.6] {
            m.initialize(&inputs(&m, l, 0.0, 0.0)).unwrap();
            if a > 0.0 {
                // Activation at L sets the fibre memory r₀ there (ramped up: a jump
                // to 0.6 in one quasi-static step does not converge), then held.
                for i in 1..=6 {
                    settle(&mut m, l, a * i as f64 / 6.0, 1);
                }
                settle(&mut m, l, a, 3);
            }
            let at_l = m.save_state();
            let f0 = m.tendon_force();
            let k = m.outputs().tendon_stiffness;
            let mut force = |dl: f64| {
                m.load_state(&at_l).unwrap();
                settle(&mut m, l + dl, a, if a > 0.0 { 3 } else { 1 })
            };
            let (fp, fm) = (force(delta), force(-delta));
            let fd = (fp - fm) / (2.0 * delta);
            // The one-sided differences bound the curvature error of the central one
            // (measured: they differ from it by ≈ 1e-4, the central one from k by ≈ 2e-5).
            let (kp, km) = ((fp - f0) / delta, (f0 - fm) / delta);
            println!(
                "{theta:+.0}°, a = {a}: F = {f0:.4} N, tendon.stiffness {k:.2} N/m, \
                 central FD {fd:.2} N/m (one-sided {kp:.2} / {km:.2})"
            );
            assert!(k.is_finite() && k > 0.0, "{theta}°, a = {a}: k = {k}");
            assert!(
                (k - fd).abs() < 3e-4 * fd.abs(),
                "{theta}°, a = {a}: tendon.stiffness {k} N/m vs FD {fd} N/m"
            );
        }
    }
}

/// Whether `v` at the JSON path `field` ("config.a.b", "inputs.x", "inputs.drives[1]")
/// is accepted: parameters by `ModelConfig::validate` (a value the field's type cannot
/// hold counts as rejected), inputs by `Muscle::check_inputs`.
fn accepted(m: &Muscle, field: &str, v: f64) -> bool {
    let (root, path) = field.split_once('.').unwrap();
    let mut doc = match root {
        "config" => serde_json::to_value(ModelConfig::default()).unwrap(),
        "inputs" => serde_json::to_value(inputs(m, 0.30, 0.0, 0.5)).unwrap(),
        _ => panic!("unexpected field {field}"),
    };
    let mut slot = &mut doc;
    for key in path.split('.') {
        slot = match key.split_once('[') {
            Some((k, i)) => &mut slot[k][i.trim_end_matches(']').parse::<usize>().unwrap()],
            None => &mut slot[key],
        };
    }
    assert!(!slot.is_null(), "{field} is not a field");
    *slot = if slot.is_u64() && v.fract() == 0.0 && v >= 0.0 {
        serde_json::json!(v as u64)
    } else if slot.is_u64() && v.fract() == 0.0 {
        serde_json::json!(v as i64)
    } else {
        serde_json::json!(v)
    };
    match root {
        "config" => serde_json::from_value::<ModelConfig>(doc).is_ok_and(|c| c.validate().is_ok()),
        _ => m
            .check_inputs(&serde_json::from_value(doc).unwrap())
            .is_ok(),
    }
}

/// The ranges the FMU declares (and checks) in `modelDescription/variables.json` are
/// those the model enforces: for every input and numeric parameter, each bound is
/// accepted or rejected as its `min_exclusive`/`max_exclusive` says and the values just
/// beyond it are rejected; a side without a bound accepts values far out.
#[test]
fn input_and_parameter_ranges_agree_with_variables_json() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/modelDescription/variables.json"
    );
    let table: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let m = Muscle::new(&ModelConfig {
        mesh_level: 0,
        ..ModelConfig::default()
    })
    .unwrap();
    let mut checked = 0;
    for var in table["variables"].as_array().unwrap() {
        let causality = var["causality"].as_str().unwrap_or("");
        let ty = var["type"].as_str().unwrap_or("");
        if !matches!(causality, "input" | "parameter") || !matches!(ty, "Real" | "Integer") {
            continue;
        }
        let (name, field) = (
            var["name"].as_str().unwrap(),
            var["field"].as_str().unwrap(),
        );
        let ok = |v: f64| accepted(&m, field, v);
        let start = var["start"].as_f64().unwrap();
        assert!(ok(start), "{name}: start {start} rejected");
        let step = |b: f64| {
            if ty == "Integer" {
                1.0
            } else {
                1e-9 * b.abs().max(1.0)
            }
        };
        // Each side: `outward` is −1 for min, +1 for max.
        for (bound, outward) in [("min", -1.0), ("max", 1.0)] {
            match var[bound].as_f64() {
                Some(b) => {
                    let exclusive = var[format!("{bound}_exclusive")].as_bool() == Some(true);
                    let d = outward * step(b);
                    assert_eq!(
                        ok(b),
                        !exclusive,
                        "{name}: {bound} {b} (exclusive {exclusive})"
                    );
                    assert!(!ok(b + d), "{name}: {} beyond {bound} accepted", b + d);
                    assert!(ok(b - d), "{name}: {} inside {bound} rejected", b - d);
                }
                None => assert!(ok(outward * 1e12), "{name}: no {bound}, far value rejected"),
            }
        }
        checked += 1;
    }
    assert!(checked >= 26, "only {checked} variables checked");
}

/// A step that does not converge keeps the state at its start, and the outputs read
/// after it are that state's, even when no output was read before the step (the failed
/// attempt's internal forces are not the state's).
#[test]
fn outputs_after_a_failed_step_are_those_of_the_kept_state() {
    let mut cfg = ModelConfig {
        mesh_level: 0,
        ..ModelConfig::default()
    };
    cfg.time.integrator = IntegratorKind::QuasiStatic;
    cfg.time.max_step = 0.01;
    let l = mtu_length_mm(30.0) * 1e-3;
    let mut direct = Muscle::new(&cfg).unwrap();
    direct.initialize(&inputs(&direct, l, 0.0, 0.0)).unwrap();
    let rest = direct.outputs();
    // One iteration and no cut-back cannot absorb a jump to full activation with a 5 mm
    // stretch (the initial equilibrium is solved with the default limits).
    cfg.solver.max_iterations = 1;
    cfg.solver.max_cutbacks = 0;
    let mut m = Muscle::new(&cfg).unwrap();
    m.initialize(&inputs(&m, l, 0.0, 0.0)).unwrap();
    let r = m.step(0.0, 0.01, &inputs(&m, l + 0.005, 0.0, 1.0));
    assert!(r.is_err(), "the provoking step converged");
    let kept = m.outputs();
    assert_eq!(kept.tendon_force, rest.tendon_force);
    assert_eq!(kept.fascicle_deep_length, rest.fascicle_deep_length);
    assert_eq!(kept.volume_error, rest.volume_error);
}

/// A start consistent with the initial MTU velocity: initialised at 306 mm while the MTU
/// lengthens at 62.8 mm/s (the bench gait cycle's start), passive, on Houbolt steps, the
/// tendon force over the first 50 ms is the same on 1/300 s and on 0.5 ms steps to
/// 2e-4 of itself: the smooth response of a body already in steady motion. Started at
/// rest instead, the body rings after the impulsive start, differently for each step
/// (level 0: 29.71 against 29.37 N at 10 ms, 1.1 %). The history's tendon-end levels are
/// those of the motion, spaced by h v.
#[test]
fn houbolt_start_follows_the_initial_mtu_velocity() {
    let v = 0.0628;
    let run = |h: f64| -> (Vec<f64>, Vec<f64>) {
        let mut cfg = ModelConfig::preset(myofem::params::Fidelity::Fast);
        cfg.time.integrator = IntegratorKind::Houbolt;
        cfg.time.max_step = h;
        let mut m = Muscle::new(&cfg).unwrap();
        m.initialize(&inputs(&m, 0.306, v, 0.0)).unwrap();
        let end = m.simulation().sys.mesh.node_set("tendon_end").unwrap()[0];
        let levels: Vec<f64> = m
            .simulation()
            .hist
            .levels
            .iter()
            .map(|l| l[3 * end])
            .collect();
        let mut f = Vec::new();
        for k in 0..5 {
            let t = k as f64 * 0.01;
            m.step(t, 0.01, &inputs(&m, 0.306 + v * t, v, 0.0)).unwrap();
            f.push(m.tendon_force());
        }
        (f, levels)
    };
    let (coarse, levels) = run(1.0 / 300.0);
    for (k, l) in levels.iter().enumerate() {
        let want = levels[0] - k as f64 * (1.0 / 300.0) * v * 1e3;
        assert!((l - want).abs() < 1e-12, "level {k}: {l} mm, want {want}");
    }
    let (fine, _) = run(5e-4);
    for (a, b) in coarse.iter().zip(&fine) {
        assert!((a - b).abs() < 2e-4 * b, "{coarse:?} against {fine:?}");
    }
}
