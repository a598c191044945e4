//! 1-D fibre elements embedded in a host hexahedron.
//!
//! End points sit at fixed natural coordinates ξ_a, ξ_b of the host, so the fibre vector
//! is `d = Σ_n c_n x_n` with `c_n = N_n(ξ_b) − N_n(ξ_a)` and its length `ℓ = |d|`
//! follows the continuum. A fibre carrying the axial force N(ℓ) contributes
//!
//! ```text
//! f_n = N c_n d/ℓ,    K_nm = c_n c_m [N′(ℓ) d̂ d̂ᵀ + (N/ℓ)(I − d̂ d̂ᵀ)]
//! ```
//!
//! to the host's 24 dofs (the second term is the geometric stiffness).

use nalgebra::{Matrix3, Vector3};

use super::hex8::{shape, Mat24, Vec24};

/// Geometry of an embedded fibre: the 8 interpolation weights c_n.
#[derive(Clone, Copy, Debug)]
pub struct LineGeom {
    pub c: [f64; 8],
}

impl LineGeom {
    pub fn new(xi_a: [f64; 3], xi_b: [f64; 3]) -> Self {
        let (na, nb) = (shape(xi_a), shape(xi_b));
        LineGeom {
            c: std::array::from_fn(|n| nb[n] - na[n]),
        }
    }

    /// Current fibre vector d.
    pub fn vector(&self, x: &[[f64; 3]; 8]) -> Vector3<f64> {
        let mut d = Vector3::zeros();
        for n in 0..8 {
            d += self.c[n] * Vector3::new(x[n][0], x[n][1], x[n][2]);
        }
        d
    }

    pub fn length(&self, x: &[[f64; 3]; 8]) -> f64 {
        self.vector(x).norm()
    }

    /// Adds the contribution of axial force `n` with slope `dn` = dN/dℓ to `f` and `k`.
    pub fn add_force(
        &self,
        x: &[[f64; 3]; 8],
        n: f64,
        dn: f64,
        f: &mut Vec24,
        k: Option<&mut Mat24>,
    ) {
        let d = self.vector(x);
        let l = d.norm();
        if l <= 0.0 {
            return;
        }
        let e = d / l;
        for a in 0..8 {
            for i in 0..3 {
                f[3 * a + i] += n * self.c[a] * e[i];
            }
        }
        if let Some(k) = k {
            let ee = e * e.transpose();
            let kl: Matrix3<f64> = dn * ee + (n / l) * (Matrix3::identity() - ee);
            for a in 0..8 {
                for b in 0..8 {
                    let cab = self.c[a] * self.c[b];
                    for i in 0..3 {
                        for j in 0..3 {
                            k[(3 * a + i, 3 * b + j)] += cab * kl[(i, j)];
                        }
                    }
                }
            }
        }
    }
}
