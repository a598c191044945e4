//! The VTU series of the paper run (`myofem paper --vtu DIR`): the deformed muscle with
//! its solution fields, one file per passive state and per isometric step, and the
//! `.pvd` collections.

use std::path::{Path, PathBuf};

use super::vtu::{mesh_frame, write_pvd, write_vtu, Field, VtuError, VtuFrame};
use myofem::experiments::{isometric_with, Work, PASSIVE_ANGLES, STEP};
use myofem::mesh::LineKind;
use myofem::model::{Inputs, ModelConfig, ModelError, Muscle};

/// The deformed mesh of the muscle's current state with the cell fields material,
/// compartment, fibre direction (deformed, unit), fibre stretch λ = |F̄ n₀| (F̄ the
/// element-mean deformation gradient), active stress (N/mm²: active fibre force over
/// the cross-section it carries, force–velocity factor 1), pressure p (MPa) and the
/// element volume ratio J = Θ, and the point field displacement.
pub fn vtu_frame(m: &Muscle) -> Result<VtuFrame, VtuError> {
    let sim = m.simulation();
    let sys = &sim.sys;
    let x = sim.positions();
    let mut frame = mesh_frame(&sys.mesh, &x)?;
    let ne = sys.mesh.hexes.len();
    let (mut dir, mut stretch) = (Vec::with_capacity(3 * ne), Vec::with_capacity(ne));
    for (e, h) in sys.mesh.hexes.iter().enumerate() {
        let xe = sys.element_x(e, &sim.u);
        let r = &sys.refs[e];
        let mut f = nalgebra::Matrix3::zeros();
        for q in 0..8 {
            f += r.deformation_gradient(q, &xe) * (r.w[q] / r.volume);
        }
        let d = f * nalgebra::Vector3::new(h.fibre[0], h.fibre[1], h.fibre[2]);
        let l = d.norm();
        stretch.push(l);
        dir.extend([d[0] / l, d[1] / l, d[2] / l]);
    }
    let load = sim.static_load();
    let mut active = vec![0.0; ne];
    for (i, line) in sys.mesh.lines.iter().enumerate() {
        if let LineKind::Active { area, .. } = line.kind {
            let l = sys.line_length(i, &sim.u);
            active[line.host] = sys.line_force(i, l, &load).0 / area;
        }
    }
    frame.cell_fields.retain(|f| f.name != "fibre");
    frame.cell_fields.extend([
        Field::new("fibre_direction", 3, dir),
        Field::new("fibre_stretch", 1, stretch),
        Field::new("active_stress", 1, active),
        Field::new(
            "pressure",
            1,
            sys.elem_state.iter().map(|s| s.pressure).collect(),
        ),
        Field::new("J", 1, sys.elem_state.iter().map(|s| s.theta).collect()),
    ]);
    Ok(frame)
}

/// Why a VTU series could not be written: the model run or a file failed.
#[derive(Debug)]
pub enum SeriesError {
    Model(ModelError),
    Vtu(VtuError),
}

impl std::fmt::Display for SeriesError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let e: &dyn std::fmt::Display = match self {
            SeriesError::Model(e) => e,
            SeriesError::Vtu(e) => e,
        };
        e.fmt(f)
    }
}

impl std::error::Error for SeriesError {}

impl From<ModelError> for SeriesError {
    fn from(e: ModelError) -> Self {
        SeriesError::Model(e)
    }
}

impl From<VtuError> for SeriesError {
    fn from(e: VtuError) -> Self {
        SeriesError::Vtu(e)
    }
}

/// Writes the passive states and every step of the a = 1 isometric run as VTU files with
/// `.pvd` series (`passive.pvd`, `isometric_a1.pvd`) into `dir`.
pub fn write_vtu_series(cfg: &ModelConfig, dir: &Path) -> Result<Vec<PathBuf>, SeriesError> {
    std::fs::create_dir_all(dir).map_err(|source| VtuError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut m = Muscle::new(cfg)?;
    let drives = vec![1.0; m.compartment_names().len()];
    let mut series = Vec::new();
    for (theta, l) in PASSIVE_ANGLES {
        m.initialize(&Inputs::held(l, 0.0, &drives))?;
        let name = format!("passive_{theta:+03.0}.vtu");
        write_vtu(dir.join(&name), &vtu_frame(&m)?)?;
        series.push((theta, name));
    }
    let passive = dir.join("passive.pvd");
    write_pvd(&passive, &series)?;
    let mut steps = Vec::new();
    let mut err = None;
    isometric_with(
        &mut m,
        PASSIVE_ANGLES[4].1,
        1.0,
        &drives,
        &mut Work::default(),
        &mut |m, t| {
            let name = format!("isometric_a1_{:04}.vtu", (t / STEP).round() as usize);
            if let Err(e) = vtu_frame(m).and_then(|f| write_vtu(dir.join(&name), &f)) {
                err.get_or_insert(e);
            }
            steps.push((t, name));
            Ok(())
        },
    )?;
    if let Some(e) = err {
        return Err(e.into());
    }
    let iso = dir.join("isometric_a1.pvd");
    write_pvd(&iso, &steps)?;
    Ok(vec![passive, iso])
}
