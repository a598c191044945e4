//! Houbolt's scheme on a linear oscillator m ü + k u = f(t), started from rest.

use myofem::integrator::{History, Houbolt};

const W: f64 = 2.0 * std::f64::consts::PI;

/// u(t) for f = t, k = ω², m = 1, from rest: (t − sin(ωt)/ω)/ω².
fn exact(t: f64) -> f64 {
    (t - (W * t).sin() / W) / (W * W)
}

/// Integrates to t_end with the step sequence `steps` (cycled).
fn run(t_end: f64, steps: &[f64]) -> f64 {
    let mut h = History::at_rest(&[0.0], steps[0]);
    let mut t = 0.0;
    let mut k = 0;
    while t < t_end - 1e-12 {
        let dt = steps[k % steps.len()].min(t_end - t);
        k += 1;
        h.resample(dt);
        let tn = t + dt;
        // (2/dt² + ω²) u₊ = f(t₊) − acc_hist
        let u = (tn - Houbolt::acc_hist(&h, 0)) / (Houbolt::acc_coef(dt) + W * W);
        h.push(&[u]);
        t = tn;
    }
    h.levels[0][0]
}

#[test]
fn houbolt_converges_with_order_two_on_a_linear_oscillator() {
    let errs: Vec<f64> = [0.02, 0.01, 0.005, 0.0025]
        .iter()
        .map(|&dt| (run(1.0, &[dt]) - exact(1.0)).abs())
        .collect();
    for w in errs.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!(order > 1.8 && order < 2.3, "order {order} from {errs:?}");
    }
}

#[test]
fn houbolt_keeps_order_two_with_varying_steps_through_history_resampling() {
    let errs: Vec<f64> = [0.02, 0.01, 0.005]
        .iter()
        .map(|&dt| (run(1.0, &[dt, 0.5 * dt, 0.75 * dt]) - exact(1.0)).abs())
        .collect();
    for w in errs.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!(order > 1.7, "order {order} from {errs:?}");
    }
}

#[test]
fn houbolt_is_stable_at_steps_much_larger_than_the_period() {
    // Constant force 1 from rest: bounded by 2/k, and tends to the static 1/k.
    let k = W * W;
    let dt = 10.0;
    let mut h = History::at_rest(&[0.0], dt);
    for _ in 0..200 {
        let u = (1.0 - Houbolt::acc_hist(&h, 0)) / (Houbolt::acc_coef(dt) + k);
        assert!(u.abs() <= 2.0 / k);
        h.push(&[u]);
    }
    assert!((h.levels[0][0] - 1.0 / k).abs() < 1e-6 / k);
}

/// Houbolt's velocity u̇₊ = VEL·u₊ + vel_hist(u, u₋, u₋₋) and acceleration
/// ü₊ = ACC·u₊ + acc_hist are the derivatives at t₊ of the cubic through the four levels:
/// exact for polynomials up to degree 3; for a quartic the velocity error falls with
/// Δt³ and the acceleration error with Δt².
#[test]
fn houbolt_velocity_and_acceleration_coefficients_are_exact_for_cubics() {
    // q(t) = Σ c_k t^k at t₊ = 0.7 and three earlier levels, spacing dt.
    let poly = |c: &[f64], t: f64| c.iter().rev().fold(0.0, |s, &ck| s * t + ck);
    let derivative = |c: &[f64]| -> Vec<f64> {
        c.iter()
            .enumerate()
            .skip(1)
            .map(|(k, &ck)| k as f64 * ck)
            .collect()
    };
    let errors = |c: &[f64], dt: f64| {
        let tp = 0.7;
        let q = [tp - dt, tp - 2.0 * dt, tp - 3.0 * dt].map(|t| poly(c, t));
        let h = History {
            levels: q.map(|v| vec![v]),
            dt,
        };
        let qp = poly(c, tp);
        let vel = Houbolt::vel_coef(dt) * qp + Houbolt::vel_hist_of(q, dt);
        let acc = Houbolt::acc_coef(dt) * qp + Houbolt::acc_hist(&h, 0);
        let d1 = derivative(c);
        let d2 = derivative(&d1);
        ((vel - poly(&d1, tp)).abs(), (acc - poly(&d2, tp)).abs())
    };
    let cubic = [0.3, -1.2, 2.5, 4.0];
    for dt in [0.1, 0.01, 1e-3] {
        let (ev, ea) = errors(&cubic, dt);
        assert!(ev < 1e-9 && ea < 1e-6, "dt = {dt}: {ev:e}, {ea:e}");
    }
    let quartic = [0.3, -1.2, 2.5, 4.0, 3.0];
    let (v1, a1) = errors(&quartic, 0.02);
    let (v2, a2) = errors(&quartic, 0.01);
    let (ov, oa) = ((v1 / v2).log2(), (a1 / a2).log2());
    assert!((ov - 3.0).abs() < 0.15, "velocity order {ov}");
    assert!((oa - 2.0).abs() < 0.15, "acceleration order {oa}");
}

