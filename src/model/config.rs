//! The configuration of one muscle: the top of the parameter hierarchy.
//!
//! [`ModelConfig`] holds, in this order of the FMU's variable names: the fidelity preset
//! (`fidelity`, `mesh_level`), the muscle's geometry ([`TaParams`], `geometry.*`), its
//! materials ([`Materials`], `materials.*`), the nonlinear solver ([`NonlinearSolver`],
//! `solver.*`) and the time integration ([`Time`], `time.*`). The sub-structures live next
//! to the code that uses them (`crate::params` for materials, solver and time,
//! `crate::ta::geometry` for the geometry); the serde names are the JSON keys of
//! `--config` files and the FMU's variable names, and do not change.

use serde::{Deserialize, Serialize};

use super::ModelError;
use crate::params::{Fidelity, Materials, ModelOrder, NonlinearSolver, Time};
use crate::ta::TaParams;

/// Everything that configures a muscle instance (FMU parameters map onto these fields).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ModelConfig {
    /// The preset this configuration was built from (see [`Fidelity`]); the fields it
    /// sets may have been changed since.
    pub fidelity: Fidelity,
    /// Mesh refinement level: 0 coarse (230 hex8), 1 default (824), 2 (1612), 3 finest
    /// (6368).
    pub mesh_level: u32,
    /// Element divisions that replace those of `mesh_level` (convergence studies that
    /// refine one direction at a time); `None` for the level's own (not written then).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub divisions: Option<crate::ta::geometry::Divisions>,
    /// Use the paper's three heads A, B, C instead of the two unipennate halves.
    pub three_heads: bool,
    pub geometry: TaParams,
    pub materials: Materials,
    pub solver: NonlinearSolver,
    pub time: Time,
    /// The full finite-element model, or the reduced-order model trained on it
    /// (`model.order`; not set by a preset, not part of the reduced model's hash).
    pub order: ModelOrder,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            fidelity: Fidelity::Default,
            mesh_level: Fidelity::Default.preset().mesh_level,
            divisions: None,
            three_heads: false,
            geometry: TaParams::default(),
            materials: Materials::default(),
            solver: NonlinearSolver::default(),
            time: Time::default(),
            order: ModelOrder::Full,
        }
    }
}

impl ModelConfig {
    /// The default configuration with the preset `f` applied.
    pub fn preset(f: Fidelity) -> ModelConfig {
        let mut c = ModelConfig::default();
        c.apply_fidelity(f);
        c
    }

    /// Sets the fields of the preset `f` (mesh level, solver, integrator, internal step,
    /// local error tolerance, absolute tolerance) and records `f`; everything else is kept.
    pub fn apply_fidelity(&mut self, f: Fidelity) {
        let p = f.preset();
        self.fidelity = f;
        self.mesh_level = p.mesh_level;
        self.solver.kind = p.solver;
        self.time.integrator = p.integrator;
        self.time.max_step = p.max_step;
        self.time.tolerance = p.step_tol;
        self.solver.abs_tol = p.abs_tol;
    }

