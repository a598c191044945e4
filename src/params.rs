//! Typed parameter hierarchy with defaults: one source for the CLI, the FMU parameters
//! and the docs. Units: mm, N, MPa, s unless a field says otherwise.
//!
//! The hierarchy, with the JSON key / FMU variable prefix of each level:
//!
//! ```text
//! model::ModelConfig                 (top: fidelity, mesh_level, divisions, three_heads)
//! ├── geometry:  ta::TaParams        geometry.*   the muscle's shape and architecture
//! ├── materials: params::Materials   materials.*  constitutive constants per tissue
//! ├── solver:    params::NonlinearSolver solver.* tolerances and iteration limits
//! └── time:      params::Time        time.*       integrator and largest internal step
//! ```
//!
//! `Fidelity` presets set a few fields across the levels (`Fidelity::preset`); every
//! default of this module is the `default` preset's value. Each struct lives next to the
//! code that reads it; `ModelConfig::validate` checks the ranges of all levels.

use serde::{Deserialize, Serialize};

/// `ModelConfig::materials` (`materials.*`): Mooney–Rivlin shear moduli μ (MPa) per
/// tissue (Lemos et al. 2005) and the a/b split, the tendon law, the active fibre law.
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
    /// Passive fibre damping β: a linear damper in parallel with every fibre segment,
    /// σ_d = β·f(1)·ℓ̇/(v₀ℓ_opt) ([`crate::material::active::ActiveLaw::damping_stress`];
    /// Millard et al. 2013's form, β = 0.1 there). 0 (no damping, Lemos et al.'s model)
    /// by default; a zero does not enter the reduced models' model hash
    /// (`rom::file::model_hash`), so files trained before this field stay valid.
    pub fibre_damping: f64,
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
            fibre_damping: 0.0,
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

/// Which model steps the muscle (`model.order`): the finite-element model itself, or
/// the reduced-order model trained on it (`crate::rom`, a basis shipped in the FMU's
/// `resources/rom/` for the preset's mesh, geometry and materials).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelOrder {
    #[default]
    Full,
    Reduced,
}

/// A name that is none of an enum's names (on the command line or in a setting).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownName {
    /// What was being named: "solver", "integrator", "fidelity".
    pub kind: &'static str,
    pub given: String,
    pub choices: &'static [&'static str],
}

impl std::fmt::Display for UnknownName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "unknown {} '{}' ({})",
            self.kind,
            self.given,
            self.choices.join(" | ")
        )
    }
}

impl std::error::Error for UnknownName {}

