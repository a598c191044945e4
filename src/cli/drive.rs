//! How the tools and the tests drive a muscle: inputs with every compartment drive at 1,
//! and the one deterministic generator of random inputs (xorshift64*). The binary uses it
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

/// xorshift64* generator: a fixed seed gives the same sequence on every machine.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }
    /// Uniform in [−1, 1).
    #[allow(dead_code)] // the tests use it, the binary does not
    pub fn symmetric(&mut self) -> f64 {
        self.range(-1.0, 1.0)
    }
    /// True with probability p.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
}
