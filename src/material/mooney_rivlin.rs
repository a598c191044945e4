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

/// (J^{-2/3}, J^{-4/3}): near J = 1 (the tissue's range) from a Taylor start and two
/// Newton steps, which is cheaper than the library's cube root; else from one cube root
/// (much cheaper than two `powf`).
#[inline]
pub(crate) fn j_powers(J: f64) -> (f64, f64) {
    if (J - 1.0).abs() <= J_NEAR_ONE {
        let j23 = j23_near_one(J);
        return (j23, j23 * j23);
    }
    let c = J.cbrt();
    let j23 = 1.0 / (c * c);
    (j23, j23 * j23)
}

/// The range |J − 1| ≤ `J_NEAR_ONE` of [`j23_near_one`].
pub(crate) const J_NEAR_ONE: f64 = 0.05;

/// J^{-2/3} for |J − 1| ≤ [`J_NEAR_ONE`]: y = J^{-1/3} from its Taylor polynomial about 1
/// (error ≤ 1e-6 there), then two Newton steps on y⁻³ = J, each squaring the relative
/// error: to rounding. Branch-free, so that a kernel can run it in vector lanes.
#[inline(always)]
pub(crate) fn j23_near_one(J: f64) -> f64 {
    let e = J - 1.0;
    let mut y = 1.0 + e * (-1.0 / 3.0 + e * (2.0 / 9.0 - e * (14.0 / 81.0)));
    for _ in 0..2 {
        y *= (4.0 - J * (y * y * y)) * (1.0 / 3.0);
    }
    y * y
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
        let st = self.stress_parts(k);
        if !tangent {
            return (st.energy, st.P, None);
        }
        let (F, G, C, J, I1, I2) = (&k.F, &k.G, &k.C, k.J, k.I1, k.I2);
        let (a, b) = (self.a, self.b);
        let (j23, j43) = (k.j23, k.j43);
        let (p1, p2, pJ) = (st.p1, st.p2, st.pJ);
        let (dI1, dI2, dJ) = (st.dI1, st.dI2, st.dJ);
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
        (st.energy, st.P, Some(A))
    }
}

impl MooneyRivlin {
    /// ψ_iso and P = ∂ψ_iso/∂F of [`MooneyRivlin::evaluate`] without the tangent (the
    /// residual kernels' call, inlined there).
    #[inline(always)]
    pub fn energy_stress(&self, k: &Kinematics) -> (f64, Mat3) {
        let st = self.stress_parts(k);
        (st.energy, st.P)
    }

    /// ψ, the derivatives of ψ in (I₁, I₂, J), those of the invariants in F, and P: what
    /// the stress and the tangent share.
    #[inline(always)]
    fn stress_parts(&self, k: &Kinematics) -> StressParts {
        let (F, G, C, J, I1, I2) = (&k.F, &k.G, &k.C, k.J, k.I1, k.I2);
        let (a, b) = (self.a, self.b);
        let (j23, j43) = (k.j23, k.j43);
        let energy = a * (j23 * I1 - 3.0) + b * (j43 * I2 - 3.0);
        // ψ = a j23 I1 + b j43 I2 ; derivatives with respect to (I1, I2, J).
        let p1 = a * j23;
        let p2 = b * j43;
        let pJ = -2.0 / 3.0 * a * j23 * I1 / J - 4.0 / 3.0 * b * j43 * I2 / J;
        let dI1 = 2.0 * F;
        let dI2 = 2.0 * (I1 * F - F * C);
        let dJ = J * G;
        let P = p1 * dI1 + p2 * dI2 + pJ * dJ;
        StressParts {
            energy,
            P,
            p1,
            p2,
            pJ,
            dI1,
            dI2,
            dJ,
        }
    }
}

