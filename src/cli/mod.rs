//! The command-line tools: the parts of `myofem` that only the binary needs (tables,
//! timing, the stress runs and the stability map, VTU output). The library (and so
//! `MyoFEM.so`) keeps the model, the experiment protocols and the FMI layer.
//!
//! These files use the library as `myofem::…` and each other as `super::…`, so that tests
//! and examples can compile them by path (`#[path = "../src/cli"] mod cli { … }`) instead
//! of keeping copies.

pub mod bench;
pub mod convergence_table;
pub mod drive;
pub mod envelope;
pub mod paper_table;
pub mod stress;
pub mod vtu;
pub mod vtu_series;
