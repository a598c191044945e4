//! FMI 2.0 co-simulation interface of the muscle model: the C ABI and nothing else.
//!
//! - `exports`: the 34 `fmi2*` functions, each checking its allowed states first; the only
//!   place that touches the importer's raw pointers;
//! - `instance`: one instance (config, inputs, cached outputs, muscle, logging);
//! - `body`: what an instance steps, the full model or its reduced-order model;
//! - `state`: the life-cycle phase, the phase masks, parameter values and the effective
//!   configuration (used by `instance` and `snapshot`, which do not use each other's
//!   internals);
//! - `snapshot`: FMU states and their serialised form (`crate::codec`);
//! - `error`: what can fail inside an instance;
//! - `variables`: the variable table generated from `modelDescription/variables.json`;
//! - `package`: writes `MyoFEM.fmu`.

pub mod body;
pub mod crosscheck;
pub mod error;
pub mod exports;
pub mod instance;
pub mod package;
pub mod resource;
pub mod snapshot;
pub mod state;
pub mod types;
pub mod variables;
pub mod worker;

pub use variables::{GUID, MODEL_DESCRIPTION_XML};
