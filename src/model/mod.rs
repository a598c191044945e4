//! The tibialis anterior muscle as a co-simulation model: inputs → state → outputs.
//! SI units at this interface (m, m/s, N, rad); the solver inside works in mm, N, MPa.
//!
//! API CONTRACT used by the FMI layer (`crate::fmi`). The body below is a TEMPORARY
//! lumped placeholder so that the FMI layer can be built and tested while the finite-
//! element model is wired in; it is replaced by the FE model before release.

use serde::{Deserialize, Serialize};

use crate::params::{IntegratorKind, Materials, NonlinearSolver, SolverKind, Time};

/// Everything that configures a muscle instance (FMU parameters map onto these fields).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ModelConfig {
    /// Mesh refinement level: 0 coarse, 1 default (≈ 390 hex8), 2, 3 finest.
    pub mesh_level: u32,
    /// Use the paper's three heads A, B, C instead of the two unipennate halves.
    pub three_heads: bool,
    pub materials: Materials,
    pub solver: NonlinearSolver,
    pub time: Time,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            mesh_level: 1,
            three_heads: false,
            materials: Materials::default(),
            solver: NonlinearSolver::default(),
            time: Time::default(),
        }
    }
}

impl ModelConfig {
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
            ("solver.volume_tol", self.solver.volume_tol),
            ("time.max_step", self.time.max_step),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(ModelError::InvalidParameter(format!(
                    "{name} = {v} must be finite and > 0"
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

/// Inputs at one instant (SI).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Inputs {
    /// Muscle–tendon length (m).
    pub mtu_length: f64,
    /// Its rate (m/s), used to move the tendon end inside a step.
    pub mtu_velocity: f64,
    /// Whole-muscle activation in [0, 1].
    pub activation: f64,
    /// Per-compartment factor on `activation`, in [0, 1], one per `Muscle::compartment_names()`.
    pub drives: Vec<f64>,
}

/// Outputs of the current converged state (SI).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Outputs {
    pub tendon_force: f64,
    pub fascicle_superficial_length: f64,
    pub fascicle_deep_length: f64,
    pub fascicle_superficial_pennation: f64,
    pub fascicle_deep_pennation: f64,
    /// dF/dL_MT of the converged state (N/m).
    pub tendon_stiffness: f64,
    /// Largest element volume error max |J̄ − 1|.
    pub volume_error: f64,
    /// Nonlinear iterations in the last `step`.
    pub iterations: u64,
    /// Numeric factorisations in the last `step`.
    pub factorizations: u64,
}

#[derive(Clone, Debug, PartialEq)]
pub enum ModelError {
    /// A parameter is out of range; the message names it.
    InvalidParameter(String),
    /// An input is out of range or not finite; the message names it.
    InvalidInput(String),
    /// The step did not converge (the state is that of the start of the step).
    NotConverged(String),
    /// A serialised state could not be read.
    BadState(String),
}

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModelError::InvalidParameter(s) => write!(f, "invalid parameter: {s}"),
            ModelError::InvalidInput(s) => write!(f, "invalid input: {s}"),
            ModelError::NotConverged(s) => write!(f, "step did not converge: {s}"),
            ModelError::BadState(s) => write!(f, "bad FMU state: {s}"),
        }
    }
}

impl std::error::Error for ModelError {}

/// One muscle instance. `Send` (instances may live on different threads).
pub struct Muscle {
    cfg: ModelConfig,
    // placeholder state
    l: f64,
    a: f64,
    f: f64,
    iters: u64,
}

impl Muscle {
    /// Builds the mesh and the solver structures (symbolic factorisation) for `cfg`.
    pub fn new(cfg: &ModelConfig) -> Result<Muscle, ModelError> {
        cfg.validate()?;
        Ok(Muscle {
            cfg: cfg.clone(),
            l: 0.3,
            a: 0.0,
            f: 0.0,
            iters: 0,
        })
    }

    pub fn config(&self) -> &ModelConfig {
        &self.cfg
    }

