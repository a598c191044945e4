//! Cost of the element kernels: the mixed hex8 (residual alone, residual and tangent, the
//! reduced model's κ = 0 call) and the Mooney–Rivlin point evaluation, in ns per call on
//! a distorted, stretched element (median of 7 batches). For kernel work: the reduced
//! model spends most of its time in the residual-only call. The row after a dense
//! product runs a faer product first, as the reduced model's evaluation loop does, and
//! subtracts the product's own time: with the upper register state left dirty by it, the
//! SSE kernel costs about 4× (`element::clear_upper_state`).
//!
//! ```sh
//! cargo run --release --example kernel_bench
//! ```

#![allow(non_snake_case)]

use std::hint::black_box;
use std::time::Instant;

use faer::linalg::matmul::matmul;
use faer::{Accum, Par};

use myofem::element::hex8::{
    hex8, hex8_force_at_pressure, Formulation, Hex8Ref, Mat24, Vec24, NODE_XI,
};
use myofem::material::mooney_rivlin::{Kinematics, MooneyRivlin, Volumetric};

fn median_ns(mut f: impl FnMut(), calls: usize) -> f64 {
    let mut t: Vec<f64> = (0..7)
        .map(|_| {
            let t0 = Instant::now();
            for _ in 0..calls {
                f();
            }
            t0.elapsed().as_secs_f64() * 1e9 / calls as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[3]
}

fn main() {
    // A 4 × 3 × 2 mm brick, sheared, stretched 5 % along x and squeezed across.
    let xref: [[f64; 3]; 8] =
        std::array::from_fn(|a| [2.0 * NODE_XI[a][0], 1.5 * NODE_XI[a][1], NODE_XI[a][2]]);
    let x: [[f64; 3]; 8] = std::array::from_fn(|a| {
        let [X, Y, Z] = xref[a];
        [
            1.05 * X + 0.1 * Y,
            0.976 * Y + 0.02 * Z,
            0.976 * Z + 0.03 * X,
        ]
    });
    let r = Hex8Ref::new(&xref).expect("valid element");
    let mat = MooneyRivlin::from_mu(0.0135, 0.5);
    let vol = Volumetric { kappa: 100.0 };
    let free = Volumetric { kappa: 0.0 };
    let (mut f, mut k) = (Vec24::zeros(), Mat24::zeros());
    let n = 200_000;
    // One mixed hex8 call on the element, with or without the tangent.
    let mut element = |vol: &Volumetric, tangent: bool| {
        let k = if tangent { Some(&mut k) } else { None };
        let out = hex8(
            &r,
            black_box(&x),
            &mat,
            vol,
            0.01,
            Formulation::Mixed,
            &mut f,
            k,
        );
        black_box(out.ok());
    };
    let ke = faer::Mat::<f64>::from_fn(24, 24, |i, j| 1.0 / (1 + i + j) as f64);
    let ve = faer::Mat::<f64>::from_fn(24, 26, |i, j| ((i * 7 + j) % 5) as f64 - 2.0);
    let mut kv = faer::Mat::<f64>::zeros(24, 26);
    // As in the reduced model's loop: a faer product (AVX-512 or AVX2 code).
    let mut product = || {
        matmul(
            kv.as_mut(),
            Accum::Replace,
            ke.as_ref(),
            ve.as_ref(),
            1.0,
            Par::Seq,
        );
        black_box(&kv);
    };
    let product_ns = median_ns(&mut product, n);
    let rows = [
        ("hex8 residual", median_ns(|| element(&vol, false), n)),
        (
            "hex8 residual, kappa = 0 (reduced model)",
            median_ns(|| element(&free, false), n),
        ),
        (
            "hex8 force at a given pressure (reduced)",
            median_ns(
                || {
                    let mut g = Vec24::zeros();
                    black_box(hex8_force_at_pressure(&r, black_box(&x), &mat, 0.01, &mut g).ok());
                    black_box(g);
                },
                n,
            ),
        ),
        (
            "hex8 residual + tangent",
            median_ns(|| element(&vol, true), n / 4),
        ),
        (
            "hex8 + tangent after a dense product",
            median_ns(
                || {
                    // The product before the SSE kernel; `clear_upper_state` keeps its cost.
                    product();
                    element(&vol, true);
                },
                n / 4,
            ) - product_ns,
        ),
        (
            "Mooney-Rivlin stress at a point",
            median_ns(
                || {
                    let F = r.deformation_gradient(0, black_box(&x));
                    black_box(mat.evaluate(&Kinematics::new(&F), false).1);
                },
                n * 4,
            ),
        ),
        (
            "Mooney-Rivlin stress + tangent at a point",
            median_ns(
                || {
                    let F = r.deformation_gradient(0, black_box(&x));
                    black_box(mat.evaluate(&Kinematics::new(&F), true).2);
                },
                n,
            ),
        ),
    ];
    println!("{:<42} {:>10}", "kernel", "ns/call");
    for (name, ns) in rows {
        println!("{name:<42} {ns:>10.1}");
    }
    let w = |v: &[f64]| {
        v.iter()
            .enumerate()
            .map(|(i, x)| (i as f64 + 1.0) * x)
            .sum::<f64>()
    };
    println!("checksum {:.12e} {:.12e}", w(f.as_slice()), w(k.as_slice()));
}
