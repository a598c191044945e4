//! Output files: VTK XML unstructured grids and ParaView time series.

pub mod series;
pub mod vtu;

pub use vtu::{mesh_frame, write_pvd, write_vtu, Field, VtuError, VtuFrame};