/// `ALL`, `name()` (the lowercase name used in JSON, on the CLI and in the FMU's
/// enumerations), `Display` and `FromStr` of a configuration enum, from one list.
macro_rules! named_enum {
    ($ty:ident, $kind:literal, [$($var:ident = $name:literal),+ $(,)?]) => {
        impl $ty {
            pub const ALL: [$ty; [$($name),+].len()] = [$($ty::$var),+];

            /// The lowercase name, as in JSON and on the command line.
            pub const fn name(self) -> &'static str {
                match self {
                    $($ty::$var => $name),+
                }
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl std::str::FromStr for $ty {
            type Err = UnknownName;
            fn from_str(s: &str) -> Result<$ty, UnknownName> {
                $ty::ALL
                    .into_iter()
                    .find(|v| v.name() == s)
                    .ok_or_else(|| UnknownName {
                        kind: $kind,
                        given: s.to_string(),
                        choices: &[$($name),+],
                    })
            }
        }
    };
}

named_enum!(
    SolverKind,
    "solver",
    [Newton = "newton", Broyden = "broyden"]
);
named_enum!(
    IntegratorKind,
    "integrator",
    [Houbolt = "houbolt", QuasiStatic = "quasistatic"]
);
named_enum!(
    ModelOrder,
    "model order",
    [Full = "full", Reduced = "reduced"]
);
named_enum!(
    Fidelity,
    "fidelity",
    [Fast = "fast", Default = "default", Reference = "reference"]
);

/// One switch for the cost/accuracy trade-off. A preset sets these fields of the model
/// configuration and no others (geometry, materials and the other solver settings stay):
///
/// | preset      | `mesh_level`  | `solver.kind` | `time.integrator` | `time.max_step` | `time.tolerance` | `solver.abs_tol` |
/// |-------------|---------------|---------------|-------------------|-----------------|------------------|------------------|
/// | `fast`      | 0 (230 hex8)  | Newton        | quasi-static      | 10 ms           | 0 (fixed steps)  | 1e-3 N           |
/// | `default`   | 1 (824 hex8)  | Newton        | Houbolt           | 1/300 s (3.33 ms) | 0 (fixed steps)  | 1e-3 N           |
/// | `reference` | 2 (1612 hex8) | Newton        | Houbolt           | 2.5 ms          | 0 (fixed steps)  | 1e-6 N           |
///
/// The error-controlled internal steps (`time.tolerance` > 0) are not a preset's yet: with
/// 0.03 mm the gait-like cycle communicated every 10 ms and every 1 ms (the same input
/// signal) agrees within 0.23 % in tendon force instead of 2.14 % (`cargo run --release
/// --example comm_step -- default 5:0 5:0.3 5:0.1 5:0.03`: 2.14 / 1.36 / 0.90 / 0.23 %),
/// at about twice the factorisations; but after a release the muscle then rings on its
/// tendon (±5 N at ≈ 70 Hz, still ±4 N 200 ms later; `examples/release_ringing.py`,
/// `docs/bench/release_ringing.png`), which the fixed 5 ms steps damp numerically within
/// 20 ms: Lemos et al.'s model has no tissue viscosity, and the resolved solution shows
/// it. The passive fibre damper (`Materials::fibre_damping`, β = 0.1) removes the ringing
/// and gives the held-out trajectories a time-converged answer (README, "Fibre
/// damping"); it is not the default yet: it carries compression through slack fibres
/// (a passive muscle shortened at 1 m/s pushes on its tendon), and the shipped reduced
/// models and the measured figures are those of the undamped model.
///
/// On quasi-static steps (`fast`) the tolerance chooses the steps too. On the held-out
/// random trajectories (seeds 2000–2003, activation jumps and releases) the `fast` model's
/// time error, against itself on 0.5 ms steps (which are within 0.54 % of 0.25 ms), is
/// 14.3 % at worst on the fixed 10 ms steps and 1.8 % at 0.3 mm, the largest tolerance
/// tried that keeps it within 2.5 %, half of `fast`'s 5 % budget (`cargo run --release
/// --example qs_tolerance`, `docs/rom/steps/qs_tolerance.txt`). On the bench's gait-like
/// cycle that takes the reduced `fast` model from 5.16 to 3.45 % against the reference,
/// at 1.02× OpenSim Millard's cost (`docs/rom/steps/tendon_bed.txt`,
/// `docs/bench/millard-rom-tendon-bed.txt`; 5.22 → 3.54 % at 0.9× with the file trained
/// before the tendon's bed, `docs/bench/millard-rom-fast-qs-tol.txt`). It is not
/// `fast`'s setting either: a release is a jump between two quasi-static equilibria that
/// no shorter step makes smaller, so the control repeats its hard solve at ever shorter
/// steps, and the stability map's (`myofem envelope`, off the tendon's bed) hardest `fast`
/// step goes from 51 / 59 / 69 to 445 / 436 / 528 factorisations at 1 / 10 / 20 ms, and the whole map takes
/// ten times the factorisations (`docs/envelope/fast-step-tol-0.3/README.md`, which also
/// gives the variants measured and not kept). An importer that wants the accuracy sets
/// `time.tolerance`.
///
/// `default`'s internal step, 1/300 s (three steps per 10 ms communication step), is set
/// by the time error on the bench's gait-like cycle against `reference`, the one part of
/// that error the mesh does not set: the reduced `default` model (`rom/default-3.3ms.rom`)
/// is 1.52 % off in force on 5 ms steps, 0.77 % on 1/300 s and 0.61 % on 2.5 ms, the full
/// model 1.52 / 0.73 / 0.56 % (`cargo run --release --example rom_steps --
/// rom/default-3.3ms.rom 5 3.3333333333333335 2.5`; `myofem bench`; README, "Reduced-order
/// model", which also gives the reference's own time error). 5 ms, the step up to commit
/// fc3d8b0, misses the 1 % goal on the time step alone; 1/300 s is the longest step
/// dividing a 10 ms communication step that meets it.
///
/// `default` is `ModelConfig::default()`. The values live in [`Fidelity::preset`] only.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fidelity {
    Fast,
    #[default]
    Default,
    Reference,
}

