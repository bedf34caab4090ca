//! What the pipeline has seen and refused: one counter per kind of input, and one per
//! [`RejectReason`], whose keys name the `/diagnostics` values (`rejected_<key>`).

/// Why an input was refused: the kind of an [`InputError`](super::InputError), as counted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum RejectReason {
    /// A configured joint is missing from a joint state.
    MissingJoint,
    /// Names and positions of a joint state differ in length.
    JointLengths,
    /// A joint name appears twice.
    DuplicateJoint,
    /// A value is NaN or infinite.
    NonFinite,
    /// A stamp earlier than the previous one on the same topic.
    BackwardsStamp,
    /// A tactile message stamped exactly as the previous one.
    DuplicateStamp,
    /// A stamp that is not a time (nanoseconds of a second or more, negative seconds).
    MalformedStamp,
    /// A stamp further ahead of the node's clock than the tolerance.
    FutureStamp,
    /// A configured fingertip is missing.
    MissingFinger,
    /// A fingertip appears twice.
    DuplicateFinger,
    /// A fingertip with the wrong number of taxels.
    TaxelCount,
    /// No joint state close enough in time.
    Unpaired,
    /// A grasp event with an unknown code.
    UnknownEvent,
    /// START while a grasp is in progress.
    NestedStart,
    /// END without a grasp in progress.
    EndWithoutStart,
    /// END for another grasp than the one in progress.
    WrongEnd,
    /// A grasp id of a finished grasp still kept.
    ReusedGraspId,
    /// The features or the classifier refused the observation.
    Classifier,
    /// A joint state that could not be read (its bytes are not a message).
    MalformedJointState,
    /// A tactile message that could not be read.
    MalformedTactile,
    /// A grasp event that could not be read.
    MalformedGraspEvent,
}

impl RejectReason {
    /// Every reason, in counter order.
    pub const ALL: [RejectReason; 21] = [
        Self::MissingJoint,
        Self::JointLengths,
        Self::DuplicateJoint,
        Self::NonFinite,
        Self::BackwardsStamp,
        Self::DuplicateStamp,
        Self::MalformedStamp,
        Self::FutureStamp,
        Self::MissingFinger,
        Self::DuplicateFinger,
        Self::TaxelCount,
        Self::Unpaired,
        Self::UnknownEvent,
        Self::NestedStart,
        Self::EndWithoutStart,
        Self::WrongEnd,
        Self::ReusedGraspId,
        Self::Classifier,
        Self::MalformedJointState,
        Self::MalformedTactile,
        Self::MalformedGraspEvent,
    ];

    /// The counter's key, e.g. `missing_joint` (`/diagnostics` reports `rejected_missing_joint`).
    pub const fn key(self) -> &'static str {
        match self {
            Self::MissingJoint => "missing_joint",
            Self::JointLengths => "joint_lengths",
            Self::DuplicateJoint => "duplicate_joint",
            Self::NonFinite => "non_finite",
            Self::BackwardsStamp => "backwards_stamp",
            Self::DuplicateStamp => "duplicate_stamp",
            Self::MalformedStamp => "malformed_stamp",
            Self::FutureStamp => "future_stamp",
            Self::MissingFinger => "missing_finger",
            Self::DuplicateFinger => "duplicate_finger",
            Self::TaxelCount => "taxel_count",
            Self::Unpaired => "unpaired",
            Self::UnknownEvent => "unknown_event",
            Self::NestedStart => "nested_start",
            Self::EndWithoutStart => "end_without_start",
            Self::WrongEnd => "wrong_end",
            Self::ReusedGraspId => "reused_grasp_id",
            Self::Classifier => "classifier",
            Self::MalformedJointState => "malformed_joint_states",
            Self::MalformedTactile => "malformed_tactile_states",
            Self::MalformedGraspEvent => "malformed_grasp_event",
        }
    }
}

/// Refusals counted by reason (no allocation when counting).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Rejections([u64; RejectReason::ALL.len()]);

impl Rejections {
    /// Counts one refusal.
    pub fn add(&mut self, reason: RejectReason) {
        self.0[reason as usize] += 1;
    }

    /// Refusals for one reason.
    pub fn get(&self, reason: RejectReason) -> u64 {
        self.0[reason as usize]
    }

    /// All refusals.
    pub fn total(&self) -> u64 {
        self.0.iter().sum()
    }

    /// The reasons with at least one refusal, and their counts, in [`RejectReason::ALL`] order.
    pub fn nonzero(&self) -> impl Iterator<Item = (RejectReason, u64)> + '_ {
        RejectReason::ALL
            .iter()
            .map(|&r| (r, self.get(r)))
            .filter(|&(_, n)| n > 0)
    }
}

/// What the pipeline has seen and refused.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Counters {
    /// Joint states accepted.
    pub joint_states: u64,
    /// Tactile messages accepted.
    pub tactile: u64,
    /// Observations classified (tactile messages inside a grasp).
    pub observations: u64,
    /// Patches of accepted tactile messages that the hand profile does not name (ignored; a
    /// message lacking a patch the profile names is refused).
    pub ignored_patches: u64,
    /// Tactile messages outside any grasp (ignored).
    pub outside_grasp: u64,
    /// Tactile messages that arrived before their grasp's START but are stamped at or after
    /// it, classified in that grasp when the START came (counted in `observations`, not in
    /// `outside_grasp`).
    pub adopted: u64,
    /// Grasps finished.
    pub grasps: u64,
    /// Labels learned.
    pub labels: u64,
    /// Times the joint states' stamps jumped back and the topic moved to the new time base.
    pub reanchored_joint_states: u64,
    /// Times the tactile messages' stamps did.
    pub reanchored_tactile_states: u64,
    /// Grasps in progress ended early because a sensor topic moved to a new time base.
    pub grasps_ended_by_jump: u64,
    /// Refused inputs, by reason.
    pub rejected: Rejections,
}

impl Counters {
    /// All refused inputs.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.total()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_reason_has_its_own_slot_and_key() {
        for (i, r) in RejectReason::ALL.iter().enumerate() {
            assert_eq!(*r as usize, i, "{r:?} is out of order in ALL");
        }
        let mut keys: Vec<_> = RejectReason::ALL.iter().map(|r| r.key()).collect();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), RejectReason::ALL.len(), "keys are distinct");
        let mut c = Rejections::default();
        c.add(RejectReason::Unpaired);
        c.add(RejectReason::Unpaired);
        c.add(RejectReason::WrongEnd);
        assert_eq!(c.total(), 3);
        assert_eq!(
            c.nonzero().collect::<Vec<_>>(),
            [(RejectReason::Unpaired, 2), (RejectReason::WrongEnd, 1)]
        );
    }
}
