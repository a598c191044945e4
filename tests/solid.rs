//! Whole-body verification: patch test, uniaxial tension against the analytic
//! Mooney–Rivlin curve, volumetric locking, Newton's quadratic convergence, Broyden.
#![allow(non_snake_case)]

mod common;
use common::{mask, target_x, uniaxial_block};
use myofem::assembly::FeSystem;
use myofem::element::hex8::Formulation;
use myofem::mesh::{Mesh, Tissue};
use myofem::params::{Materials, SolverKind};
use myofem::simulation::{Mode, Simulation};

#[test]
fn patch_test_homogeneous_isochoric_deformation_is_reproduced_on_a_distorted_mesh() {
    let mut mesh = Mesh::block([2, 2, 2], [2.0, 2.0, 2.0], Tissue::Muscle);
    let centre = 1 + 3 * (1 + 3);
    mesh.nodes[centre] = [1.2, 0.85, 1.1];
    let faces: [(&str, &[usize]); 6] = [
        ("x0", &[0, 1, 2]),
        ("x1", &[0, 1, 2]),
        ("y0", &[0, 1, 2]),
        ("y1", &[0, 1, 2]),
        ("z0", &[0, 1, 2]),
        ("z1", &[0, 1, 2]),
    ];
    let m = mask(&mesh, &faces);
    assert!(!m[3 * centre]);
    let mut sim = Simulation::new(FeSystem::new(mesh, &Materials::default(), &m).unwrap()).unwrap();
    let s = 1.2f64;
    let F = nalgebra::Matrix3::new(
        s,
        0.1,
        0.0,
        0.0,
        1.0 / s.sqrt(),
        0.05,
        0.0,
        0.0,
        1.0 / s.sqrt(),
    );
    assert!((F.determinant() - 1.0).abs() < 1e-12);
    let mut target = vec![0.0; sim.u.len()];
    for (n, X) in sim.sys.mesh.nodes.iter().enumerate() {
        let X = nalgebra::Vector3::new(X[0], X[1], X[2]);
        let u = F * X - X;
        for i in 0..3 {
            target[3 * n + i] = u[i];
        }
    }
    sim.step(&target, &[], Mode::Static).unwrap();
    for i in 0..3 {
        assert!((sim.u[3 * centre + i] - target[3 * centre + i]).abs() < 1e-9);
    }
    for e in 0..sim.sys.mesh.hexes.len() {
        let x = sim.sys.element_x(e, &sim.u);
        for q in 0..8 {
            let Fq = sim.sys.refs[e].deformation_gradient(q, &x);
            assert!((Fq - F).amax() < 1e-9, "element {e} gp {q}");
        }
    }
}

/// Incompressible Mooney–Rivlin in uniaxial tension: P₁₁ = 2(λ − λ⁻²)(a + b/λ).
#[test]
fn uniaxial_tension_follows_the_analytic_mooney_rivlin_curve() {
    let mu = 0.4;
    let mut sim = uniaxial_block([3, 2, 2], [10.0, 5.0, 5.0], mu);
    let (a, b) = (mu / 4.0, mu / 4.0);
    let mut prev = 0.0;
    for k in 1..=6 {
        let lam = 1.0 + 0.1 * k as f64;
        let t = target_x(&sim, "x1", 10.0 * (lam - 1.0));
        let rep = sim.step(&t, &[], Mode::Static).unwrap();
        assert!(rep.max_volume_error <= 1e-3);
        let force = sim
            .sys
            .reaction(sim.sys.mesh.node_set("x1").unwrap(), [1.0, 0.0, 0.0]);
        let exact = 2.0 * (lam - lam.powi(-2)) * (a + b / lam) * 25.0;
        assert!(
            (force - exact).abs() < 2e-3 * exact,
            "λ = {lam}: {force} vs {exact}"
        );
        assert!(force > prev);
        prev = force;
        for s in &sim.sys.elem_state {
            assert!((s.theta - 1.0).abs() <= 1e-3);
        }
    }
}

