//! Projection-based reduced-order model of the muscle (issue 13): snapshots of the full
//! model on training trajectories ([`train`]), a mass-weighted POD basis with an affine
//! lifting of the tendon end ([`pod`]), the Galerkin-projected reduced Newton with the
//! full assembly or with ECSW hyper-reduction ([`reduced`]), in the volume-penalty form
//! or the mixed (displacement, pressure-mode) form with supremizers, and the
//! Lawson–Hanson NNLS that picks the ECSW elements and weights ([`nnls`]); a trained model
//! as one file tied to the model configuration, and its training pipeline ([`file`]);
//! the reduced model behind the full model's interface, as the FMU steps it ([`muscle`]).

pub mod file;
pub mod muscle;
pub mod nnls;
pub mod pod;
pub mod reduced;
pub mod train;

pub use file::{model_hash, Envelope, TrainOptions, TrainedRom};
pub use muscle::{find_trained, residual_check_due, ReducedMuscle, RESIDUAL_CHECK_INTERVAL};
pub use reduced::{Basis, Rom, Sampling};
