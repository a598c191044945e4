//! Tendon collagen fibre law with a toe region (Lemos et al. 2005, eq. 5):
//!
//! ```text
//! σ(ε) = E [ε − w (1 − exp(−((1 − α)/w) ε))]   for ε ≥ 0,
//! σ(ε) = α E ε                                  for ε < 0,
//! ```
//!
//! nominal stress (MPa) of a fibre of strain ε = ℓ/ℓ₀ − 1. The slope is αE at ε = 0 from
//! both sides (continuous tangent) and tends to E at large strain.

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TendonLaw {
    pub e: f64,
    pub alpha: f64,
    pub w: f64,
}

impl TendonLaw {
    /// Nominal stress σ(ε) (MPa).
    pub fn stress(&self, eps: f64) -> f64 {
        if eps >= 0.0 {
            self.e * (eps - self.w * (1.0 - (-(1.0 - self.alpha) / self.w * eps).exp()))
        } else {
            self.alpha * self.e * eps
        }
    }

    /// Tangent modulus dσ/dε (MPa).
    pub fn modulus(&self, eps: f64) -> f64 {
        if eps >= 0.0 {
            self.e * (1.0 - (1.0 - self.alpha) * (-(1.0 - self.alpha) / self.w * eps).exp())
        } else {
            self.alpha * self.e
        }
    }
}