/// Cantilever of incompressible material, tip deflection δ imposed: the reaction
/// against Euler–Bernoulli (E = 3μ). The mixed element converges with refinement; the
/// pure-displacement hex8 locks (far too stiff).
#[test]
fn mixed_element_does_not_lock_in_bending_where_displacement_hex8_does() {
    let (l, h, mu) = (10.0, 1.0, 1.0);
    let delta = 0.01;
    let theory = 3.0 * (3.0 * mu) * (h * h * h * h / 12.0) * delta / (l * l * l);
    let ratio = |n: [usize; 3], form: Formulation| {
        let mesh = Mesh::block(n, [l, h, h], Tissue::Muscle);
        let m = mask(&mesh, &[("x0", &[0, 1, 2]), ("x1", &[1])]);
        let mat = Materials {
            mu_muscle: mu,
            ..Materials::default()
        };
        let mut sys = FeSystem::new(mesh, &mat, &m).unwrap();
        sys.formulation = form;
        let mut sim = Simulation::new(sys).unwrap();
        sim.max_volume_updates = 0;
        let mut t = vec![0.0; sim.u.len()];
        for &nd in sim.sys.mesh.node_set("x1").unwrap() {
            t[3 * nd + 1] = delta;
        }
        sim.step(&t, &[], Mode::Static).unwrap();
        sim.sys
            .reaction(sim.sys.mesh.node_set("x1").unwrap(), [0.0, 1.0, 0.0])
            / theory
    };
    let m1 = ratio([10, 1, 1], Formulation::Mixed);
    let m2 = ratio([20, 2, 2], Formulation::Mixed);
    let m3 = ratio([40, 4, 2], Formulation::Mixed);
    let d1 = ratio([10, 1, 1], Formulation::Displacement);
    let d2 = ratio([20, 2, 2], Formulation::Displacement);
    eprintln!(
        "stiffness / beam theory: mixed {m1:.3} {m2:.3} {m3:.3}; displacement {d1:.3} {d2:.3}"
    );
    assert!((m3 - 1.0).abs() < 0.1, "mixed fine mesh {m3}");
    assert!((m3 - m2).abs() < (m2 - m1).abs());
    assert!(
        d1 > 5.0 && d2 > 3.0,
        "displacement hex8 should lock: {d1} {d2}"
    );
}

fn clamped_block() -> Simulation {
    let mesh = Mesh::block([4, 2, 2], [12.0, 4.0, 4.0], Tissue::Muscle);
    let m = mask(&mesh, &[("x0", &[0, 1, 2]), ("x1", &[0, 1, 2])]);
    Simulation::new(FeSystem::new(mesh, &Materials::default(), &m).unwrap()).unwrap()
}

#[test]
fn newton_converges_quadratically_and_broyden_reaches_the_same_solution() {
    let mut sim = clamped_block();
    sim.settings.abs_tol = 1e-10;
    sim.settings.rel_tol = 0.0;
    sim.settings.max_iterations = 30;
    let t = target_x(&sim, "x1", 5.0);
    let rep = sim.step(&t, &[], Mode::Static).unwrap();
    let e = &rep.residuals;
    eprintln!("Newton residuals: {e:?}");
    // Quadratic convergence in the final iterations: with ε_k = |R_k|/|R_0|, some step
    // from ε_k < 1e-3 gives ε_{k+1} ≤ 100 ε_k² (or the round-off floor) while cutting the
    // residual by more than 1000× — a linearly converging method cannot do both.
    let eps: Vec<f64> = e.iter().map(|v| v / e[0]).collect();
    let quadratic = eps
        .windows(2)
        .any(|w| w[0] < 1e-3 && w[1] <= (100.0 * w[0] * w[0]).max(1e-14) && w[1] <= 1e-3 * w[0]);
    assert!(quadratic, "no quadratic step in {eps:?}");
    assert!(*eps.last().unwrap() < 1e-12);
    let u_newton = sim.u.clone();

    let mut sim_b = clamped_block();
    sim_b.solver = SolverKind::Broyden;
    sim_b.settings.abs_tol = 1e-10;
    sim_b.settings.rel_tol = 0.0;
    sim_b.settings.max_iterations = 200;
    // Broyden in five load increments of 1 mm (a secant model is not made for a 40 %
    // stretch in one go); the end state must be Newton's.
    let (mut iterations, mut factorizations) = (0, 0);
    for k in 1..=5 {
        let tk = target_x(&sim_b, "x1", k as f64);
        let rep_b = sim_b.step(&tk, &[], Mode::Static).unwrap();
        iterations += rep_b.iterations;
        factorizations += rep_b.factorizations;
    }
    eprintln!("Broyden: {iterations} iterations, {factorizations} factorizations");
    let umax = u_newton.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = u_newton
        .iter()
        .zip(&sim_b.u)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(diff < 1e-7 * umax, "Broyden differs from Newton by {diff}");
    assert!(factorizations < iterations);
}

