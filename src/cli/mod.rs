//! Subcommands of the `stork` binary: argument parsing, file I/O and reporting around the
//! library, plus the helpers they share (plots, progress bars).

pub mod bench;
pub mod client;
pub mod config;
pub mod dashboard;
pub mod dataset;
pub mod e2e;
pub mod evaluate;
pub mod evaluate_plots;
pub mod node;
pub mod offline;
pub mod plot;
pub mod predict;
pub mod progress;
pub mod replay;
pub mod ros;
pub mod soak;
pub mod speed;
