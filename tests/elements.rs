//! Element kernels and the assembled system against finite differences.
#![allow(non_snake_case)]

mod common;
use common::{mask, Rng};
use myofem::assembly::{FeSystem, Load};
use myofem::element::hex8::{
    hex8, hex8_force_at_pressure, hex8_force_at_pressure_baseline, hex8_with_geometric_pressure,
    Formulation, Hex8Out, Hex8Ref, Mat24, Vec24, NODE_XI,
};
use myofem::element::line::LineGeom;
use myofem::material::mooney_rivlin::{MooneyRivlin, Volumetric};
use myofem::mesh::{LineElement, LineKind, Mesh, Tissue};
use myofem::params::Materials;

fn distorted_hex(rng: &mut Rng) -> [[f64; 3]; 8] {
    std::array::from_fn(|a| {
        let c = NODE_XI[a];
        [
            2.0 * c[0] + 0.2 * rng.symmetric(),
            1.5 * c[1] + 0.2 * rng.symmetric(),
            c[2] + 0.2 * rng.symmetric(),
        ]
    })
}

/// The residual f against central differences of the energy and the tangent k against
/// central differences of the residual (residual-only calls), at x.
#[allow(clippy::too_many_arguments)]
fn check_against_differences(
    r: &Hex8Ref,
    x: &[[f64; 3]; 8],
    mat: &MooneyRivlin,
    vol: &Volumetric,
    lambda: f64,
    form: Formulation,
    f: &Vec24,
    k: &Mat24,
) {
    let h = 1e-6;
    let mut fp = Vec24::zeros();
    let mut fm = Vec24::zeros();
    for b in 0..24 {
        let mut xp = *x;
        xp[b / 3][b % 3] += h;
        let mut xm = *x;
        xm[b / 3][b % 3] -= h;
        let ep = hex8(r, &xp, mat, vol, lambda, form, &mut fp, None).unwrap();
        let em = hex8(r, &xm, mat, vol, lambda, form, &mut fm, None).unwrap();
        // residual = ∂Π/∂x
        let fd_e = (ep.energy - em.energy) / (2.0 * h);
        assert!(
            (fd_e - f[b]).abs() < 1e-6 * (1.0 + f.amax()),
            "f[{b}]: {fd_e} vs {}",
            f[b]
        );
        // tangent = ∂f/∂x
        for a in 0..24 {
            let fd = (fp[a] - fm[a]) / (2.0 * h);
            assert!(
                (fd - k[(a, b)]).abs() < 1e-5 * (1.0 + k.amax()),
                "K[{a},{b}]: {fd} vs {}",
                k[(a, b)]
            );
        }
    }
}

/// Both kernel paths at x (with the tangent, and the residual-only one, a separate code
/// path): the same force, volume ratio, pressure, energy and ∂v/∂x; then the residual and
/// tangent against finite differences. Returns the tangent call's output and tangent.
fn check_kernel(
    r: &Hex8Ref,
    x: &[[f64; 3]; 8],
    mat: &MooneyRivlin,
    vol: &Volumetric,
    lambda: f64,
    form: Formulation,
) -> (Hex8Out, Mat24) {
    let (mut f, mut k, mut f_only) = (Vec24::zeros(), Mat24::zeros(), Vec24::zeros());
    let out = hex8(r, x, mat, vol, lambda, form, &mut f, Some(&mut k)).unwrap();
    let only = hex8(r, x, mat, vol, lambda, form, &mut f_only, None).unwrap();
    assert!((f - f_only).norm() < 1e-12 * f.norm());
    assert!((out.theta - only.theta).abs() < 1e-14);
    assert!((out.pressure - only.pressure).abs() < 1e-12 * (1.0 + out.pressure.abs()));
    assert!((out.energy - only.energy).abs() < 1e-12 * (1.0 + out.energy.abs()));
    let dv_gap = (0..24).fold(0.0f64, |m, i| m.max((out.dv[i] - only.dv[i]).abs()));
    assert!(dv_gap < 1e-12, "dv differs by {dv_gap:e}");
    check_against_differences(r, x, mat, vol, lambda, form, &f, &k);
    (out, k)
}

