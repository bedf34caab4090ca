//! stork: online tactile object classification with spatio-temporal Gaussian process experts.
//!
//! Built in floors, each module using only the floors below it (docs/architecture.md):
//!
//! - the ground: the node's interface, its topics, services and message mirrors
//!   ([`interface`]), the rules a setting can break ([`rule`]), the system clock ([`clock`]), a
//!   seeded generator ([`rng`]), CSV tables ([`table`]), error metrics ([`metrics`]);
//! - the mathematics, with no ROS, no async runtime and no file I/O: observations from the hand
//!   ([`tactile`]), STORK-GP ([`gp`]), the STORK-TC classifier ([`classifier`]), the one-step
//!   protocol of online models ([`protocol`]), the regression benchmarks of Table I
//!   ([`regression`]), the iCub dataset ([`dataset`]);
//! - the node's logic on messages, without ROS ([`pipeline`]), the checked files of a saved
//!   expert ([`model_file`]) and of a finished grasp ([`grasp_journal`]), rosbag2 MCAP bags
//!   ([`bag`]); the configuration ([`config`]); the online evaluation ([`evaluation`]);
//! - with the `node` feature, the node's core (`node`: one way in for inputs and requests, the
//!   model directory, parameters, diagnostics) and `stork replay`'s replay of bags ([`replay`]);
//! - with `dashboard` (or `ros`), the labelling station in the browser (`dashboard`); with
//!   `ros`, DDS: the event loop of `stork node` and the Rust clients (`ros`).
//!
//! The `stork` binary (feature `cli`) is a thin shell around it.

#![warn(missing_docs)]

pub mod bag;
pub mod classifier;
pub mod clock;
pub mod config;
#[cfg(any(feature = "ros", feature = "dashboard"))]
pub mod dashboard;
pub mod dataset;
pub mod evaluation;
pub mod fleet;
pub mod gp;
pub mod grasp_journal;
pub mod interface;
pub mod metrics;
pub mod model_file;
#[cfg(feature = "node")]
pub mod node;
pub mod pipeline;
pub mod protocol;
pub mod regression;
pub mod replay;
pub mod rng;
#[cfg(feature = "ros")]
pub mod ros;
pub mod rule;
pub mod table;
pub mod tactile;
