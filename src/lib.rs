//! stork: online tactile object classification with spatio-temporal Gaussian process experts.
//!
//! The library holds the mathematics (no ROS, no async runtime, no file I/O): the STORK-GP
//! model ([`gp`]), the tactile features ([`tactile`]), the STORK-TC classifier
//! ([`classifier`]), its configuration ([`config`]) and online evaluation ([`evaluation`]), the
//! iCub dataset's format ([`dataset`]), rosbag2 MCAP bags of grasps ([`bag`]), serde mirrors of
//! the node's ROS 2 interfaces ([`interfaces`]), the checked file format of a saved expert
//! ([`model_file`]), the node's logic without ROS ([`pipeline`]) and its replay of bags
//! ([`replay`]), the regression benchmarks of Table I with their baselines and hyper-parameter
//! fitting ([`bench`](mod@bench)), error metrics ([`metrics`]), the reference protocol of
//! one-step-ahead prediction ([`protocol`]), a CSV parser for numeric tables ([`table`]) and a
//! seeded random generator ([`rng`]). The `stork` binary is a thin shell around it.

#![warn(missing_docs)]

pub mod bag;
pub mod bench;
pub mod classifier;
pub mod config;
pub mod dataset;
pub mod evaluation;
pub mod gp;
pub mod interfaces;
pub mod metrics;
pub mod model_file;
pub mod pipeline;
pub mod protocol;
pub mod replay;
pub mod rng;
pub mod table;
pub mod tactile;
