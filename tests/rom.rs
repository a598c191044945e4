//! The reduced-order model (src/rom): NNLS against the Kuhn–Tucker conditions, the reduced
//! tangent against finite differences of the reduced residual, the reduced model with the
//! full basis against the full model, ECSW with every element at weight 1 against the
//! projection, and the trained ECSW weights against the training forces.

use myofem::model::{ModelConfig, Muscle};
use myofem::rng::Rng;
use myofem::rom::nnls::{nnls, ColMatrix};
use myofem::rom::train::{
    build_basis, full_substeps, linear_lifting, max_rel_err, mixed_basis, pressure_basis, project,
    project_pressure, random_trajectory, run_full, run_rom, run_rom_planned, train_ecsw, Snapshot,
    Trajectory,
};
use myofem::rom::{Basis, Rom, Sampling};
use myofem::ta::geometry::Divisions;

/// A small mesh (50 hex8) with the default physics and preset, on fixed internal steps
/// (the reduced model takes fixed steps of `time.max_step`; the full model it is compared
/// with must take the same ones, not error-controlled ones).
fn tiny() -> ModelConfig {
    let mut c = ModelConfig {
        mesh_level: 0,
        divisions: Some(Divisions {
            n_s: 4,
            n_y: 2,
            n_z: 2,
            n_t: 1,
        }),
        ..ModelConfig::default()
    };
    c.time.tolerance = 0.0;
    // Two internal steps of 5 ms per 10 ms step: the plans and sub-step figures below are
    // written for it (the default preset's step is 1/300 s).
    c.time.max_step = 0.005;
    // These tests compare solutions (complete bases against the full model, kept against
    // fresh tangents): the reduced solves are converged as tightly as the full model's,
    // not to the looser `reduced_abs_tol` of the presets (tested on its own below).
    c.solver.reduced_abs_tol = c.solver.abs_tol;
    c
}

/// The level-0 mixed basis of the energy and sub-step tests: six displacement modes from a
/// 0.3 s training run (seed 3), `pressure_modes` pressure modes and their supremizers; with
/// the muscle whose system it was built on and the training snapshots.
fn tiny_mixed(cfg: &ModelConfig, pressure_modes: usize) -> (Muscle, Vec<Snapshot>, Basis) {
    let (_, snaps) = training(cfg, 3, 0.3);
    let disp = build_basis(cfg, linear_lifting(cfg).unwrap(), &snaps, 6).unwrap();
    let m = Muscle::new(cfg).unwrap();
    let sys = &m.simulation().sys;
    let (pmodes, _) = pressure_basis(sys, &snaps, pressure_modes);
    let basis = mixed_basis(sys, &disp, &pmodes, true);
    (m, snaps, basis)
}

/// [`tiny_mixed`] with three pressure modes and its ECSW sampling at tolerance 1e-2 on the
/// training snapshots (fewer elements than the mesh has).
fn tiny_mixed_ecsw(cfg: &ModelConfig) -> (Basis, Sampling) {
    let (m, snaps, basis) = tiny_mixed(cfg, 3);
    let proj = Rom::new(cfg, basis.clone(), None).unwrap();
    let rep = train_ecsw(&proj, &snaps, 1e-2);
    let ne = m.simulation().sys.mesh.hexes.len();
    assert!(rep.sampling.elements.len() < ne, "ECSW must sample");
    (basis, rep.sampling)
}

/// The complete basis of the free dofs with one pressure mode per element: the mixed
/// reduced model is then the full model's perturbed-Lagrangian form.
fn complete_mixed_basis(cfg: &ModelConfig) -> Basis {
    let m = Muscle::new(cfg).unwrap();
    let sys = &m.simulation().sys;
    let mut basis = Basis::complete(sys, linear_lifting(cfg).unwrap());
    basis.pressure = Basis::complete_pressure(sys);
    basis
}

fn training(cfg: &ModelConfig, seed: u64, secs: f64) -> (Trajectory, Vec<Snapshot>) {
    let tr = random_trajectory("t", seed, secs, 0.01, (0.298, 0.325), 2);
    let mut snaps = Vec::new();
    let r = run_full(cfg, &tr, Some(&mut snaps)).expect("full run");
    assert!(r.failure.is_none(), "{:?}", r.failure);
    (tr, snaps)
}

#[test]
fn nnls_meets_the_kuhn_tucker_conditions() {
    let mut rng = Rng::new(7);
    let (m, n) = (40, 25);
    let a = ColMatrix {
        rows: m,
        cols: (0..n)
            .map(|_| (0..m).map(|_| rng.range(-1.0, 1.0)).collect())
            .collect(),
    };
    // An exactly representable non-negative solution with zeros: recovered.
    let xs: Vec<f64> = (0..n)
        .map(|j| if j % 3 == 0 { 0.0 } else { rng.range(0.1, 2.0) })
        .collect();
    let b: Vec<f64> = (0..m)
        .map(|i| (0..n).map(|j| a.cols[j][i] * xs[j]).sum())
        .collect();
    let r = nnls(&a, &b, 0.0, 10 * n);
    for (x, e) in r.x.iter().zip(&xs) {
        assert!((x - e).abs() < 1e-8, "{x} vs {e}");
    }
    // A right-hand side no non-negative combination reaches: x ≥ 0, the gradient
    // w = Aᵀ(b − Ax) is zero where x > 0 and ≤ 0 where x = 0.
    let b2: Vec<f64> = (0..m).map(|_| rng.range(-1.0, 1.0)).collect();
    let r = nnls(&a, &b2, 0.0, 10 * n);
    let res: Vec<f64> = (0..m)
        .map(|i| b2[i] - (0..n).map(|j| a.cols[j][i] * r.x[j]).sum::<f64>())
        .collect();
    let mut zeros = 0;
    for j in 0..n {
        let w: f64 = a.cols[j].iter().zip(&res).map(|(p, q)| p * q).sum();
        assert!(r.x[j] >= 0.0);
        if r.x[j] > 0.0 {
            assert!(w.abs() < 1e-9, "w = {w} on a positive weight");
        } else {
            zeros += 1;
            assert!(w <= 1e-9, "w = {w} > 0 on a zero weight");
        }
    }
    assert!(zeros > 0, "the constraint must be active somewhere");
    // The early stop: a loose tolerance ends with fewer columns at that residual.
    let loose = nnls(&a, &b, 0.3, 10 * n);
    assert!(loose.reached_tolerance && loose.relative_residual <= 0.3);
    assert!(loose.x.iter().filter(|v| **v > 0.0).count() < xs.iter().filter(|v| **v > 0.0).count());
}

/// Central-difference step of coordinate `j` of `z` and the two perturbed copies
/// (eps, z + eps e_j, z − eps e_j).
fn perturbed(z: &[f64], j: usize) -> (f64, Vec<f64>, Vec<f64>) {
    let eps = 1e-6 * (1.0 + z[j].abs());
    let (mut zp, mut zm) = (z.to_vec(), z.to_vec());
    zp[j] += eps;
    zm[j] -= eps;
    (eps, zp, zm)
}

fn fd_check(rom: &mut Rom, q: &[f64], d: f64, act: &[f64]) -> f64 {
    let (_, k, _) = rom.residual_and_tangent(q, d, act, q).expect("evaluation");
    let n = q.len();
    let mut worst = 0.0f64;
    let scale = k.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for j in 0..n {
        let (eps, qp, qm) = perturbed(q, j);
        let (rp, _, _) = rom
            .residual_and_tangent(&qp, d, act, q)
            .expect("evaluation");
        let (rm, _, _) = rom
            .residual_and_tangent(&qm, d, act, q)
            .expect("evaluation");
        for i in 0..n {
            let fd = (rp[i] - rm[i]) / (2.0 * eps);
            worst = worst.max((fd - k[i * n + j]).abs() / scale);
        }
    }
    worst
}

#[test]
fn reduced_tangent_is_the_derivative_of_the_reduced_residual() {
    let cfg = tiny();
    let (_, snaps) = training(&cfg, 3, 0.3);
    let basis = build_basis(&cfg, linear_lifting(&cfg).unwrap(), &snaps, 6).unwrap();
    let ne = Muscle::new(&cfg).unwrap().simulation().sys.mesh.hexes.len();
    let all = Sampling {
        elements: (0..ne).collect(),
        weights: vec![1.0; ne],
    };
    for sampling in [None, Some(&all)] {
        let mut rom = Rom::new(&cfg, basis.clone(), sampling).unwrap();
        let s = &snaps[snaps.len() - 1];
        let q = project(&rom, s);
        let nl = rom.system().mesh.lines.len();
        // Passive, and active at a = 0.6 (memories at the state's ratios).
        for a in [0.0, 0.6] {
            let err = fd_check(&mut rom, &q, s.d, &vec![a; nl]);
            assert!(err < 1e-5, "a = {a}: tangent vs FD {err:.2e}");
        }
    }
}

