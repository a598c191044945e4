//! Mixed Q1/P0 8-node hexahedron for nearly incompressible hyperelasticity.
//!
//! Choice: Q1/P0 with the pressure condensed element-wise (the "mean dilatation"
//! element) combined with an augmented Lagrangian. The element energy is
//!
//! ```text
//! Π_e(u) = ∫_{Ω_e} ψ_iso(F) dV + V_e U(Θ_e),    Θ_e = v_e / V_e = (1/V_e) ∫_{Ω_e} J dV,
//! U(Θ) = λ_e (Θ − 1) + κ/2 (Θ − 1)²,
//! ```
//!
//! i.e. one constant pressure p_e = U′(Θ_e) per element. Because ψ_iso sees only the
//! isochoric part of F, this is the same as evaluating the deviatoric energy on the
//! modified gradient F̄ = (Θ/J)^{1/3} F of Simo–Taylor–Pister. One constraint per element
//! (instead of one per Gauss point) removes volumetric locking; the residual and the
//! tangent derive from one energy, so the tangent is exact and symmetric, and the
//! pressure unknown is eliminated inside the element (no saddle-point system: the
//! global matrix stays symmetric positive definite and sparse Cholesky applies). The
//! multiplier λ_e is updated between Newton solves (λ ← λ + κ(Θ − 1)) until
//! |Θ − 1| ≤ tolerance, so the constraint is met to a set accuracy with a moderate κ.

#![allow(non_snake_case)]

use nalgebra::{SMatrix, SVector, Vector3};

use crate::material::mooney_rivlin::{
    cofactor_of, j23_near_one, j_powers, Kinematics, MooneyRivlin, Volumetric, J_NEAR_ONE,
};
use crate::material::Mat3;

pub type Vec24 = SVector<f64, 24>;
pub type Mat24 = SMatrix<f64, 24, 24>;

/// Natural coordinates of the 8 nodes (VTK order).
pub const NODE_XI: [[f64; 3]; 8] = [
    [-1.0, -1.0, -1.0],
    [1.0, -1.0, -1.0],
    [1.0, 1.0, -1.0],
    [-1.0, 1.0, -1.0],
    [-1.0, -1.0, 1.0],
    [1.0, -1.0, 1.0],
    [1.0, 1.0, 1.0],
    [-1.0, 1.0, 1.0],
];

/// Trilinear shape functions N_a(ξ).
pub fn shape(xi: [f64; 3]) -> [f64; 8] {
    let mut n = [0.0; 8];
    for (a, c) in NODE_XI.iter().enumerate() {
        n[a] = 0.125 * (1.0 + c[0] * xi[0]) * (1.0 + c[1] * xi[1]) * (1.0 + c[2] * xi[2]);
    }
    n
}

/// ∂N_a/∂ξ_k.
pub fn shape_grad(xi: [f64; 3]) -> [[f64; 3]; 8] {
    let mut g = [[0.0; 3]; 8];
    for (a, c) in NODE_XI.iter().enumerate() {
        let f = [1.0 + c[0] * xi[0], 1.0 + c[1] * xi[1], 1.0 + c[2] * xi[2]];
        g[a][0] = 0.125 * c[0] * f[1] * f[2];
        g[a][1] = 0.125 * c[1] * f[0] * f[2];
        g[a][2] = 0.125 * c[2] * f[0] * f[1];
    }
    g
}

/// 2×2×2 Gauss points (weights 1).
pub fn gauss_points() -> [[f64; 3]; 8] {
    let g = 1.0 / 3f64.sqrt();
    let mut p = [[0.0; 3]; 8];
    for (a, c) in NODE_XI.iter().enumerate() {
        p[a] = [c[0] * g, c[1] * g, c[2] * g];
    }
    p
}