fn check_element(form: Formulation) {
    let mut rng = Rng(3);
    let X = distorted_hex(&mut rng);
    let r = Hex8Ref::new(&X).unwrap();
    let mat = MooneyRivlin::from_mu(1.0, 0.4);
    let vol = Volumetric { kappa: 50.0 };
    let lambda = 0.3;
    let x: [[f64; 3]; 8] = std::array::from_fn(|a| {
        [
            X[a][0] * 1.1 + 0.1 * rng.symmetric(),
            X[a][1] * 0.95 + 0.1 * rng.symmetric(),
            X[a][2] + 0.1 * rng.symmetric(),
        ]
    });
    let (out, k) = check_kernel(&r, &x, &mat, &vol, lambda, form);
    assert!((k - k.transpose()).amax() < 1e-9 * k.amax());
    assert!(out.theta > 0.0);
}

#[test]
fn mixed_hex8_residual_and_tangent_match_finite_differences() {
    check_element(Formulation::Mixed);
}

/// A nearly isochoric deformation (|J − 1| ≤ 0.05 at every Gauss point: the branch of
/// J^{-2/3} that the tissue takes) through both kernel paths and finite differences.
#[test]
fn mixed_hex8_matches_finite_differences_near_isochoric() {
    let mut rng = Rng(11);
    let X = distorted_hex(&mut rng);
    let r = Hex8Ref::new(&X).unwrap();
    let mat = MooneyRivlin::from_mu(1.0, 0.4);
    let vol = Volumetric { kappa: 50.0 };
    let x: [[f64; 3]; 8] = std::array::from_fn(|a| {
        let [p, q, s] = X[a];
        [
            1.08 * p + 0.05 * q,
            q / 1.04 + 0.01 * rng.symmetric(),
            s / 1.04 + 0.01 * rng.symmetric(),
        ]
    });
    for q in 0..8 {
        let J = r.deformation_gradient(q, &x).determinant();
        assert!((J - 1.0).abs() <= 0.05, "Gauss point {q}: J = {J}");
    }
    check_kernel(&r, &x, &mat, &vol, 0.1, Formulation::Mixed);
}

/// The kernel with a given geometric pressure: at the element's own pressure it is the
/// consistent kernel (which the finite differences above check); at another pressure
/// p_g the force, energy, Θ and pressure are unchanged and the tangent differs from the
/// consistent one by exactly (p_g − p) ∂²v, where ∂²v is the tangent's change per unit
/// multiplier with no penalty (κ = 0: K(λ = 1) − K(λ = 0)).
#[test]
fn geometric_pressure_changes_only_the_initial_stress_term_of_the_tangent() {
    let mut rng = Rng(5);
    let X = distorted_hex(&mut rng);
    let r = Hex8Ref::new(&X).unwrap();
    let mat = MooneyRivlin::from_mu(1.0, 0.4);
    let vol = Volumetric { kappa: 50.0 };
    let lambda = 0.3;
    let x: [[f64; 3]; 8] = std::array::from_fn(|a| {
        [
            X[a][0] * 1.05 + 0.1 * rng.symmetric(),
            X[a][1] * 0.97 + 0.1 * rng.symmetric(),
            X[a][2] + 0.1 * rng.symmetric(),
        ]
    });
    let m = Formulation::Mixed;
    let (mut f, mut k) = (Vec24::zeros(), Mat24::zeros());
    let own = hex8(&r, &x, &mat, &vol, lambda, m, &mut f, Some(&mut k)).unwrap();
    assert!(
        own.pressure.abs() > 0.1,
        "a pressure to change: {}",
        own.pressure
    );
    // ∂²v from the multiplier alone.
    let free = Volumetric { kappa: 0.0 };
    let (mut f1, mut k1, mut k0) = (Vec24::zeros(), Mat24::zeros(), Mat24::zeros());
    hex8(&r, &x, &mat, &free, 1.0, m, &mut f1, Some(&mut k1)).unwrap();
    hex8(&r, &x, &mat, &free, 0.0, m, &mut f1, Some(&mut k0)).unwrap();
    let d2v = k1 - k0;
    assert!(d2v.amax() > 0.1, "∂²v is not zero: {}", d2v.amax());
    for p_g in [own.pressure, 0.0, -2.0, 7.5] {
        let (mut fg, mut kg) = (Vec24::zeros(), Mat24::zeros());
        let out = hex8_with_geometric_pressure(
            &r,
            &x,
            &mat,
            &vol,
            lambda,
            m,
            Some(p_g),
            &mut fg,
            Some(&mut kg),
        )
        .unwrap();
        assert_eq!(fg, f, "p_g {p_g}: the force");
        assert_eq!(out.energy, own.energy);
        assert_eq!(out.theta, own.theta);
        assert_eq!(out.pressure, own.pressure);
        let expected = k + (p_g - own.pressure) * d2v;
        let gap = (kg - expected).amax();
        assert!(
            gap < 1e-12 * (1.0 + k.amax()),
            "p_g {p_g}: tangent off by {gap:e}"
        );
        if p_g != own.pressure {
            assert!(
                (kg - k).amax() > 1e-3 * d2v.amax(),
                "p_g {p_g} changed nothing"
            );
        }
        // The term is symmetric, so the tangent stays symmetric.
        assert!((kg - kg.transpose()).amax() < 1e-9 * kg.amax());
    }
}

