//! Output files: VTK XML unstructured grids and ParaView time series.

pub mod vtu;

pub use vtu::{write_pvd, write_vtu, Field, VtuFrame};