/// With the complete basis (k = number of free dofs) the reduced model is the full model:
/// the same tendon force and fascicle lengths on a random trajectory, to the solver
/// tolerance.
#[test]
fn complete_basis_reproduces_the_full_model() {
    let cfg = tiny();
    let tr = random_trajectory("t", 11, 0.15, 0.01, (0.298, 0.325), 2);
    let full = run_full(&cfg, &tr, None).unwrap();
    assert!(full.failure.is_none());
    let m = Muscle::new(&cfg).unwrap();
    let basis = Basis::complete(&m.simulation().sys, linear_lifting(&cfg).unwrap());
    let mut rom = Rom::new(&cfg, basis, None).unwrap();
    let red = run_rom(&mut rom, &tr).unwrap();
    assert!(red.failure.is_none(), "{:?}", red.failure);
    let fe = max_rel_err(&red.force, &full.force);
    let le = max_rel_err(&red.fascicle_sup, &full.fascicle_sup);
    assert!(fe < 1e-4 && le < 1e-6, "force {fe:.2e}, fascicle {le:.2e}");
}

/// ECSW with every element at weight 1 is the projection: the reduced assembly over the
/// elements equals Vᵀ of the full assembly (same forces along a random trajectory).
#[test]
fn ecsw_with_all_elements_equals_the_projection() {
    let cfg = tiny();
    let (_, snaps) = training(&cfg, 5, 0.3);
    let basis = build_basis(&cfg, linear_lifting(&cfg).unwrap(), &snaps, 8).unwrap();
    let ne = Muscle::new(&cfg).unwrap().simulation().sys.mesh.hexes.len();
    let all = Sampling {
        elements: (0..ne).collect(),
        weights: vec![1.0; ne],
    };
    let tr = random_trajectory("t", 21, 0.15, 0.01, (0.298, 0.325), 2);
    let mut proj = Rom::new(&cfg, basis.clone(), None).unwrap();
    let mut ecsw = Rom::new(&cfg, basis, Some(&all)).unwrap();
    let a = run_rom(&mut proj, &tr).unwrap();
    let b = run_rom(&mut ecsw, &tr).unwrap();
    assert!(a.failure.is_none() && b.failure.is_none());
    assert_eq!(a.force.len(), tr.inputs.len());
    let fe = max_rel_err(&b.force, &a.force);
    let le = max_rel_err(&b.fascicle_deep, &a.fascicle_deep);
    assert!(fe < 1e-8 && le < 1e-10, "force {fe:.2e}, fascicle {le:.2e}");
}

/// The trained ECSW weights reproduce the reduced internal forces of the training
/// snapshots within the NNLS tolerance (each snapshot's force normalised, as trained),
/// evaluated by the sampled reduced assembly against Vᵀ of the full assembly; the
/// tendon-end elements are sampled with weight 1, and fewer than all elements are kept.
#[test]
fn ecsw_weights_reproduce_the_training_forces() {
    let cfg = tiny();
    let (_, snaps) = training(&cfg, 8, 0.4);
    let basis = build_basis(&cfg, linear_lifting(&cfg).unwrap(), &snaps, 8).unwrap();
    let proj0 = Rom::new(&cfg, basis.clone(), None).unwrap();
    let tol = 1e-2;
    let train: Vec<Snapshot> = snaps.iter().step_by(2).cloned().collect();
    let rep = train_ecsw(&proj0, &train, tol);
    assert!(
        rep.reached_tolerance,
        "NNLS residual {}",
        rep.relative_residual
    );
    let ne = proj0.system().mesh.hexes.len();
    assert!(rep.sampling.elements.len() < ne);
    assert!(rep.sampling.weights.iter().all(|&w| w > 0.0));
    let ends = proj0.system().mesh.node_set("tendon_end").unwrap().to_vec();
    for (e, h) in proj0.system().mesh.hexes.iter().enumerate() {
        if h.nodes.iter().any(|n| ends.contains(n)) {
            let i = rep.sampling.elements.iter().position(|&x| x == e);
            assert_eq!(i.map(|i| rep.sampling.weights[i]), Some(1.0), "element {e}");
        }
    }
    let mut proj = Rom::new(&cfg, basis.clone(), None).unwrap();
    let mut ecsw = Rom::new(&cfg, basis, Some(&rep.sampling)).unwrap();
    let mut sum = 0.0;
    for s in &train {
        let q = project(&proj, s);
        let load = myofem::assembly::Load {
            activation: s.activation.clone(),
            r0: s.r0.clone(),
            rate: None,
            inertia: None,
        };
        let rp = proj.reduced_internal_force(&q, s.d, &load).unwrap();
        let re = ecsw.reduced_internal_force(&q, s.d, &load).unwrap();
        let n2: f64 = rp.iter().map(|v| v * v).sum();
        let e2: f64 = rp.iter().zip(&re).map(|(a, b)| (a - b).powi(2)).sum();
        sum += e2 / n2;
    }
    let rel = (sum / train.len() as f64).sqrt();
    assert!(
        rel <= tol * (1.0 + 1e-6),
        "ECSW force error {rel:.3e} > {tol}"
    );
    // A tighter tolerance samples more elements.
    let tight = train_ecsw(&proj0, &train, 1e-3);
    assert!(tight.sampling.elements.len() > rep.sampling.elements.len());
}

/// The mixed (q, π) tangent against central differences of the mixed residual, block by
/// block (the blocks have different units), with and without supremizers, projection and
/// ECSW with every element, passive and active.
#[test]
fn mixed_tangent_is_the_derivative_of_the_mixed_residual() {
    let cfg = tiny();
    let (_, snaps) = training(&cfg, 3, 0.3);
    let disp = build_basis(&cfg, linear_lifting(&cfg).unwrap(), &snaps, 6).unwrap();
    let m = Muscle::new(&cfg).unwrap();
    let sys = &m.simulation().sys;
    let (pmodes, _) = pressure_basis(sys, &snaps, 4);
    assert_eq!(pmodes.len(), 4);
    let ne = sys.mesh.hexes.len();
    let half = Sampling {
        elements: (0..ne).step_by(2).collect(),
        weights: vec![1.7; ne.div_ceil(2)],
    };
    for sup in [false, true] {
        let basis = mixed_basis(sys, &disp, &pmodes, sup);
        assert_eq!(basis.k(), if sup { 10 } else { 6 });
        for sampling in [None, Some(&half)] {
            let mut rom = Rom::new(&cfg, basis.clone(), sampling).unwrap();
            let s = &snaps[snaps.len() - 1];
            let mut z = project(&rom, s);
            z.extend(project_pressure(sys, &basis.pressure, &s.pressure));
            let nl = rom.system().mesh.lines.len();
            for a in [0.0, 0.6] {
                let err = fd_check_blocks(&mut rom, &z, s.d, &vec![a; nl], basis.k());
                assert!(err < 1e-5, "sup {sup}, a = {a}: tangent vs FD {err:.2e}");
            }
        }
    }
}

/// Worst |FD − K| over each of the four (q, π) blocks, relative to that block's largest
/// entry.
fn fd_check_blocks(rom: &mut Rom, z: &[f64], d: f64, act: &[f64], k: usize) -> f64 {
    let (_, kt, _) = rom.residual_and_tangent(z, d, act, z).expect("evaluation");
    let n = z.len();
    let block = |i: usize, j: usize| (i >= k) as usize * 2 + (j >= k) as usize;
    let mut scale = [0.0f64; 4];
    for i in 0..n {
        for j in 0..n {
            let b = block(i, j);
            scale[b] = scale[b].max(kt[i * n + j].abs());
        }
    }
    assert!(scale.iter().all(|&s| s > 0.0), "a zero block: {scale:?}");
    let mut worst = 0.0f64;
    for j in 0..n {
        let (eps, zp, zm) = perturbed(z, j);
        let (rp, _, _) = rom
            .residual_and_tangent(&zp, d, act, z)
            .expect("evaluation");
        let (rm, _, _) = rom
            .residual_and_tangent(&zm, d, act, z)
            .expect("evaluation");
        for i in 0..n {
            let fd = (rp[i] - rm[i]) / (2.0 * eps);
            worst = worst.max((fd - kt[i * n + j]).abs() / scale[block(i, j)]);
        }
    }
    worst
}

/// With the complete displacement basis and one pressure mode per element, the mixed
/// reduced model is the full model in perturbed-Lagrangian form: the same tendon force
/// and fascicle lengths on a random trajectory, to within what the full model's
/// augmented-Lagrangian volume tolerance leaves open.
#[test]
fn complete_mixed_basis_reproduces_the_full_model() {
    let cfg = tiny();
    let tr = random_trajectory("t", 11, 0.15, 0.01, (0.298, 0.325), 2);
    let full = run_full(&cfg, &tr, None).unwrap();
    assert!(full.failure.is_none());
    let basis = complete_mixed_basis(&cfg);
    let mut rom = Rom::new(&cfg, basis, None).unwrap();
    let red = run_rom(&mut rom, &tr).unwrap();
    assert!(red.failure.is_none(), "{:?}", red.failure);
    let fe = max_rel_err(&red.force, &full.force);
    let le = max_rel_err(&red.fascicle_sup, &full.fascicle_sup);
    println!("complete mixed: force {fe:.2e}, fascicle {le:.2e}");
    assert!(fe < 1e-4 && le < 1e-6, "force {fe:.2e}, fascicle {le:.2e}");
}

