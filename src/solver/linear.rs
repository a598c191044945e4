//! Sparse symmetric direct solver on faer's supernodal Cholesky: symbolic analysis
//! (fill-reducing ordering, elimination tree, supernodes) once per pattern; numeric
//! LLᵀ per Newton step, with an LDLᵀ fall-back on the same symbolic structure when the
//! tangent is not positive definite (e.g. large compressive pressures far from
//! equilibrium). Work buffers are allocated once.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LdltRef, LltRef, SymbolicCholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

use crate::assembly::Pattern;

#[derive(Clone, Debug, PartialEq)]
pub enum LinearError {
    /// Neither LLᵀ nor LDLᵀ succeeded (singular matrix).
    Singular,
    Other(String),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    None,
    Llt,
    Ldlt,
}

pub struct SparseCholesky {
    pattern: SymbolicSparseColMat<usize>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    kind: Kind,
    factor_buf: MemBuffer,
    solve_buf: MemBuffer,
    pub factorizations: u64,
    /// Factorisations that needed the LDLᵀ fall-back.
    pub indefinite: u64,
}

impl SparseCholesky {
    /// Symbolic analysis of the lower-triangular pattern.
    pub fn new(p: &Pattern) -> Result<Self, LinearError> {
        let pattern =
            SymbolicSparseColMat::new_checked(p.n, p.n, p.col_ptr.clone(), None, p.row_idx.clone());
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            Default::default(),
            Default::default(),
        )
        .map_err(|e| LinearError::Other(format!("{e:?}")))?;
        // Sequential kernels: an FMU may be stepped from several threads at once, and
        // results must not depend on the thread count.
        let par = Par::Seq;
        let req = symbolic
            .factorize_numeric_llt_scratch::<f64>(par, Default::default())
            .or(symbolic.factorize_numeric_ldlt_scratch::<f64>(par, Default::default()));
        let factor_buf = MemBuffer::new(req);
        let solve_buf = MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, par));
        Ok(SparseCholesky {
            l_values: vec![0.0; symbolic.len_val()],
            pattern,
            symbolic,
            kind: Kind::None,
            factor_buf,
            solve_buf,
            factorizations: 0,
            indefinite: 0,
        })
    }

    /// Numeric factorisation of the values in pattern order.
    pub fn factorize(&mut self, values: &[f64]) -> Result<(), LinearError> {
        let a = SparseColMatRef::new(self.pattern.as_ref(), values);
        self.factorizations += 1;
        let llt = self.symbolic.factorize_numeric_llt::<f64>(
            &mut self.l_values,
            a,
            Side::Lower,
            LltRegularization::default(),
            Par::Seq,
            MemStack::new(&mut self.factor_buf),
            Default::default(),
        );
        if llt.is_ok() {
            self.kind = Kind::Llt;
            return Ok(());
        }
        self.indefinite += 1;
        let ldlt = self.symbolic.factorize_numeric_ldlt::<f64>(
            &mut self.l_values,
            a,
            Side::Lower,
            LdltRegularization::default(),
            Par::Seq,
            MemStack::new(&mut self.factor_buf),
            Default::default(),
        );
        let ok = ldlt.is_ok() && self.l_values.iter().all(|v| v.is_finite());
        if ok {
            self.kind = Kind::Ldlt;
            Ok(())
        } else {
            self.kind = Kind::None;
            Err(LinearError::Singular)
        }
    }

    pub fn is_factorized(&self) -> bool {
        self.kind != Kind::None
    }

    /// Solves in place with the last factorisation (no-op without one).
    pub fn solve(&mut self, rhs: &mut [f64]) {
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

    /// Stored entries of the factor L.
    pub fn factor_nnz(&self) -> usize {
        self.symbolic.len_val()
    }
}