/// The configuration fields a [`Fidelity`] preset sets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Preset {
    pub mesh_level: u32,
    pub solver: SolverKind,
    pub integrator: IntegratorKind,
    /// Largest internal time step (s).
    pub max_step: f64,
    /// Absolute residual tolerance (N).
    pub abs_tol: f64,
    /// Local error tolerance of the internal steps (mm; 0: fixed steps).
    pub step_tol: f64,
}

impl Fidelity {
    /// The preset values (the one table of them; the defaults of `ModelConfig`,
    /// `NonlinearSolver` and `Time` read the `Default` row).
    pub const fn preset(self) -> Preset {
        match self {
            Fidelity::Fast => Preset {
                mesh_level: 0,
                solver: SolverKind::Newton,
                integrator: IntegratorKind::QuasiStatic,
                max_step: 0.01,
                abs_tol: 1e-3,
                step_tol: 0.0,
            },
            Fidelity::Default => Preset {
                mesh_level: 1,
                solver: SolverKind::Newton,
                integrator: IntegratorKind::Houbolt,
                max_step: 1.0 / 300.0,
                abs_tol: 1e-3,
                step_tol: 0.0,
            },
            Fidelity::Reference => Preset {
                mesh_level: 2,
                solver: SolverKind::Newton,
                integrator: IntegratorKind::Houbolt,
                max_step: 0.0025,
                abs_tol: 1e-6,
                step_tol: 0.0,
            },
        }
    }
}

impl Fidelity {
    /// What the preset sets, in FMU variable names (as in `modelDescription.xml`).
    pub fn describe(self) -> String {
        let p = self.preset();
        format!(
            "mesh.level {}, solver.method {}, integrator {}, time.max_step {} s, time.tolerance {} mm, solver.abs_tol {:e} N",
            p.mesh_level,
            p.solver,
            p.integrator,
            // Eight decimals: 1/300 s reads 0.00333333 (the value is the exact quotient).
            (p.max_step * 1e8).round() / 1e8,
            p.step_tol,
            p.abs_tol
        )
    }
}

/// `ModelConfig::solver` (`solver.*`): the nonlinear solver and its stopping rules.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NonlinearSolver {
    pub kind: SolverKind,
    /// Converged when ‖R‖ ≤ max(abs_tol, rel_tol · ‖R₀‖) and the update is below du_tol (mm).
    pub rel_tol: f64,
    pub abs_tol: f64,
    /// Absolute residual tolerance (N) of the reduced model's solves (`model.order` =
    /// reduced), in place of `abs_tol`. 2e-2 N, a documented choice: on the gait-like
    /// cycle it moves the reduced `default` model's force by at most 0.04 N (0.02 % of its
    /// peak, a third of that model's own 0.06 % against its full model) and takes 3.05
    /// residual evaluations per internal step against 4.75 at 1e-3 N (the sensitivity from
    /// 1e-3 to 0.3 N: README, "Reduced-order model"; `examples/rom_gait.rs --abs-tol`).
    pub reduced_abs_tol: f64,
    /// The reduced model's guard (N; 0 turns it off): every
    /// [`crate::rom::RESIDUAL_CHECK_INTERVAL`] of simulated time the FMU evaluates ‖R‖₂ of the
    /// full model's residual at the lifted reduced state (`Rom::full_residual_norm`),
    /// and above this limit hands the muscle to the full model with a Warning. 200 N,
    /// a documented choice (`examples/rom_indicator.rs`, `docs/rom/README.md`, "Error
    /// indicator"): the shipped models stay at or below 30 N on the gait-like cycle and
    /// four held-out random trajectories, while the same files cut to the first half or
    /// quarter of their displacement basis reach 205–23 800 N. At 200 N the guard fires
    /// on all 20 cut runs, with at most 0.35 % force error in the windows before the
    /// check that fires; at 100 N on the same runs, at 500 N on 15 of them. (Chosen on
    /// the files trained before on 0.2–1.5 Hz: 29 N shipped, 150–17 000 N cut.)
    pub reduced_residual_limit: f64,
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
        let p = Fidelity::Default.preset();
        NonlinearSolver {
            kind: p.solver,
            rel_tol: 1e-9,
            abs_tol: p.abs_tol,
            reduced_abs_tol: 2e-2,
            reduced_residual_limit: 200.0,
            du_tol: 1e-6,
            max_iterations: 25,
            max_broyden_updates: 12,
            volume_tol: 1e-3,
            max_cutbacks: 6,
        }
    }
}