/// The solver-trace diagnostic names the node that carries a residual, its tissue, and
/// the residual's norm per tissue.
#[test]
fn residual_location_names_the_node_and_tissue_that_carry_the_residual() {
    let mesh = Mesh::block([4, 2, 2], [12.0, 4.0, 4.0], Tissue::Muscle);
    let m = mask(&mesh, &[("x0", &[0, 1, 2])]);
    let sys = FeSystem::new(mesh, &Materials::default(), &m).unwrap();
    let n = sys.n_free();
    let mut r = vec![1e-3; n];
    // The last free dof is on the far corner node of the block (x = 12, y = z = 4).
    r[n - 1] = 5.0;
    let node = sys.dofs.free_dofs[n - 1] / 3;
    let text = sys.residual_location(&r);
    let x = sys.mesh.nodes[node];
    let first = format!(
        "largest: node {node} ({:.1}, {:.1}, {:.1}) Muscle |R| 5.00e0",
        x[0], x[1], x[2]
    );
    assert!(text.contains(&first), "{text}");
    assert!(text.contains("SuperficialAponeurosis 0.00e0"), "{text}");
    let total = (25.0 + 1e-6 * (n - 1) as f64).sqrt();
    assert!(text.contains(&format!("Muscle {total:.2e}")), "{text}");
}

/// The sparse pattern against its definition, on the TA mesh with its own prescribed
/// dofs and with random ones: the entries of each column are exactly the free rows at or
/// below the diagonal that share an element with it, ascending; every element slot points
/// at its own entry, and is `u32::MAX` exactly where a dof is prescribed or the entry lies
/// above the diagonal; and every entry is some element's slot.
#[test]
fn sparse_pattern_is_the_element_connectivity_of_the_free_dofs() {
    use myofem::assembly::{DofMap, Pattern};
    use std::collections::BTreeSet;
    let m = myofem::model::Muscle::new(&myofem::model::ModelConfig::preset(
        myofem::params::Fidelity::Fast,
    ))
    .unwrap();
    let sys = &m.simulation().sys;
    let mut rng = myofem::rng::Rng::new(7);
    let random = DofMap::new(
        &(0..sys.dofs.free_index.len())
            .map(|_| rng.chance(0.3))
            .collect::<Vec<_>>(),
    );
    for dofs in [&sys.dofs, &random] {
        let p = Pattern::new(&sys.elem_dofs, dofs);
        let n = dofs.n_free();
        assert_eq!(p.n, n);
        assert_eq!(p.col_ptr.len(), n + 1);
        let mut want = BTreeSet::new();
        for ed in &sys.elem_dofs {
            for &da in ed {
                for &db in ed {
                    let (ia, ib) = (dofs.free_index[da], dofs.free_index[db]);
                    if ia != u32::MAX && ib != u32::MAX && ia >= ib {
                        want.insert((ib as usize, ia as usize));
                    }
                }
            }
        }
        let mut got = BTreeSet::new();
        for c in 0..n {
            let rows = &p.row_idx[p.col_ptr[c]..p.col_ptr[c + 1]];
            assert!(
                rows.windows(2).all(|w| w[0] < w[1]),
                "column {c} not ascending"
            );
            got.extend(rows.iter().map(|&r| (c, r)));
        }
        assert_eq!(got, want);
        let mut hit = vec![false; p.nnz()];
        for (e, ed) in sys.elem_dofs.iter().enumerate() {
            for a in 0..24 {
                for b in 0..24 {
                    let s = p.slots[576 * e + 24 * a + b];
                    let (ia, ib) = (dofs.free_index[ed[a]], dofs.free_index[ed[b]]);
                    if ia == u32::MAX || ib == u32::MAX || ia < ib {
                        assert_eq!(s, u32::MAX, "element {e} ({a}, {b})");
                        continue;
                    }
                    let s = s as usize;
                    let c = ib as usize;
                    assert!(
                        p.col_ptr[c] <= s && s < p.col_ptr[c + 1],
                        "element {e} ({a}, {b})"
                    );
                    assert_eq!(p.row_idx[s], ia as usize, "element {e} ({a}, {b})");
                    hit[s] = true;
                }
            }
        }
        assert!(hit.iter().all(|&h| h), "an entry no element fills");
    }
}