/// The reduced model's kernel at a given pressure is the mixed kernel's force with κ = 0
/// and λ = p, to rounding, and its Θ: on distorted elements (|J − 1| beyond 0.05, the
/// cube-root branch) and near isochoric ones (the Taylor–Newton branch), for pressures
/// of both signs; an inverted element is refused as by the general kernel.
#[test]
fn hex8_force_at_pressure_is_the_mixed_kernels_force() {
    let mut rng = Rng(29);
    let mat = MooneyRivlin::from_mu(1.0, 0.4);
    let free = Volumetric { kappa: 0.0 };
    let (mut near, mut far) = (0, 0);
    for case in 0..40 {
        let X = distorted_hex(&mut rng);
        let r = Hex8Ref::new(&X).unwrap();
        let amp = if case % 2 == 0 { 0.01 } else { 0.15 };
        let (sx, sy) = if case % 2 == 0 {
            (1.04, 1.0 / 1.02)
        } else {
            (1.2, 0.9)
        };
        let x: [[f64; 3]; 8] = std::array::from_fn(|a| {
            [
                X[a][0] * sx + amp * rng.symmetric(),
                X[a][1] * sy + amp * rng.symmetric(),
                X[a][2] * sy + amp * rng.symmetric(),
            ]
        });
        let js: Vec<f64> = (0..8)
            .map(|q| r.deformation_gradient(q, &x).determinant())
            .collect();
        if js.iter().all(|j| (j - 1.0).abs() <= 0.05) {
            near += 1;
        }
        if js.iter().any(|j| (j - 1.0).abs() > 0.05) {
            far += 1;
        }
        let p = 0.3 * rng.symmetric();
        let (mut fa, mut fb) = (Vec24::zeros(), Vec24::zeros());
        let out = hex8(&r, &x, &mat, &free, p, Formulation::Mixed, &mut fa, None).unwrap();
        let theta = hex8_force_at_pressure(&r, &x, &mat, p, &mut fb).unwrap();
        let scale = fa.amax();
        assert!(scale > 1e-3, "case {case}: no force to compare");
        assert!(
            (fa - fb).amax() <= 1e-12 * scale,
            "case {case}: {:e} of {scale:e}",
            (fa - fb).amax()
        );
        assert!((theta - out.theta).abs() <= 1e-14, "case {case}");
    }
    assert!(
        near >= 10 && far >= 10,
        "branches not both covered: {near} / {far}"
    );
    // Inverted: one node pushed through the opposite face.
    let X = distorted_hex(&mut rng);
    let r = Hex8Ref::new(&X).unwrap();
    let mut x = X;
    x[0] = [3.0, 3.0, 3.0];
    let mut f = Vec24::zeros();
    assert!(hex8(&r, &x, &mat, &free, 0.0, Formulation::Mixed, &mut f, None).is_err());
    assert!(hex8_force_at_pressure(&r, &x, &mat, 0.0, &mut f).is_err());
}

