//! Non-negative least squares by the active-set method of Lawson & Hanson (1974, ch. 23),
//! with the early stop of ECSW: the iteration ends as soon as ‖A x − b‖ ≤ tol ‖b‖, which
//! keeps the solution sparse (few sampled elements).
//!
//! The least-squares subproblem on the passive set P is solved through the normal
//! equations A_Pᵀ A_P z = A_Pᵀ b by a Cholesky factorisation of the Gram block; the Gram
//! matrix AᵀA is formed once. The residual norm is always evaluated from A directly.

/// A dense matrix stored by columns: `cols[j]` has `rows` entries.
#[derive(Clone, Debug)]
pub struct ColMatrix {
    pub rows: usize,
    pub cols: Vec<Vec<f64>>,
}

/// Result of [`nnls`].
#[derive(Clone, Debug)]
pub struct NnlsResult {
    pub x: Vec<f64>,
    /// ‖A x − b‖ / ‖b‖ at the end.
    pub relative_residual: f64,
    /// Outer iterations (columns added to the passive set).
    pub iterations: usize,
    /// Whether ‖A x − b‖ ≤ tol ‖b‖ was reached (else the iteration ran out or the
    /// Kuhn–Tucker conditions held with a larger residual).
    pub reached_tolerance: bool,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// In-place Cholesky of the symmetric positive definite `n × n` row-major `a` (lower
/// factor written to the lower triangle); `false` when a pivot is not positive.
fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut s = a[j * n + j];
        for k in 0..j {
            s -= a[j * n + k] * a[j * n + k];
        }
        if s <= 0.0 || !s.is_finite() {
            return false;
        }
        let d = s.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

/// Least squares on the passive set: solves G_PP z = c_P (a relative ridge of 1e-13 on
/// the diagonal only if the block is numerically singular).
fn passive_solve(gram: &[Vec<f64>], c: &[f64], p: &[usize]) -> Vec<f64> {
    let n = p.len();
    let build = |ridge: f64| {
        let mut a = vec![0.0; n * n];
        for (i, &pi) in p.iter().enumerate() {
            for (j, &pj) in p.iter().enumerate() {
                a[i * n + j] = gram[pi][pj];
            }
            a[i * n + i] *= 1.0 + ridge;
        }
        a
    };
    let mut z: Vec<f64> = p.iter().map(|&i| c[i]).collect();
    let mut a = build(0.0);
    if !cholesky(&mut a, n) {
        a = build(1e-13);
        if !cholesky(&mut a, n) {
            a = build(1e-9);
            cholesky(&mut a, n);
        }
    }
    cholesky_solve(&a, n, &mut z);
    z
}

/// Solves min ‖A x − b‖ subject to x ≥ 0, stopping once ‖A x − b‖ ≤ `tol` ‖b‖ (tol = 0:
/// to the Kuhn–Tucker conditions) or after `max_iter` outer iterations.
pub fn nnls(a: &ColMatrix, b: &[f64], tol: f64, max_iter: usize) -> NnlsResult {
    let n = a.cols.len();
    let bn = dot(b, b).sqrt().max(1e-300);
    let gram: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| dot(&a.cols[i], &a.cols[j])).collect())
        .collect();
    let c: Vec<f64> = a.cols.iter().map(|col| dot(col, b)).collect();
    let residual = |x: &[f64]| {
        let mut r = b.to_vec();
        for (j, &xj) in x.iter().enumerate() {
            if xj != 0.0 {
                for (ri, aij) in r.iter_mut().zip(&a.cols[j]) {
                    *ri -= aij * xj;
                }
            }
        }
        dot(&r, &r).sqrt() / bn
    };
    let mut x = vec![0.0; n];
    let mut passive = vec![false; n];
    let mut iterations = 0;
    let scale = gram
        .iter()
        .enumerate()
        .fold(0.0f64, |m, (i, g)| m.max(g[i]))
        .sqrt()
        * bn;
    let mut rel = 1.0;
    while iterations < max_iter {
        rel = residual(&x);
        if rel <= tol {
            break;
        }
        // Gradient of −½‖Ax − b‖²: w = Aᵀ(b − A x) = c − G x.
        let w: Vec<f64> = (0..n)
            .map(|i| c[i] - (0..n).map(|j| gram[i][j] * x[j]).sum::<f64>())
            .collect();
        let Some((jmax, wmax)) = (0..n)
            .filter(|&i| !passive[i])
            .map(|i| (i, w[i]))
            .max_by(|p, q| p.1.total_cmp(&q.1))
        else {
            break;
        };
        if wmax <= 1e-14 * scale {
            break;
        }
        passive[jmax] = true;
        iterations += 1;
        loop {
            let p: Vec<usize> = (0..n).filter(|&i| passive[i]).collect();
            let z = passive_solve(&gram, &c, &p);
            if z.iter().all(|&v| v > 0.0) {
                for (&i, &v) in p.iter().zip(&z) {
                    x[i] = v;
                }
                break;
            }
            // Step from x towards z until the first passive weight reaches zero.
            let mut alpha = f64::INFINITY;
            for (&i, &zi) in p.iter().zip(&z) {
                if zi <= 0.0 {
                    alpha = alpha.min(x[i] / (x[i] - zi));
                }
            }
            for (&i, &zi) in p.iter().zip(&z) {
                x[i] += alpha * (zi - x[i]);
                if x[i] <= 1e-15 * x.iter().fold(0.0f64, |m, v| m.max(*v)) {
                    x[i] = 0.0;
                    passive[i] = false;
                }
            }
            if !passive.iter().any(|&v| v) {
                break;
            }
        }
    }
    rel = if iterations == 0 { rel } else { residual(&x) };
    NnlsResult {
        x,
        relative_residual: rel,
        iterations,
        reached_tolerance: rel <= tol,
    }
}
