//! Subcommands of the `stork` binary: argument parsing, file I/O and reporting around the
//! library, plus the helpers they share (plots, progress bars).

pub mod bench;
pub mod plot;
pub mod predict;
pub mod progress;