/// The force kernel's AVX2 + FMA path (taken on a CPU that has them) and its baseline
/// path give the same force and Θ to the bit: the same operations in the same order, in
/// wider registers. On distorted and near-isochoric elements (both J^{-2/3} branches),
/// pressures of both signs, and an inverted element refused by both. On a CPU without
/// AVX2 or FMA both calls take the baseline path, and the test says so.
#[test]
fn the_force_kernel_is_the_same_to_the_bit_with_and_without_avx2() {
    #[cfg(target_arch = "x86_64")]
    let wide =
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma");
    #[cfg(not(target_arch = "x86_64"))]
    let wide = false;
    if !wide {
        println!("no AVX2 + FMA on this CPU: both calls take the baseline path");
    }
    let mut rng = Rng(31);
    let mat = MooneyRivlin::from_mu(1.0, 0.4);
    let mut compared = 0;
    for case in 0..200 {
        let X = distorted_hex(&mut rng);
        let r = Hex8Ref::new(&X).unwrap();
        let amp = [0.002, 0.01, 0.15][case % 3];
        let x: [[f64; 3]; 8] = std::array::from_fn(|a| {
            std::array::from_fn(|c| X[a][c] * (1.0 + 0.1 * rng.symmetric()) + amp * rng.symmetric())
        });
        let p = 0.3 * rng.symmetric();
        let (mut fa, mut fb) = (Vec24::zeros(), Vec24::zeros());
        let ta = hex8_force_at_pressure(&r, &x, &mat, p, &mut fa);
        let tb = hex8_force_at_pressure_baseline(&r, &x, &mat, p, &mut fb);
        match (ta, tb) {
            (Ok(ta), Ok(tb)) => {
                assert_eq!(ta.to_bits(), tb.to_bits(), "case {case}: theta");
                for m in 0..24 {
                    assert_eq!(fa[m].to_bits(), fb[m].to_bits(), "case {case}: f[{m}]");
                }
                compared += 1;
            }
            (Err(_), Err(_)) => {}
            (a, b) => panic!("case {case}: {a:?} against {b:?}"),
        }
    }
    assert!(compared >= 150, "{compared} of 200 elements evaluated");
    let X = distorted_hex(&mut rng);
    let r = Hex8Ref::new(&X).unwrap();
    let mut x = X;
    x[0] = [3.0, 3.0, 3.0];
    let mut f = Vec24::zeros();
    assert!(hex8_force_at_pressure(&r, &x, &mat, 0.0, &mut f).is_err());
    assert!(hex8_force_at_pressure_baseline(&r, &x, &mat, 0.0, &mut f).is_err());
}

#[test]
fn displacement_hex8_residual_and_tangent_match_finite_differences() {
    check_element(Formulation::Displacement);
}

