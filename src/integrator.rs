//! Time integration: Houbolt's implicit scheme and quasi-static stepping.
//!
//! Houbolt (1950) fits a cubic through u₊, u, u₋, u₋₋ (constant step Δt):
//!
//! ```text
//! ü₊ = (2u₊ − 5u + 4u₋ − u₋₋)/Δt²,     u̇₊ = (11u₊ − 18u + 9u₋ − 2u₋₋)/(6Δt),
//! ```
//!
//! so both are `c·u₊ + (history)`; the effective tangent is `K + (2/Δt²) M`.
//!
//! Start-up: the model always starts from a static equilibrium at rest, for which
//! u₋ = u₋₋ = u₀ is the exact history (zero velocity and acceleration), so the very first
//! step already uses the full scheme with consistent data.
//!
//! Step changes: the scheme needs equally spaced history. When a step differs from the
//! previous one (a shorter last sub-step inside a communication interval, a cut-back, a
//! new communication step size) the history is resampled at t − Δt_new and t − 2Δt_new
//! from the quadratic through the three stored levels, which keeps the scheme second
//! order (the resampling error is O(Δt³) in u, O(Δt) in ü), then the constant-step
//! formulas apply again.
//!
//! Quasi-static stepping drops inertia; rates (fibre velocities) use the backward
//! difference u̇₊ = (u₊ − u)/Δt.

use serde::{Deserialize, Serialize};

/// Three past levels u_n, u_{n−1}, u_{n−2} with spacing `dt`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct History {
    pub levels: [Vec<f64>; 3],
    pub dt: f64,
}

impl History {
    /// At rest at `u`: all levels equal (exact for a start from equilibrium at rest).
    pub fn at_rest(u: &[f64], dt: f64) -> Self {
        History {
            levels: [u.to_vec(), u.to_vec(), u.to_vec()],
            dt,
        }
    }

    /// In steady motion through `u` at the rate `rate` (per second): levels u − k dt rate,
    /// on which Houbolt's velocity formula gives `rate` exactly and its acceleration 0.
    pub fn moving(u: &[f64], rate: &[f64], dt: f64) -> Self {
        History {
            levels: std::array::from_fn(|k| {
                u.iter()
                    .zip(rate)
                    .map(|(a, b)| a - k as f64 * dt * b)
                    .collect()
            }),
            dt,
        }
    }

    /// Resamples the history for a new step `dt` (no-op when unchanged).
    pub fn resample(&mut self, dt: f64) {
        if dt == self.dt {
            return;
        }
        let t1 = dt / self.dt;
        let t2 = 2.0 * t1;
        // Quadratic in τ = (t_n − t)/dt_old through τ = 0, 1, 2.
        let w = |t: f64| {
            [
                (t - 1.0) * (t - 2.0) / 2.0,
                -t * (t - 2.0),
                t * (t - 1.0) / 2.0,
            ]
        };
        let (w1, w2) = (w(t1), w(t2));
        let [u0, u1, u2] = &self.levels;
        let n1: Vec<f64> = (0..u0.len())
            .map(|i| w1[0] * u0[i] + w1[1] * u1[i] + w1[2] * u2[i])
            .collect();
        let n2: Vec<f64> = (0..u0.len())
            .map(|i| w2[0] * u0[i] + w2[1] * u1[i] + w2[2] * u2[i])
            .collect();
        self.levels[1] = n1;
        self.levels[2] = n2;
        self.dt = dt;
    }

    /// The quadratic through the three levels, evaluated a step `h` ahead (at t + h):
    /// the predictor of the step-size control (its difference from the converged u₊ is
    /// h³ d³u/dt³ to leading order).
    pub fn extrapolate(&self, h: f64) -> Vec<f64> {
        let t = -h / self.dt;
        let w = [
            (t - 1.0) * (t - 2.0) / 2.0,
            -t * (t - 2.0),
            t * (t - 1.0) / 2.0,
        ];
        let [u0, u1, u2] = &self.levels;
        (0..u0.len())
            .map(|i| w[0] * u0[i] + w[1] * u1[i] + w[2] * u2[i])
            .collect()
    }

    /// Pushes the new converged level u₊.
    pub fn push(&mut self, u: &[f64]) {
        self.levels.rotate_right(1);
        self.levels[0].copy_from_slice(u);
    }
}

/// Houbolt coefficients for step Δt: ü₊ = ACC·u₊ + acc_hist, u̇₊ = VEL·u₊ + vel_hist.
pub struct Houbolt;

/// The error controller's factor on the next step after a step with local error `e`
/// against the tolerance `tol`: 0.9 (tol / e)^⅓ (the estimate is ≈ h³ |d³u/dt³|), kept
/// within [0.2, 2]; 2 for an error of zero. Shared by the full and the reduced model.
pub fn step_factor(tol: f64, e: f64) -> f64 {
    if e > 0.0 {
        (0.9 * (tol / e).cbrt()).clamp(0.2, 2.0)
    } else {
        2.0
    }
}

impl Houbolt {
    pub fn acc_coef(dt: f64) -> f64 {
        2.0 / (dt * dt)
    }
    pub fn vel_coef(dt: f64) -> f64 {
        11.0 / (6.0 * dt)
    }
    /// History part of ü₊ for entry i.
    pub fn acc_hist(h: &History, i: usize) -> f64 {
        let [u, um, umm] = &h.levels;
        (-5.0 * u[i] + 4.0 * um[i] - umm[i]) / (h.dt * h.dt)
    }
    /// History part of u̇₊ from three past values of any quantity.
    pub fn vel_hist_of(q: [f64; 3], dt: f64) -> f64 {
        (-18.0 * q[0] + 9.0 * q[1] - 2.0 * q[2]) / (6.0 * dt)
    }
}