/// Reference-configuration data of one element, computed once per mesh.
#[derive(Clone, Debug)]
pub struct Hex8Ref {
    /// ∂N_a/∂X at each Gauss point.
    pub dNdX: [[Vector3<f64>; 8]; 8],
    /// det(∂X/∂ξ) × weight at each Gauss point.
    pub w: [f64; 8],
    /// Reference volume V_e.
    pub volume: f64,
    /// `dNdX` by component: `dn[q][J][a]` = ∂N_a/∂X_J at Gauss point q (the residual
    /// kernel's sums over the nodes run along the last index).
    pub dn: [[[f64; 8]; 3]; 8],
}

/// Errors of the kernel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KernelError {
    /// det F ≤ 0 (or the reference element is degenerate).
    Inverted,
}

impl Hex8Ref {
    pub fn new(X: &[[f64; 3]; 8]) -> Result<Self, KernelError> {
        let mut dNdX = [[Vector3::zeros(); 8]; 8];
        let mut w = [0.0; 8];
        for (q, xi) in gauss_points().iter().enumerate() {
            let g = shape_grad(*xi);
            let mut Jm = Mat3::zeros();
            for a in 0..8 {
                for i in 0..3 {
                    for k in 0..3 {
                        Jm[(i, k)] += X[a][i] * g[a][k];
                    }
                }
            }
            let det = Jm.determinant();
            if det <= 0.0 {
                return Err(KernelError::Inverted);
            }
            let JinvT = Jm.try_inverse().ok_or(KernelError::Inverted)?.transpose();
            for a in 0..8 {
                dNdX[q][a] = JinvT * Vector3::new(g[a][0], g[a][1], g[a][2]);
            }
            w[q] = det;
        }
        let volume = w.iter().sum();
        let dn = std::array::from_fn(|q| {
            std::array::from_fn(|J| std::array::from_fn(|a| dNdX[q][a][J]))
        });
        Ok(Hex8Ref {
            dNdX,
            w,
            volume,
            dn,
        })
    }

    /// Deformation gradient at Gauss point q for current nodal positions x.
    pub fn deformation_gradient(&self, q: usize, x: &[[f64; 3]; 8]) -> Mat3 {
        let mut F = Mat3::zeros();
        for a in 0..8 {
            let d = &self.dNdX[q][a];
            for i in 0..3 {
                for k in 0..3 {
                    F[(i, k)] += x[a][i] * d[k];
                }
            }
        }
        F
    }

    /// Current volume ratio Θ = v/V.
    pub fn volume_ratio(&self, x: &[[f64; 3]; 8]) -> f64 {
        let mut v = 0.0;
        for q in 0..8 {
            v += self.deformation_gradient(q, x).determinant() * self.w[q];
        }
        v / self.volume
    }

    /// Θ at the nodal positions `x` and its derivative along the nodal displacement
    /// `dx`: dΘ = Σ_q J_q tr(F_q⁻¹ dF_q) w_q / V_e, dF_q = Σ_a dx_a ⊗ ∂N_a/∂X.
    pub fn volume_ratio_and_derivative(
        &self,
        x: &[[f64; 3]; 8],
        dx: &[[f64; 3]; 8],
    ) -> Option<(f64, f64)> {
        let (mut v, mut dv) = (0.0, 0.0);
        for q in 0..8 {
            let F = self.deformation_gradient(q, x);
            let dF = self.deformation_gradient(q, dx);
            let J = F.determinant();
            let Finv = F.try_inverse()?;
            v += J * self.w[q];
            dv += J * (Finv * dF).trace() * self.w[q];
        }
        Some((v / self.volume, dv / self.volume))
    }
}

/// Output of one element evaluation.
pub struct Hex8Out {
    pub energy: f64,
    pub theta: f64,
    pub pressure: f64,
    /// The volumetric part of `energy`.
    pub vol_energy: f64,
    /// ∂v/∂x, the derivative of the current element volume (local dof order).
    pub dv: [f64; 24],
}

