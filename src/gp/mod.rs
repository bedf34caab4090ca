//! STORK-GP: the spatio-temporal sparse online Gaussian process of the paper
//! (docs/algorithm.md §2).
//!
//! [`StorkGp`] is the model to use; [`SparseOnlineGp`] and [`RecursiveArdKernel`] are its
//! parts, each exposing the equations it implements.

pub mod basis;
mod cpu;
mod distinct;
pub mod kernel;
mod packed;
pub mod params;
mod simd;
pub mod sogp;
pub mod stork;
pub mod window;

pub use basis::BasisSet;
pub use kernel::RecursiveArdKernel;
pub use params::{HyperParamError, StorkConfig, StorkParams, MAX_MODEL_VALUES};
pub use sogp::{Health, Precision, Refusal, SparseOnlineGp, TrainOutcome};
pub use stork::{SnapshotError, StorkGp, SNAPSHOT_FORMAT_VERSION};
pub use window::Window;
