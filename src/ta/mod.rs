//! The tibialis anterior: parametric bipennate mesh and the ankle-angle → muscle–tendon
//! length map.

pub mod ankle;
pub mod geometry;

pub use geometry::{build_ta, Divisions, FascicleGeometry, TaModel, TaParams};