/// Evaluates energy, internal force `f` (= ∂Π_e/∂x) and, if `k` is given, the tangent
/// `K = ∂f/∂x` of the mixed element. Local dof order: 3·node + component.
///
/// `f = ∫ P_iso ∇N dV + p g`, `g_a = ∂v/∂x_a = ∫ J F⁻ᵀ∇N_a dV`, and
/// `K = ∫ ∇N·A_iso·∇N dV + p ∂²v + (κ/V) g ⊗ g` with
/// `∂²v_ab = ∫ J (b_a ⊗ b_b − b_b ⊗ b_a) dV`, `b_a = F⁻ᵀ∇N_a` (spatial gradients).
pub fn hex8_mixed(
    r: &Hex8Ref,
    x: &[[f64; 3]; 8],
    mat: &MooneyRivlin,
    vol: &Volumetric,
    lambda: f64,
    f: &mut Vec24,
    k: Option<&mut Mat24>,
) -> Result<Hex8Out, KernelError> {
    hex8(r, x, mat, vol, lambda, Formulation::Mixed, f, k)
}

/// How the volumetric energy is integrated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Formulation {
    /// Q1/P0: U on the element volume ratio (locking-free; the default).
    Mixed,
    /// Pure displacement: U(J) at every Gauss point (locks when nearly incompressible;
    /// kept for the locking comparison).
    Displacement,
}

/// Element kernel for either formulation; see [`hex8_mixed`].
#[allow(clippy::too_many_arguments)]
pub fn hex8(
    r: &Hex8Ref,
    x: &[[f64; 3]; 8],
    mat: &MooneyRivlin,
    vol: &Volumetric,
    lambda: f64,
    form: Formulation,
    f: &mut Vec24,
    k: Option<&mut Mat24>,
) -> Result<Hex8Out, KernelError> {
    hex8_with_geometric_pressure(r, x, mat, vol, lambda, form, None, f, k)
}