    /// Checks ranges; the error text names the offending field and its allowed range.
    pub fn validate(&self) -> Result<(), ModelError> {
        let m = &self.materials;
        let pos = [
            ("materials.mu_muscle", m.mu_muscle),
            (
                "materials.mu_superficial_aponeurosis",
                m.mu_superficial_aponeurosis,
            ),
            ("materials.mu_central_aponeurosis", m.mu_central_aponeurosis),
            ("materials.mu_tendon", m.mu_tendon),
            ("materials.kappa_over_mu", m.kappa_over_mu),
            ("materials.tendon_e", m.tendon_e),
            ("materials.tendon_w", m.tendon_w),
            ("materials.k_min", m.k_min),
            ("materials.v0_per_lopt", m.v0_per_lopt),
            ("materials.density", m.density),
            ("solver.rel_tol", self.solver.rel_tol),
            ("solver.abs_tol", self.solver.abs_tol),
            ("solver.reduced_abs_tol", self.solver.reduced_abs_tol),
            ("solver.volume_tol", self.solver.volume_tol),
            ("solver.du_tol", self.solver.du_tol),
            ("time.max_step", self.time.max_step),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(ModelError::InvalidParameter(format!(
                    "{name} = {v} must be finite and > 0"
                )));
            }
        }
        let beta = m.fibre_damping;
        if !(beta.is_finite() && (0.0..=10.0).contains(&beta)) {
            return Err(ModelError::InvalidParameter(format!(
                "materials.fibre_damping = {beta} must lie in [0, 10] (0: no damping)"
            )));
        }
        let tol = self.time.tolerance;
        if !(tol.is_finite() && (0.0..=10.0).contains(&tol)) {
            return Err(ModelError::InvalidParameter(format!(
                "time.tolerance = {tol} mm must lie in [0, 10] (0: fixed internal steps)"
            )));
        }
        let s = &self.solver;
        let limit = s.reduced_residual_limit;
        if !(limit.is_finite() && limit >= 0.0) {
            return Err(ModelError::InvalidParameter(format!(
                "solver.reduced_residual_limit = {limit} N must be finite and >= 0 (0: no check)"
            )));
        }
        let at_most_one = [
            ("solver.rel_tol", s.rel_tol),
            ("solver.volume_tol", s.volume_tol),
            ("time.max_step", self.time.max_step),
        ];
        if let Some((name, v)) = at_most_one.into_iter().find(|(_, v)| *v > 1.0) {
            return Err(ModelError::InvalidParameter(format!(
                "{name} = {v} must be at most 1"
            )));
        }
        let counts = [
            ("solver.max_iterations", s.max_iterations, 1, 1000),
            ("solver.max_broyden_updates", s.max_broyden_updates, 1, 1000),
            ("solver.max_cutbacks", s.max_cutbacks, 0, 30),
        ];
        for (name, v, lo, hi) in counts {
            if !(lo..=hi).contains(&v) {
                return Err(ModelError::InvalidParameter(format!(
                    "{name} = {v} must lie in [{lo}, {hi}]"
                )));
            }
        }
        if !(0.0..=1.0).contains(&m.mr_beta) {
            return Err(ModelError::InvalidParameter(format!(
                "materials.mr_beta = {} must lie in [0, 1]",
                m.mr_beta
            )));
        }
        if !(0.0..1.0).contains(&m.tendon_alpha) {
            return Err(ModelError::InvalidParameter(format!(
                "materials.tendon_alpha = {} must lie in [0, 1)",
                m.tendon_alpha
            )));
        }
        if self.mesh_level > 3 {
            return Err(ModelError::InvalidParameter(format!(
                "mesh_level = {} must be 0, 1, 2 or 3",
                self.mesh_level
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{IntegratorKind, SolverKind};

    #[test]
    fn default_preset_is_the_default_config() {
        assert_eq!(
            ModelConfig::preset(Fidelity::Default),
            ModelConfig::default()
        );
        assert_eq!(ModelConfig::default().fidelity, Fidelity::Default);
        let text = serde_json::to_string(&ModelConfig::default()).unwrap();
        assert!(text.contains("\"fidelity\":\"default\""), "{text}");
        // A configuration file without the field is read as the default preset.
        let mut v = serde_json::to_value(ModelConfig::preset(Fidelity::Fast)).unwrap();
        v.as_object_mut().unwrap().remove("fidelity");
        let c: ModelConfig = serde_json::from_value(v).unwrap();
        assert_eq!(c.fidelity, Fidelity::Default);
        assert_eq!(c.mesh_level, Fidelity::Fast.preset().mesh_level);
    }

    #[test]
    fn a_preset_sets_its_fields_and_no_others() {
        let mut base = ModelConfig {
            three_heads: true,
            geometry: TaParams {
                width_mm: TaParams::default().width_mm + 1.0,
                ..TaParams::default()
            },
            ..ModelConfig::default()
        };
        base.materials.mu_muscle = 0.02;
        base.solver.rel_tol = 1e-7;
        base.solver.max_cutbacks = 3;
        base.solver.max_iterations = 40;
        base.solver.volume_tol = 2e-3;
        for f in Fidelity::ALL {
            let mut c = base.clone();
            c.mesh_level = 3;
            c.solver.kind = SolverKind::Broyden;
            c.apply_fidelity(f);
            let p = f.preset();
            assert_eq!(c.fidelity, f);
            assert_eq!(c.mesh_level, p.mesh_level, "{f:?}");
            assert_eq!(c.solver.kind, p.solver, "{f:?}");
            assert_eq!(c.time.integrator, p.integrator, "{f:?}");
            assert_eq!(c.time.max_step, p.max_step, "{f:?}");
            assert_eq!(c.solver.abs_tol, p.abs_tol, "{f:?}");
            // everything else is that of the configuration it was applied to
            let mut rest = c.clone();
            rest.fidelity = base.fidelity;
            rest.mesh_level = base.mesh_level;
            rest.solver.kind = base.solver.kind;
            rest.time = base.time.clone();
            rest.solver.abs_tol = base.solver.abs_tol;
            assert_eq!(rest, base, "{f:?}");
            assert!(c.validate().is_ok(), "{f:?}");
            assert_eq!(ModelConfig::preset(f).geometry, TaParams::default());
        }
    }

    #[test]
    fn presets_are_ordered_by_cost() {
        let [fast, default, reference] = Fidelity::ALL.map(Fidelity::preset);
        assert!(fast.mesh_level < default.mesh_level && default.mesh_level < reference.mesh_level);
        assert!(fast.max_step >= default.max_step && default.max_step > reference.max_step);
        assert!(fast.abs_tol >= default.abs_tol && default.abs_tol > reference.abs_tol);
        assert_eq!(fast.integrator, IntegratorKind::QuasiStatic);
        assert_eq!(reference.integrator, IntegratorKind::Houbolt);
    }
}
