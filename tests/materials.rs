//! Constitutive laws against finite differences and the SPEC formulas.
#![allow(non_snake_case)]

mod common;
use common::Rng;
use myofem::material::active::{force_length, force_velocity, ActiveLaw, Memory};
use myofem::material::mooney_rivlin::MooneyRivlin;
use myofem::material::tendon::TendonLaw;
use myofem::material::{flat, Mat3};

fn random_F(rng: &mut Rng) -> Mat3 {
    let mut F = Mat3::identity();
    for i in 0..3 {
        for j in 0..3 {
            F[(i, j)] += 0.3 * rng.symmetric();
        }
    }
    assert!(F.determinant() > 0.2);
    F
}

/// Central difference (step 1e-6) of `f` at `F` with respect to the entry F_ij.
fn central<T>(F: &Mat3, i: usize, j: usize, f: impl Fn(&Mat3) -> T) -> T
where
    T: std::ops::Sub<Output = T> + std::ops::Div<f64, Output = T>,
{
    let h = 1e-6;
    let (mut Fp, mut Fm) = (*F, *F);
    Fp[(i, j)] += h;
    Fm[(i, j)] -= h;
    (f(&Fp) - f(&Fm)) / (2.0 * h)
}

#[test]
fn mooney_rivlin_stress_is_energy_derivative() {
    let mut rng = Rng(7);
    for beta in [0.0, 0.5, 1.0] {
        let m = MooneyRivlin::from_mu(2.0, beta);
        for _ in 0..5 {
            let F = random_F(&mut rng);
            let P = m.stress(&F);
            let (P2, _) = m.stress_tangent(&F);
            for i in 0..3 {
                for j in 0..3 {
                    let fd = central(&F, i, j, |F| m.energy(F));
                    assert!(
                        (fd - P[(i, j)]).abs() < 1e-7 * (1.0 + fd.abs()),
                        "{fd} vs {}",
                        P[(i, j)]
                    );
                    assert!((P2[(i, j)] - P[(i, j)]).abs() < 1e-12);
                }
            }
        }
    }
}

#[test]
fn mooney_rivlin_tangent_is_stress_derivative() {
    let mut rng = Rng(11);
    let m = MooneyRivlin::from_mu(2.0, 0.3);
    for _ in 0..5 {
        let F = random_F(&mut rng);
        let (_, A) = m.stress_tangent(&F);
        for k in 0..3 {
            for l in 0..3 {
                let dP = central(&F, k, l, |F| m.stress(F));
                for i in 0..3 {
                    for j in 0..3 {
                        let a = A[(flat(i, j), flat(k, l))];
                        assert!((dP[(i, j)] - a).abs() < 1e-6 * (1.0 + a.abs()));
                        // Major symmetry of a hyperelastic tangent.
                        assert!((a - A[(flat(k, l), flat(i, j))]).abs() < 1e-10);
                    }
                }
            }
        }
    }
}

#[test]
fn mooney_rivlin_at_isochoric_state_is_the_papers_law_plus_pressure() {
    // For J = 1 the isochoric stress differs from 2aF + 2b(F trC − FC) by a multiple of F⁻ᵀ.
    let m = MooneyRivlin { a: 0.3, b: 0.7 };
    let l: f64 = 1.3;
    let F = Mat3::from_diagonal(&nalgebra::Vector3::new(l, 1.0 / l.sqrt(), 1.0 / l.sqrt()));
    let C = F.transpose() * F;
    let paper = 2.0 * m.a * F + 2.0 * m.b * (F * C.trace() - F * C);
    let diff = m.stress(&F) - paper;
    let FinvT = F.try_inverse().unwrap().transpose();
    let p = diff[(0, 0)] / FinvT[(0, 0)];
    assert!((diff - p * FinvT).norm() < 1e-12);
    assert!(m.stress(&Mat3::identity()).norm() < 1e-14);
}

#[test]
fn tendon_toe_law_matches_formula_and_is_c1_at_zero() {
    let t = TendonLaw {
        e: 2000.0,
        alpha: 0.015,
        w: 0.15,
    };
    for eps in [0.0f64, 0.01, 0.03, 0.08] {
        let s = 2000.0 * (eps - 0.15 * (1.0 - (-(0.985 / 0.15) * eps).exp()));
        assert!((t.stress(eps) - s).abs() < 1e-12);
    }
    assert!((t.stress(-0.01) - 0.015 * 2000.0 * -0.01).abs() < 1e-12);
    // slope continuity at ε = 0: αE from both sides
    assert!((t.modulus(0.0) - 30.0).abs() < 1e-9);
    assert!((t.modulus(-1e-9) - 30.0).abs() < 1e-9);
    let h = 1e-7;
    assert!(((t.stress(h) - t.stress(-h)) / (2.0 * h) - 30.0).abs() < 1e-3);
    // tangent = FD of stress, and tends to E
    for eps in [-0.02, 0.005, 0.02, 0.05] {
        let fd = (t.stress(eps + 1e-7) - t.stress(eps - 1e-7)) / 2e-7;
        assert!((fd - t.modulus(eps)).abs() < 1e-4 * fd.abs().max(1.0));
    }
    assert!(t.modulus(2.0) > 0.999 * 2000.0);
}