/// [`hex8`] with the pressure of the tangent's initial-stress term `p ∂²v` given
/// (`p_geo`; `None`: the element's own p = λ + κ(Θ − 1), the consistent tangent). The
/// force, the energy and every other tangent term are those of [`hex8`]; only the mixed
/// formulation has the term. A Newton iteration that takes `p_geo` from the state it
/// started at keeps the pressure of a trial point's second-order volume error out of its
/// tangent (see `FeSystem::geometric_pressure`).
#[allow(clippy::too_many_arguments)]
pub fn hex8_with_geometric_pressure(
    r: &Hex8Ref,
    x: &[[f64; 3]; 8],
    mat: &MooneyRivlin,
    vol: &Volumetric,
    lambda: f64,
    form: Formulation,
    p_geo: Option<f64>,
    f: &mut Vec24,
    mut k: Option<&mut Mat24>,
) -> Result<Hex8Out, KernelError> {
    super::clear_upper_state();
    if k.is_none() && form == Formulation::Mixed {
        return hex8_residual_mixed(r, x, mat, vol, lambda, f);
    }
    // `k` needs no clearing: the mirror at the end writes every entry.
    f.fill(0.0);
    let mut energy = 0.0;
    let mut v = 0.0;
    let mut g = [Vector3::zeros(); 8];
    // Per Gauss point J·w and spatial gradients, for the volumetric tangent.
    let mut jw = [0.0; 8];
    let mut bq = [[Vector3::zeros(); 8]; 8];
    // Upper node blocks of the tangent, row-major, before the mirror.
    let mut kl = [[0.0f64; 24]; 24];
    for q in 0..8 {
        let F = r.deformation_gradient(q, x);
        let kin = Kinematics::new(&F);
        let J = kin.J;
        if J <= 0.0 || !J.is_finite() {
            return Err(KernelError::Inverted);
        }
        let wq = r.w[q];
        let FinvT = kin.G;
        jw[q] = J * wq;
        v += jw[q];
        for a in 0..8 {
            bq[q][a] = FinvT * r.dNdX[q][a];
            g[a] += jw[q] * bq[q][a];
        }
        let (psi, P, A) = mat.evaluate(&kin, k.is_some());
        energy += psi * wq;
        for a in 0..8 {
            let fa = P * r.dNdX[q][a] * wq;
            for i in 0..3 {
                f[3 * a + i] += fa[i];
            }
        }
        if let (Some(_), Some(A)) = (k.as_ref(), A) {
            // T_b[(iJ), k] = Σ_L A[iJ, kL] ∂N_b/∂X_L, then K_ab[i,k] = Σ_J ∂N_a/∂X_J T_b[(iJ), k];
            // K is symmetric: blocks a ≤ b here, mirrored once at the end.
            let mut wa = [[0.0; 9]; 9];
            for (row, w) in wa.iter_mut().enumerate() {
                for (col, v) in w.iter_mut().enumerate() {
                    *v = A[(row, col)] * wq;
                }
            }
            let dn: [[f64; 3]; 8] = std::array::from_fn(|a| {
                let d = &r.dNdX[q][a];
                [d[0], d[1], d[2]]
            });
            for bn in 0..8 {
                let db = dn[bn];
                let mut t = [[0.0; 3]; 9];
                for (trow, w) in t.iter_mut().zip(&wa) {
                    for (kk, tv) in trow.iter_mut().enumerate() {
                        *tv = w[3 * kk] * db[0] + w[3 * kk + 1] * db[1] + w[3 * kk + 2] * db[2];
                    }
                }
                for a in 0..=bn {
                    let da = dn[a];
                    for i in 0..3 {
                        let row = &mut kl[3 * a + i];
                        for kk in 0..3 {
                            row[3 * bn + kk] += da[0] * t[3 * i][kk]
                                + da[1] * t[3 * i + 1][kk]
                                + da[2] * t[3 * i + 2][kk];
                        }
                    }
                }
            }
        }
    }
    let theta = v / r.volume;
    if form == Formulation::Displacement {
        if let Some(k) = k.as_deref_mut() {
            mirror_upper_blocks(&kl, k);
        }
        return Ok(add_pointwise_volumetric(
            r, &jw, &bq, vol, lambda, energy, theta, f, k,
        ));
    }
    let p = vol.pressure(theta, lambda);
    let vol_energy = r.volume * vol.energy(theta, lambda);
    energy += vol_energy;
    for a in 0..8 {
        for i in 0..3 {
            f[3 * a + i] += p * g[a][i];
        }
    }
    if let Some(k) = k {
        let kv = vol.stiffness() / r.volume;
        let pg = p_geo.unwrap_or(p);
        let pj: [f64; 8] = std::array::from_fn(|q| pg * jw[q]);
        for a in 0..8 {
            for bn in a..8 {
                // p ∂²v_ab = Σ_q p J w (b_a ⊗ b_b − b_b ⊗ b_a) is antisymmetric in (i, k).
                let mut anti = [0.0; 3];
                for q in 0..8 {
                    let (ba, bb) = (&bq[q][a], &bq[q][bn]);
                    anti[0] += pj[q] * (ba[0] * bb[1] - bb[0] * ba[1]);
                    anti[1] += pj[q] * (ba[0] * bb[2] - bb[0] * ba[2]);
                    anti[2] += pj[q] * (ba[1] * bb[2] - bb[1] * ba[2]);
                }
                let m = [
                    [0.0, anti[0], anti[1]],
                    [-anti[0], 0.0, anti[2]],
                    [-anti[1], -anti[2], 0.0],
                ];
                for i in 0..3 {
                    for kk in 0..3 {
                        kl[3 * a + i][3 * bn + kk] += kv * g[a][i] * g[bn][kk] + m[i][kk];
                    }
                }
            }
        }
        mirror_upper_blocks(&kl, k);
    }
    Ok(Hex8Out {
        energy,
        theta,
        pressure: p,
        vol_energy,
        dv: std::array::from_fn(|i| g[i / 3][i % 3]),
    })
}