    /// Compartment names in input order ("superficial", "deep"; or "A", "B", "C").
    pub fn compartment_names(&self) -> Vec<String> {
        if self.cfg.three_heads {
            vec!["A".into(), "B".into(), "C".into()]
        } else {
            vec!["superficial".into(), "deep".into()]
        }
    }

    /// Checks inputs: finite, activation and drives in [0, 1], length in the model's range.
    pub fn check_inputs(&self, u: &Inputs) -> Result<(), ModelError> {
        if !(u.mtu_length.is_finite() && (0.25..=0.36).contains(&u.mtu_length)) {
            return Err(ModelError::InvalidInput(format!(
                "mtu.length = {} m outside [0.25, 0.36] m",
                u.mtu_length
            )));
        }
        if !u.mtu_velocity.is_finite() || u.mtu_velocity.abs() > 5.0 {
            return Err(ModelError::InvalidInput(format!(
                "mtu.velocity = {} m/s must be finite with |v| ≤ 5 m/s",
                u.mtu_velocity
            )));
        }
        if !(u.activation.is_finite() && (0.0..=1.0).contains(&u.activation)) {
            return Err(ModelError::InvalidInput(format!(
                "activation = {} outside [0, 1]",
                u.activation
            )));
        }
        Ok(())
    }

    /// Quasi-static passive equilibrium at `u.mtu_length`, time reset to 0.
    pub fn initialize(&mut self, u: &Inputs) -> Result<(), ModelError> {
        self.check_inputs(u)?;
        self.l = u.mtu_length;
        self.a = 0.0;
        self.f = 1000.0 * (self.l - 0.29).max(0.0);
        Ok(())
    }

    /// Advances from `t` to `t + h` with inputs held (activation) / ramped (length, using
    /// velocity) over the step. On `Err` the state is exactly that at `t`.
    pub fn step(&mut self, _t: f64, h: f64, u: &Inputs) -> Result<(), ModelError> {
        self.check_inputs(u)?;
        if !(h.is_finite() && h > 0.0) {
            return Err(ModelError::InvalidInput(format!(
                "step size {h} s must be > 0"
            )));
        }
        self.l = u.mtu_length;
        self.a = u.activation;
        self.f = 1000.0 * (self.l - 0.29).max(0.0) + 280.0 * self.a;
        self.iters = 1;
        Ok(())
    }

    pub fn outputs(&mut self) -> Outputs {
        Outputs {
            tendon_force: self.f,
            fascicle_superficial_length: 0.09,
            fascicle_deep_length: 0.09,
            fascicle_superficial_pennation: 0.17,
            fascicle_deep_pennation: 0.17,
            tendon_stiffness: 1000.0,
            volume_error: 0.0,
            iterations: self.iters,
            factorizations: self.iters,
        }
    }

    /// Serialises the complete dynamic state (bit-exact round trip).
    pub fn save_state(&self) -> Vec<u8> {
        let mut v = Vec::new();
        for x in [self.l, self.a, self.f] {
            v.extend_from_slice(&x.to_le_bytes());
        }
        v
    }

    /// Restores a state written by `save_state` of an instance with the same config.
    /// Corrupted or truncated bytes give `Err(BadState)` and leave the state unchanged.
    pub fn load_state(&mut self, b: &[u8]) -> Result<(), ModelError> {
        if b.len() != 24 {
            return Err(ModelError::BadState("wrong length".into()));
        }
        let g = |i: usize| f64::from_le_bytes(b[8 * i..8 * i + 8].try_into().unwrap());
        self.l = g(0);
        self.a = g(1);
        self.f = g(2);
        Ok(())
    }

    /// Back to the state right after `new` (for sweeps through `fmi2Reset`).
    pub fn reset(&mut self) {
        self.l = 0.3;
        self.a = 0.0;
        self.f = 0.0;
    }
}

#[allow(dead_code)]
fn _uses(_: SolverKind, _: IntegratorKind) {}