#[test]
fn embedded_line_force_and_stiffness_match_finite_differences() {
    let mut rng = Rng(5);
    let X = distorted_hex(&mut rng);
    let g = LineGeom::new([-0.3, -1.0, 0.2], [0.4, 1.0, -0.1]);
    // A nonlinear axial force law N(ℓ) = 3ℓ² - ℓ with energy ℓ³ − ℓ²/2.
    let force = |l: f64| (3.0 * l * l - l, 6.0 * l - 1.0);
    let energy = |x: &[[f64; 3]; 8]| {
        let l = g.length(x);
        l * l * l - 0.5 * l * l
    };
    let mut f = Vec24::zeros();
    let mut k = Mat24::zeros();
    let l = g.length(&X);
    let (n, dn) = force(l);
    g.add_force(&X, n, dn, &mut f, Some(&mut k));
    let h = 1e-6;
    for b in 0..24 {
        let mut xp = X;
        xp[b / 3][b % 3] += h;
        let mut xm = X;
        xm[b / 3][b % 3] -= h;
        assert!(((energy(&xp) - energy(&xm)) / (2.0 * h) - f[b]).abs() < 1e-6);
        let mut fp = Vec24::zeros();
        let mut fm = Vec24::zeros();
        let (np, dnp) = force(g.length(&xp));
        g.add_force(&xp, np, dnp, &mut fp, None);
        let (nm, dnm) = force(g.length(&xm));
        g.add_force(&xm, nm, dnm, &mut fm, None);
        for a in 0..24 {
            assert!(((fp[a] - fm[a]) / (2.0 * h) - k[(a, b)]).abs() < 1e-5);
        }
    }
}

/// A 3×1×1 block (two muscle hexes, one tendon hex) with an active and a tendon fibre
/// in each hex, memory set, force–velocity and inertia terms on: the assembled matrix
/// is the derivative of the assembled residual. The tolerance is per 3×3 node block
/// (the largest entry of that block), so that the muscle's blocks are checked on their
/// own scale and not on that of the tendon's, ~10³ times larger.
#[test]
fn assembled_jacobian_matches_finite_differences_with_fibres_memory_rate_and_inertia() {
    assembled_jacobian_check(&Materials::default(), 0.7);
}

/// The same with the passive fibre damper on: with activation (damper and active law
/// together) and without (the damper alone carries the fibres' force).
#[test]
fn assembled_jacobian_matches_finite_differences_with_fibre_damping() {
    let mat = Materials {
        fibre_damping: 0.3,
        ..Materials::default()
    };
    assembled_jacobian_check(&mat, 0.7);
    assembled_jacobian_check(&mat, 0.0);
}

