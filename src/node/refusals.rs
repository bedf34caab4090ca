//! What the node's label and forget requests answer when refused, and a label learned: each
//! refusal with its reason, the machine-readable code a client matches on.

use super::store::StoreError;
use crate::classifier::{ClassifyError, RegistryError};
use crate::pipeline::LabelError;
use thiserror::Error;

/// Why a label was refused, as the `reason` of a `stork/label` response (clients match on
/// [`code`](Self::code)).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LabelReason {
    /// No finished grasp has the id (never seen, or no longer kept).
    UnknownGrasp,
    /// No grasp has finished yet.
    NoFinishedGrasp,
    /// The grasp (or another) is in progress.
    GraspInProgress,
    /// The grasp was labelled already, with another label.
    AlreadyLabelled,
    /// The grasp was labelled already with this label: the request repeats one learned.
    RepeatedLabel,
    /// The label breaks a naming rule.
    InvalidLabel,
    /// The grasp has too few observations to train on.
    GraspTooShort,
    /// Learning the grasp would make the expert non-finite.
    NonFiniteModel,
    /// The trained expert could not be saved (nothing was learned).
    NotSaved,
    /// The expert's training state could not be read back from its file (nothing was learned).
    NotLoaded,
    /// The classifier refused for another reason.
    Refused,
}

impl LabelReason {
    /// The code in the response, e.g. `already_labelled`.
    pub const fn code(self) -> &'static str {
        match self {
            Self::UnknownGrasp => "unknown_grasp",
            Self::NoFinishedGrasp => "no_finished_grasp",
            Self::GraspInProgress => "grasp_in_progress",
            Self::AlreadyLabelled => "already_labelled",
            Self::RepeatedLabel => "repeated_label",
            Self::InvalidLabel => "invalid_label",
            Self::GraspTooShort => "grasp_too_short",
            Self::NonFiniteModel => "non_finite_model",
            Self::NotSaved => "not_saved",
            Self::NotLoaded => "not_loaded",
            Self::Refused => "refused",
        }
    }
}

/// A label that was not learned.
#[derive(Debug, Error)]
pub enum LabelRefused {
    /// The pipeline or the classifier refused it.
    #[error(transparent)]
    Label(#[from] LabelError),
    /// The trained expert could not be saved.
    #[error("not learned: the expert could not be saved")]
    NotSaved(#[source] StoreError),
    /// The expert's training state could not be read back from its file.
    #[error("not learned: the expert's training state could not be read from its file")]
    NotLoaded(#[source] StoreError),
}

impl LabelRefused {
    /// The machine-readable reason.
    pub fn reason(&self) -> LabelReason {
        match self {
            Self::NotSaved(_) => LabelReason::NotSaved,
            Self::NotLoaded(_) => LabelReason::NotLoaded,
            Self::Label(e) => match e {
                LabelError::UnknownGrasp(_) => LabelReason::UnknownGrasp,
                LabelError::NoFinishedGrasp => LabelReason::NoFinishedGrasp,
                LabelError::InProgress(_) => LabelReason::GraspInProgress,
                LabelError::AlreadyLabelled { .. } => LabelReason::AlreadyLabelled,
                LabelError::Repeated { .. } => LabelReason::RepeatedLabel,
                LabelError::Classify(c) => match c {
                    ClassifyError::GraspInProgress { .. } => LabelReason::GraspInProgress,
                    ClassifyError::Registry(RegistryError::InvalidLabel { .. }) => {
                        LabelReason::InvalidLabel
                    }
                    ClassifyError::Registry(RegistryError::GraspTooShort(_)) => {
                        LabelReason::GraspTooShort
                    }
                    ClassifyError::Registry(RegistryError::NonFiniteModel(_)) => {
                        LabelReason::NonFiniteModel
                    }
                    _ => LabelReason::Refused,
                },
            },
        }
    }
}

/// A label learned.
#[derive(Clone, Debug, PartialEq)]
pub struct Learned {
    /// The grasp labelled.
    pub grasp: u64,
    /// Its label.
    pub label: String,
    /// Training steps run.
    pub steps: usize,
    /// Basis vectors of the expert afterwards.
    pub basis_vectors: usize,
    /// Whether a new class was created.
    pub created: bool,
    /// Classes afterwards.
    pub num_classes: usize,
}

/// Why a class was not forgotten, as the `reason` of a `stork/forget_class` response.
#[derive(Debug, Error)]
pub enum ForgetRefused {
    /// No class has the name.
    #[error("no class is named {0:?}")]
    UnknownClass(String),
    /// A grasp is in progress.
    #[error("grasp {0} is in progress: forget after it ends")]
    InProgress(u64),
    /// Its file could not be removed (nothing was forgotten).
    #[error("not forgotten: the class's file could not be removed")]
    NotRemoved(#[source] StoreError),
    /// The classifier refused.
    #[error(transparent)]
    Classify(#[from] ClassifyError),
}

impl ForgetRefused {
    /// The code in the response, e.g. `unknown_class`.
    pub fn code(&self) -> &'static str {
        match self {
            Self::UnknownClass(_) => "unknown_class",
            Self::InProgress(_) | Self::Classify(ClassifyError::GraspInProgress { .. }) => {
                "grasp_in_progress"
            }
            Self::NotRemoved(_) => "not_removed",
            Self::Classify(_) => "refused",
        }
    }
}
