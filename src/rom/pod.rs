//! Mass-weighted proper orthogonal decomposition of displacement snapshots by the method
//! of snapshots: with W = M^{1/2} S / √m̄ (M the lumped mass of the free dofs, m̄ its mean),
//! the eigenvectors φ_i of the snapshot Gram matrix C = Wᵀ W (faer's symmetric
//! eigendecomposition) give the modes v_i = S φ_i / √λ_i, orthonormal in ⟨a, b⟩ = aᵀ M b / m̄.
//! The λ_i are the snapshot energies each mode captures.

use faer::{Mat, Side};

/// POD modes of the snapshots.
#[derive(Clone, Debug)]
pub struct Pod {
    /// Modes, each over the free dofs, orthonormal in the scaled mass inner product.
    pub modes: Vec<Vec<f64>>,
    /// Eigenvalues of C in decreasing order (all of them, not only the kept modes).
    pub energy: Vec<f64>,
}

/// Scaled mass inner product aᵀ M b / m̄.
pub fn mdot(mass: &[f64], mbar: f64, a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .zip(mass)
        .map(|((x, y), m)| x * y * m)
        .sum::<f64>()
        / mbar
}

/// The first `k` POD modes of `snapshots` (each over the free dofs) in the inner product
/// of the diagonal `mass` (mean `mbar`). Modes whose energy is below 1e-12 of the first
/// are dropped, so fewer than `k` may come back. Re-orthonormalised twice by
/// Gram–Schmidt in the same inner product.
pub fn pod(snapshots: &[Vec<f64>], mass: &[f64], mbar: f64, k: usize) -> Pod {
    let m = snapshots.len();
    let n = mass.len();
    if m == 0 {
        return Pod {
            modes: Vec::new(),
            energy: Vec::new(),
        };
    }
    let sq: Vec<f64> = mass.iter().map(|v| (v / mbar).sqrt()).collect();
    let w = Mat::<f64>::from_fn(n, m, |i, j| sq[i] * snapshots[j][i]);
    let c = w.transpose() * &w;
    let energy: Vec<f64>;
    let mut modes = Vec::new();
    match c.self_adjoint_eigen(Side::Lower) {
        Ok(evd) => {
            let s = evd.S().column_vector();
            let u = evd.U();
            // Ascending from faer: walk from the top.
            energy = (0..m).rev().map(|i| s[i].max(0.0)).collect();
            let top = energy[0].max(1e-300);
            for (rank, i) in (0..m).rev().enumerate() {
                if rank >= k || energy[rank] < 1e-12 * top {
                    break;
                }
                let scale = 1.0 / energy[rank].sqrt();
                let mut v = vec![0.0; n];
                for (j, snap) in snapshots.iter().enumerate() {
                    let phi = u[(j, i)] * scale;
                    for (vd, sd) in v.iter_mut().zip(snap) {
                        *vd += phi * sd;
                    }
                }
                modes.push(v);
            }
        }
        Err(_) => energy = Vec::new(),
    }
    orthonormalize(&mut modes, mass, mbar);
    Pod { modes, energy }
}

/// Two passes of modified Gram–Schmidt in the scaled mass inner product; drops vectors
/// that become (numerically) dependent.
pub fn orthonormalize(modes: &mut Vec<Vec<f64>>, mass: &[f64], mbar: f64) {
    for _ in 0..2 {
        let mut out: Vec<Vec<f64>> = Vec::with_capacity(modes.len());
        for mut v in modes.drain(..) {
            let before = mdot(mass, mbar, &v, &v).sqrt();
            for o in &out {
                let c = mdot(mass, mbar, o, &v);
                for (a, b) in v.iter_mut().zip(o) {
                    *a -= c * b;
                }
            }
            let nv = mdot(mass, mbar, &v, &v).sqrt();
            if nv > 1e-10 * before && nv > 0.0 {
                v.iter_mut().for_each(|a| *a /= nv);
                out.push(v);
            }
        }
        *modes = out;
    }
}