/// The residual alone of the mixed element ([`hex8`] without a tangent): the same sums,
/// run over the nodes by component (`Hex8Ref::dn`), with nothing of the tangent's work.
/// `f = Σ_q w_q P_q ∇N_a + p g_a`, `g_a = ∂v/∂x_a = Σ_q w_q J_q F_q⁻ᵀ ∇N_a`.
fn hex8_residual_mixed(
    r: &Hex8Ref,
    x: &[[f64; 3]; 8],
    mat: &MooneyRivlin,
    vol: &Volumetric,
    lambda: f64,
    f: &mut Vec24,
) -> Result<Hex8Out, KernelError> {
    let xc: [[f64; 8]; 3] = std::array::from_fn(|i| std::array::from_fn(|a| x[a][i]));
    // Σ_q w P ∇N_a and g_a, by component i and node a.
    let mut fc = [[0.0f64; 8]; 3];
    let mut gc = [[0.0f64; 8]; 3];
    let (mut energy, mut v) = (0.0, 0.0);
    for q in 0..8 {
        let dn = &r.dn[q];
        let F = Mat3::from_fn(|i, J| dot8(&xc[i], &dn[J]));
        let kin = Kinematics::new(&F);
        let J = kin.J;
        if J <= 0.0 || !J.is_finite() {
            return Err(KernelError::Inverted);
        }
        let wq = r.w[q];
        let jw = J * wq;
        v += jw;
        let (psi, P) = mat.energy_stress(&kin);
        energy += psi * wq;
        for i in 0..3 {
            for c in 0..3 {
                let (s, t, d) = (P[(i, c)] * wq, kin.G[(i, c)] * jw, &dn[c]);
                for a in 0..8 {
                    fc[i][a] += s * d[a];
                    gc[i][a] += t * d[a];
                }
            }
        }
    }
    let theta = v / r.volume;
    let p = vol.pressure(theta, lambda);
    let vol_energy = r.volume * vol.energy(theta, lambda);
    for a in 0..8 {
        for i in 0..3 {
            f[3 * a + i] = fc[i][a] + p * gc[i][a];
        }
    }
    Ok(Hex8Out {
        energy: energy + vol_energy,
        theta,
        pressure: p,
        vol_energy,
        dv: std::array::from_fn(|m| gc[m % 3][m / 3]),
    })
}

/// The internal force of the mixed element at a given element pressure `p` (the reduced
/// model's mixed form, where p is an unknown of its own): `f = Σ_q w_q (P_q + p cof F_q)
/// ∇N_a` (J F⁻ᵀ = cof F), the force of [`hex8`] with κ = 0 and λ = p. Returns Θ = v / V;
/// no energy, no ∂v/∂x, no tangent.
///
/// The Mooney–Rivlin stress is that of [`MooneyRivlin::energy_stress`] written out per
/// component, `P = 2a J^{-2/3} F + 2b J^{-4/3} (I₁ F − F C) + p_J cof F`, and evaluated
/// for the eight Gauss points side by side (each quantity an array over the points, so
/// that the compiler runs the points in vector lanes), then summed over the nodes in one
/// pass. The same formulas as the general kernel in another order of the sums: equal to
/// rounding (`tests/elements.rs`, `hex8_force_at_pressure_is_the_mixed_kernels_force`).
///
/// On x86-64 CPUs with AVX2 and FMA (checked at run time, once) the same code runs
/// compiled for them: the eight Gauss points in two 4-lane registers instead of four
/// 2-lane ones. The operations and their order are the same (Rust does not contract
/// `a * b + c` into a fused multiply–add), so the result is the same to the bit on
/// either path (`tests/elements.rs`,
/// `the_force_kernel_is_the_same_to_the_bit_with_and_without_avx2`).
pub fn hex8_force_at_pressure(
    r: &Hex8Ref,
    x: &[[f64; 3]; 8],
    mat: &MooneyRivlin,
    p: f64,
    f: &mut Vec24,
) -> Result<f64, KernelError> {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2_fma() {
            // SAFETY: the CPU has AVX2 and FMA, the features the function is compiled for.
            return unsafe { hex8_force_at_pressure_avx2(r, x, mat, p, f) };
        }
    }
    hex8_force_at_pressure_body(r, x, mat, p, f)
}

