//! Checks of the sensor messages: a joint state gives the hand profile's joints, a tactile
//! message its patches' taxels, or an [`InputError`] naming what was wrong and what the
//! profile expects.

use super::counters::RejectReason;
use crate::classifier::ClassifyError;
use crate::interface::msg::{GraspEvent, Header, JointState, TactileState};
use crate::tactile::{FeatureError, HandProfile};
use thiserror::Error;

/// Taxels of one tactile message, patch by patch in the profile's order.
pub type Taxels = Vec<Vec<f64>>;

/// Joint values of one joint state, in the profile's order.
pub type Encoders = Vec<f64>;

/// A message the pipeline refuses.
#[derive(Debug, Error)]
pub enum InputError {
    /// A configured joint is missing from a joint state.
    #[error("joint state has no joint {joint:?}: hand profile {profile} takes {expected:?}")]
    MissingJoint {
        /// The joint.
        joint: String,
        /// The profile's name.
        profile: String,
        /// The profile's joints.
        expected: Vec<String>,
    },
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
    /// A patch of the profile is missing.
    #[error("tactile state has no patch {patch:?}: hand profile {profile} has {expected:?}")]
    MissingFinger {
        /// The patch missing.
        patch: String,
        /// The profile's name.
        profile: String,
        /// The profile's patches.
        expected: Vec<String>,
    },
    /// A patch appears twice.
    #[error("tactile state lists patch {0:?} twice")]
    DuplicateFinger(String),
    /// A patch with the wrong number of taxels.
    #[error("patch {finger:?} has {found} taxels, hand profile {profile} expects {expected}")]
    TaxelCount {
        /// Patch.
        finger: String,
        /// Taxels found.
        found: usize,
        /// The profile's name.
        profile: String,
        /// Taxels the profile expects.
        expected: usize,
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
            Self::MissingJoint { .. } => RejectReason::MissingJoint,
            Self::JointLengths { .. } => RejectReason::JointLengths,
            Self::DuplicateJoint(_) => RejectReason::DuplicateJoint,
            Self::NonFinite { .. } => RejectReason::NonFinite,
            Self::Backwards { .. } => RejectReason::BackwardsStamp,
            Self::MalformedStamp { .. } => RejectReason::MalformedStamp,
            Self::FutureStamp { .. } => RejectReason::FutureStamp,
            Self::DuplicateStamp { .. } => RejectReason::DuplicateStamp,
            Self::MissingFinger { .. } => RejectReason::MissingFinger,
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

/// One input message of the node, from whichever shell received it (DDS, a bag, a replay):
/// every shell hands its messages to [`Pipeline::take`](super::Pipeline::take) as these.
#[derive(Clone, Copy, Debug)]
pub enum Input<'a> {
    /// A `joint_states` message.
    JointState(&'a JointState),
    /// A `tactile_states` message.
    Tactile(&'a TactileState),
    /// A `stork/grasp_event` message.
    GraspEvent(&'a GraspEvent),
}

impl super::Pipeline {
    /// Takes one input message: [`on_joint_state`](Self::on_joint_state),
    /// [`on_tactile`](Self::on_tactile) or [`on_grasp_event`](Self::on_grasp_event).
    pub fn take(
        &mut self,
        input: Input<'_>,
        out: &mut Vec<super::Output>,
    ) -> Result<(), InputError> {
        match input {
            Input::JointState(m) => self.on_joint_state(m, out),
            Input::Tactile(m) => self.on_tactile(m, out),
            Input::GraspEvent(m) => self.on_grasp_event(m, out),
        }
    }
}

/// Seconds of a header stamp (already checked, or not needed to be well formed).
pub(super) fn stamp_of(h: &Header) -> f64 {
    h.stamp.as_secs_f64()
}

/// The profile's names and taxel counts.
pub(super) struct InputChecks {
    profile: String,
    joint_names: Vec<String>,
    patch_names: Vec<String>,
    taxels: Vec<usize>,
    seen: Vec<bool>,
}

impl InputChecks {
    pub(super) fn new(hand: &HandProfile) -> Self {
        Self {
            profile: hand.name().to_string(),
            joint_names: hand.joints().to_vec(),
            patch_names: hand.patches().iter().map(|p| p.name.clone()).collect(),
            taxels: hand.patches().iter().map(|p| p.taxels).collect(),
            seen: vec![false; hand.patches().len()],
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
        let mut values = vec![0.0; self.joint_names.len()];
        for (v, name) in values.iter_mut().zip(&self.joint_names) {
            let mut found = msg.name.iter().enumerate().filter(|(_, n)| *n == name);
            let (i, _) = found.next().ok_or_else(|| InputError::MissingJoint {
                joint: name.clone(),
                profile: self.profile.clone(),
                expected: self.joint_names.clone(),
            })?;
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

    /// The profile's patches' taxels of a tactile message, in order, and how many of the
    /// message's patches the profile does not name (ignored, as joints it does not name are: a
    /// driver publishes every patch its hand has).
    pub(super) fn taxels(&mut self, msg: &TactileState) -> Result<(Taxels, u64), InputError> {
        let mut taxels: Taxels = self.taxels.iter().map(|&n| vec![0.0; n]).collect();
        self.seen.fill(false);
        let mut ignored = 0;
        for s in &msg.sensors {
            let Some(f) = self.patch_names.iter().position(|n| *n == s.name) else {
                ignored += 1;
                continue;
            };
            if std::mem::replace(&mut self.seen[f], true) {
                return Err(InputError::DuplicateFinger(s.name.clone()));
            }
            if s.values.len() != self.taxels[f] {
                return Err(InputError::TaxelCount {
                    finger: s.name.clone(),
                    found: s.values.len(),
                    profile: self.profile.clone(),
                    expected: self.taxels[f],
                });
            }
            for (k, (out, &v)) in taxels[f].iter_mut().zip(&s.values).enumerate() {
                if !v.is_finite() {
                    return Err(InputError::NonFinite {
                        what: format!("taxel {k} of patch {:?}", s.name),
                        value: v as f64,
                    });
                }
                *out = v as f64;
            }
        }
        if let Some(f) = self.seen.iter().position(|s| !s) {
            return Err(InputError::MissingFinger {
                patch: self.patch_names[f].clone(),
                profile: self.profile.clone(),
                expected: self.patch_names.clone(),
            });
        }
        Ok((taxels, ignored))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::interface::msg::ChannelFloat32;
    use crate::tactile::TaxelConvention;

    fn patch(name: &str, value: f32, n: usize) -> ChannelFloat32 {
        ChannelFloat32 {
            name: name.into(),
            values: vec![value; n],
        }
    }

    #[test]
    fn patches_the_profile_does_not_name_are_ignored_and_counted() {
        let hand = HandProfile::icub(TaxelConvention::DATASET);
        let mut checks = InputChecks::new(&hand);
        let named = ["little", "ring", "middle", "index", "thumb"];
        let mut msg = TactileState::default();
        msg.sensors.push(patch("palm", 9.0, 48));
        for (k, n) in named.iter().enumerate() {
            msg.sensors.push(patch(n, k as f32, 12));
        }
        msg.sensors.push(patch("palm", 9.0, 3));
        let (taxels, ignored) = checks.taxels(&msg).unwrap();
        assert_eq!(ignored, 2, "each patch not named counts, repeated or not");
        // In the profile's order, whatever the message's.
        assert_eq!(
            taxels,
            (0..5).rev().map(|k| vec![k as f64; 12]).collect::<Vec<_>>()
        );

        msg.sensors.retain(|s| s.name != "ring");
        let e = checks.taxels(&msg).unwrap_err().to_string();
        assert_eq!(
            e,
            "tactile state has no patch \"ring\": hand profile icub_right_hand has \
             [\"thumb\", \"index\", \"middle\", \"ring\", \"little\"]"
        );
        msg.sensors.push(patch("thumb", 1.0, 12));
        msg.sensors.push(patch("ring", 1.0, 12));
        assert!(matches!(
            checks.taxels(&msg),
            Err(InputError::DuplicateFinger(p)) if p == "thumb"
        ));
    }
}