#[test]
fn force_length_parabola_and_window() {
    assert!((force_length(1.0) - 0.278).abs() < 1e-12);
    assert_eq!(force_length(0.39), 0.0);
    assert_eq!(force_length(1.61), 0.0);
    for r in [0.5, 0.8, 1.2, 1.5] {
        assert!((force_length(r) - (-0.772 * r * r + 1.544 * r - 0.494)).abs() < 1e-12);
    }
    let (fv, dfv) = force_velocity(0.0);
    assert_eq!(fv, 1.0);
    assert_eq!(dfv, -1.0);
    assert!((force_velocity(1.0).0 - (1.0 - 1f64.tanh())).abs() < 1e-15);
}

#[test]
fn active_stiffness_is_positive_on_the_descending_limb() {
    let law = ActiveLaw {
        k_min: 0.05,
        v0_per_lopt: 10.0,
        damping: 0.0,
    };
    for i in 0..=120 {
        let r0 = 0.4 + i as f64 * 0.01;
        assert!(law.stiffness(r0) > 0.0, "k({r0}) = {}", law.stiffness(r0));
    }
    // ascending limb: the parabola's slope
    assert!((law.stiffness(0.8) - (1.544 - 1.544 * 0.8)).abs() < 1e-12);
    // linearised law about r0, and its r-derivative by FD
    let (s, ds) = law.stress(0.6, 1.2, 1.3, 0.9);
    let k = law.stiffness(1.3);
    assert!((s - 0.6 * 0.9 * (force_length(1.3) + k * (1.2 - 1.3))).abs() < 1e-12);
    let (sp, _) = law.stress(0.6, 1.2 + 1e-7, 1.3, 0.9);
    assert!(((sp - s) / 1e-7 - ds).abs() < 1e-6);
    // never negative; a fibre activated outside the window has f(r0) = 0 and only the
    // stiffness term, which stays positive when it is stretched past r = 1.6
    assert_eq!(
        law.stress(1.0, 1.0, 1.2, 1.0).0.max(0.0),
        law.stress(1.0, 1.0, 1.2, 1.0).0
    );
    assert_eq!(law.stress(1.0, 1.6, 1.65, 1.0).0, 0.0);
    let (s_out, ds_out) = law.stress(1.0, 1.8, 1.65, 1.0);
    assert!((s_out - law.k_min * 0.15).abs() < 1e-12 && ds_out == law.k_min);
    let (s_past, _) = law.stress(1.0, 1.7, 1.5, 1.0);
    assert!((s_past - (force_length(1.5) + law.stiffness(1.5) * 0.2)).abs() < 1e-12);
    assert_eq!(law.stress(0.0, 1.0, 1.0, 1.0), (0.0, 0.0));
}

#[test]
fn memory_is_set_on_activation_kept_and_forgotten() {
    let mut m = Memory::default();
    m.update(0.0, 1.1);
    assert_eq!(m.r0(), None);
    m.update(0.2, 1.1);
    assert_eq!(m.r0(), Some(1.1));
    m.update(0.8, 0.9); // kept while a > 0
    assert_eq!(m.r0(), Some(1.1));
    m.update(0.0, 0.9); // forgotten
    assert_eq!(m.r0(), None);
    m.update(0.5, 0.95);
    assert_eq!(m.r0(), Some(0.95));
}

/// fv(x) = 1 − tanh x and its derivative −(1 − tanh² x) against central differences
/// away from x = 0, on the shortening (x > 0) and the lengthening (x < 0) side, and the
/// symmetry fv(−x) = 2 − fv(x) of the law.
#[test]
fn force_velocity_derivative_matches_finite_differences_at_nonzero_speed() {
    let h = 1e-6;
    for x in [-2.5, -1.0, -0.3, -0.05, 0.02, 0.4, 1.0, 3.0] {
        let (fv, dfv) = force_velocity(x);
        assert!((fv - (1.0 - f64::tanh(x))).abs() < 1e-15, "fv({x})");
        let fd = (force_velocity(x + h).0 - force_velocity(x - h).0) / (2.0 * h);
        assert!(
            (fd - dfv).abs() < 1e-8 * dfv.abs().max(1e-3),
            "fv'({x}) = {dfv} vs FD {fd}"
        );
        assert!(dfv < 0.0 && dfv > -1.0, "fv'({x}) = {dfv}");
        assert!((force_velocity(-x).0 - (2.0 - fv)).abs() < 1e-14);
    }
}

#[test]
fn fibre_damping_is_millards_normalised_damper() {
    use myofem::material::active::{force_length, PEAK_STRESS};
    // The normalising stress is the parabola's peak f(1).
    assert!((PEAK_STRESS - force_length(1.0)).abs() < 1e-12);
    let law = ActiveLaw {
        k_min: 0.05,
        v0_per_lopt: 10.0,
        damping: 0.1,
    };
    // At ℓ̇ = v₀ℓ_opt (one maximal velocity) the damper carries β·f(1); linear in ℓ̇,
    // odd (it resists lengthening and shortening alike), and its slope is σ/ℓ̇.
    let l_opt = 85.6;
    let vmax = 10.0 * l_opt;
    let (s, ds) = law.damping_stress(vmax, l_opt);
    assert!((s - 0.1 * 0.278).abs() < 1e-12, "{s}");
    assert!((ds * vmax - s).abs() < 1e-15);
    assert!((law.damping_stress(-0.3 * vmax, l_opt).0 + 0.3 * s).abs() < 1e-15);
    let off = ActiveLaw {
        damping: 0.0,
        ..law
    };
    assert_eq!(off.damping_stress(vmax, l_opt), (0.0, 0.0));
}
