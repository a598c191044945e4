//! Linear and nonlinear solvers. Newton and Broyden see the problem only through the
//! [`nonlinear::Problem`] trait (residual, factorise, solve).

pub mod linear;
pub mod nonlinear;