/// Locking of the penalty form: on two active isometric holds (a = 1, lengths not held
/// in training) with 8 POD modes trained on a random trajectory, the mixed form (4
/// pressure modes with supremizers) meets the 1 % tendon-force goal of the `default`
/// preset (issue 13) against the full model, and the penalty form on the same modes,
/// whose element pressures are κ(Θ − 1) of a displacement that cannot keep every element
/// isochoric, misses it.
#[test]
fn mixed_form_removes_the_penalty_locking_on_isometric_holds() {
    use myofem::model::Inputs;
    let cfg = tiny();
    let (_, snaps) = training(&cfg, 3, 0.4);
    let m = Muscle::new(&cfg).unwrap();
    let sys = &m.simulation().sys;
    let nd = m.compartment_names().len();
    let disp = build_basis(&cfg, linear_lifting(&cfg).unwrap(), &snaps, 8).unwrap();
    let (pm, _) = pressure_basis(sys, &snaps, 4);
    let goal = 0.01;
    for l_mm in [305.0, 318.0] {
        let tr = Trajectory {
            name: "isometric".into(),
            h: 0.01,
            inputs: (0..20)
                .map(|_| Inputs::held(l_mm, 1.0, &vec![1.0; nd]))
                .collect(),
        };
        let full = run_full(&cfg, &tr, None).unwrap();
        assert!(full.failure.is_none());
        let mut pen = Rom::new(&cfg, disp.clone(), None).unwrap();
        let mut mix = Rom::new(&cfg, mixed_basis(sys, &disp, &pm, true), None).unwrap();
        let a = run_rom(&mut pen, &tr).unwrap();
        let b = run_rom(&mut mix, &tr).unwrap();
        assert!(a.failure.is_none() && b.failure.is_none());
        let f = *full.force.last().unwrap();
        assert!(f > 100.0, "an active state: {f} N");
        // The locking shows in the element pressures κ(Θ − 1), which the tendon-end
        // reaction reads; the variational output of the penalty form is much closer.
        let ep = (a.force_reaction.last().unwrap() - f).abs() / f;
        let em = (b.force.last().unwrap() - f).abs() / f;
        let emr = (b.force_reaction.last().unwrap() - f).abs() / f;
        println!("L = {l_mm} mm: mixed {em:.2e} (reaction {emr:.2e}), penalty reaction {ep:.2e}");
        assert!(em < goal, "L = {l_mm} mm: mixed form {em:.2e} off");
        assert!(
            emr < goal,
            "L = {l_mm} mm: mixed form's reaction {emr:.2e} off"
        );
        assert!(
            ep > goal,
            "L = {l_mm} mm: penalty form's reaction only {ep:.2e} off"
        );
    }
}

/// The tendon-force output ℓᵀ f is the derivative of the reduced Lagrangian with respect
/// to the tendon-end displacement d, and the reduced residual rows are its derivatives
/// with respect to (q, π): their mixed second derivatives agree (Maxwell–Betti),
/// ∂F/∂z_j = ∂r_j/∂d, both by central differences, for the mixed form on every element
/// and on a weighted half of them, in a passive state (the active fibre force with its
/// memory is not derived from a potential). The element reaction, a local force, does
/// not have this property.
#[test]
fn tendon_force_is_the_d_derivative_of_the_reduced_energy() {
    let cfg = tiny();
    let (m, snaps, basis) = tiny_mixed(&cfg, 4);
    let sys = &m.simulation().sys;
    let ne = sys.mesh.hexes.len();
    let half = Sampling {
        elements: (0..ne).step_by(2).collect(),
        weights: vec![1.7; ne.div_ceil(2)],
    };
    let k = basis.k();
    for sampling in [None, Some(&half)] {
        let mut rom = Rom::new(&cfg, basis.clone(), sampling).unwrap();
        let s = &snaps[snaps.len() - 1];
        let mut z = project(&rom, s);
        z.extend(project_pressure(sys, &basis.pressure, &s.pressure));
        let nl = rom.system().mesh.lines.len();
        for a in [0.0] {
            let act = vec![a; nl];
            let n = z.len();
            // ∂r/∂d.
            let ed = 1e-4;
            let (rp, _, _) = rom.residual_and_tangent(&z, s.d + ed, &act, &z).unwrap();
            let (rm, _, _) = rom.residual_and_tangent(&z, s.d - ed, &act, &z).unwrap();
            let mut worst = [0.0f64; 2];
            let mut scale = [0.0f64; 2];
            let mut react_worst = 0.0f64;
            for j in 0..n {
                let (eps, zp, zm) = perturbed(&z, j);
                let (_, _, fp) = rom.residual_and_tangent(&zp, s.d, &act, &z).unwrap();
                let (_, _, fm) = rom.residual_and_tangent(&zm, s.d, &act, &z).unwrap();
                let df = (fp - fm) / (2.0 * eps);
                let dr = (rp[j] - rm[j]) / (2.0 * ed);
                let b = usize::from(j >= k);
                worst[b] = worst[b].max((df - dr).abs());
                scale[b] = scale[b].max(dr.abs());
                // The same for the element reaction (projection mode: evaluated on the
                // lifted state's tendon-end elements).
                rom.residual_and_tangent(&zp, s.d, &act, &z).unwrap();
                let rp_ = rom.tendon_force_reaction();
                rom.residual_and_tangent(&zm, s.d, &act, &z).unwrap();
                let rm_ = rom.tendon_force_reaction();
                react_worst = react_worst.max(((rp_ - rm_) / (2.0 * eps) - dr).abs());
            }
            for b in 0..2 {
                assert!(scale[b] > 0.0);
                let rel = worst[b] / scale[b];
                assert!(
                    rel < 1e-4,
                    "sampling {}, a = {a}, block {b}: ∂F/∂z vs ∂r/∂d {rel:.2e}",
                    sampling.is_some()
                );
            }
            let rel = react_worst / scale[0].max(scale[1]);
            assert!(
                rel > 1e-2,
                "the element reaction is not the energy derivative: {rel:.2e}"
            );
        }
    }
}

/// Planned internal sub-steps: the default plan (two of 5 ms per 10 ms step) reproduces
/// `Rom::step` (to rounding), a plan that does not sum to the step is refused without
/// changing the state, and halving the sub-steps (5, 2.5, 1.25 ms) converges in time:
/// the difference between successive refinements shrinks.
#[test]
fn planned_substeps_reproduce_the_step_and_converge_in_time() {
    let cfg = tiny();
    let (_, _, basis) = tiny_mixed(&cfg, 3);
    let tr = random_trajectory("t", 17, 0.2, 0.01, (0.298, 0.325), 2);
    let mut rom = Rom::new(&cfg, basis, None).unwrap();
    // The nominal steps throughout (a jump's halved first step is not the default plan).
    rom.halve_at_jumps = false;
    let own = run_rom(&mut rom, &tr).unwrap();
    let planned = |n: usize, rom: &mut Rom| {
        let plan = vec![vec![0.01 / n as f64; n]; tr.inputs.len()];
        run_rom_planned(rom, &tr, None, Some(&plan)).unwrap()
    };
    let two = planned(2, &mut rom);
    assert!(own.failure.is_none() && two.failure.is_none());
    // The same sub-steps; the ends differ by rounding (t + 5 ms + 5 ms against the sums).
    assert!(max_rel_err(&two.force, &own.force) < 1e-12);
    rom.initialize(&tr.inputs[0]).unwrap();
    let before = rom.tendon_force();
    assert!(rom
        .step_planned(0.0, 0.01, &tr.inputs[0], Some(&[0.004, 0.004]))
        .is_err());
    assert_eq!(rom.tendon_force(), before);
    let four = planned(4, &mut rom);
    let eight = planned(8, &mut rom);
    let d1 = max_rel_err(&two.force, &four.force);
    let d2 = max_rel_err(&four.force, &eight.force);
    println!("time refinement: 5 → 2.5 ms {d1:.2e}, 2.5 → 1.25 ms {d2:.2e}");
    assert!(d1 > 1e-6, "the sub-steps must matter: {d1:.2e}");
    assert!(
        d2 < 0.7 * d1,
        "no convergence in time: {d1:.2e} then {d2:.2e}"
    );
}

