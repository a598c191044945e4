//! Ankle angle → tibialis anterior muscle–tendon length and moment arm.
//!
//! Table: OpenSim gait2392 geometry, subtalar angle 0 (SPEC §2); θ in degrees,
//! plantarflexion positive. Between the table points the data are interpolated by a
//! monotone piecewise cubic Hermite spline (Fritsch–Carlson slopes with the weighted
//! harmonic mean of Fritsch & Butland, as in PCHIP): C¹, reproduces the table exactly,
//! and keeps the monotonicity of the data, so L_MT(θ) stays invertible. Outside
//! [−15°, 30°] both maps continue linearly with the end slopes (C¹ at the ends).

/// Ankle angles of the table (deg).
pub const THETA_DEG: [f64; 6] = [-15.0, -10.0, 0.0, 10.0, 20.0, 30.0];
/// Muscle–tendon length at `THETA_DEG` (mm).
pub const L_MT_MM: [f64; 6] = [292.6, 296.3, 303.8, 311.0, 317.7, 324.0];
/// TA moment arm at `THETA_DEG` (mm).
pub const MOMENT_ARM_MM: [f64; 6] = [43.5, 43.2, 42.0, 40.0, 37.4, 34.4];

/// Monotone cubic Hermite interpolant with linear extrapolation.
#[derive(Clone, Debug)]
pub struct MonotoneCubic {
    x: Vec<f64>,
    y: Vec<f64>,
    d: Vec<f64>,
}

impl MonotoneCubic {
    /// `x` strictly increasing, at least two points.
    pub fn new(x: &[f64], y: &[f64]) -> MonotoneCubic {
        assert!(x.len() >= 2 && x.len() == y.len());
        assert!(x.windows(2).all(|w| w[1] > w[0]), "abscissae must increase");
        let n = x.len();
        let h: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
        let del: Vec<f64> = (0..n - 1).map(|k| (y[k + 1] - y[k]) / h[k]).collect();
        let mut d = vec![0.0; n];
        if n == 2 {
            d[0] = del[0];
            d[1] = del[0];
            return MonotoneCubic {
                x: x.to_vec(),
                y: y.to_vec(),
                d,
            };
        }
        for k in 1..n - 1 {
            if del[k - 1] * del[k] > 0.0 {
                let w1 = 2.0 * h[k] + h[k - 1];
                let w2 = h[k] + 2.0 * h[k - 1];
                d[k] = (w1 + w2) / (w1 / del[k - 1] + w2 / del[k]);
            }
        }
        // One-sided three-point end slopes, limited so the end intervals stay monotone.
        let end = |h0: f64, h1: f64, d0: f64, d1: f64| {
            let s = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1);
            if s * d0 <= 0.0 {
                0.0
            } else if d0 * d1 <= 0.0 && s.abs() > 3.0 * d0.abs() {
                3.0 * d0
            } else {
                s
            }
        };
        d[0] = end(h[0], h[1], del[0], del[1]);
        d[n - 1] = end(h[n - 2], h[n - 3], del[n - 2], del[n - 3]);
        MonotoneCubic {
            x: x.to_vec(),
            y: y.to_vec(),
            d,
        }
    }

    /// Value and first derivative at `t`.
    pub fn eval(&self, t: f64) -> (f64, f64) {
        let n = self.x.len();
        if t <= self.x[0] {
            return (self.y[0] + self.d[0] * (t - self.x[0]), self.d[0]);
        }
        if t >= self.x[n - 1] {
            return (
                self.y[n - 1] + self.d[n - 1] * (t - self.x[n - 1]),
                self.d[n - 1],
            );
        }
        let k = self.x.partition_point(|&xk| xk <= t).clamp(1, n - 1) - 1;
        let h = self.x[k + 1] - self.x[k];
        let u = (t - self.x[k]) / h;
        let (y0, y1, d0, d1) = (self.y[k], self.y[k + 1], self.d[k], self.d[k + 1]);
        let h00 = (1.0 + 2.0 * u) * (1.0 - u) * (1.0 - u);
        let h10 = u * (1.0 - u) * (1.0 - u);
        let h01 = u * u * (3.0 - 2.0 * u);
        let h11 = u * u * (u - 1.0);
        let v = h00 * y0 + h10 * h * d0 + h01 * y1 + h11 * h * d1;
        let dh00 = 6.0 * u * (u - 1.0);
        let dh10 = (1.0 - u) * (1.0 - 3.0 * u);
        let dh01 = -dh00;
        let dh11 = u * (3.0 * u - 2.0);
        let dv = (dh00 * y0 + dh01 * y1) / h + dh10 * d0 + dh11 * d1;
        (v, dv)
    }
}

fn l_mt_spline() -> &'static MonotoneCubic {
    static S: std::sync::OnceLock<MonotoneCubic> = std::sync::OnceLock::new();
    S.get_or_init(|| MonotoneCubic::new(&THETA_DEG, &L_MT_MM))
}

fn moment_arm_spline() -> &'static MonotoneCubic {
    static S: std::sync::OnceLock<MonotoneCubic> = std::sync::OnceLock::new();
    S.get_or_init(|| MonotoneCubic::new(&THETA_DEG, &MOMENT_ARM_MM))
}