/// `ModelConfig::time` (`time.*`): the time integrator and the largest internal step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Time {
    pub integrator: IntegratorKind,
    /// Largest internal time step (s).
    pub max_step: f64,
    /// Local error tolerance of the internal steps, Houbolt or quasi-static (mm): the root
    /// mean square over the free displacements of a step's difference from their
    /// quadratic extrapolation from the history (≈ h³ |d³u/dt³|). 0: fixed steps of
    /// `max_step` (at most; equal steps per communication step).
    pub tolerance: f64,
}

impl Default for Time {
    fn default() -> Self {
        let Preset {
            integrator,
            max_step,
            step_tol,
            ..
        } = Fidelity::Default.preset();
        Time {
            integrator,
            max_step,
            tolerance: step_tol,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fidelity_names_round_trip_through_serde_and_from_str() {
        for (f, name) in [
            (Fidelity::Fast, "fast"),
            (Fidelity::Default, "default"),
            (Fidelity::Reference, "reference"),
        ] {
            assert_eq!(f.name(), name);
            assert_eq!(serde_json::to_string(&f).unwrap(), format!("\"{name}\""));
            assert_eq!(
                serde_json::from_str::<Fidelity>(&format!("\"{name}\"")).unwrap(),
                f
            );
            assert_eq!(name.parse::<Fidelity>().unwrap(), f);
        }
        assert!(serde_json::from_str::<Fidelity>("\"Fast\"").is_err());
        assert!("medium".parse::<Fidelity>().is_err());
        assert_eq!(Fidelity::default(), Fidelity::Default);
    }

    /// The names of `Display`/`FromStr` are those serde writes and reads, for every
    /// variant, and an unknown name says which names there are.
    #[test]
    fn solver_and_integrator_names_round_trip_through_serde_display_and_from_str() {
        fn check<T>(all: &[T])
        where
            T: Copy + PartialEq + std::fmt::Debug + std::fmt::Display,
            T: std::str::FromStr<Err = UnknownName> + Serialize + for<'de> Deserialize<'de>,
        {
            for &v in all {
                let name = v.to_string();
                assert_eq!(serde_json::to_string(&v).unwrap(), format!("\"{name}\""));
                assert_eq!(
                    serde_json::from_str::<T>(&format!("\"{name}\"")).unwrap(),
                    v
                );
                assert_eq!(name.parse::<T>().unwrap(), v);
            }
            let e = "nope".parse::<T>().unwrap_err();
            assert_eq!(e.given, "nope");
            assert_eq!(e.choices.len(), all.len());
        }
        check(&SolverKind::ALL);
        check(&IntegratorKind::ALL);
        check(&Fidelity::ALL);
        assert_eq!(SolverKind::Broyden.to_string(), "broyden");
        assert_eq!(IntegratorKind::QuasiStatic.to_string(), "quasistatic");
        assert_eq!(
            "euler".parse::<IntegratorKind>().unwrap_err().to_string(),
            "unknown integrator 'euler' (houbolt | quasistatic)"
        );
    }

    #[test]
    fn solver_and_time_defaults_are_the_default_preset() {
        let p = Fidelity::Default.preset();
        assert_eq!(NonlinearSolver::default().kind, p.solver);
        assert_eq!(NonlinearSolver::default().abs_tol, p.abs_tol);
        assert_eq!(Time::default().integrator, p.integrator);
        assert_eq!(Time::default().max_step, p.max_step);
    }
}
