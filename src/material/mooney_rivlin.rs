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
        self.evaluate(&Kinematics::new(F), false).0
    }

    /// First Piola–Kirchhoff stress P = ∂ψ_iso/∂F.
    pub fn stress(&self, F: &Mat3) -> Mat3 {
        self.evaluate(&Kinematics::new(F), false).1
    }

    /// First Piola–Kirchhoff stress P = ∂ψ_iso/∂F and tangent A = ∂P/∂F.
    pub fn stress_tangent(&self, F: &Mat3) -> (Mat3, Tangent) {
        let (_, P, A) = self.evaluate(&Kinematics::new(F), true);
        (P, A.expect("tangent requested"))
    }

    /// Energy ψ_iso, stress P and (with `tangent`) A = ∂P/∂F from one set of invariants.
    ///
    /// With ψ = a J^{-2/3} I₁ + b J^{-4/3} I₂ and the invariant derivatives
    /// `∂I₁/∂F = 2F`, `∂I₂/∂F = 2(I₁F − FC)`, `∂J/∂F = J F⁻ᵀ`, the chain rule gives
    /// `P = Σ ψ_k ∂I_k/∂F` and `A = Σ ψ_kl ∂I_k/∂F ⊗ ∂I_l/∂F + Σ ψ_k ∂²I_k/∂F²`
    /// (ψ is linear in I₁ and I₂, so only the mixed and JJ second derivatives appear).
    /// In components, with G = F⁻ᵀ and b = FFᵀ:
    ///
    /// ```text
    /// ∂²I₁/∂F_iJ∂F_kL = 2 δ_ik δ_JL
    /// ∂²I₂/∂F_iJ∂F_kL = 2 (2 F_iJ F_kL + I₁ δ_ik δ_JL − δ_ik C_LJ − F_iL F_kJ − b_ik δ_JL)
    /// ∂²J /∂F_iJ∂F_kL = J (G_iJ G_kL − G_iL G_kJ)
    /// ```
    pub fn evaluate(&self, k: &Kinematics, tangent: bool) -> (f64, Mat3, Option<Tangent>) {
        let (F, G, C, J, I1, I2) = (&k.F, &k.G, &k.C, k.J, k.I1, k.I2);
        let (a, b) = (self.a, self.b);
        let (j23, j43) = (k.j23, k.j43);
        let energy = a * (j23 * I1 - 3.0) + b * (j43 * I2 - 3.0);
        // ψ = a j23 I1 + b j43 I2 ; derivatives with respect to (I1, I2, J).
        let p1 = a * j23;
        let p2 = b * j43;
        let pJ = -2.0 / 3.0 * a * j23 * I1 / J - 4.0 / 3.0 * b * j43 * I2 / J;
        let FC = F * C;
        let dI1 = 2.0 * F;
        let dI2 = 2.0 * (I1 * F - FC);
        let dJ = J * G;
        let P = p1 * dI1 + p2 * dI2 + pJ * dJ;
        if !tangent {
            return (energy, P, None);
        }
        let p1J = -2.0 / 3.0 * a * j23 / J;
        let p2J = -4.0 / 3.0 * b * j43 / J;
        let pJJ = 10.0 / 9.0 * a * j23 * I1 / (J * J) + 28.0 / 9.0 * b * j43 * I2 / (J * J);
        let bm = F * F.transpose();
        // X ⊗ dJ + dJ ⊗ X collects the mixed (I_k, J) terms.
        let X = p1J * dI1 + p2J * dI2;
        let (c4, c2, cg) = (4.0 * p2, 2.0 * p2, pJ * J);
        let diag = 2.0 * p1 + 2.0 * p2 * I1;
        let mut A = Tangent::zeros();
        for i in 0..3 {
            for jj in 0..3 {
                let row = flat(i, jj);
                for kk in 0..3 {
                    for l in 0..3 {
                        let col = flat(kk, l);
                        if col < row {
                            continue;
                        }
                        let mut v = X[(i, jj)] * dJ[(kk, l)]
                            + dJ[(i, jj)] * X[(kk, l)]
                            + pJJ * dJ[(i, jj)] * dJ[(kk, l)]
                            + c4 * F[(i, jj)] * F[(kk, l)]
                            - c2 * F[(i, l)] * F[(kk, jj)]
                            + cg * (G[(i, jj)] * G[(kk, l)] - G[(i, l)] * G[(kk, jj)]);
                        if i == kk {
                            v -= c2 * C[(l, jj)];
                            if jj == l {
                                v += diag;
                            }
                        }
                        if jj == l {
                            v -= c2 * bm[(i, kk)];
                        }
                        A[(row, col)] = v;
                        A[(col, row)] = v;
                    }
                }
            }
        }
        (energy, P, Some(A))
    }
}

/// Kinematic quantities of one deformation gradient shared by energy, stress, tangent
/// and the element's volumetric terms.
#[derive(Clone, Copy, Debug)]
pub struct Kinematics {
    pub F: Mat3,
    /// F⁻ᵀ.
    pub G: Mat3,
    /// C = FᵀF.
    pub C: Mat3,
    pub J: f64,
    pub I1: f64,
    pub I2: f64,
    /// J^{-2/3}, J^{-4/3}.
    pub j23: f64,
    pub j43: f64,
}

impl Kinematics {
    /// Requires det F > 0 for meaningful results (F⁻ᵀ = 0 if F is singular).
    pub fn new(F: &Mat3) -> Self {
        let J = F.determinant();
        let G = F.try_inverse().unwrap_or_else(Mat3::zeros).transpose();
        let C = F.transpose() * F;
        let I1 = C.trace();
        let I2 = 0.5 * (I1 * I1 - C.component_mul(&C).sum());
        let (j23, j43) = j_powers(J);
        Kinematics {
            F: *F,
            G,
            C,
            J,
            I1,
            I2,
            j23,
            j43,
        }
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
