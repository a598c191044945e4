//! Active muscle fibre law (Lemos et al. 2005, eqs. 9 and 11):
//!
//! ```text
//! F = a · fv(v) · [f(r₀) + k(r₀)(r − r₀)] · A,      0.4 ≤ r ≤ 1.6, F ≥ 0,
//! f(r) = −0.772 r² + 1.544 r − 0.494   (N/mm²),      r = ℓ / ℓ_opt,
//! fv(v) = 1 − tanh(v / v₀),   v = shortening speed,  v₀ = c · ℓ_opt / s,
//! ```
//!
//! with `A` the physiological cross-section the fibre carries (mm²). The length memory
//! r₀ is the fibre's r at the moment its activation rose above zero; it is kept while
//! a > 0 and forgotten when a returns to 0 ([`Memory`]).
//!
//! The paper leaves the stiffness k(r₀) open. We take `k(r₀) = max(f′(r₀), k_min)` with
//! `f′(r) = −1.544 r + 1.544`: the slope of the force–length parabola on the ascending
//! limb, and a small positive floor `k_min` on the plateau and the descending limb, so
//! that an active fibre never has a negative stiffness (a negative one makes the
//! equilibrium of fibres in series unstable and the tangent indefinite).

/// Parameters of the fibre law.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActiveLaw {
    /// Floor of k(r₀) (N/mm² per unit r).
    pub k_min: f64,
    /// v₀ in optimal lengths per second.
    pub v0_per_lopt: f64,
    /// Passive fibre damping β ([`ActiveLaw::damping_stress`]); 0: none.
    pub damping: f64,
}

/// Peak of the force–length parabola, f(1) (N/mm²): the isometric stress the damping is
/// normalised by.
pub const PEAK_STRESS: f64 = 0.278;

pub const R_MIN: f64 = 0.4;
pub const R_MAX: f64 = 1.6;

/// Force–length parabola f(r) (N/mm²); zero outside [0.4, 1.6].
pub fn force_length(r: f64) -> f64 {
    if (R_MIN..=R_MAX).contains(&r) {
        (-0.772 * r * r + 1.544 * r - 0.494).max(0.0)
    } else {
        0.0
    }
}

/// f′(r) of the parabola (defined everywhere).
pub fn force_length_slope(r: f64) -> f64 {
    -1.544 * r + 1.544
}

/// Force–velocity factor `1 − tanh(v/v₀)` and its derivative with respect to `v/v₀`.
pub fn force_velocity(v_over_v0: f64) -> (f64, f64) {
    let t = v_over_v0.tanh();
    (1.0 - t, -(1.0 - t * t))
}

impl ActiveLaw {
    /// Nominal stress of the linear fibre damper in parallel with the fibre, active or
    /// not, and its derivative with respect to ℓ̇:
    ///
    /// ```text
    /// σ_d = β · f(1) · ℓ̇ / (v₀ ℓ_opt),
    /// ```
    ///
    /// the normalised damping of Millard et al. 2013 (J Biomech Eng 135:021005; their
    /// β = 0.1 is OpenSim's `fiber_damping` default), the force F₀ = f(1)·A and the
    /// velocity v_max·ℓ_opt of that form taken as this law's peak stress and v₀. `ldot`
    /// and `l_opt` in mm/s and mm.
    pub fn damping_stress(&self, ldot: f64, l_opt: f64) -> (f64, f64) {
        let c = self.damping * PEAK_STRESS / (self.v0_per_lopt * l_opt);
        (c * ldot, c)
    }

    /// k(r₀) = max(f′(r₀), k_min) > 0.
    pub fn stiffness(&self, r0: f64) -> f64 {
        force_length_slope(r0).max(self.k_min)
    }

    /// Nominal active stress (N/mm²) at activation `a`, fibre ratio `r`, memory `r0` and
    /// force–velocity factor `fv`, with ∂/∂r; clamped at zero where the linearised law
    /// would go negative.
    ///
    /// The window 0.4 ≤ r ≤ 1.6 belongs to the parabola f, which the memory law
    /// evaluates at r₀: a fibre activated outside the window has f(r₀) = 0. The linear
    /// term k(r₀)(r − r₀) is not cut at the window edges: cutting it would make a fibre
    /// that is stretched past r = 1.6 by its neighbours in series lose all force, be
    /// stretched further and leave its whole fascicle slack (a softening instability
    /// that the positive k(r₀) is there to prevent).
    pub fn stress(&self, a: f64, r: f64, r0: f64, fv: f64) -> (f64, f64) {
        if a <= 0.0 {
            return (0.0, 0.0);
        }
        let k = self.stiffness(r0);
        let s = force_length(r0) + k * (r - r0);
        if s <= 0.0 {
            return (0.0, 0.0);
        }
        (a * fv * s, a * fv * k)
    }
}

/// Length memory r₀ of one fibre.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Memory(pub Option<f64>);

impl Memory {
    /// Update at the start of a step whose activation is `a`, with the fibre's current
    /// (converged) ratio `r`: set when activation rises above zero, kept while a > 0,
    /// forgotten at a = 0.
    pub fn update(&mut self, a: f64, r: f64) {
        if a > 0.0 {
            if self.0.is_none() {
                self.0 = Some(r);
            }
        } else {
            self.0 = None;
        }
    }

    pub fn r0(&self) -> Option<f64> {
        self.0
    }
}