/// Muscle–tendon length (mm) at ankle angle `theta_deg` (deg, plantarflexion positive).
pub fn mtu_length_mm(theta_deg: f64) -> f64 {
    l_mt_spline().eval(theta_deg).0
}

/// dL_MT/dθ (mm per degree).
pub fn mtu_length_slope_mm_per_deg(theta_deg: f64) -> f64 {
    l_mt_spline().eval(theta_deg).1
}

/// TA moment arm (mm) at ankle angle `theta_deg`.
pub fn moment_arm_mm(theta_deg: f64) -> f64 {
    moment_arm_spline().eval(theta_deg).0
}

/// Inverse of `mtu_length_mm`: the ankle angle (deg) at which the MTU has length `l_mt_mm`.
/// Newton's method safeguarded by bisection on the strictly increasing map; lengths
/// outside the table are handled by the linear extrapolation. Non-finite input gives NaN.
pub fn ankle_angle_deg(l_mt_mm: f64) -> f64 {
    if !l_mt_mm.is_finite() {
        return f64::NAN;
    }
    let s = l_mt_spline();
    let (x0, x1) = (THETA_DEG[0], THETA_DEG[THETA_DEG.len() - 1]);
    let (y0, d0) = s.eval(x0);
    let (y1, d1) = s.eval(x1);
    if l_mt_mm <= y0 {
        return x0 + (l_mt_mm - y0) / d0;
    }
    if l_mt_mm >= y1 {
        return x1 + (l_mt_mm - y1) / d1;
    }
    let (mut lo, mut hi) = (x0, x1);
    let mut t = x0 + (l_mt_mm - y0) / (y1 - y0) * (x1 - x0);
    for _ in 0..100 {
        let (v, dv) = s.eval(t);
        let r = v - l_mt_mm;
        if r.abs() < 1e-12 {
            break;
        }
        if r > 0.0 {
            hi = t;
        } else {
            lo = t;
        }
        let tn = if dv > 0.0 { t - r / dv } else { f64::NAN };
        t = if tn.is_finite() && tn > lo && tn < hi {
            tn
        } else {
            0.5 * (lo + hi)
        };
        if hi - lo < 1e-13 {
            break;
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_points_are_reproduced_exactly() {
        for i in 0..6 {
            assert!((mtu_length_mm(THETA_DEG[i]) - L_MT_MM[i]).abs() < 1e-12);
            assert!((moment_arm_mm(THETA_DEG[i]) - MOMENT_ARM_MM[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn length_increases_and_moment_arm_decreases_everywhere() {
        let mut prev_l = f64::NEG_INFINITY;
        let mut prev_r = f64::INFINITY;
        let mut t = -25.0;
        while t <= 40.0 {
            let l = mtu_length_mm(t);
            let r = moment_arm_mm(t);
            assert!(l > prev_l, "L_MT not increasing at {t}");
            assert!(r <= prev_r + 1e-12, "moment arm not decreasing at {t}");
            assert!(mtu_length_slope_mm_per_deg(t) > 0.0);
            prev_l = l;
            prev_r = r;
            t += 0.05;
        }
    }

    #[test]
    fn interpolant_is_c1_at_knots_and_linear_outside() {
        for &k in &THETA_DEG {
            let e = 1e-7;
            let sl = (mtu_length_mm(k) - mtu_length_mm(k - e)) / e;
            let sr = (mtu_length_mm(k + e) - mtu_length_mm(k)) / e;
            assert!((sl - sr).abs() < 1e-4, "kink at {k}: {sl} vs {sr}");
        }
        let s0 = mtu_length_slope_mm_per_deg(-15.0);
        assert!((mtu_length_mm(-25.0) - (292.6 - 10.0 * s0)).abs() < 1e-9);
        let s1 = mtu_length_slope_mm_per_deg(30.0);
        assert!((mtu_length_mm(35.0) - (324.0 + 5.0 * s1)).abs() < 1e-9);
    }

    #[test]
    fn inverse_round_trip() {
        let mut t = -30.0;
        while t <= 45.0 {
            let back = ankle_angle_deg(mtu_length_mm(t));
            assert!((back - t).abs() < 1e-9, "{t} -> {back}");
            t += 0.37;
        }
        for (i, &l) in L_MT_MM.iter().enumerate() {
            assert!((ankle_angle_deg(l) - THETA_DEG[i]).abs() < 1e-9);
        }
        assert!(ankle_angle_deg(f64::NAN).is_nan());
    }

    #[test]
    fn moment_arm_is_close_to_the_length_slope() {
        // Virtual work: r = dL_MT/dθ (θ in rad). The two table rows come from the same
        // geometry, so they should agree to a few per cent.
        for &t in &[-10.0, 0.0, 10.0, 20.0] {
            let r = mtu_length_slope_mm_per_deg(t) * 180.0 / std::f64::consts::PI;
            let rel = (r - moment_arm_mm(t)).abs() / moment_arm_mm(t);
            assert!(
                rel < 0.08,
                "θ = {t}: dL/dθ = {r} mm/rad vs r = {}",
                moment_arm_mm(t)
            );
        }
    }
}
