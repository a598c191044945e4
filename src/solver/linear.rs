//! Sparse symmetric direct solver on faer's supernodal Cholesky: symbolic analysis
//! (fill-reducing ordering, elimination tree, supernodes) and the permutation of the
//! matrix pattern once per pattern; numeric LDLᵀ per Newton step (the tangent need not
//! be positive definite: large pressures), LLᵀ on the same symbolic structure as the
//! fall-back. Work buffers are allocated once.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, supernodal, LdltRef, LltRef, SymbolicCholesky, SymbolicCholeskyRaw,
};
use faer::sparse::utils::{permute_self_adjoint_scratch, permute_self_adjoint_to_unsorted};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

use crate::assembly::Pattern;

#[derive(Clone, Debug, PartialEq)]
pub enum LinearError {
    /// Neither LLᵀ nor LDLᵀ succeeded (singular matrix).
    Singular,
    /// The symbolic analysis of the pattern failed (index overflow, out of memory).
    Symbolic(faer::sparse::FaerError),
}

impl std::fmt::Display for LinearError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinearError::Singular => write!(f, "singular matrix (neither LLᵀ nor LDLᵀ succeeded)"),
            LinearError::Symbolic(e) => write!(f, "symbolic factorisation failed: {e:?}"),
        }
    }
}

impl std::error::Error for LinearError {}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    None,
    Llt,
    Ldlt,
}

/// The matrix pattern in the fill-reducing order, and where each of its entries comes
/// from in the assembled values (computed once, so that a numeric factorisation gathers
/// the values instead of permuting the matrix every time).
struct Permuted {
    pattern: SymbolicSparseColMat<usize>,
    source: Vec<usize>,
    values: Vec<f64>,
}

pub struct SparseCholesky {
    /// The lower-triangular pattern, until the analysis is made from it (then emptied).
    lower: (usize, Vec<usize>, Vec<usize>),
    /// The symbolic analysis and the factor's storage: made by the first
    /// factorisation, not at construction, so that a model that never factorises (the
    /// full muscle under a reduced model) does not pay for it.
    analysed: Option<Analysed>,
    pub factorizations: u64,
    /// Factorisations where LDLᵀ met a zero pivot and LLᵀ was tried.
    pub ldlt_failures: u64,
}

struct Analysed {
    pattern: SymbolicSparseColMat<usize>,
    permuted: Option<Permuted>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    kind: Kind,
    factor_buf: MemBuffer,
    solve_buf: MemBuffer,
}

impl SparseCholesky {
    /// A solver for the lower-triangular pattern `p`; the symbolic analysis follows at
    /// the first [`SparseCholesky::factorize`] (or [`SparseCholesky::analyse`]).
    pub fn new(p: &Pattern) -> Result<Self, LinearError> {
        Ok(SparseCholesky {
            lower: (p.n, p.col_ptr.clone(), p.row_idx.clone()),
            analysed: None,
            factorizations: 0,
            ldlt_failures: 0,
        })
    }

    /// The symbolic analysis of the pattern, if not made yet.
    pub fn analyse(&mut self) -> Result<(), LinearError> {
        if self.analysed.is_none() {
            let (n, col_ptr, row_idx) = &self.lower;
            self.analysed = Some(Analysed::new(*n, col_ptr, row_idx)?);
            self.lower = Default::default();
        }
        Ok(())
    }

    /// Numeric factorisation of the values in pattern order: LDLᵀ (no pivoting) first,
    /// because the tangent of an active, pressurised muscle is often indefinite (the
    /// pressure term p ∂²v); LLᵀ if LDLᵀ meets a zero pivot. For a positive definite
    /// matrix both give the same factor up to rounding; trying LLᵀ first cost a failed
    /// attempt on about a third of the factorisations of a gait cycle.
    pub fn factorize(&mut self, values: &[f64]) -> Result<(), LinearError> {
        self.factorizations += 1;
        self.analyse()?;
        let a = self.analysed.as_mut().expect("analysed above");
        if let Some(pm) = &mut a.permuted {
            for (v, &k) in pm.values.iter_mut().zip(&pm.source) {
                *v = values[k];
            }
        }
        if a.numeric(values, Kind::Ldlt) && a.l_values.iter().all(|v| v.is_finite()) {
            a.kind = Kind::Ldlt;
            return Ok(());
        }
        self.ldlt_failures += 1;
        if a.numeric(values, Kind::Llt) {
            a.kind = Kind::Llt;
            Ok(())
        } else {
            a.kind = Kind::None;
            Err(LinearError::Singular)
        }
    }

