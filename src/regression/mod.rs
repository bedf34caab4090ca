//! The regression benchmarks of the paper's Table I (docs/algorithm.md §4): the series and their
//! generators ([`series`]), the baselines ([`esn`], [`models`]), hyper-parameter fitting
//! ([`fit`], [`lbfgs`]), the six problems ([`problem`]) and the benchmark itself ([`benchmark`]).
//!
//! Pure computation: the binary (`stork bench regression`) reads the shipped series, prints,
//! plots and writes files.

pub mod benchmark;
pub mod esn;
pub mod fit;
pub mod lbfgs;
pub mod models;
pub mod problem;
pub mod series;

use crate::gp::HyperParamError;
use crate::protocol::ProtocolError;

/// A benchmark computation that could not be done; the message states the rule and value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BenchError {
    /// A GP hyper-parameter broke a rule.
    #[error(transparent)]
    Gp(#[from] HyperParamError),
    /// The table does not fit the model or the number of steps.
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
    /// A baseline's parameter broke a rule.
    #[error("`{field}` must be {rule}, got {value}")]
    Param {
        /// Field name.
        field: &'static str,
        /// The rule, e.g. "in (0, 1]".
        rule: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// Inputs of the wrong size.
    #[error("{what} must have {expected} values, got {got}")]
    Shape {
        /// What had the wrong size.
        what: &'static str,
        /// Expected number of values.
        expected: usize,
        /// Actual number.
        got: usize,
    },
    /// The full-GP kernel matrix (with noise) failed its Cholesky factorisation.
    #[error("the {n} x {n} kernel matrix plus noise must be positive definite, its Cholesky factorisation failed")]
    NotPositiveDefinite {
        /// Matrix size.
        n: usize,
    },
}
