//! Sparse symmetric direct solver: faer's supernodal Cholesky (LLᵀ) on the lower
//! triangle, with the symbolic analysis (fill-reducing ordering, elimination tree) done
//! once per pattern and a numeric refactorisation per Newton step.

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{MatMut, Side};

use crate::assembly::Pattern;

#[derive(Clone, Debug, PartialEq)]
pub enum LinearError {
    /// The matrix is not positive definite (or singular).
    NotPositiveDefinite,
    Other(String),
}

pub struct SparseCholesky {
    pattern: SymbolicSparseColMat<usize>,
    symbolic: SymbolicLlt<usize>,
    numeric: Option<Llt<usize, f64>>,
    pub factorizations: u64,
}

impl SparseCholesky {
    /// Symbolic analysis of the lower-triangular pattern.
    pub fn new(p: &Pattern) -> Result<Self, LinearError> {
        // Faer's kernels run sequentially here: the FMU may be stepped from several
        // threads at once, and results must not depend on the thread count.
        faer::set_global_parallelism(faer::Par::Seq);
        let pattern = SymbolicSparseColMat::new_checked(
            p.n,
            p.n,
            p.col_ptr.clone(),
            None,
            p.row_idx.clone(),
        );
        let symbolic = SymbolicLlt::try_new(pattern.as_ref(), Side::Lower)
            .map_err(|e| LinearError::Other(format!("{e:?}")))?;
        Ok(SparseCholesky {
            pattern,
            symbolic,
            numeric: None,
            factorizations: 0,
        })
    }

    /// Numeric factorisation of the values in pattern order.
    pub fn factorize(&mut self, values: &[f64]) -> Result<(), LinearError> {
        let m = SparseColMatRef::new(self.pattern.as_ref(), values);
        self.factorizations += 1;
        match Llt::try_new_with_symbolic(self.symbolic.clone(), m, Side::Lower) {
            Ok(l) => {
                self.numeric = Some(l);
                Ok(())
            }
            Err(_) => {
                self.numeric = None;
                Err(LinearError::NotPositiveDefinite)
            }
        }
    }

    pub fn is_factorized(&self) -> bool {
        self.numeric.is_some()
    }

    /// Solves in place with the last factorisation.
    pub fn solve(&self, rhs: &mut [f64]) {
        if let Some(l) = &self.numeric {
            let n = rhs.len();
            let m = MatMut::from_column_major_slice_mut(rhs, n, 1);
            l.solve_in_place(m);
        }
    }

    /// Entries of L (a measure of the factorisation's cost).
    pub fn n_pattern(&self) -> usize {
        self.pattern.row_idx().len()
    }
}