/// The full model's accepted sub-steps as read from its trace: on a full model whose
/// Newton is limited to 4 iterations (it cuts back at an activation jump), every step's
/// sub-steps sum to the step and are the nominal 5 ms over powers of 2, and the jump's
/// step has more than two. The reduced model follows such a plan: on it, a mixed reduced
/// model differs from its own run only from the cut-back step on.
#[test]
fn full_model_substeps_are_read_and_followed() {
    let cfg = tiny();
    let mut hard = tiny();
    // 4: with the initial-stress pressure of the solve's start in Newton's tangent the
    // jump converges in 5 (it did not before).
    hard.solver.max_iterations = 4;
    // Isometric at 310 mm, the activation jumping 0 → 1 at the third step.
    let nd = Muscle::new(&cfg).unwrap().compartment_names().len();
    let tr = Trajectory {
        name: "jump".into(),
        h: 0.01,
        inputs: (0..4)
            .map(|k| {
                myofem::model::Inputs::held(310.0, if k >= 2 { 1.0 } else { 0.0 }, &vec![1.0; nd])
            })
            .collect(),
    };
    let plan = full_substeps(&hard, &tr).unwrap();
    assert_eq!(plan.len(), tr.inputs.len());
    for p in &plan {
        assert!((p.iter().sum::<f64>() - 0.01).abs() < 1e-12, "{p:?}");
        for &h in &p[..p.len() - 1] {
            let j = (0.005 / h).log2();
            assert!((j - j.round()).abs() < 1e-9 && j >= -1e-9, "{p:?}");
        }
    }
    println!("sub-steps: {plan:?}");
    assert_eq!(
        plan[0],
        vec![0.005, 0.005],
        "a passive hold needs no cut-back"
    );
    assert!(plan[2].len() > 2, "the jump must cut back: {:?}", plan[2]);
    let (_, _, basis) = tiny_mixed(&cfg, 3);
    let mut rom = Rom::new(&cfg, basis, None).unwrap();
    let on_plan = run_rom_planned(&mut rom, &tr, None, Some(&plan)).unwrap();
    let own = run_rom(&mut rom, &tr).unwrap();
    assert!(on_plan.failure.is_none() && own.failure.is_none());
    let fmax = own.force.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let d: Vec<f64> = own
        .force
        .iter()
        .zip(&on_plan.force)
        .map(|(a, b)| (a - b).abs() / fmax)
        .collect();
    println!("own vs planned, per step: {d:?}");
    assert!(d[0] < 1e-12 && d[1] < 1e-12, "{d:?}");
    assert!(
        d[2] > 1e-4,
        "the planned sub-steps must change the jump's step: {d:?}"
    );
}

/// Keeping the factorised reduced tangent across iterations and steps (Broyden on the
/// reduced unknowns, a chord predictor) solves the same equations as a fresh tangent at
/// every Newton iteration: on an ECSW-sampled mixed model along a dynamic random
/// trajectory the forces agree to the solver's tolerance, with far fewer tangents.
#[test]
fn reused_tangent_solves_the_same_steps_with_fewer_tangents() {
    let cfg = tiny();
    let (basis, sampling) = tiny_mixed_ecsw(&cfg);
    let tr = random_trajectory("t", 23, 0.3, 0.01, (0.298, 0.325), 2);
    let mut fresh = Rom::new(&cfg, basis.clone(), Some(&sampling)).unwrap();
    fresh.reuse_tangent = false;
    let a = run_rom(&mut fresh, &tr).unwrap();
    let mut kept = Rom::new(&cfg, basis, Some(&sampling)).unwrap();
    assert!(kept.reuse_tangent, "the default keeps the tangent");
    let b = run_rom(&mut kept, &tr).unwrap();
    assert!(a.failure.is_none() && b.failure.is_none());
    let err = max_rel_err(&b.force, &a.force);
    let (tf, tk) = (fresh.work.tangents, kept.work.tangents);
    println!("kept against fresh tangents: force {err:.2e}, tangents {tk} against {tf}");
    assert!(err < 1e-4, "the same equations: {err:.2e}");
    assert!(2 * tk < tf, "{tk} tangents kept against {tf} fresh");
}

/// Error-controlled Houbolt steps change length at almost every step: a kept tangent
/// taken to the new length with its inertia term updated exactly (`Rom::update_inertia`,
/// a dense k × k factorisation) solves the same steps as fresh tangents at each change,
/// with fewer tangents. On an ECSW-sampled mixed model along a random trajectory with
/// activation changes.
#[test]
fn a_kept_tangent_taken_to_another_step_length_solves_the_same_steps() {
    let mut cfg = tiny();
    cfg.time.tolerance = 0.01;
    let (basis, sampling) = tiny_mixed_ecsw(&cfg);
    let tr = random_trajectory("t", 23, 0.3, 0.01, (0.298, 0.325), 2);
    let mut fresh = Rom::new(&cfg, basis.clone(), Some(&sampling)).unwrap();
    fresh.update_inertia = false;
    let a = run_rom(&mut fresh, &tr).unwrap();
    let mut updated = Rom::new(&cfg, basis, Some(&sampling)).unwrap();
    assert!(
        updated.update_inertia,
        "the default updates the inertia term"
    );
    let b = run_rom(&mut updated, &tr).unwrap();
    assert!(a.failure.is_none() && b.failure.is_none());
    let err = max_rel_err(&b.force, &a.force);
    let (wf, wu) = (&fresh.work, &updated.work);
    println!(
        "updated against fresh tangents: force {err:.2e}; tangents {} + {} updated against \
         {}; {} / {} internal steps",
        wu.tangents, wu.updated_tangents, wf.tangents, wu.steps, wf.steps
    );
    assert_eq!(wf.updated_tangents, 0);
    assert!(wu.updated_tangents > 0, "the step length must change");
    assert!(err < 1e-4, "the same equations: {err:.2e}");
    assert!(
        wu.tangents < wf.tangents,
        "{} tangents with updates against {} without",
        wu.tangents,
        wf.tangents
    );
}

/// The error control's root mean square over the free displacements, taken from the
/// Gram matrix of the basis in O(k²), is the direct O(n k) sum to rounding.
#[test]
fn the_step_error_from_the_gram_matrix_is_the_direct_sum() {
    let cfg = tiny();
    let (basis, sampling) = tiny_mixed_ecsw(&cfg);
    let k = basis.k();
    let tr = random_trajectory("t", 5, 0.05, 0.01, (0.298, 0.325), 2);
    let mut rom = Rom::new(&cfg, basis, Some(&sampling)).unwrap();
    let _ = run_rom(&mut rom, &tr).unwrap();
    let mut rng = myofem::rng::Rng::new(7);
    let (q, d) = rom.state();
    for trial in 0..20 {
        // Differences of every size, from the mode scale down to rounding's.
        let s = 10f64.powi(-(trial % 10));
        let mut z: Vec<f64> = q.iter().map(|v| v + s * rng.symmetric()).collect();
        z.push(d + s * rng.symmetric());
        assert_eq!(z.len(), k + 1);
        let (g, direct) = (rom.step_error_gram(&z), rom.step_error_direct(&z));
        assert!(direct > 0.0);
        assert!(
            (g - direct).abs() <= 1e-9 * direct,
            "Gram {g:e} against direct {direct:e} (scale {s:e})"
        );
    }
}

/// The predictor's residual taken from the converged one by a pass over the lines (no
/// element kernel) is the evaluated residual to rounding: on an ECSW-sampled mixed model
/// along a dynamic random trajectory with activation changes, the same forces as with
/// the predictor evaluated, the same iterations, and one evaluation fewer per line pass.
#[test]
fn incremental_predictor_is_the_evaluated_one_to_rounding() {
    let cfg = tiny();
    let (basis, sampling) = tiny_mixed_ecsw(&cfg);
    let tr = random_trajectory("t", 29, 0.3, 0.01, (0.298, 0.325), 2);
    let mut evaluated = Rom::new(&cfg, basis.clone(), Some(&sampling)).unwrap();
    evaluated.incremental_predictor = false;
    let a = run_rom(&mut evaluated, &tr).unwrap();
    let mut stored = Rom::new(&cfg, basis, Some(&sampling)).unwrap();
    assert!(stored.incremental_predictor, "the default");
    let b = run_rom(&mut stored, &tr).unwrap();
    assert!(a.failure.is_none() && b.failure.is_none());
    let err = max_rel_err(&b.force, &a.force);
    let (wa, wb) = (&evaluated.work, &stored.work);
    println!(
        "force {err:.2e}; evaluations {} against {}, line passes {}, iterations {} against {}",
        wb.evaluations, wa.evaluations, wb.line_passes, wa.iterations, wb.iterations
    );
    assert_eq!(wa.line_passes, 0);
    assert!(
        wb.line_passes > tr.inputs.len() / 2,
        "{} line passes",
        wb.line_passes
    );
    assert!(err < 1e-9, "the same predictor: {err:.2e}");
    assert_eq!(wa.iterations, wb.iterations, "the same path");
    assert_eq!(wa.evaluations, wb.evaluations + wb.line_passes);
}

/// The geometry outputs lift only the nodes they read (`Rom::output_positions`): there
/// the positions are those of the whole lifted mesh to the bit, everywhere else NaN, and
/// the fascicle lengths are the same whichever is used.
#[test]
fn output_positions_are_the_lifted_ones_where_the_outputs_read() {
    let cfg = tiny();
    let (basis, sampling) = tiny_mixed_ecsw(&cfg);
    let tr = random_trajectory("t", 31, 0.1, 0.01, (0.298, 0.325), 2);
    let mut rom = Rom::new(&cfg, basis, Some(&sampling)).unwrap();
    let run = run_rom(&mut rom, &tr).unwrap();
    assert!(run.failure.is_none());
    let (all, some) = (rom.positions(), rom.output_positions());
    let lifted: Vec<usize> = (0..all.len()).filter(|&n| !some[n][0].is_nan()).collect();
    assert!(
        !lifted.is_empty() && lifted.len() < all.len() / 2,
        "{} of {}",
        lifted.len(),
        all.len()
    );
    for (n, (a, b)) in all.iter().zip(&some).enumerate() {
        if lifted.contains(&n) {
            assert_eq!(a, b, "node {n}");
        } else {
            assert!(b.iter().all(|v| v.is_nan()), "node {n}");
        }
    }
    let mesh = &rom.system().mesh;
    for c in 0..mesh.chains.len() {
        let (ga, gb) = (
            myofem::ta::geometry::fascicle_geometry(mesh, &all, c),
            myofem::ta::geometry::fascicle_geometry(mesh, &some, c),
        );
        assert_eq!(ga.length_mm, gb.length_mm);
        assert_eq!(ga.pennation_rad, gb.pennation_rad);
        assert!(ga.length_mm > 10.0, "{}", ga.length_mm);
    }
}

