//! Subcommands of the `stork` binary: argument parsing, file I/O and reporting around the
//! library, plus the helpers they share (plots, progress bars). Each file is named after its
//! subcommand. The ROS commands (`node`, `call`, `play`, `bench speed --e2e`) come with the
//! `ros` feature, the labelling station (`--dashboard`) with `dashboard`.

pub mod bench;
pub mod classes_bench;
#[cfg(feature = "ros")]
pub mod client;
pub mod config;
#[cfg(feature = "dashboard")]
pub mod dashboard;
pub mod dataset;
#[cfg(feature = "ros")]
pub mod e2e;
pub mod evaluate;
pub mod evaluate_plots;
pub mod fleet_bench;
#[cfg(feature = "dashboard")]
pub mod live_replay;
pub mod logging;
#[cfg(any(feature = "ros", feature = "dashboard"))]
pub mod model_dir;
#[cfg(feature = "ros")]
pub mod node;
pub mod offline;
pub mod plot;
pub mod predict;
pub mod progress;
pub mod replay;
#[cfg(feature = "ros")]
pub mod ros;
pub mod soak;
pub mod speed;