/// Whether the CPU has AVX2 and FMA (std caches the detection).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn has_avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// [`hex8_force_at_pressure`] compiled for AVX2 and FMA.
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn hex8_force_at_pressure_avx2(
    r: &Hex8Ref,
    x: &[[f64; 3]; 8],
    mat: &MooneyRivlin,
    p: f64,
    f: &mut Vec24,
) -> Result<f64, KernelError> {
    hex8_force_at_pressure_body(r, x, mat, p, f)
}

/// [`hex8_force_at_pressure`] compiled for the baseline x86-64 (SSE2) whatever the CPU,
/// for the test that both paths agree to the bit.
#[doc(hidden)]
pub fn hex8_force_at_pressure_baseline(
    r: &Hex8Ref,
    x: &[[f64; 3]; 8],
    mat: &MooneyRivlin,
    p: f64,
    f: &mut Vec24,
) -> Result<f64, KernelError> {
    hex8_force_at_pressure_body(r, x, mat, p, f)
}

#[inline(always)]
fn hex8_force_at_pressure_body(
    r: &Hex8Ref,
    x: &[[f64; 3]; 8],
    mat: &MooneyRivlin,
    p: f64,
    f: &mut Vec24,
) -> Result<f64, KernelError> {
    type Lanes = [f64; 8];
    let xc: [[f64; 8]; 3] = std::array::from_fn(|i| std::array::from_fn(|a| x[a][i]));
    // F_iJ at the eight points.
    let mut fm = [[[0.0f64; 8]; 3]; 3];
    for q in 0..8 {
        for i in 0..3 {
            for J in 0..3 {
                fm[i][J][q] = dot8(&xc[i], &r.dn[q][J]);
            }
        }
    }
    let mut cof = [[[0.0f64; 8]; 3]; 3];
    let mut jac: Lanes = [0.0; 8];
    let mut i1: Lanes = [0.0; 8];
    let mut i2: Lanes = [0.0; 8];
    let mut cm = [[[0.0f64; 8]; 3]; 3];
    for q in 0..8 {
        let g = |i: usize, j: usize| fm[i][j][q];
        let c = cofactor_of(g);
        for i in 0..3 {
            for j in 0..3 {
                cof[i][j][q] = c[i][j];
            }
        }
        jac[q] = g(0, 0) * cof[0][0][q] + g(0, 1) * cof[0][1][q] + g(0, 2) * cof[0][2][q];
        // C = FᵀF.
        for a in 0..3 {
            for b in 0..3 {
                cm[a][b][q] = g(0, a) * g(0, b) + g(1, a) * g(1, b) + g(2, a) * g(2, b);
            }
        }
        let mut cc = 0.0;
        for a in 0..3 {
            for b in 0..3 {
                cc += cm[a][b][q] * cm[a][b][q];
            }
        }
        i1[q] = cm[0][0][q] + cm[1][1][q] + cm[2][2][q];
        i2[q] = 0.5 * (i1[q] * i1[q] - cc);
    }
    let mut v = 0.0;
    for q in 0..8 {
        if jac[q] <= 0.0 || !jac[q].is_finite() {
            return Err(KernelError::Inverted);
        }
        v += jac[q] * r.w[q];
    }
    // J^{-2/3}: `j_powers`' near-one branch in every lane, then the lanes beyond its
    // range by `j_powers` itself (the cube root).
    let mut j23: Lanes = [0.0; 8];
    for q in 0..8 {
        j23[q] = j23_near_one(jac[q]);
    }
    for q in 0..8 {
        if (jac[q] - 1.0).abs() > J_NEAR_ONE {
            j23[q] = j_powers(jac[q]).0;
        }
    }
    let (a, b) = (mat.a, mat.b);
    // s_ic = w (P_ic + p cof_ic) at each point.
    let mut st = [[[0.0f64; 8]; 3]; 3];
    for q in 0..8 {
        let (jq, j23q) = (jac[q], j23[q]);
        let j43q = j23q * j23q;
        let (p1, p2) = (a * j23q, b * j43q);
        let pj = -2.0 / 3.0 * a * j23q * i1[q] / jq - 4.0 / 3.0 * b * j43q * i2[q] / jq;
        let w = r.w[q];
        for i in 0..3 {
            for c in 0..3 {
                let fcq = fm[i][0][q] * cm[0][c][q]
                    + fm[i][1][q] * cm[1][c][q]
                    + fm[i][2][q] * cm[2][c][q];
                let pic = 2.0 * p1 * fm[i][c][q]
                    + 2.0 * p2 * (i1[q] * fm[i][c][q] - fcq)
                    + pj * cof[i][c][q];
                st[i][c][q] = w * (pic + p * cof[i][c][q]);
            }
        }
    }
    let mut fc = [[0.0f64; 8]; 3];
    for q in 0..8 {
        let dn = &r.dn[q];
        for i in 0..3 {
            for c in 0..3 {
                let s = st[i][c][q];
                for n in 0..8 {
                    fc[i][n] += s * dn[c][n];
                }
            }
        }
    }
    for n in 0..8 {
        for i in 0..3 {
            f[3 * n + i] = fc[i][n];
        }
    }
    Ok(v / r.volume)
}

