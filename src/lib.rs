//! MyoFEM: a finite-element model of the human tibialis anterior after Lemos et al. (2005),
//! shipped as an FMI 2.0 co-simulation FMU.
//!
//! Layers, one direction of dependency:
//! `mesh` / `material` → `element` → `assembly` → `solver` → `simulation` → `ta` (the
//! muscle's geometry) → `model` (inputs → state → outputs) → `fmi` (the C ABI).

pub mod assembly;
pub mod codec;
pub mod convergence;
pub mod element;
pub mod experiments;
pub mod fmi;
pub mod integrator;
pub mod material;
pub mod mesh;
pub mod model;
pub mod params;
pub mod rng;
pub mod rom;
pub mod scenes;
pub mod simulation;
pub mod solver;
pub mod ta;
