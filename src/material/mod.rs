//! Constitutive laws, each a pure function of its kinematics with a parameter struct.
//!
//! * [`mooney_rivlin`]: the isochoric (deviatoric) part of the tissue matrix and the
//!   volumetric penalty / multiplier that enforces incompressibility element-wise;
//! * [`tendon`]: the 1-D toe law of tendon collagen fibres;
//! * [`active`]: the 1-D active fibre law (force–length with memory, force–velocity).

pub mod active;
pub mod mooney_rivlin;
pub mod tendon;

use nalgebra::{Matrix3, SMatrix};

pub type Mat3 = Matrix3<f64>;
/// Fourth-order tangent ∂P/∂F as a 9×9 matrix on the row-major flattening `F[i][J] → 3i+J`.
pub type Tangent = SMatrix<f64, 9, 9>;

/// Row-major flat index of the component (i, J) of a second-order tensor.
#[inline]
pub fn flat(i: usize, j: usize) -> usize {
    3 * i + j
}
