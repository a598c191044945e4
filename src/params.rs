//! Typed parameter hierarchy with defaults: one source for the CLI, the FMU parameters
//! and the docs. Units: mm, N, MPa, s unless a field says otherwise.

use serde::{Deserialize, Serialize};

/// Mooney–Rivlin shear moduli μ (MPa) per tissue (Lemos et al. 2005) and the a/b split.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Materials {
    pub mu_muscle: f64,
    pub mu_superficial_aponeurosis: f64,
    pub mu_central_aponeurosis: f64,
    pub mu_tendon: f64,
    /// Fraction of μ/2 carried by the I₁ term: a = β μ/2, b = (1 − β) μ/2. β = 0.5 gives a = b = μ/4.
    pub mr_beta: f64,
    /// Bulk-like penalty of the element-volume constraint, as a multiple of the tissue's μ.
    pub kappa_over_mu: f64,
    /// Tendon fibre Young's modulus E (MPa), toe parameters α and w.
    pub tendon_e: f64,
    pub tendon_alpha: f64,
    pub tendon_w: f64,
    /// Lower bound of the active stiffness k(r₀) = max(f′(r₀), k_min) (N/mm² per unit r).
    pub k_min: f64,
    /// Maximal shortening velocity v₀ in optimal lengths per second (v₀ = this × L_opt / s).
    pub v0_per_lopt: f64,
    /// Density (t/mm³).
    pub density: f64,
}

impl Default for Materials {
    fn default() -> Self {
        Materials {
            mu_muscle: 0.015,
            mu_superficial_aponeurosis: 15.0,
            mu_central_aponeurosis: 2.0,
            mu_tendon: 10.0,
            mr_beta: 0.5,
            kappa_over_mu: 2.0e4,
            tendon_e: 2000.0,
            tendon_alpha: 0.015,
            tendon_w: 0.15,
            k_min: 0.05,
            v0_per_lopt: 10.0,
            density: 1.06e-9,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SolverKind {
    /// Full Newton: a fresh factorisation every iteration (the paper's reference).
    Newton,
    /// Broyden's secant method on one factorisation (the paper's alternative).
    Broyden,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum IntegratorKind {
    Houbolt,
    QuasiStatic,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NonlinearSolver {
    pub kind: SolverKind,
    /// Converged when ‖R‖ ≤ max(abs_tol, rel_tol · ‖R₀‖) and the update is below du_tol (mm).
    pub rel_tol: f64,
    pub abs_tol: f64,
    pub du_tol: f64,
    pub max_iterations: usize,
    /// Broyden: iterations before a fresh factorisation is forced.
    pub max_broyden_updates: usize,
    /// Largest relative volume error |J̄ − 1| accepted at convergence (augmented-Lagrangian
    /// pressure updates run until it holds).
    pub volume_tol: f64,
    pub max_cutbacks: usize,
}

impl Default for NonlinearSolver {
    fn default() -> Self {
        NonlinearSolver {
            kind: SolverKind::Newton,
            rel_tol: 1e-9,
            abs_tol: 1e-5,
            du_tol: 1e-6,
            max_iterations: 25,
            max_broyden_updates: 12,
            volume_tol: 1e-3,
            max_cutbacks: 6,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Time {
    pub integrator: IntegratorKind,
    /// Largest internal time step (s).
    pub max_step: f64,
}

impl Default for Time {
    fn default() -> Self {
        Time {
            integrator: IntegratorKind::Houbolt,
            max_step: 0.005,
        }
    }
}
