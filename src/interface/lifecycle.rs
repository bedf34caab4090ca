//! Serde mirrors of `lifecycle_msgs`: the states, transitions and services of a managed node,
//! as rclcpp_lifecycle serves them.

use super::msg::Time;

ros_struct!(
    /// `lifecycle_msgs/State`: a state's id (`PRIMARY_STATE_*`, `TRANSITION_STATE_*`) and label.
    State as "lifecycle_msgs/State" {
        /// The id.
        id: u8,
        /// The label, e.g. `inactive`.
        label: String,
    }
);

ros_struct!(
    /// `lifecycle_msgs/Transition`: a transition's id (`TRANSITION_*`) and label.
    Transition as "lifecycle_msgs/Transition" {
        /// The id.
        id: u8,
        /// The label, e.g. `configure`.
        label: String,
    }
);

ros_struct!(
    /// `lifecycle_msgs/TransitionDescription`: a transition with the states it joins.
    TransitionDescription as "lifecycle_msgs/TransitionDescription" {
        /// The transition.
        transition: Transition,
        /// The state it starts from.
        start_state: State,
        /// The state it leads to.
        goal_state: State,
    }
);

ros_struct!(
    /// `lifecycle_msgs/TransitionEvent`: published on `transition_event` at every change of state.
    TransitionEvent as "lifecycle_msgs/TransitionEvent" {
        /// Nanoseconds of the node's clock.
        timestamp: u64,
        /// The transition taken.
        transition: Transition,
        /// The state left.
        start_state: State,
        /// The state entered.
        goal_state: State,
    }
);

ros_struct!(
    /// `lifecycle_msgs/ChangeState` request: the transition, by label when it has one, else by id.
    ChangeStateRequest as "lifecycle_msgs/ChangeState_Request" {
        /// The transition.
        transition: Transition,
    }
);

ros_struct!(
    /// `lifecycle_msgs/ChangeState` response.
    ChangeStateResponse as "lifecycle_msgs/ChangeState_Response" {
        /// Whether the node reached the transition's goal state.
        success: bool,
    }
);

ros_struct!(
    /// `lifecycle_msgs/GetState` request (empty; one placeholder byte on the wire).
    GetStateRequest as "lifecycle_msgs/GetState_Request" {
        /// Placeholder for the empty request.
        structure_needs_at_least_one_member: u8,
    }
);

ros_struct!(
    /// `lifecycle_msgs/GetState` response.
    GetStateResponse as "lifecycle_msgs/GetState_Response" {
        /// The node's state.
        current_state: State,
    }
);

ros_struct!(
    /// `lifecycle_msgs/GetAvailableStates` request (empty).
    GetAvailableStatesRequest as "lifecycle_msgs/GetAvailableStates_Request" {
        /// Placeholder for the empty request.
        structure_needs_at_least_one_member: u8,
    }
);

ros_struct!(
    /// `lifecycle_msgs/GetAvailableStates` response.
    GetAvailableStatesResponse as "lifecycle_msgs/GetAvailableStates_Response" {
        /// Every state of the state machine.
        available_states: Vec<State>,
    }
);

ros_struct!(
    /// `lifecycle_msgs/GetAvailableTransitions` request (empty), of `get_available_transitions`
    /// and `get_transition_graph`.
    GetAvailableTransitionsRequest as "lifecycle_msgs/GetAvailableTransitions_Request" {
        /// Placeholder for the empty request.
        structure_needs_at_least_one_member: u8,
    }
);

ros_struct!(
    /// `lifecycle_msgs/GetAvailableTransitions` response.
    GetAvailableTransitionsResponse as "lifecycle_msgs/GetAvailableTransitions_Response" {
        /// The transitions: from the current state, or the whole graph.
        available_transitions: Vec<TransitionDescription>,
    }
);

/// The node's clock as a `TransitionEvent` timestamp.
pub fn timestamp(t: &Time) -> u64 {
    (t.sec.max(0) as u64) * 1_000_000_000 + u64::from(t.nanosec)
}