fn assembled_jacobian_check(mat: &Materials, activation: f64) {
    let mut mesh = Mesh::block([3, 1, 1], [30.0, 10.0, 10.0], Tissue::Muscle);
    mesh.hexes[2].tissue = Tissue::Tendon;
    mesh.compartments = vec!["all".into()];
    for host in 0..3 {
        mesh.lines.push(LineElement {
            host,
            xi_a: [-1.0, -0.2, 0.1],
            xi_b: [1.0, 0.3, 0.0],
            kind: LineKind::Active {
                area: 50.0,
                l_opt: 9.0,
                compartment: 0,
            },
            chain: None,
        });
        mesh.lines.push(LineElement {
            host,
            xi_a: [-1.0, 0.0, 0.0],
            xi_b: [1.0, 0.0, 0.0],
            kind: LineKind::Tendon { area: 2.0 },
            chain: None,
        });
    }
    let m = mask(&mesh, &[("x0", &[0, 1, 2])]);
    let mut sys = FeSystem::new(mesh, mat, &m).unwrap();
    let mut rng = Rng(9);
    let n = 3 * sys.mesh.nodes.len();
    let u: Vec<f64> = (0..n)
        .map(|d| {
            if m[d] {
                0.0
            } else {
                0.5 * rng.symmetric()
                    + if d % 3 == 0 {
                        0.05 * (d / 3) as f64
                    } else {
                        0.0
                    }
            }
        })
        .collect();
    for e in 0..3 {
        sys.lambda[e] = 0.01;
    }
    let nl = sys.mesh.lines.len();
    let load = Load {
        activation: vec![activation; nl],
        r0: vec![(activation > 0.0).then_some(1.05); nl],
        rate: Some((100.0, (0..nl).map(|i| -90.0 * 10.0 - i as f64).collect())),
        inertia: Some((4.0e4, (0..n).map(|d| 0.1 * d as f64).collect())),
    };
    let nf = sys.n_free();
    let mut r = vec![0.0; nf];
    sys.evaluate(&u, &load, &mut r, true, None).unwrap();
    // check that every fibre actually carries force (the test exercises them)
    for i in 0..nl {
        let l = sys.line_length(i, &u);
        assert!(
            sys.line_force(i, l, &load).0.abs() > 1e-3,
            "line {i} carries no force"
        );
    }
    // dense lower-triangular matrix from pattern
    let p = sys.pattern.clone();
    let vals = sys.values.clone();
    let mut kd = vec![vec![0.0; nf]; nf];
    for c in 0..nf {
        for s in p.col_ptr[c]..p.col_ptr[c + 1] {
            kd[p.row_idx[s]][c] = vals[s];
            kd[c][p.row_idx[s]] = vals[s];
        }
    }
    let free = sys.dofs.free_dofs.clone();
    let node = |i: usize| free[i] / 3;
    let nn = sys.mesh.nodes.len();
    let mut block = vec![0.0f64; nn * nn];
    for (i, row) in kd.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            let b = &mut block[node(i) * nn + node(j)];
            *b = b.max(v.abs());
        }
    }
    let (largest, smallest) = block
        .iter()
        .filter(|&&b| b > 0.0)
        .fold((0.0f64, f64::INFINITY), |(a, b), &v| (a.max(v), b.min(v)));
    assert!(
        largest > 1e2 * smallest,
        "blocks of one scale: {smallest} .. {largest}"
    );
    let h = 1e-6;
    let mut rp = vec![0.0; nf];
    let mut rm = vec![0.0; nf];
    for (j, &dj) in free.iter().enumerate() {
        let mut up = u.clone();
        up[dj] += h;
        let mut um = u.clone();
        um[dj] -= h;
        sys.evaluate(&up, &load, &mut rp, false, None).unwrap();
        sys.evaluate(&um, &load, &mut rm, false, None).unwrap();
        for i in 0..nf {
            let fd = (rp[i] - rm[i]) / (2.0 * h);
            let scale = block[node(i) * nn + node(j)].max(fd.abs());
            assert!(
                (fd - kd[i][j]).abs() < 1e-6 * scale + 1e-9,
                "K[{i},{j}] = {} vs FD {fd} (block scale {scale:e})",
                kd[i][j]
            );
        }
    }
}