/// The predictor of the step-size control: the quadratic through the three levels,
/// extrapolated a step ahead, is exact for quadratics whatever the new step, and on the
/// oscillator its difference from the Houbolt solution falls as h³ (halving the step
/// divides it by ≈ 8), the scaling the controller's exponent 1/3 assumes.
#[test]
fn the_step_control_predictor_is_exact_for_quadratics_and_its_error_scales_as_h_cubed() {
    let q = |t: f64| 1.5 - 0.7 * t + 2.25 * t * t;
    let dt = 0.01;
    let mut h = History::at_rest(&[0.0], dt);
    h.levels = [
        [q(0.0)].to_vec(),
        [q(-dt)].to_vec(),
        [q(-2.0 * dt)].to_vec(),
    ];
    for step in [0.003, 0.01, 0.027] {
        let p = h.extrapolate(step)[0];
        assert!(
            (p - q(step)).abs() < 1e-12,
            "h = {step}: {p} vs {}",
            q(step)
        );
    }
    // The oscillator, 0.3 s from rest with constant steps, then one more step: the
    // difference between the extrapolation and the solved step.
    let estimate = |dt: f64| {
        let mut h = History::at_rest(&[0.0], dt);
        let n = (0.3 / dt).round() as usize;
        let mut last = 0.0;
        for k in 1..=n + 1 {
            let tn = k as f64 * dt;
            let predicted = h.extrapolate(dt)[0];
            let u = (tn - Houbolt::acc_hist(&h, 0)) / (Houbolt::acc_coef(dt) + W * W);
            h.push(&[u]);
            last = (u - predicted).abs();
        }
        last
    };
    let e: Vec<f64> = [0.004, 0.002, 0.001]
        .iter()
        .map(|&dt| estimate(dt))
        .collect();
    for w in e.windows(2) {
        let ratio = w[0] / w[1];
        assert!(ratio > 6.0 && ratio < 10.0, "ratio {ratio} from {e:?}");
    }
}

/// A history in steady motion (`History::moving`): the step that continues the motion,
/// u₊ = u + dt·rate, has Houbolt velocity `rate` and acceleration 0 to rounding, for any
/// step; a history at rest would give 11/6 of the rate.
#[test]
fn a_moving_history_gives_the_motions_velocity_in_the_first_step() {
    for dt in [1e-3, 1.0 / 300.0, 0.01] {
        let (u, rate) = (0.25, -1.7);
        let h = History::moving(&[u], &[rate], dt);
        let q = [h.levels[0][0], h.levels[1][0], h.levels[2][0]];
        let up = u + dt * rate;
        let vel = Houbolt::vel_coef(dt) * up + Houbolt::vel_hist_of(q, dt);
        let acc = Houbolt::acc_coef(dt) * up + Houbolt::acc_hist(&h, 0);
        assert!((vel - rate).abs() < 1e-9, "dt {dt}: velocity {vel}");
        assert!(acc.abs() < 1e-6, "dt {dt}: acceleration {acc}");
        let rest = History::at_rest(&[u], dt);
        let q0 = [rest.levels[0][0], rest.levels[1][0], rest.levels[2][0]];
        let v0 = Houbolt::vel_coef(dt) * up + Houbolt::vel_hist_of(q0, dt);
        assert!((v0 / rate - 11.0 / 6.0).abs() < 1e-9, "at rest: {v0}");
    }
}
