//! How the tools and the tests drive a muscle: inputs with every compartment drive at 1,
//! and the one deterministic generator of random inputs (`myofem::rng::Rng`, re-exported). The binary uses it
//! as `cli::drive`; `tests/common` and `tests/stress.rs` compile this same file by path.

use myofem::model::{Inputs, Muscle};

/// Inputs with every compartment drive at 1.
pub fn inputs(m: &Muscle, length: f64, velocity: f64, activation: f64) -> Inputs {
    Inputs {
        mtu_length: length,
        mtu_velocity: velocity,
        activation,
        drives: vec![1.0; m.compartment_names().len()],
    }
}

/// The library's one generator, for the tools and the tests.
pub use myofem::rng::Rng;
