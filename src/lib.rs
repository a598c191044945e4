//! MyoFEM: a finite-element model of the human tibialis anterior after Lemos et al. (2005),
//! shipped as an FMI 2.0 co-simulation FMU.
//!
//! Layers, one direction of dependency:
//! `mesh` / `material` → `element` → `assembly` → `solver` → `model` → `fmi`.

pub mod fmi;
pub mod mesh;
pub mod model;
pub mod params;