/// The inertia part of the assembled system on its own scale (it is ~10⁻⁹ of the
/// elastic entries, below any tolerance on the whole matrix): with and without the
/// inertia term, the residuals differ by M(c·u + hist) and the matrices by c·M on the
/// diagonal only (M lumped, Σ m = ρ V), and that difference is the derivative of the
/// residual difference (central differences; the term is linear, so they are exact up
/// to rounding).
#[test]
fn inertia_block_of_the_jacobian_is_the_derivative_of_the_inertia_residual() {
    let mesh = Mesh::block([3, 2, 2], [30.0, 10.0, 10.0], Tissue::Muscle);
    let m = mask(&mesh, &[("x0", &[0, 1, 2])]);
    let mat = Materials::default();
    let mut sys = FeSystem::new(mesh, &mat, &m).unwrap();
    let total: f64 = sys.mass.iter().sum();
    let rho_v = mat.density * 30.0 * 10.0 * 10.0;
    assert!(
        (total - rho_v).abs() < 1e-12 * rho_v,
        "Σ m = {total}, ρV = {rho_v}"
    );
    let mut rng = Rng(13);
    let n = 3 * sys.mesh.nodes.len();
    let u: Vec<f64> = (0..n)
        .map(|d| if m[d] { 0.0 } else { 0.3 * rng.symmetric() })
        .collect();
    let c = 4.0e4; // Houbolt's 2/Δt² at Δt ≈ 7 ms
    let hist: Vec<f64> = (0..n).map(|_| 50.0 * rng.symmetric()).collect();
    let with = Load {
        inertia: Some((c, hist.clone())),
        ..Load::default()
    };
    let without = Load::default();
    let nf = sys.n_free();
    let free = sys.dofs.free_dofs.clone();
    let (mut r_in, mut r_no) = (vec![0.0; nf], vec![0.0; nf]);
    sys.evaluate(&u, &without, &mut r_no, true, None).unwrap();
    let k_no = sys.values.clone();
    sys.evaluate(&u, &with, &mut r_in, true, None).unwrap();
    let k_in = sys.values.clone();
    let mass = sys.mass.clone();
    let cm = |i: usize| c * mass[free[i] / 3];
    let eps = f64::EPSILON;
    for (i, &d) in free.iter().enumerate() {
        let expected = sys.mass[d / 3] * (c * u[d] + hist[d]);
        let got = r_in[i] - r_no[i];
        assert!(
            (got - expected).abs() <= 1e-12 * expected.abs() + 4.0 * eps * r_no[i].abs(),
            "inertia residual at {i}: {got} vs {expected}"
        );
    }
    let p = &sys.pattern;
    for col in 0..nf {
        for s in p.col_ptr[col]..p.col_ptr[col + 1] {
            let row = p.row_idx[s];
            let expected = if row == col { cm(col) } else { 0.0 };
            let got = k_in[s] - k_no[s];
            assert!(
                (got - expected).abs() <= 1e-9 * cm(col) + 4.0 * eps * k_no[s].abs(),
                "inertia block ({row}, {col}): {got} vs {expected}"
            );
        }
    }
    // The derivative of the inertia residual, column by column.
    let h = 0.1;
    let diff = |sys: &mut FeSystem, u: &[f64]| -> Vec<f64> {
        let (mut a, mut b) = (vec![0.0; nf], vec![0.0; nf]);
        sys.evaluate(u, &with, &mut a, false, None).unwrap();
        sys.evaluate(u, &without, &mut b, false, None).unwrap();
        a.iter().zip(&b).map(|(x, y)| x - y).collect()
    };
    for j in (0..nf).step_by(5) {
        let (mut up, mut um) = (u.clone(), u.clone());
        up[free[j]] += h;
        um[free[j]] -= h;
        let (dp, dm) = (diff(&mut sys, &up), diff(&mut sys, &um));
        for i in 0..nf {
            let fd = (dp[i] - dm[i]) / (2.0 * h);
            let expected = if i == j { cm(j) } else { 0.0 };
            assert!(
                (fd - expected).abs() < 1e-6 * cm(j),
                "d(inertia residual)[{i}]/du[{j}] = {fd} vs {expected}"
            );
        }
    }
}

/// A muscle block of `divisions` hex8 (30 × 20 × 15 mm) held on its x = 0 face, and a
/// random displacement of its free dofs of up to `amplitude` mm (seeded `rng`); returns
/// the system, its mask of held dofs and the displacement.
fn displaced_block(
    divisions: [usize; 3],
    rng: &mut Rng,
    amplitude: f64,
) -> (FeSystem, Vec<bool>, Vec<f64>) {
    let mesh = Mesh::block(divisions, [30.0, 20.0, 15.0], Tissue::Muscle);
    let m = mask(&mesh, &[("x0", &[0, 1, 2])]);
    let sys = FeSystem::new(mesh, &Materials::default(), &m).unwrap();
    let n = 3 * sys.mesh.nodes.len();
    let u: Vec<f64> = (0..n)
        .map(|d| {
            if m[d] {
                0.0
            } else {
                amplitude * rng.symmetric()
            }
        })
        .collect();
    (sys, m, u)
}

