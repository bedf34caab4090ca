//! Checks of the sensor messages: a joint state gives the configured encoders, a tactile
//! message the configured fingertips' taxels, or an [`InputError`] naming what was wrong.

use super::counters::RejectReason;
use crate::classifier::ClassifyError;
use crate::ros::msg::{Header, JointState, TactileState};
use crate::tactile::{FeatureError, N_ENCODERS, N_FINGERS, TAXELS_PER_FINGER};
use thiserror::Error;

/// Taxels of one tactile message, fingertip by fingertip in the configured order.
pub type Taxels = [[f64; TAXELS_PER_FINGER]; N_FINGERS];

/// Encoders of one joint state, in the configured order.
pub type Encoders = [f64; N_ENCODERS];

/// A message the pipeline refuses.
#[derive(Debug, Error)]
pub enum InputError {
    /// A configured joint is missing from a joint state.
    #[error("joint state has no joint {0:?} (configured in node.joint_names)")]
    MissingJoint(String),
    /// Names and positions of a joint state differ in length.
    #[error("joint state has {names} names but {positions} positions")]
    JointLengths {
        /// Names.
        names: usize,
        /// Positions.
        positions: usize,
    },
    /// A joint name appears twice.
    #[error("joint state lists joint {0:?} twice")]
    DuplicateJoint(String),
    /// A value is NaN or infinite.
    #[error("{what} is {value}: values must be finite")]
    NonFinite {
        /// Which value.
        what: String,
        /// The value.
        value: f64,
    },
    /// A stamp earlier than the previous one on the same topic.
    #[error(
        "{topic} stamp {stamp:.6} s is earlier than the previous one, {previous:.6} s \
         ({more} more in order move the topic to the new time base)"
    )]
    Backwards {
        /// Topic.
        topic: &'static str,
        /// The stamp.
        stamp: f64,
        /// The previous stamp.
        previous: f64,
        /// Messages in order behind the previous stamp still needed to re-anchor the topic.
        more: u32,
    },
    /// A stamp that is not a time: negative seconds, or nanoseconds of a second or more.
    #[error(
        "{topic} stamp has sec {sec} and nanosec {nanosec}: a stamp has sec >= 0 and nanosec \
         below 1 000 000 000"
    )]
    MalformedStamp {
        /// Topic.
        topic: &'static str,
        /// Its seconds.
        sec: i32,
        /// Its nanoseconds.
        nanosec: u32,
    },
    /// A stamp further ahead of the node's clock than the tolerance.
    #[error(
        "{topic} stamp {stamp:.6} s is {:.3} s ahead of the node's clock ({now:.6} s), more than \
         node.future_stamp_tolerance ({tolerance} s)",
        stamp - now
    )]
    FutureStamp {
        /// Topic.
        topic: &'static str,
        /// The stamp.
        stamp: f64,
        /// The node's clock.
        now: f64,
        /// The tolerance.
        tolerance: f64,
    },
    /// A tactile message stamped exactly as the previous one: a repeat, which would count one
    /// step twice (joint states with equal stamps are harmless and kept).
    #[error(
        "{topic} stamp {stamp:.6} s repeats the previous one: a repeated message is not a new step"
    )]
    DuplicateStamp {
        /// Topic.
        topic: &'static str,
        /// The stamp.
        stamp: f64,
    },
    /// A fingertip name that is not configured.
    #[error("tactile state has an unknown fingertip {0:?} (configured: node.finger_names)")]
    UnknownFinger(String),
    /// A configured fingertip is missing.
    #[error("tactile state has no fingertip {0:?}")]
    MissingFinger(String),
    /// A fingertip appears twice.
    #[error("tactile state lists fingertip {0:?} twice")]
    DuplicateFinger(String),
    /// A fingertip with the wrong number of taxels.
    #[error("fingertip {finger:?} has {found} taxels, expected {TAXELS_PER_FINGER}")]
    TaxelCount {
        /// Finger.
        finger: String,
        /// Taxels found.
        found: usize,
    },
    /// No joint state close enough in time.
    #[error("no joint state within {tolerance} s of the tactile stamp {stamp:.6} s")]
    Unpaired {
        /// Tactile stamp.
        stamp: f64,
        /// Tolerance.
        tolerance: f64,
    },
    /// A grasp event with an unknown code.
    #[error("grasp event {0} is neither START (0) nor END (1)")]
    UnknownEvent(u8),
    /// START while a grasp is in progress.
    #[error("grasp {new} starts while grasp {current} is in progress: end it first")]
    NestedStart {
        /// Grasp in progress.
        current: u64,
        /// Grasp announced.
        new: u64,
    },
    /// END without a grasp in progress.
    #[error("grasp {0} ends but no grasp is in progress")]
    EndWithoutStart(u64),
    /// END for another grasp than the one in progress.
    #[error("grasp {ended} ends but grasp {current} is in progress")]
    WrongEnd {
        /// Grasp in progress.
        current: u64,
        /// Grasp ended.
        ended: u64,
    },
    /// A grasp id of a finished grasp still kept for a label.
    #[error(
        "grasp id {0} belongs to a finished grasp: ids must be new (or 0 for the next free one)"
    )]
    ReusedId(u64),
    /// The features refused the observation.
    #[error(transparent)]
    Features(#[from] FeatureError),
    /// The classifier refused (e.g. a non-finite observation).
    #[error(transparent)]
    Classifier(#[from] ClassifyError),
}

impl InputError {
    /// The reason it is counted under.
    pub fn reason(&self) -> RejectReason {
        match self {
            Self::MissingJoint(_) => RejectReason::MissingJoint,
            Self::JointLengths { .. } => RejectReason::JointLengths,
            Self::DuplicateJoint(_) => RejectReason::DuplicateJoint,
            Self::NonFinite { .. } => RejectReason::NonFinite,
            Self::Backwards { .. } => RejectReason::BackwardsStamp,
            Self::MalformedStamp { .. } => RejectReason::MalformedStamp,
            Self::FutureStamp { .. } => RejectReason::FutureStamp,
            Self::DuplicateStamp { .. } => RejectReason::DuplicateStamp,
            Self::UnknownFinger(_) => RejectReason::UnknownFinger,
            Self::MissingFinger(_) => RejectReason::MissingFinger,
            Self::DuplicateFinger(_) => RejectReason::DuplicateFinger,
            Self::TaxelCount { .. } => RejectReason::TaxelCount,
            Self::Unpaired { .. } => RejectReason::Unpaired,
            Self::UnknownEvent(_) => RejectReason::UnknownEvent,
            Self::NestedStart { .. } => RejectReason::NestedStart,
            Self::EndWithoutStart(_) => RejectReason::EndWithoutStart,
            Self::WrongEnd { .. } => RejectReason::WrongEnd,
            Self::ReusedId(_) => RejectReason::ReusedGraspId,
            Self::Features(_) | Self::Classifier(_) => RejectReason::Classifier,
        }
    }
}

/// Seconds of a header stamp (already checked, or not needed to be well formed).
pub(super) fn stamp_of(h: &Header) -> f64 {
    h.stamp.as_secs_f64()
}

/// The configured names.
pub(super) struct InputChecks {
    joint_names: [String; N_ENCODERS],
    finger_names: [String; N_FINGERS],
}

impl InputChecks {
    pub(super) fn new(
        joint_names: [String; N_ENCODERS],
        finger_names: [String; N_FINGERS],
    ) -> Self {
        Self {
            joint_names,
            finger_names,
        }
    }

    /// The configured joints' positions of a joint state, in order.
    pub(super) fn joint_values(&self, msg: &JointState) -> Result<Encoders, InputError> {
        if msg.name.len() != msg.position.len() {
            return Err(InputError::JointLengths {
                names: msg.name.len(),
                positions: msg.position.len(),
            });
        }
        let mut values = [0.0; N_ENCODERS];
        for (v, name) in values.iter_mut().zip(&self.joint_names) {
            let mut found = msg.name.iter().enumerate().filter(|(_, n)| *n == name);
            let (i, _) = found
                .next()
                .ok_or_else(|| InputError::MissingJoint(name.clone()))?;
            if found.next().is_some() {
                return Err(InputError::DuplicateJoint(name.clone()));
            }
            let p = msg.position[i];
            if !p.is_finite() {
                return Err(InputError::NonFinite {
                    what: format!("joint {name:?}"),
                    value: p,
                });
            }
            *v = p;
        }
        Ok(values)
    }

    /// The configured fingertips' taxels of a tactile message, in order.
    pub(super) fn taxels(&self, msg: &TactileState) -> Result<Taxels, InputError> {
        let mut taxels = [[0.0; TAXELS_PER_FINGER]; N_FINGERS];
        let mut seen = [false; N_FINGERS];
        for s in &msg.sensors {
            let f = self
                .finger_names
                .iter()
                .position(|n| *n == s.name)
                .ok_or_else(|| InputError::UnknownFinger(s.name.clone()))?;
            if std::mem::replace(&mut seen[f], true) {
                return Err(InputError::DuplicateFinger(s.name.clone()));
            }
            if s.values.len() != TAXELS_PER_FINGER {
                return Err(InputError::TaxelCount {
                    finger: s.name.clone(),
                    found: s.values.len(),
                });
            }
            for (k, (out, &v)) in taxels[f].iter_mut().zip(&s.values).enumerate() {
                if !v.is_finite() {
                    return Err(InputError::NonFinite {
                        what: format!("taxel {k} of fingertip {:?}", s.name),
                        value: v as f64,
                    });
                }
                *out = v as f64;
            }
        }
        if let Some(f) = seen.iter().position(|s| !s) {
            return Err(InputError::MissingFinger(self.finger_names[f].clone()));
        }
        Ok(taxels)
    }
}