/// `solver.reduced_abs_tol` is the reduced model's own residual tolerance: at the presets'
/// 2e-2 N it takes fewer residual evaluations than at the full model's 1e-3 N, and moves
/// the force by no more than a small multiple of itself (on the gait cycle of the shipped
/// `default` model: 0.04 N, docs/rom/README.md).
#[test]
fn the_reduced_tolerance_trades_evaluations_for_a_force_change_of_its_size() {
    let tight = tiny();
    let mut loose = tiny();
    loose.solver.reduced_abs_tol = ModelConfig::default().solver.reduced_abs_tol;
    assert!(loose.solver.reduced_abs_tol > 10.0 * tight.solver.reduced_abs_tol);
    let (basis, sampling) = tiny_mixed_ecsw(&tight);
    let tr = random_trajectory("t", 29, 0.3, 0.01, (0.298, 0.325), 2);
    let run = |cfg: &ModelConfig| {
        let mut rom = Rom::new(cfg, basis.clone(), Some(&sampling)).unwrap();
        let r = run_rom(&mut rom, &tr).unwrap();
        assert!(r.failure.is_none());
        (r.force, rom.work.evaluations)
    };
    let ((ft, et), (fl, el)) = (run(&tight), run(&loose));
    let df = ft
        .iter()
        .zip(&fl)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!("evaluations {el} against {et}; max |dF| {df:.3e} N");
    assert!(el < et, "{el} against {et} evaluations");
    assert!(df > 0.0, "the tolerance is in use");
    assert!(
        df < 10.0 * loose.solver.reduced_abs_tol,
        "max |dF| {df:.3e} N"
    );
}

/// Initialising again at the MTU length of the last initialisation restores the
/// equilibrium reached there (no residual evaluated) and gives the state a solve gives,
/// to the bit, also after steps; another length is solved.
#[test]
fn reinitialising_at_the_same_length_restores_the_same_equilibrium() {
    let cfg = tiny();
    let (basis, sampling) = tiny_mixed_ecsw(&cfg);
    let tr = random_trajectory("t", 41, 0.1, 0.01, (0.298, 0.325), 2);
    let u0 = &tr.inputs[0];
    let mut fresh = Rom::new(&cfg, basis.clone(), Some(&sampling)).unwrap();
    fresh.initialize(u0).unwrap();
    let solved = fresh.save_state();
    let ev = fresh.work.evaluations;
    assert!(ev > 0);

    let mut rom = Rom::new(&cfg, basis, Some(&sampling)).unwrap();
    rom.initialize(u0).unwrap();
    for (i, u) in tr.inputs.iter().enumerate() {
        rom.step(i as f64 * tr.h, tr.h, u).unwrap();
    }
    assert_ne!(rom.save_state(), solved, "the steps moved the state");
    let before = rom.work.evaluations;
    rom.initialize(u0).unwrap();
    assert_eq!(rom.work.evaluations, before, "restored, not solved");
    assert_eq!(
        rom.save_state(),
        solved,
        "the solved equilibrium, to the bit"
    );
    let f = rom.tendon_force();
    assert!(f.is_finite() && f > 0.0, "{f}");

    let mut other = u0.clone();
    other.mtu_length += 2e-3;
    rom.initialize(&other).unwrap();
    assert!(rom.work.evaluations > before, "another length is solved");
    assert!(rom.tendon_force() > f, "{} against {f}", rom.tendon_force());
}

