//! stork: online tactile object classification with spatio-temporal Gaussian process experts.
//!
//! The library holds the mathematics (no ROS, no async runtime, no file I/O): the STORK-GP
//! model ([`gp`]), its error metrics ([`metrics`]), the reference protocol of one-step-ahead
//! prediction ([`protocol`]), a CSV parser for numeric tables ([`table`]), and the regression
//! benchmarks of Table I with their baselines and hyper-parameter fitting
//! ([`bench`](mod@bench)). The `stork` binary is a thin shell around it.

#![warn(missing_docs)]

pub mod bench;
pub mod gp;
pub mod metrics;
pub mod protocol;
pub mod table;
