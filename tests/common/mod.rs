#![allow(dead_code)]
use myofem::assembly::FeSystem;
use myofem::mesh::{Mesh, Tissue};
use myofem::params::Materials;
use myofem::simulation::Simulation;

/// Inputs with every drive at 1, and the one deterministic generator (`Rng::symmetric`
/// gives numbers in [-1, 1)).
#[allow(unused_imports)]
pub use drive::{inputs, Rng};

/// The binary's input helpers, compiled here from the same file.
#[path = "../../src/cli/drive.rs"]
mod drive;

/// Prescribed mask for the given (node set, components).
pub fn mask(mesh: &Mesh, fixed: &[(&str, &[usize])]) -> Vec<bool> {
    let mut m = vec![false; 3 * mesh.nodes.len()];
    for (set, comps) in fixed {
        for &n in mesh.node_set(set).unwrap() {
            for &c in comps.iter() {
                m[3 * n + c] = true;
            }
        }
    }
    m
}

/// Uniaxial tension block: x0 face u_x = 0, y0 u_y = 0, z0 u_z = 0; x1 face u_x prescribed.
pub fn uniaxial_block(n: [usize; 3], l: [f64; 3], mu: f64) -> Simulation {
    let mesh = Mesh::block(n, l, Tissue::Muscle);
    let m = mask(
        &mesh,
        &[("x0", &[0]), ("y0", &[1]), ("z0", &[2]), ("x1", &[0])],
    );
    let mat = Materials {
        mu_muscle: mu,
        ..Materials::default()
    };
    Simulation::new(FeSystem::new(mesh, &mat, &m).unwrap()).unwrap()
}

/// Full-length target vector with u_x = `ux` on the node set `set`, zero elsewhere.
pub fn target_x(sim: &Simulation, set: &str, ux: f64) -> Vec<f64> {
    let mut t = vec![0.0; sim.u.len()];
    for &n in sim.sys.mesh.node_set(set).unwrap() {
        t[3 * n] = ux;
    }
    t
}
