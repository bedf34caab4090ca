//! What a run of the protocol is given: the settings of the classifier and the protocol, the
//! sensor perturbations, the teach-early, test-late split, and the errors a run stops with.

use crate::classifier::{ClassifyError, DecisionConfig};
use crate::gp::{Precision, StorkConfig};
use crate::tactile::{FeatureError, FeatureSettings};
use thiserror::Error;

/// Sensor perturbations applied to the raw streams (raw taxel units).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Perturbation {
    /// Standard deviation of white noise added to every raw taxel reading.
    pub taxel_noise_sd: f64,
    /// Baseline drift of every raw taxel over the whole session, growing linearly with the
    /// presentation index (negative: readings sink, i.e. apparent pressure rises).
    pub taxel_drift: f64,
}

/// Settings of an evaluation.
#[derive(Clone, Debug)]
pub struct EvalSettings {
    /// Repeats (shuffles).
    pub repeats: usize,
    /// Seed of the first repeat; repeat r uses `seed + r`.
    pub seed: u64,
    /// Feature settings (differenced mode among them).
    pub features: FeatureSettings,
    /// Configuration of every expert.
    pub expert: StorkConfig,
    /// The precision of the copy of each expert's model that its predictions read.
    pub prediction_precision: Precision,
    /// Decision settings.
    pub decision: DecisionConfig,
    /// Sensor perturbations.
    pub perturbation: Perturbation,
    /// Number of grasps whose posterior over time is kept from the first repeat.
    pub traces: usize,
    /// Classes never taught in each repeat (chosen at random per repeat).
    pub unknown_classes: usize,
    /// Teach early, test late: the protocol teaches only the grasps of `teach` trials, then
    /// presents those of `test` trials, never labelled (`None`: the protocol of every trial).
    pub split: Option<TrialSplit>,
}

/// The trials a teach-early, test-late repeat teaches and tests (inclusive ranges).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TrialSplit {
    /// Trials taught, first and last.
    pub teach: (u32, u32),
    /// Trials tested (never labelled), first and last.
    pub test: (u32, u32),
}

/// An evaluation that cannot run.
#[derive(Debug, Error)]
pub enum EvalError {
    /// Fewer than two classes.
    #[error("the dataset has {0} class(es): the protocol needs at least 2")]
    TooFewClasses(usize),
    /// Too many unknown classes: at least two must be taught.
    #[error("{unknown} unknown classes of {classes}: at least 2 classes must be taught")]
    TooManyUnknown {
        /// Unknown classes asked for.
        unknown: usize,
        /// Classes in the dataset.
        classes: usize,
    },
    /// A class has a single grasp: nothing is left for phase 2.
    #[error("class {0:?} has one grasp: the protocol needs at least 2 per class")]
    TooFewGrasps(String),
    /// A slice gives no observation.
    #[error("{class}_{trial}, slice {slice}: {source}")]
    Feature {
        /// Class of the grasp.
        class: String,
        /// Trial number.
        trial: u32,
        /// Slice index, 0-based.
        slice: usize,
        /// The feature error.
        source: FeatureError,
    },
    /// The classifier refused a step.
    #[error(transparent)]
    Classify(#[from] ClassifyError),
}
