//! Incompressible Mooney–Rivlin tissue matrix, split into an isochoric part evaluated at
//! the quadrature points and a volumetric part acting on the element volume ratio.
//!
//! The paper (Lemos et al. 2005, eq. 3) writes the stress of the incompressible law as
//! `P = 2aF + 2b(F tr C − F C) − p F⁻ᵀ` with `a + b = μ/2`. We use the uncoupled form
//!
//! ```text
//! ψ(F) = a (Ī₁ − 3) + b (Ī₂ − 3) + U(J),   Ī₁ = J^{-2/3} I₁,  Ī₂ = J^{-4/3} I₂,
//! ```
//!
//! whose isochoric stress at `J = 1` is the paper's `2aF + 2b(F trC − FC)` plus a
//! hydrostatic part that is absorbed into the pressure; the volumetric part
//! `U = λ(J − 1) + κ/2 (J − 1)²` gives `P_vol = p J F⁻ᵀ` with `p = U′(J)` (tension
//! positive). Splitting this way lets the mixed element integrate the isochoric part at
//! every Gauss point and the volumetric part once per element (Q1/P0).

#![allow(non_snake_case)]

use super::{flat, Mat3, Tangent};

/// (J^{-2/3}, J^{-4/3}) from one cube root (much cheaper than two `powf`).
#[inline]
fn j_powers(J: f64) -> (f64, f64) {
    let c = J.cbrt();
    let j23 = 1.0 / (c * c);
    (j23, j23 * j23)
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MooneyRivlin {
    /// Coefficient of (Ī₁ − 3), MPa.
    pub a: f64,
    /// Coefficient of (Ī₂ − 3), MPa.
    pub b: f64,
}

impl MooneyRivlin {
    /// From the ground-state shear modulus μ and the split β: a = β μ/2, b = (1 − β) μ/2.
    pub fn from_mu(mu: f64, beta: f64) -> Self {
        MooneyRivlin {
            a: beta * mu / 2.0,
            b: (1.0 - beta) * mu / 2.0,
        }
    }

    pub fn mu(&self) -> f64 {
        2.0 * (self.a + self.b)
    }

    /// Isochoric strain energy density ψ_iso(F) (MPa = mJ/mm³). Requires det F > 0.
    pub fn energy(&self, F: &Mat3) -> f64 {
        let J = F.determinant();
        let C = F.transpose() * F;
        let I1 = C.trace();
        let I2 = 0.5 * (I1 * I1 - (C * C).trace());
        let (j23, j43) = j_powers(J);
        self.a * (j23 * I1 - 3.0) + self.b * (j43 * I2 - 3.0)
    }

    /// First Piola–Kirchhoff stress P = ∂ψ_iso/∂F.
    pub fn stress(&self, F: &Mat3) -> Mat3 {
        let J = F.determinant();
        let FinvT = F.try_inverse().unwrap_or_else(Mat3::zeros).transpose();
        let C = F.transpose() * F;
        let I1 = C.trace();
        let I2 = 0.5 * (I1 * I1 - (C * C).trace());
        let (j23, j43) = j_powers(J);
        let pJ = -2.0 / 3.0 * self.a * j23 * I1 / J - 4.0 / 3.0 * self.b * j43 * I2 / J;
        2.0 * self.a * j23 * F + 2.0 * self.b * j43 * (I1 * F - F * C) + pJ * J * FinvT
    }

    /// First Piola–Kirchhoff stress P = ∂ψ_iso/∂F and tangent A = ∂P/∂F.
    ///
    /// With ψ = a J^{-2/3} I₁ + b J^{-4/3} I₂ and the invariant derivatives
    /// `∂I₁/∂F = 2F`, `∂I₂/∂F = 2(I₁F − FC)`, `∂J/∂F = J F⁻ᵀ`, the chain rule gives
    /// `P = Σ ψ_k ∂I_k/∂F` and `A = Σ ψ_kl ∂I_k/∂F ⊗ ∂I_l/∂F + Σ ψ_k ∂²I_k/∂F²`.
    pub fn stress_tangent(&self, F: &Mat3) -> (Mat3, Tangent) {
        let J = F.determinant();
        let Finv = F.try_inverse().unwrap_or_else(Mat3::zeros);
        let FinvT = Finv.transpose();
        let C = F.transpose() * F;
        let I1 = C.trace();
        let I2 = 0.5 * (I1 * I1 - (C * C).trace());
        let (a, b) = (self.a, self.b);
        let (j23, j43) = j_powers(J);
        // ψ = a j23 I1 + b j43 I2 ; derivatives with respect to (I1, I2, J).
        let p1 = a * j23;
        let p2 = b * j43;
        let pJ = -2.0 / 3.0 * a * j23 * I1 / J - 4.0 / 3.0 * b * j43 * I2 / J;
        let p1J = -2.0 / 3.0 * a * j23 / J;
        let p2J = -4.0 / 3.0 * b * j43 / J;
        let pJJ = 10.0 / 9.0 * a * j23 * I1 / (J * J) + 28.0 / 9.0 * b * j43 * I2 / (J * J);

        let dI1 = 2.0 * F;
        let dI2 = 2.0 * (I1 * F - F * C);
        let dJ = J * FinvT;
        let P = p1 * dI1 + p2 * dI2 + pJ * dJ;

        let mut A = Tangent::zeros();
        let FFt = F * F.transpose();
        for k in 0..3 {
            for l in 0..3 {
                // Directional derivatives along the unit tensor E_kl.
                let mut E = Mat3::zeros();
                E[(k, l)] = 1.0;
                let dI1_E = dI1[(k, l)];
                let dI2_E = dI2[(k, l)];
                let dJ_E = dJ[(k, l)];
                let d2I1 = 2.0 * E;
                let d2I2 = 2.0 * dI1_E * F + 2.0 * I1 * E
                    - 2.0 * (E * C + F * E.transpose() * F + FFt * E);
                let d2J = dJ_E * FinvT - J * FinvT * E.transpose() * FinvT;
                let col = p1 * d2I1
                    + p2 * d2I2
                    + pJ * d2J
                    + (p1J * dJ_E) * dI1
                    + (p2J * dJ_E) * dI2
                    + (p1J * dI1_E + p2J * dI2_E + pJJ * dJ_E) * dJ;
                for i in 0..3 {
                    for jj in 0..3 {
                        A[(flat(i, jj), flat(k, l))] = col[(i, jj)];
                    }
                }
            }
        }
        (P, A)
    }
}

/// Volumetric part `U(Θ) = λ(Θ − 1) + κ/2 (Θ − 1)²` on a volume ratio Θ: λ is the
/// augmented-Lagrangian multiplier (the converged pressure estimate), κ the penalty.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Volumetric {
    pub kappa: f64,
}

impl Volumetric {
    pub fn energy(&self, theta: f64, lambda: f64) -> f64 {
        lambda * (theta - 1.0) + 0.5 * self.kappa * (theta - 1.0).powi(2)
    }
    /// Pressure p = U′(Θ) (MPa, tension positive).
    pub fn pressure(&self, theta: f64, lambda: f64) -> f64 {
        lambda + self.kappa * (theta - 1.0)
    }
    /// U″(Θ) = κ.
    pub fn stiffness(&self) -> f64 {
        self.kappa
    }
}
