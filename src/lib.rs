//! stork: online tactile object classification with spatio-temporal Gaussian process experts.
//!
//! The mathematics has no ROS, no async runtime and no file I/O: the STORK-GP model ([`gp`]),
//! the tactile features ([`tactile`]), the STORK-TC classifier ([`classifier`]), its
//! configuration ([`config`]) and online evaluation ([`evaluation`]), the one-step-ahead
//! protocol of online models ([`protocol`]), the regression benchmarks of Table I with their
//! baselines and hyper-parameter fitting ([`regression`]), error metrics ([`metrics`]).
//!
//! Around it: the iCub dataset's format and loader ([`dataset`]), rosbag2 MCAP bags of grasps
//! ([`bag`]), the checked file formats of a saved expert ([`model_file`]) and of a finished grasp
//! waiting for its label ([`grasp_journal`]), the node's logic on
//! messages ([`pipeline`]) and its replay of bags ([`replay`]), a CSV parser ([`table`]) and a
//! seeded random generator ([`rng`]). The node's interface, topics, services, types and QoS,
//! is [`ros`]; with the `node` feature, [`node`] is the node's core without ROS (labels,
//! forgetting, saving, the model directory, parameters, diagnostics); with `ros`, [`ros`] also
//! holds the DDS event loop and the Rust clients, and [`dashboard`] what a labelling station in
//! the browser shows and teaches (its HTTP server with the `dashboard` feature). The `stork`
//! binary (features `ros` and `cli`) is a thin shell around it.

#![warn(missing_docs)]

pub mod bag;
pub mod classifier;
pub mod clock;
pub mod config;
#[cfg(any(feature = "ros", feature = "dashboard"))]
pub mod dashboard;
pub mod dataset;
pub mod evaluation;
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