/// Σ_a x_a y_a over the 8 nodes.
#[inline(always)]
fn dot8(x: &[f64; 8], y: &[f64; 8]) -> f64 {
    let mut s = 0.0;
    for a in 0..8 {
        s += x[a] * y[a];
    }
    s
}

/// Writes the node blocks on and above the block diagonal (a ≤ b) of `kl` and their
/// transposes into `k`.
fn mirror_upper_blocks(kl: &[[f64; 24]; 24], k: &mut Mat24) {
    for a in 0..8 {
        for bn in a..8 {
            for i in 0..3 {
                for kk in 0..3 {
                    let v = kl[3 * a + i][3 * bn + kk];
                    k[(3 * a + i, 3 * bn + kk)] = v;
                    k[(3 * bn + kk, 3 * a + i)] = v;
                }
            }
        }
    }
}

/// U(J) at each Gauss point: f_a += Σ U′(J) J w b_a,
/// K_ab += Σ w [U″ J² b_a b_bᵀ + U′ J (b_a b_bᵀ − b_b b_aᵀ)].
#[allow(clippy::too_many_arguments)]
fn add_pointwise_volumetric(
    r: &Hex8Ref,
    jw: &[f64; 8],
    bq: &[[Vector3<f64>; 8]; 8],
    vol: &Volumetric,
    lambda: f64,
    energy: f64,
    theta: f64,
    f: &mut Vec24,
    k: Option<&mut Mat24>,
) -> Hex8Out {
    let mut pmean = 0.0;
    let mut vol_energy = 0.0;
    let mut dv = [0.0; 24];
    for q in 0..8 {
        let J = jw[q] / r.w[q];
        let p = vol.pressure(J, lambda);
        pmean += p * r.w[q] / r.volume;
        vol_energy += r.w[q] * vol.energy(J, lambda);
        for a in 0..8 {
            for i in 0..3 {
                dv[3 * a + i] += jw[q] * bq[q][a][i];
            }
        }
        for a in 0..8 {
            for i in 0..3 {
                f[3 * a + i] += p * jw[q] * bq[q][a][i];
            }
        }
    }
    if let Some(k) = k {
        for q in 0..8 {
            let J = jw[q] / r.w[q];
            let p = vol.pressure(J, lambda);
            let c1 = vol.stiffness() * J * jw[q];
            let c2 = p * jw[q];
            for a in 0..8 {
                for bn in 0..8 {
                    let (ba, bb) = (&bq[q][a], &bq[q][bn]);
                    for i in 0..3 {
                        for kk in 0..3 {
                            k[(3 * a + i, 3 * bn + kk)] +=
                                c1 * ba[i] * bb[kk] + c2 * (ba[i] * bb[kk] - bb[i] * ba[kk]);
                        }
                    }
                }
            }
        }
    }
    Hex8Out {
        energy: energy + vol_energy,
        theta,
        pressure: pmean,
        vol_energy,
        dv,
    }
}
