//! Serde mirrors of the `stork_msgs/action/ClassifyGrasp` action and of the `action_msgs` wire
//! types an action server speaks (goal ids, statuses, cancel requests).

use super::msg::{ClassPosterior, GraspDecision, Time};

/// `unique_identifier_msgs/UUID` as its 16 bytes.
pub type GoalId = [u8; 16];

ros_struct!(
    /// `stork_msgs/action/ClassifyGrasp` goal.
    ClassifyGraspGoal as "stork_msgs/ClassifyGrasp_Goal" {
        /// Observations after which the grasp ends by itself (0: it ends at END).
        max_steps: u32,
    }
);

ros_struct!(
    /// `stork_msgs/action/ClassifyGrasp` result.
    ClassifyGraspResult as "stork_msgs/ClassifyGrasp_Result" {
        /// The decision at the grasp's end (all zero when it ended without one).
        decision: GraspDecision,
    }
);

ros_struct!(
    /// `stork_msgs/action/ClassifyGrasp` feedback.
    ClassifyGraspFeedback as "stork_msgs/ClassifyGrasp_Feedback" {
        /// The posterior after the grasp's latest observation.
        posterior: ClassPosterior,
    }
);

ros_struct!(
    /// `unique_identifier_msgs/UUID`.
    Uuid as "unique_identifier_msgs/UUID" {
        /// The 16 bytes.
        uuid: GoalId,
    }
);

ros_struct!(
    /// `action_msgs/GoalInfo`: a goal and when it was accepted.
    GoalInfo as "action_msgs/GoalInfo" {
        /// The goal.
        goal_id: Uuid,
        /// When it was accepted.
        stamp: Time,
    }
);

ros_struct!(
    /// `action_msgs/CancelGoal` request: cancel the goal `goal_id` (all goals when it is zero)
    /// and every goal accepted at or before `stamp` (none when it is zero).
    CancelGoalRequest as "action_msgs/CancelGoal_Request" {
        /// The goal and the time.
        goal_info: GoalInfo,
    }
);

/// The goal statuses of `action_msgs/GoalStatus`.
pub mod status {
    /// Not known to the server.
    pub const UNKNOWN: i8 = 0;
    /// Accepted, not yet executing.
    pub const ACCEPTED: i8 = 1;
    /// Executing.
    pub const EXECUTING: i8 = 2;
    /// A cancel was accepted; the goal is ending.
    pub const CANCELING: i8 = 3;
    /// Ended with a result.
    pub const SUCCEEDED: i8 = 4;
    /// Ended by a cancel.
    pub const CANCELED: i8 = 5;
    /// Ended without reaching its result.
    pub const ABORTED: i8 = 6;
}

/// The return codes of `action_msgs/CancelGoal`.
pub mod cancel {
    /// One or more goals are canceling.
    pub const NONE: i8 = 0;
    /// Refused.
    pub const REJECTED: i8 = 1;
    /// The goal named is not known.
    pub const UNKNOWN_GOAL: i8 = 2;
    /// The goal named has already ended.
    pub const GOAL_TERMINATED: i8 = 3;
}