#[test]
fn parallel_assembly_is_bit_identical_to_serial() {
    let (mut sys, _, u) = displaced_block([6, 4, 3], &mut Rng(1), 0.3);
    let load = Load::default();
    let nf = sys.n_free();
    let mut r1 = vec![0.0; nf];
    sys.evaluate(&u, &load, &mut r1, true, None).unwrap();
    let v1 = sys.values.clone();
    sys.parallel = true;
    let mut r2 = vec![0.0; nf];
    sys.evaluate(&u, &load, &mut r2, true, None).unwrap();
    assert!(r1.iter().zip(&r2).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(v1
        .iter()
        .zip(&sys.values)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
}

/// Θ′(x)·dx of `Hex8Ref::volume_ratio_and_derivative` against central differences of Θ
/// along dx, on a distorted element.
#[test]
fn the_volume_ratios_derivative_matches_central_differences() {
    let mut rng = Rng(23);
    let X = distorted_hex(&mut rng);
    let r = Hex8Ref::new(&X).unwrap();
    let x: [[f64; 3]; 8] =
        std::array::from_fn(|a| std::array::from_fn(|i| X[a][i] * 1.05 + 0.1 * rng.symmetric()));
    let dx: [[f64; 3]; 8] = std::array::from_fn(|_| std::array::from_fn(|_| rng.symmetric()));
    let (theta, dtheta) = r.volume_ratio_and_derivative(&x, &dx).unwrap();
    assert!((theta - r.volume_ratio(&x)).abs() < 1e-14);
    let h = 1e-6;
    let at = |s: f64| {
        let y: [[f64; 3]; 8] =
            std::array::from_fn(|a| std::array::from_fn(|i| x[a][i] + s * dx[a][i]));
        r.volume_ratio(&y)
    };
    let fd = (at(h) - at(-h)) / (2.0 * h);
    assert!(dtheta.abs() > 1e-2, "a trivial direction: dΘ = {dtheta}");
    assert!(
        (fd - dtheta).abs() < 1e-7 * (1.0 + dtheta.abs()),
        "dΘ = {dtheta} against {fd} by differences"
    );
}

/// `FeSystem::linearise_geometric_pressure(from, to)` is the pressure at `to` without
/// the second-order part of the volume change from `from`: at `to = from` each element's
/// own pressure; along u + ε d its gap to the pressure at `to` falls fourfold when ε
/// halves, while its gap to the pressure at `from` (the start's, the frozen one) falls
/// only twofold.
#[test]
fn the_linearised_geometric_pressure_is_the_pressure_less_its_second_order_part() {
    let mut rng = Rng(5);
    let (mut sys, m, u) = displaced_block([3, 2, 2], &mut rng, 0.5);
    let d: Vec<f64> = (0..u.len())
        .map(|i| if m[i] { 0.0 } else { rng.symmetric() })
        .collect();
    let pressure_at = |sys: &mut FeSystem, v: &[f64]| {
        sys.freeze_geometric_pressure(v);
        sys.geometric_pressure.take().unwrap()
    };
    let linearised = |sys: &mut FeSystem, from: &[f64], to: &[f64]| {
        sys.linearise_geometric_pressure(from, to);
        sys.geometric_pressure.take().unwrap()
    };
    let gap = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .fold(0.0f64, |g, (x, y)| g.max((x - y).abs()))
    };
    let own = pressure_at(&mut sys, &u);
    assert!(gap(&linearised(&mut sys, &u, &u), &own) < 1e-9);
    let step = |eps: f64| -> Vec<f64> { u.iter().zip(&d).map(|(a, b)| a + eps * b).collect() };
    let gaps = |sys: &mut FeSystem, eps: f64| {
        let to = step(eps);
        let lin = linearised(sys, &u, &to);
        (gap(&lin, &pressure_at(sys, &to)), gap(&lin, &own))
    };
    let (second, first) = gaps(&mut sys, 0.02);
    let (second_half, first_half) = gaps(&mut sys, 0.01);
    assert!(
        second > 0.0 && second < 0.1 * first,
        "{second} against {first}"
    );
    let (r2, r1) = (second / second_half, first / first_half);
    assert!(
        (3.6..4.4).contains(&r2),
        "second-order gap fell {r2}× on halving ε"
    );
    assert!(
        (1.8..2.2).contains(&r1),
        "first-order gap fell {r1}× on halving ε"
    );
}
