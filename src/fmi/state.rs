//! What an instance's state is made of, shared by `instance` (which holds it) and
//! `snapshot` (which stores it): the life-cycle phase, the masks of the phases each entry
//! point allows, the parameter values set by the importer and the configuration that
//! follows from them.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::variables::{self, vr, DEFAULT_TOLERANCE};
use crate::model::{ModelConfig, Outputs};

/// Life-cycle state of an instance (the FMI 2.0 co-simulation state machine).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
/// Each phase is one bit, so that a set of phases (a `mask`) is a `u32`.
pub enum Phase {
    Instantiated = 1 << 0,
    InitializationMode = 1 << 1,
    StepComplete = 1 << 2,
    StepFailed = 1 << 3,
    Terminated = 1 << 4,
    Error = 1 << 5,
}

impl Phase {
    pub const ALL: [Phase; 6] = [
        Phase::Instantiated,
        Phase::InitializationMode,
        Phase::StepComplete,
        Phase::StepFailed,
        Phase::Terminated,
        Phase::Error,
    ];
    pub fn bit(self) -> u32 {
        self as u32
    }
    pub fn from_u8(b: u8) -> Option<Phase> {
        Phase::ALL.into_iter().find(|p| *p as u32 == b as u32)
    }
}

/// The phases in which each entry point may be called (FMI 2.0, section 4.2.4); a call in
/// another phase is answered "illegal call sequence".
pub mod mask {
    use super::Phase;

    const INST: u32 = Phase::Instantiated as u32;
    const INIT: u32 = Phase::InitializationMode as u32;
    const DONE: u32 = Phase::StepComplete as u32;
    const FAIL: u32 = Phase::StepFailed as u32;
    const TERM: u32 = Phase::Terminated as u32;
    const ERR: u32 = Phase::Error as u32;
    const ANY: u32 = INST | INIT | DONE | FAIL | TERM | ERR;

    pub const SET_DEBUG_LOGGING: u32 = ANY;
    pub const SETUP_EXPERIMENT: u32 = INST;
    pub const ENTER_INITIALIZATION_MODE: u32 = INST;
    pub const EXIT_INITIALIZATION_MODE: u32 = INIT;
    pub const TERMINATE: u32 = DONE | FAIL;
    pub const RESET: u32 = ANY;
    pub const GET: u32 = INIT | DONE | FAIL | TERM | ERR;
    pub const SET: u32 = INST | INIT | DONE;
    pub const FMU_STATE: u32 = ANY;
    pub const DIRECTIONAL_DERIVATIVE: u32 = INIT | DONE | FAIL | TERM | ERR;
    pub const SET_INPUT_DERIVATIVES: u32 = INST | INIT | DONE;
    pub const GET_OUTPUT_DERIVATIVES: u32 = DONE | FAIL | TERM | ERR;
    pub const DO_STEP: u32 = DONE;
    /// Steps never run asynchronously; the call is answered "not supported" in every state.
    pub const CANCEL_STEP: u32 = ANY;
    pub const GET_STATUS: u32 = DONE | FAIL | TERM;
}

/// A parameter value set by the importer (range checked when it was set).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ParamValue {
    Real(f64),
    Integer(i32),
}

/// Parameters set by the importer, by value reference; the last value set wins.
pub type ExplicitParams = BTreeMap<u32, ParamValue>;

/// First derivatives of inputs set by `fmi2SetRealInputDerivatives`, by value reference,
/// for the next step.
pub type InputDerivatives = BTreeMap<u32, f64>;

/// The effective configuration: the preset of `fidelity` (the default one if it was not
/// set); the solver tolerances scaled by the experiment's `tolerance` against the
/// `DefaultExperiment` one (`solver.abs_tol`, `solver.reduced_abs_tol`, `solver.rel_tol` and `time.tolerance` times
/// `tolerance / DEFAULT_TOLERANCE`); then every other parameter the importer set. The
/// order of the calls does not matter.
pub fn effective_config(explicit: &ExplicitParams, tolerance: Option<f64>) -> ModelConfig {
    let mut base = ModelConfig::default();
    if let Some(&ParamValue::Integer(x)) = explicit.get(&vr::FIDELITY) {
        variables::set_integer(vr::FIDELITY, &mut base, x);
    }
    let mut cfg = ModelConfig::preset(base.fidelity);
    if let Some(tol) = tolerance {
        let s = tol / DEFAULT_TOLERANCE;
        cfg.solver.abs_tol *= s;
        cfg.solver.reduced_abs_tol *= s;
        cfg.solver.rel_tol = (cfg.solver.rel_tol * s).min(1.0);
        cfg.time.tolerance = (cfg.time.tolerance * s).min(10.0);
    }
    let (mut u, mut y) = (variables::start_inputs(), Outputs::default());
    for (&r, &x) in explicit {
        match x {
            ParamValue::Real(x) => {
                if let Some(slot) = variables::real_slot(r, &mut cfg, &mut u, &mut y) {
                    *slot = x;
                }
            }
            ParamValue::Integer(x) => {
                variables::set_integer(r, &mut cfg, x);
            }
        }
    }
    cfg
}

/// An experiment tolerance outside (0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BadTolerance(pub f64);

impl std::fmt::Display for BadTolerance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "tolerance = {} rejected: a relative tolerance in (0, 1] is expected",
            self.0
        )
    }
}

impl std::error::Error for BadTolerance {}

/// Checks an experiment tolerance: a relative tolerance in (0, 1].
pub fn check_tolerance(tol: f64) -> Result<(), BadTolerance> {
    if tol.is_finite() && tol > 0.0 && tol <= 1.0 {
        Ok(())
    } else {
        Err(BadTolerance(tol))
    }
}