    pub fn is_factorized(&self) -> bool {
        self.analysed.as_ref().is_some_and(|a| a.kind != Kind::None)
    }

    /// Solves in place with the last factorisation (no-op without one).
    pub fn solve(&mut self, rhs: &mut [f64]) {
        if let Some(a) = self.analysed.as_mut() {
            a.solve(rhs);
        }
    }

    /// Stored entries of the factor L (None before the analysis).
    pub fn factor_nnz(&self) -> Option<usize> {
        self.analysed.as_ref().map(|a| a.symbolic.len_val())
    }
}

impl Analysed {
    /// Symbolic analysis of the lower-triangular pattern (n, col_ptr, row_idx).
    fn new(n: usize, col_ptr: &[usize], row_idx: &[usize]) -> Result<Self, LinearError> {
        let pattern =
            SymbolicSparseColMat::new_checked(n, n, col_ptr.to_vec(), None, row_idx.to_vec());
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            Default::default(),
            Default::default(),
        )
        .map_err(LinearError::Symbolic)?;
        // Sequential kernels: an FMU may be stepped from several threads at once, and
        // results must not depend on the thread count.
        let par = Par::Seq;
        let req = symbolic
            .factorize_numeric_llt_scratch::<f64>(par, Default::default())
            .or(symbolic.factorize_numeric_ldlt_scratch::<f64>(par, Default::default()));
        let factor_buf = MemBuffer::new(req);
        let permuted = match (symbolic.perm(), symbolic.raw()) {
            (Some(perm), SymbolicCholeskyRaw::Supernodal(_)) => {
                // Permute the entry numbers once: entry k of the permuted matrix is
                // entry source[k] of the assembled one.
                let nnz = row_idx.len();
                let numbers: Vec<f64> = (0..nnz).map(|i| i as f64).collect();
                let (mut val, mut col_ptr, mut row_idx) =
                    (vec![0.0; nnz], vec![0usize; n + 1], vec![0usize; nnz]);
                let mut buf = MemBuffer::new(permute_self_adjoint_scratch::<usize>(n));
                permute_self_adjoint_to_unsorted(
                    &mut val,
                    &mut col_ptr,
                    &mut row_idx,
                    SparseColMatRef::new(pattern.as_ref(), &numbers),
                    perm,
                    Side::Lower,
                    Side::Lower,
                    MemStack::new(&mut buf),
                );
                let len = col_ptr[n];
                let mut source = Vec::with_capacity(len);
                let mut rows = Vec::with_capacity(len);
                for c in 0..n {
                    let mut col: Vec<(usize, usize)> = (col_ptr[c]..col_ptr[c + 1])
                        .map(|k| (row_idx[k], val[k] as usize))
                        .collect();
                    col.sort_unstable();
                    rows.extend(col.iter().map(|e| e.0));
                    source.extend(col.iter().map(|e| e.1));
                }
                Some(Permuted {
                    pattern: SymbolicSparseColMat::new_checked(n, n, col_ptr, None, rows),
                    source,
                    values: vec![0.0; len],
                })
            }
            _ => None,
        };
        let solve_buf = MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, par));
        Ok(Analysed {
            l_values: vec![0.0; symbolic.len_val()],
            pattern,
            permuted,
            symbolic,
            kind: Kind::None,
            factor_buf,
            solve_buf,
        })
    }

    /// One numeric factorisation attempt; `true` on success.
    fn numeric(&mut self, values: &[f64], kind: Kind) -> bool {
        let stack = MemStack::new(&mut self.factor_buf);
        match (&self.permuted, self.symbolic.raw(), kind) {
            (Some(pm), SymbolicCholeskyRaw::Supernodal(sn), Kind::Ldlt) => {
                supernodal::factorize_supernodal_numeric_ldlt::<usize, f64>(
                    &mut self.l_values,
                    SparseColMatRef::new(pm.pattern.as_ref(), &pm.values),
                    LdltRegularization::default(),
                    sn,
                    Par::Seq,
                    stack,
                    Default::default(),
                )
                .is_ok()
            }
            (Some(pm), SymbolicCholeskyRaw::Supernodal(sn), Kind::Llt) => {
                supernodal::factorize_supernodal_numeric_llt::<usize, f64>(
                    &mut self.l_values,
                    SparseColMatRef::new(pm.pattern.as_ref(), &pm.values),
                    LltRegularization::default(),
                    sn,
                    Par::Seq,
                    stack,
                    Default::default(),
                )
                .is_ok()
            }
            (_, _, Kind::Ldlt) => self
                .symbolic
                .factorize_numeric_ldlt::<f64>(
                    &mut self.l_values,
                    SparseColMatRef::new(self.pattern.as_ref(), values),
                    Side::Lower,
                    LdltRegularization::default(),
                    Par::Seq,
                    stack,
                    Default::default(),
                )
                .is_ok(),
            (_, _, Kind::Llt) => self
                .symbolic
                .factorize_numeric_llt::<f64>(
                    &mut self.l_values,
                    SparseColMatRef::new(self.pattern.as_ref(), values),
                    Side::Lower,
                    LltRegularization::default(),
                    Par::Seq,
                    stack,
                    Default::default(),
                )
                .is_ok(),
            (_, _, Kind::None) => false,
        }
    }

    /// Solves in place with the last factorisation (no-op without one).
    fn solve(&mut self, rhs: &mut [f64]) {
        let n = rhs.len();
        let m = MatMut::from_column_major_slice_mut(rhs, n, 1);
        let stack = MemStack::new(&mut self.solve_buf);
        match self.kind {
            Kind::Llt => LltRef::new(&self.symbolic, &self.l_values).solve_in_place_with_conj(
                Conj::No,
                m,
                Par::Seq,
                stack,
            ),
            Kind::Ldlt => LdltRef::new(&self.symbolic, &self.l_values).solve_in_place_with_conj(
                Conj::No,
                m,
                Par::Seq,
                stack,
            ),
            Kind::None => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assembly::DofMap;
    use crate::mesh::{Mesh, Tissue};

    /// Lower-triangular pattern of a hex8 block (`n` elements a side), nothing prescribed.
    fn block_pattern(n: usize) -> Pattern {
        let m = Mesh::block([n, n, n], [1.0, 1.0, 1.0], Tissue::Muscle);
        let elem_dofs: Vec<[usize; 24]> = m
            .hexes
            .iter()
            .map(|h| std::array::from_fn(|i| 3 * h.nodes[i / 3] + i % 3))
            .collect();
        Pattern::new(&elem_dofs, &DofMap::new(&vec![false; 3 * m.nodes.len()]))
    }

    /// y = K x for the symmetric matrix stored as its lower triangle in `p`.
    fn sym_mul(p: &Pattern, v: &[f64], x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; p.n];
        for c in 0..p.n {
            for k in p.col_ptr[c]..p.col_ptr[c + 1] {
                let r = p.row_idx[k];
                y[r] += v[k] * x[c];
                if r != c {
                    y[c] += v[k] * x[r];
                }
            }
        }
        y
    }

    /// Diagonally dominant values on the pattern; `sign(i)` sets the sign of diagonal i.
    fn values(p: &Pattern, sign: impl Fn(usize) -> f64) -> Vec<f64> {
        let mut v = vec![0.0; p.row_idx.len()];
        let mut off = vec![0.0; p.n];
        for c in 0..p.n {
            for k in p.col_ptr[c]..p.col_ptr[c + 1] {
                let r = p.row_idx[k];
                if r != c {
                    v[k] = ((7 * r + 13 * c) % 17) as f64 / 17.0 - 0.5;
                    off[r] += v[k].abs();
                    off[c] += v[k].abs();
                }
            }
        }
        for c in 0..p.n {
            v[p.col_ptr[c]] = sign(c) * (off[c] + 1.0);
        }
        v
    }

    fn solve_residual(p: &Pattern, chol: &mut SparseCholesky, v: &[f64]) -> f64 {
        chol.factorize(v).unwrap();
        let b: Vec<f64> = (0..p.n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut x = b.clone();
        chol.solve(&mut x);
        let kx = sym_mul(p, v, &x);
        kx.iter()
            .zip(&b)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn solves_definite_and_indefinite_systems_on_the_permuted_pattern() {
        let p = block_pattern(4);
        let mut chol = SparseCholesky::new(&p).unwrap();
        chol.analyse().unwrap();
        assert!(
            chol.analysed.as_ref().unwrap().permuted.is_some(),
            "expected the supernodal, permuted path"
        );
        let spd = values(&p, |_| 1.0);
        assert!(solve_residual(&p, &mut chol, &spd) < 1e-10);
        let indefinite = values(&p, |i| if i % 3 == 0 { -1.0 } else { 1.0 });
        assert!(solve_residual(&p, &mut chol, &indefinite) < 1e-10);
        assert_eq!(chol.ldlt_failures, 0);
        assert_eq!(chol.factorizations, 2);
    }
}
