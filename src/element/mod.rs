//! Element kernels: local residuals and tangents, no global data, no allocation.
//!
//! * [`hex8`]: the mixed Q1/P0 hexahedron for the incompressible tissue matrix;
//! * [`line`]: 1-D fibres embedded in a host hexahedron (tendon and active fibres).

pub mod hex8;
pub mod line;