/// The trained-model file (`rom::file`): the CI-sized pipeline on a 50-element mesh trains,
/// writes and reads back a model that runs bit-identically to the one in memory; a file
/// is refused, with the command that retrains it, for a configuration with other
/// materials, and accepted for one with other solver settings (not part of the hash); a
/// flipped byte anywhere is refused; of several files for one model, the one trained on
/// the nearest internal steps is taken.
#[test]
fn trained_rom_file_round_trips_and_refuses_a_stale_or_corrupted_one() {
    use myofem::rom::file::{model_hash, train, TrainOptions, TrainedRom};
    let cfg = tiny();
    let opts = TrainOptions {
        trajectories: 1,
        duration: 0.2,
        passive_lengths: vec![0.30, 0.32],
        modes: 6,
        pressure_modes: 3,
        ..TrainOptions::default()
    };
    let mut lines = 0;
    let trained = train(&cfg, &opts, &mut |_| lines += 1).unwrap();
    assert!(lines >= 4, "one progress line per stage");
    assert_eq!(trained.hash, model_hash(&cfg));
    assert_eq!(trained.basis.k(), 6 + 3, "6 modes and 3 supremizers");
    assert_eq!(trained.basis.kp(), 3);
    let ne = Muscle::new(&cfg).unwrap().simulation().sys.mesh.hexes.len();
    assert!(trained.sampling.elements.len() < ne, "ECSW samples");

    let bytes = trained.to_bytes();
    let back = TrainedRom::from_bytes(&bytes).unwrap();
    assert_eq!(back.report, trained.report);
    let tr = random_trajectory("t", 31, 0.15, 0.01, (0.298, 0.325), 2);
    let a = run_rom(&mut trained.rom(&cfg).unwrap(), &tr).unwrap();
    let b = run_rom(&mut back.rom(&cfg).unwrap(), &tr).unwrap();
    assert!(a.failure.is_none());
    assert_eq!(a.force, b.force, "the file's model is the trained one");

    let mut other = cfg.clone();
    other.materials.mu_muscle *= 1.1;
    let e = back.rom(&other).err().expect("other materials are refused");
    assert!(e.to_string().contains("train-rom"), "{e}");
    let mut tol = cfg.clone();
    tol.solver.abs_tol *= 10.0;
    assert!(
        back.rom(&tol).is_ok(),
        "solver settings are not part of the hash"
    );

    for i in (0..bytes.len()).step_by(bytes.len() / 97 + 1) {
        let mut c = bytes.clone();
        c[i] ^= 0x10;
        assert!(TrainedRom::from_bytes(&c).is_err(), "flip at {i} accepted");
    }
    assert!(TrainedRom::from_bytes(&bytes[..bytes.len() - 1]).is_err());

    // The hash a file states is read from its first bytes (to pick the file among
    // several), and only from a file that starts as a trained model of this version.
    let dir = std::env::temp_dir().join(format!("myofem-peek-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.rom");
    trained.write(&path).unwrap();
    assert_eq!(TrainedRom::peek_hash(&path), Some(trained.hash));
    for at in [0, 9, 13] {
        let mut c = bytes.clone();
        c[at] ^= 0x01;
        std::fs::write(&path, &c).unwrap();
        assert_eq!(TrainedRom::peek_hash(&path), None, "flip at {at}");
    }
    std::fs::write(&path, &bytes[..20]).unwrap();
    assert_eq!(TrainedRom::peek_hash(&path), None, "too short");
    std::fs::remove_dir_all(&dir).unwrap();

    // Several files for one model: `find_trained` takes the one trained on the nearest
    // internal steps (the integrator first, then the step in ratio); the file of another
    // model is passed over.
    use myofem::params::IntegratorKind;
    let other_integrator = match cfg.time.integrator {
        IntegratorKind::Houbolt => IntegratorKind::QuasiStatic,
        IntegratorKind::QuasiStatic => IntegratorKind::Houbolt,
    };
    let dir = std::env::temp_dir().join(format!("myofem-pick-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let step = cfg.time.max_step;
    let write = |name: &str, s: f64, integrator: IntegratorKind, hash_flip: u64| {
        let mut c: ModelConfig = serde_json::from_str(&trained.config).unwrap();
        c.time.max_step = s;
        c.time.integrator = integrator;
        let mut t = TrainedRom::from_bytes(&bytes).unwrap();
        t.config = serde_json::to_string(&c).unwrap();
        t.report = name.into();
        t.hash ^= hash_flip;
        t.write(&dir.join(format!("{name}.rom"))).unwrap();
    };
    write("0", step, cfg.time.integrator, 1);
    write("a", step, cfg.time.integrator, 0);
    write("b", step / 2.0, cfg.time.integrator, 0);
    write("c", step / 2.0, other_integrator, 0);
    let pick = |s: f64, integrator: IntegratorKind| {
        let mut c = cfg.clone();
        c.time.max_step = s;
        c.time.integrator = integrator;
        let (t, name) = myofem::rom::find_trained(&c, &dir).unwrap();
        assert_eq!(
            format!("{}.rom", t.report),
            name,
            "the file read is the one named"
        );
        name
    };
    let h = cfg.time.integrator;
    assert_eq!(
        pick(step, h),
        "a.rom",
        "not the other model's file, first by name"
    );
    assert_eq!(pick(step / 2.0, h), "b.rom");
    assert_eq!(pick(step / 3.0, h), "b.rom", "the nearest step in ratio");
    assert_eq!(pick(step * 3.0, h), "a.rom");
    assert_eq!(
        pick(step, other_integrator),
        "c.rom",
        "the integrator first"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The reduced model's state (`Rom::save_state`): a model restored from a state saved
/// mid-trajectory continues bit-identically to the one that saved it (the kept
/// factorisation travels with the state); a truncated or corrupted state, or one of
/// other bases, is refused and leaves the state unchanged.
#[test]
fn reduced_state_round_trips_bit_exactly_and_refuses_bad_bytes() {
    let cfg = tiny();
    let (basis, sampling) = tiny_mixed_ecsw(&cfg);
    let tr = random_trajectory("t", 37, 0.2, 0.01, (0.298, 0.325), 2);
    let (first, rest) = tr.inputs.split_at(10);
    let mut a = Rom::new(&cfg, basis.clone(), Some(&sampling)).unwrap();
    a.initialize(&first[0]).unwrap();
    for (i, u) in first.iter().enumerate() {
        a.step(i as f64 * tr.h, tr.h, u).unwrap();
    }
    let saved = a.save_state();
    let t0 = first.len() as f64 * tr.h;
    let go = |m: &mut Rom| -> Vec<f64> {
        rest.iter()
            .enumerate()
            .map(|(i, u)| {
                m.step(t0 + i as f64 * tr.h, tr.h, u).unwrap();
                m.tendon_force()
            })
            .collect()
    };
    let fa = go(&mut a);
    let mut b = Rom::new(&cfg, basis.clone(), Some(&sampling)).unwrap();
    b.initialize(&rest[0]).unwrap();
    b.load_state(&saved).unwrap();
    let fb = go(&mut b);
    assert_eq!(fa, fb, "the restored model continues bit-identically");

    let before = b.save_state();
    assert!(b.load_state(&saved[..saved.len() - 3]).is_err());
    let mut c = saved.clone();
    let mid = c.len() / 2;
    c[mid] ^= 1;
    assert!(b.load_state(&c).is_err());
    let mut small = Rom::new(&cfg, basis.truncated(basis.k() - 1), Some(&sampling)).unwrap();
    small.initialize(&rest[0]).unwrap();
    let e = b.load_state(&small.save_state()).expect_err("other bases");
    assert!(e.to_string().contains("other bases"), "{e}");
    assert_eq!(
        b.save_state(),
        before,
        "refused states leave the state unchanged"
    );
}

/// A sampling that does not fit the mesh (an element out of range or repeated, a negative
/// or non-finite weight, or weights of another length) is refused when the reduced model
/// is built, not met as an out-of-range index later.
#[test]
fn a_sampling_that_does_not_fit_the_mesh_is_refused() {
    let cfg = tiny();
    let (m, _, basis) = tiny_mixed(&cfg, 3);
    let ne = m.simulation().sys.mesh.hexes.len();
    let ok = Sampling {
        elements: vec![0, 1, ne - 1],
        weights: vec![1.0, 2.0, 0.5],
    };
    assert!(Rom::new(&cfg, basis.clone(), Some(&ok)).is_ok());
    let bad = [
        (vec![0, ne], vec![1.0, 1.0]),
        (vec![0, 0], vec![1.0, 1.0]),
        (vec![0, 1], vec![1.0, -1.0]),
        (vec![0, 1], vec![1.0, f64::NAN]),
        (vec![0, 1], vec![1.0]),
    ];
    for (elements, weights) in bad {
        let s = Sampling { elements, weights };
        let e = Rom::new(&cfg, basis.clone(), Some(&s))
            .err()
            .map(|e| e.to_string());
        assert!(
            e.is_some_and(|e| e.contains("does not fit")),
            "{s:?} accepted"
        );
    }
}

/// The complete basis as a trained file (every element sampled at weight 1): the reduced
/// model behind the full model's interface is then the full model.
fn complete_trained(cfg: &ModelConfig) -> myofem::rom::TrainedRom {
    let m = Muscle::new(cfg).unwrap();
    let sys = &m.simulation().sys;
    let ne = sys.mesh.hexes.len();
    myofem::rom::TrainedRom {
        hash: myofem::rom::model_hash(cfg),
        config: String::new(),
        basis: Basis::complete(sys, linear_lifting(cfg).unwrap()),
        sampling: Sampling {
            elements: (0..ne).collect(),
            weights: vec![1.0; ne],
        },
        report: String::new(),
        envelope: myofem::rom::Envelope::declared(),
    }
}

/// `ReducedMuscle` (what the FMU steps with `model.order = reduced`) on the complete
/// basis gives the full model's outputs: the force and every geometry output after a few
/// moving, activated steps, and the tendon stiffness, whose central difference over two
/// static reduced equilibria must agree with the full model's linearised one.
#[test]
fn reduced_muscle_outputs_are_the_full_models_on_the_complete_basis() {
    use myofem::model::{InputRates, OutputSet};
    use myofem::rom::ReducedMuscle;
    let cfg = tiny();
    let mut red = ReducedMuscle::new(&cfg, &complete_trained(&cfg), "complete").unwrap();
    let mut full = Muscle::new(&cfg).unwrap();
    let tr = random_trajectory("t", 41, 0.08, 0.01, (0.298, 0.325), 2);
    red.initialize(&tr.inputs[0]).unwrap();
    full.initialize(&tr.inputs[0]).unwrap();
    let none = InputRates::default();
    for (i, u) in tr.inputs.iter().enumerate() {
        let t = i as f64 * tr.h;
        red.step_ramped(t, tr.h, u, &none).unwrap();
        full.step_ramped(t, tr.h, u, &none).unwrap();
    }
    let (a, b) = (red.outputs_selected(OutputSet::ALL), full.outputs());
    let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-12);
    assert!(
        b.tendon_force.abs() > 1.0,
        "an activated state: {}",
        b.tendon_force
    );
    assert!(rel(a.tendon_force, b.tendon_force) < 1e-3, "{a:?}\n{b:?}");
    for (x, y) in [
        (a.fascicle_superficial_length, b.fascicle_superficial_length),
        (a.fascicle_deep_length, b.fascicle_deep_length),
        (
            a.fascicle_superficial_pennation,
            b.fascicle_superficial_pennation,
        ),
        (a.fascicle_deep_pennation, b.fascicle_deep_pennation),
        (a.tendon_elongation, b.tendon_elongation),
        (a.aponeurosis_central_strain, b.aponeurosis_central_strain),
    ] {
        // The full model's augmented-Lagrangian volume updates are not the reduced
        // model's: the states agree to the volume tolerance, not to round-off.
        assert!(x.is_finite() && rel(x, y) < 1e-3, "{x} vs {y}");
    }
    assert!(b.tendon_stiffness > 0.0);
    assert!(
        rel(a.tendon_stiffness, b.tendon_stiffness) < 1e-3,
        "stiffness {} vs {} N/m",
        a.tendon_stiffness,
        b.tendon_stiffness
    );
    assert!(a.iterations > 0 && a.factorizations > 0, "{a:?}");
}

/// `Rom::step_ramped`: zero rates are `Rom::step` bit for bit; an activation ramp over
/// two internal steps is the two steps with the ramp's values at their ends; a step that
/// fails leaves the state exactly as it was at its start.
#[test]
fn reduced_ramped_steps_follow_the_ramp_and_a_failed_step_keeps_the_state() {
    use myofem::model::InputRates;
    let cfg = tiny();
    let (basis, sampling) = tiny_mixed_ecsw(&cfg);
    let new = || {
        let mut r = Rom::new(&cfg, basis.clone(), Some(&sampling)).unwrap();
        r.initialize(&myofem::model::Inputs::held(305.0, 0.0, &[1.0, 1.0]))
            .unwrap();
        r
    };
    let h = 2.0 * cfg.time.max_step;
    let mut u = myofem::model::Inputs::held(305.0, 0.2, &[1.0, 1.0]);
    u.mtu_velocity = 0.02;
    let (mut a, mut b) = (new(), new());
    a.step(0.0, h, &u).unwrap();
    b.step_ramped(0.0, h, &u, &InputRates::default()).unwrap();
    assert_eq!(
        a.save_state(),
        b.save_state(),
        "zero rates are a plain step"
    );

    let rate = 30.0; // activation per second: 0.2 → 0.5 over the step
    let (mut ramp, mut pieces) = (new(), new());
    let rates = InputRates {
        activation: rate,
        drives: vec![0.0; 2],
    };
    ramp.step_ramped(0.0, h, &u, &rates).unwrap();
    let mut first = u.clone();
    first.activation = u.activation + rate * h / 2.0;
    pieces.step(0.0, h / 2.0, &first).unwrap();
    let mut second = first.clone();
    second.activation = u.activation + rate * h;
    second.mtu_length = u.mtu_length + u.mtu_velocity * h / 2.0;
    pieces.step(h / 2.0, h / 2.0, &second).unwrap();
    let (fr, fp) = (ramp.tendon_force(), pieces.tendon_force());
    assert!((fr - fp).abs() < 1e-8 * fp.abs(), "{fr} vs {fp}");
    assert!(fr > a.tendon_force() + 1.0, "the ramp activates more: {fr}");

    // A 30 mm jump of the tendon end in 1 µs with no cut-backs allowed fails.
    let mut strict = cfg.clone();
    strict.solver.max_cutbacks = 0;
    strict.solver.max_iterations = 2;
    let mut r = Rom::new(&strict, basis.clone(), Some(&sampling)).unwrap();
    r.initialize(&myofem::model::Inputs::held(305.0, 0.0, &[1.0, 1.0]))
        .unwrap_or_else(|e| panic!("{e}"));
    let before = r.save_state();
    let mut jump = myofem::model::Inputs::held(335.0, 1.0, &[1.0, 1.0]);
    jump.mtu_velocity = 0.0;
    let e = r
        .step_ramped(0.0, 1e-6, &jump, &rates)
        .expect_err("must fail");
    assert!(e.to_string().contains("reduced step"), "{e}");
    assert_eq!(r.save_state(), before, "a failed step keeps the state");
}

/// The fallback to the full model: a trained model whose envelope ends at 315 mm, driven
/// beyond it, hands the muscle to the full model (with a notice naming the length), and
/// the full model continues from the lifted state as if it had run all along. On the
/// complete mixed basis (the reduced model is the full model there) the force after the
/// hand-over must agree with a full run of the whole trajectory, which needs the lifted
/// displacements, Houbolt history and fibre memories right; the element pressures after
/// the hand-over step must be the full run's (the full model's volume updates reach them
/// from the lifted pressures, or from zero multipliers alike: measured 4e-8 of 2.3 MPa
/// both ways, so the lifted pressures are only the better first iterate).
#[test]
fn the_full_model_takes_over_from_the_lifted_reduced_state() {
    use myofem::model::{InputRates, Inputs, OutputSet};
    use myofem::rom::{Envelope, ReducedMuscle};
    let cfg = tiny();
    let mut trained = complete_trained(&cfg);
    trained.basis = complete_mixed_basis(&cfg);
    trained.envelope = Envelope {
        length: (0.29, 0.315),
        speed: 1.0,
    };
    // Activated from 305 mm, stretched at 0.1 m/s through 315 mm.
    let inputs: Vec<Inputs> = (0..16)
        .map(|k| {
            let mut u = Inputs::held(305.0 + 1.0 * k as f64, 0.6, &[1.0, 1.0]);
            u.mtu_velocity = 0.1;
            u
        })
        .collect();
    let h = 0.01;
    let mut red = ReducedMuscle::new(&cfg, &trained, "complete").unwrap();
    let mut full = Muscle::new(&cfg).unwrap();
    red.initialize(&inputs[0]).unwrap();
    full.initialize(&inputs[0]).unwrap();
    assert!(red.take_notice().is_none() && !red.on_full_model());
    let none = InputRates::default();
    let mut handed = None;
    let mut worst: f64 = 0.0;
    for (k, u) in inputs.iter().enumerate() {
        let t = k as f64 * h;
        red.step_ramped(t, h, u, &none).unwrap();
        full.step_ramped(t, h, u, &none).unwrap();
        if let Some(n) = red.take_notice() {
            // The element pressures the full model carries on with are the full run's.
            let p = |m: &Muscle| -> Vec<f64> {
                let sys = &m.simulation().sys;
                (0..sys.lambda.len())
                    .map(|e| sys.vol[e].pressure(sys.elem_state[e].theta, sys.lambda[e]))
                    .collect()
            };
            let (pa, pb) = (p(red.full_model_built().unwrap()), p(&full));
            let scale = pb.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let gap = pa
                .iter()
                .zip(&pb)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(gap < 1e-3 * scale, "pressures {gap:.3e} of {scale:.3e}");
            assert!(handed.is_none(), "one hand-over: {n}");
            assert!(
                n.contains("outside the trained") && n.contains("mtu.length"),
                "{n}"
            );
            handed = Some(k);
        }
        let (a, b) = (
            red.outputs_selected(OutputSet::default()).tendon_force,
            full.tendon_force(),
        );
        worst = worst.max((a - b).abs() / b.abs());
    }
    let k = handed.expect("the trajectory leaves the envelope");
    assert_eq!(k, 11, "the first input beyond 315 mm");
    assert!(red.on_full_model());
    assert!(worst < 1e-3, "after the hand-over: {worst:.2e}");
    // The state is now the full model's: it round-trips, and a new initialisation
    // inside the envelope returns to the reduced model.
    let s = red.save_state();
    red.load_state(&s).unwrap();
    assert!(red.on_full_model());
    red.initialize(&inputs[0]).unwrap();
    assert!(!red.on_full_model());
}

/// Fibres outside the sampled elements are not evaluated by the reduced model, but their
/// length memories are kept for a hand-over: set at activation onset, forgotten at 0.
#[test]
fn memories_of_unsampled_fibres_are_kept_for_a_hand_over() {
    use myofem::model::Inputs;
    let cfg = tiny();
    let (basis, sampling) = tiny_mixed_ecsw(&cfg);
    let mut rom = Rom::new(&cfg, basis, Some(&sampling)).unwrap();
    rom.initialize(&Inputs::held(305.0, 0.0, &[1.0, 1.0]))
        .unwrap();
    let mesh = &Muscle::new(&cfg).unwrap().simulation().sys.mesh.clone();
    let active: Vec<usize> = (0..mesh.lines.len())
        .filter(|&i| matches!(mesh.lines[i].kind, myofem::mesh::LineKind::Active { .. }))
        .collect();
    let sampled: std::collections::HashSet<usize> = sampling.elements.iter().copied().collect();
    assert!(
        active
            .iter()
            .any(|&i| !sampled.contains(&mesh.lines[i].host)),
        "some fibres lie outside the sampled elements"
    );
    rom.step(0.0, 0.01, &Inputs::held(305.0, 0.5, &[1.0, 1.0]))
        .unwrap();
    rom.step(0.01, 0.01, &Inputs::held(305.0, 0.5, &[1.0, 1.0]))
        .unwrap();
    let (st, _, p) = rom.lifted_state();
    assert!(p.is_some(), "the mixed form lifts its pressures");
    for &i in &active {
        let r = st.memory[i].expect("every active fibre remembers its onset length");
        assert!(r > 0.5 && r < 1.5, "fibre {i}: r0 = {r}");
    }
    rom.step(0.02, 0.01, &Inputs::held(305.0, 0.0, &[1.0, 1.0]))
        .unwrap();
    rom.step(0.03, 0.01, &Inputs::held(305.0, 0.0, &[1.0, 1.0]))
        .unwrap();
    let (st, _, _) = rom.lifted_state();
    assert!(
        active.iter().all(|&i| st.memory[i].is_none()),
        "forgotten at a = 0"
    );
}

/// Error-controlled reduced steps (`time.tolerance` > 0 on Houbolt): on the complete
/// mixed basis the reduced model's error estimate is the full model's (the lifted
/// displacements are the full ones), so both take the same internal steps, rejections
/// included, and give the same forces on a trajectory with activation jumps; with the
/// tolerance the steps are shorter than the fixed ones at a jump (rejections counted).
#[test]
fn error_controlled_reduced_steps_follow_the_full_models() {
    let mut cfg = tiny();
    cfg.time.tolerance = 0.01;
    controlled_steps_follow_the_full_models(cfg);
}

/// The same on quasi-static steps (10 ms at most), whose error control uses the same
/// predictor on the history they keep for it.
#[test]
fn error_controlled_quasi_static_reduced_steps_follow_the_full_models() {
    let mut cfg = tiny();
    cfg.time.integrator = myofem::params::IntegratorKind::QuasiStatic;
    cfg.time.max_step = 0.01;
    cfg.time.tolerance = 0.01;
    controlled_steps_follow_the_full_models(cfg);
}

fn controlled_steps_follow_the_full_models(cfg: ModelConfig) {
    let tr = random_trajectory("t", 13, 0.12, 0.01, (0.298, 0.325), 2);
    let full = run_full(&cfg, &tr, None).unwrap();
    assert!(full.failure.is_none());
    let basis = complete_mixed_basis(&cfg);
    let mut rom = Rom::new(&cfg, basis.clone(), None).unwrap();
    let red = run_rom(&mut rom, &tr).unwrap();
    assert!(red.failure.is_none(), "{:?}", red.failure);
    assert!(
        rom.work.rejected > 0,
        "the tolerance must reject some steps"
    );
    let fe = max_rel_err(&red.force, &full.force);
    assert!(fe < 1e-4, "force {fe:.2e}");
    let mut fixed_cfg = cfg.clone();
    fixed_cfg.time.tolerance = 0.0;
    let mut fixed = Rom::new(&fixed_cfg, basis, None).unwrap();
    let _ = run_rom(&mut fixed, &tr).unwrap();
    assert!(
        rom.work.steps > fixed.work.steps,
        "controlled {} against fixed {} internal steps",
        rom.work.steps,
        fixed.work.steps
    );
}

/// The held-out studies' "away from jumps" error: only steps at least `lag` steps after an
/// activation change of more than 0.05 count, on the reference's peak as the scale.
#[test]
fn the_error_away_from_jumps_leaves_out_the_steps_after_a_jump() {
    use myofem::model::Inputs;
    use myofem::rom::train::{max_rel_err, max_rel_err_away_from_jumps, Trajectory};
    let inputs = |a: f64| Inputs::held(310.0, a, &[1.0, 1.0]);
    // Activation jumps 0 → 0.5 at step 5; a 0.01 change at step 12 is no jump.
    let traj = Trajectory {
        name: "jumps".into(),
        h: 0.01,
        inputs: (0..20)
            .map(|k| {
                inputs(if k < 5 {
                    0.0
                } else if k < 12 {
                    0.5
                } else {
                    0.51
                })
            })
            .collect(),
    };
    let reference = vec![100.0; 20];
    let mut a = reference.clone();
    a[6] += 10.0; // one step after the jump: left out
    a[13] += 2.0; // after the small change: counted
    assert!((max_rel_err(&a, &reference) - 0.10).abs() < 1e-12);
    assert!((max_rel_err_away_from_jumps(&a, &reference, &traj, 3) - 0.02).abs() < 1e-12);
    // With lag 1 the step right after the jump counts as well.
    assert!((max_rel_err_away_from_jumps(&a, &reference, &traj, 1) - 0.10).abs() < 1e-12);
}

/// The fibre damper enters the model hash only when it is on: the shipped files, trained
/// without it, stay those of the undamped model, and a damped model needs its own.
#[test]
fn fibre_damping_enters_the_model_hash_only_when_on() {
    use myofem::rom::file::model_hash;
    let undamped = ModelConfig::default();
    let mut damped = undamped.clone();
    damped.materials.fibre_damping = 0.1;
    assert_ne!(model_hash(&undamped), model_hash(&damped));
    let mut other = damped.clone();
    other.materials.fibre_damping = 0.2;
    assert_ne!(model_hash(&damped), model_hash(&other));
    // The serialised configuration always shows the field.
    let json = serde_json::to_value(&undamped).unwrap();
    assert_eq!(json["materials"]["fibre_damping"], serde_json::json!(0.0));
}

/// The reduced model starts in the same steady motion as the full one
/// (`Muscle::start_moving`): on the complete mixed basis, initialised while the MTU
/// lengthens at 62.8 mm/s, its lifted Houbolt history moves the tendon end by h v per
/// level, and its tendon force over the first five 10 ms steps is the full model's to
/// 1e-4 (a reduced model started at rest would be off by the full model's start-up
/// ringing, ≈ 1 %).
#[test]
fn reduced_start_follows_the_initial_mtu_velocity_as_the_full_one() {
    use myofem::model::Inputs;
    let cfg = tiny();
    let mut rom = Rom::new(&cfg, complete_mixed_basis(&cfg), None).unwrap();
    let mut full = Muscle::new(&cfg).unwrap();
    let v = 0.0628;
    let u = |t: f64| {
        let mut x = Inputs::held(306.0 + v * 1e3 * t, 0.0, &[1.0, 1.0]);
        x.mtu_velocity = v;
        x
    };
    rom.initialize(&u(0.0)).unwrap();
    full.initialize(&u(0.0)).unwrap();
    let (st, _, _) = rom.lifted_state();
    let end = full.simulation().sys.mesh.node_set("tendon_end").unwrap()[0];
    let h = cfg.time.max_step;
    for k in 0..3 {
        let want = st.hist.levels[0][3 * end] - k as f64 * h * v * 1e3;
        let got = st.hist.levels[k][3 * end];
        assert!(
            (got - want).abs() < 1e-9,
            "level {k}: {got} mm, want {want}"
        );
    }
    for k in 0..5 {
        let t = k as f64 * 0.01;
        rom.step(t, 0.01, &u(t)).unwrap();
        full.step(t, 0.01, &u(t)).unwrap();
        let (a, b) = (rom.tendon_force(), full.tendon_force());
        assert!((a - b).abs() < 1e-4 * b, "step {k}: {a} N against {b} N");
    }
}

/// The guard's checks depend on the step alone: a step is checked when it starts at, or
/// runs past, a multiple of `RESIDUAL_CHECK_INTERVAL` (0.1 s), whatever the step size.
#[test]
fn the_guard_checks_every_tenth_of_a_second_whatever_the_step() {
    use myofem::rom::{residual_check_due, RESIDUAL_CHECK_INTERVAL};
    assert_eq!(RESIDUAL_CHECK_INTERVAL, 0.1);
    for h in [1e-3f64, 0.01, 0.02, 0.03] {
        let n = (1.0 / h).round() as usize;
        let due: Vec<usize> = (0..n)
            .filter(|&k| residual_check_due(k as f64 * h, h))
            .collect();
        assert_eq!(due.len(), 10, "h = {h}: {due:?}");
        for (j, &k) in due.iter().enumerate() {
            // The checked step holds the grid point 0.1 j.
            let (t0, t1) = (k as f64 * h, (k + 1) as f64 * h);
            let g = 0.1 * j as f64;
            assert!(t0 <= g + 1e-9 && g < t1 - 1e-9, "h = {h}: step {k} for {g}");
        }
    }
    // Steps longer than the interval are all checked.
    assert!((0..5).all(|k| residual_check_due(k as f64 * 0.25, 0.25)));
}

/// The guard on the shipped `fast` reduced model: on the gait-like cycle the full model's
/// residual at the reduced state stays below `solver.reduced_residual_limit`, so the
/// reduced model steps the whole cycle; the same file cut to a third of its displacement
/// vectors (6 of 20: a model meant to be off) is handed to the full model at the first
/// check, on its initial equilibrium (t = 0), with a notice naming the residual and the
/// limit, and from then on its force is within 0.5 % of the peak of a full run of the
/// whole cycle (the hand-over projection's transient included). (Cut to half, 10
/// vectors, its initial equilibrium passes the check and the cycle is handed over at
/// 0.1 s, 1.1e3 N; cut to a quarter, 5 vectors, 5.8 % off before the hand-over, the
/// quasi-static steps after it start from fibre lengths that far off and the force is
/// 0.79 % off in them.) With the limit at 0 the cut model is never checked.
/// A state saved before the check and restored replays it exactly.
#[test]
fn the_guard_hands_a_reduced_model_that_is_off_to_the_full_model() {
    use myofem::model::{InputRates, OutputSet};
    use myofem::rom::{find_trained, ReducedMuscle, TrainedRom};
    use myofem::scenes::gait_inputs;
    let cfg = ModelConfig::preset(myofem::params::Fidelity::Fast);
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("rom");
    let (trained, _) = find_trained(&cfg, &dir).unwrap();
    let cut = TrainedRom {
        basis: trained.basis.truncated(trained.basis.k() / 3),
        ..trained.clone()
    };
    let h = 0.01;
    let inputs: Vec<_> = (0..100).map(|k| gait_inputs(k as f64 * h)).collect();
    let none = InputRates::default();
    let mut full = Muscle::new(&cfg).unwrap();
    full.initialize(&inputs[0]).unwrap();
    let reference: Vec<f64> = inputs
        .iter()
        .enumerate()
        .map(|(k, u)| {
            full.step_ramped(k as f64 * h, h, u, &none).unwrap();
            full.tendon_force()
        })
        .collect();
    let peak = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    // (hand-over step and its notice, largest |ΔF| / peak after it, on the full model)
    let run = |t: &TrainedRom, limit: f64| {
        let mut c = cfg.clone();
        c.solver.reduced_residual_limit = limit;
        let mut red = ReducedMuscle::new(&c, t, "test").unwrap();
        red.initialize(&inputs[0]).unwrap();
        let (mut handed, mut worst) = (None, 0.0f64);
        for (k, u) in inputs.iter().enumerate() {
            red.step_ramped(k as f64 * h, h, u, &none).unwrap();
            if let Some(n) = red.take_notice() {
                assert!(handed.is_none(), "one hand-over: {n}");
                handed = Some((k, n));
            }
            if handed.is_some() {
                let f = red.outputs_selected(OutputSet::default()).tendon_force;
                worst = worst.max((f - reference[k]).abs() / peak);
            }
        }
        (handed, worst, red.on_full_model())
    };
    let (handed, _, on_full) = run(&trained, cfg.solver.reduced_residual_limit);
    assert!(
        handed.is_none() && !on_full,
        "the shipped model: {handed:?}"
    );
    let (handed, worst, on_full) = run(&cut, cfg.solver.reduced_residual_limit);
    let (k, n) = handed.expect("the cut model is handed over");
    assert_eq!(k, 0, "at the first check, on the initial equilibrium: {n}");
    assert!(
        n.contains("residual at the reduced state") && n.contains("reduced_residual_limit = 200"),
        "{n}"
    );
    assert!(on_full);
    assert!(
        worst < 5e-3,
        "after the hand-over: {:.3} % of the peak",
        100.0 * worst
    );
    let (handed, _, on_full) = run(&cut, 0.0);
    assert!(handed.is_none() && !on_full, "limit 0: no check");

    // A state restored from before the check replays it: the same hand-over, the same
    // force after it.
    let mut red = ReducedMuscle::new(&cfg, &cut, "test").unwrap();
    red.initialize(&inputs[0]).unwrap();
    let before = red.save_state();
    let step = |red: &mut ReducedMuscle| {
        red.step_ramped(0.0, h, &inputs[0], &none).unwrap();
        let n = red.take_notice();
        (n, red.outputs_selected(OutputSet::default()).tendon_force)
    };
    let (n1, f1) = step(&mut red);
    assert!(red.on_full_model() && n1.is_some());
    red.load_state(&before).unwrap();
    assert!(!red.on_full_model(), "back on the reduced model");
    let (n2, f2) = step(&mut red);
    assert!(red.on_full_model());
    assert_eq!((n1, f1), (n2, f2));
}