/// See [`MooneyRivlin::stress_parts`].
struct StressParts {
    energy: f64,
    P: Mat3,
    p1: f64,
    p2: f64,
    pJ: f64,
    dI1: Mat3,
    dI2: Mat3,
    dJ: Mat3,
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
    #[inline(always)]
    pub fn new(F: &Mat3) -> Self {
        // F⁻ᵀ = cof F / J, the cofactors giving J too (one pass instead of a determinant
        // and a separate inverse).
        let cof = cofactor(F);
        let J = F[(0, 0)] * cof[(0, 0)] + F[(0, 1)] * cof[(0, 1)] + F[(0, 2)] * cof[(0, 2)];
        let G = if J != 0.0 && J.is_finite() {
            cof * (1.0 / J)
        } else {
            Mat3::zeros()
        };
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

/// The cofactor matrix cof F = det(F) F⁻ᵀ (defined for every F).
#[inline]
pub fn cofactor(F: &Mat3) -> Mat3 {
    let c = cofactor_of(|i, j| F[(i, j)]);
    Mat3::from_fn(|i, j| c[i][j])
}

/// The cofactors `[i][j]` of the matrix with entries `f(i, j)` (for [`cofactor`], and for
/// kernels that hold F entry by entry).
#[inline(always)]
pub(crate) fn cofactor_of(f: impl Fn(usize, usize) -> f64) -> [[f64; 3]; 3] {
    [
        [
            f(1, 1) * f(2, 2) - f(1, 2) * f(2, 1),
            f(1, 2) * f(2, 0) - f(1, 0) * f(2, 2),
            f(1, 0) * f(2, 1) - f(1, 1) * f(2, 0),
        ],
        [
            f(0, 2) * f(2, 1) - f(0, 1) * f(2, 2),
            f(0, 0) * f(2, 2) - f(0, 2) * f(2, 0),
            f(0, 1) * f(2, 0) - f(0, 0) * f(2, 1),
        ],
        [
            f(0, 1) * f(1, 2) - f(0, 2) * f(1, 1),
            f(0, 2) * f(1, 0) - f(0, 0) * f(1, 2),
            f(0, 0) * f(1, 1) - f(0, 1) * f(1, 0),
        ],
    ]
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

#[cfg(test)]
mod tests {
    use super::*;

    /// J^{-2/3} and J^{-4/3} to rounding on both branches (the Taylor–Newton one for
    /// |J − 1| ≤ 0.05 and the cube root beyond), against `powf`.
    #[test]
    fn j_powers_are_exact_to_rounding_on_both_branches() {
        let mut worst: f64 = 0.0;
        for i in 0..=4000 {
            let J = 0.5 + 1.5 * i as f64 / 4000.0;
            for J in [J, 1.0 + (J - 1.25) * 0.04] {
                let (j23, j43) = j_powers(J);
                let e23 = (j23 / J.powf(-2.0 / 3.0) - 1.0).abs();
                let e43 = (j43 / J.powf(-4.0 / 3.0) - 1.0).abs();
                worst = worst.max(e23).max(e43);
            }
        }
        assert!(worst < 2e-15, "worst relative error {worst:e}");
        // The branch edges agree.
        for J in [0.95, 1.05] {
            let (a, _) = j_powers(J);
            let (b, _) = j_powers(J + 1e-14 * (J - 1.0).signum());
            assert!((a - b).abs() < 1e-14, "{J}: {a} vs {b}");
        }
    }

    /// The cofactor matrix is det(F) F⁻ᵀ, and `Kinematics` takes J from it.
    #[test]
    fn cofactor_is_det_times_inverse_transpose() {
        let F = Mat3::new(1.1, 0.2, -0.1, 0.05, 0.9, 0.3, -0.2, 0.1, 1.05);
        let c = cofactor(&F);
        let expect = F.determinant() * F.try_inverse().unwrap().transpose();
        assert!((c - expect).amax() < 1e-15);
        let k = Kinematics::new(&F);
        assert!((k.J - F.determinant()).abs() < 1e-15);
        assert!((k.G - F.try_inverse().unwrap().transpose()).amax() < 1e-15);
    }
}
