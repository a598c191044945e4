//! The tibialis anterior: parametric bipennate mesh and the ankle-angle → muscle–tendon
//! length map.

pub mod ankle;
pub mod geometry;

pub use geometry::{build_ta, Confinement, Divisions, FascicleGeometry, TaModel, TaParams};

/// Why a TA mesh cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub enum TaError {
    /// A geometry parameter `ta.<name>` is out of range; `must` says what it must be.
    Parameter {
        name: &'static str,
        value: f64,
        must: &'static str,
    },
    /// The belly (the central aponeurosis ends at `apo_end_mm`) leaves no free tendon
    /// before the reference MTU length.
    NoFreeTendon { apo_end_mm: f64, l_mt_ref_mm: f64 },
    /// There is no such mesh level.
    Level(u32),
    /// Element divisions that make no valid mesh (n_s, n_z even and ≥ 2; n_y, n_t ≥ 1).
    Divisions(geometry::Divisions),
}

impl std::fmt::Display for TaError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TaError::Parameter { name, value, must } => {
                write!(f, "ta.{name} = {value} must {must}")
            }
            TaError::NoFreeTendon {
                apo_end_mm,
                l_mt_ref_mm,
            } => write!(
                f,
                "belly (central aponeurosis ends at x = {apo_end_mm:.1} mm) leaves no free \
                 tendon before L_MT,ref = {l_mt_ref_mm:.1} mm"
            ),
            TaError::Level(level) => write!(f, "mesh level {level} must be 0, 1, 2 or 3"),
            TaError::Divisions(d) => write!(
                f,
                "divisions n_s = {}, n_y = {}, n_z = {}, n_t = {}: n_s and n_z must be even \
                 and ≥ 2, n_y and n_t ≥ 1",
                d.n_s, d.n_y, d.n_z, d.n_t
            ),
        }
    }
}

impl std::error::Error for TaError {}
