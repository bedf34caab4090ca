//! The DDS side of a managed node: the lifecycle services (`change_state`, `get_state`,
//! `get_available_states`, `get_available_transitions`, `get_transition_graph`) and the
//! `transition_event` topic, answered from a [`Lifecycle`].

use super::dds::{dds, publisher, qos_reliable, server, RosError};
use crate::interface::lifecycle::{
    ChangeStateRequest, ChangeStateResponse, GetAvailableStatesRequest, GetAvailableStatesResponse,
    GetAvailableTransitionsRequest, GetAvailableTransitionsResponse, GetStateRequest,
    GetStateResponse, TransitionEvent,
};
use crate::interface::{
    CHANGE_STATE, GET_AVAILABLE_STATES, GET_AVAILABLE_TRANSITIONS, GET_STATE, GET_TRANSITION_GRAPH,
    TRANSITION_EVENT,
};
use crate::node::lifecycle::{Lifecycle, State, Transition, GRAPH};
use ros2_client::{Node, Publisher, Server};

/// The lifecycle services and topic.
pub struct LifecycleEntities {
    /// `change_state`.
    pub change: Server<ChangeStateRequest, ChangeStateResponse>,
    /// `get_state`.
    pub get_state: Server<GetStateRequest, GetStateResponse>,
    /// `get_available_states`.
    pub states: Server<GetAvailableStatesRequest, GetAvailableStatesResponse>,
    /// `get_available_transitions`.
    pub transitions: Server<GetAvailableTransitionsRequest, GetAvailableTransitionsResponse>,
    /// `get_transition_graph`.
    pub graph: Server<GetAvailableTransitionsRequest, GetAvailableTransitionsResponse>,
    events: Publisher<TransitionEvent>,
}

impl LifecycleEntities {
    /// The entities under the namespace `ns`.
    pub fn new(node: &mut Node, ns: &str) -> Result<Self, RosError> {
        Ok(Self {
            change: server(node, ns, &CHANGE_STATE)?,
            get_state: server(node, ns, &GET_STATE)?,
            states: server(node, ns, &GET_AVAILABLE_STATES)?,
            transitions: server(node, ns, &GET_AVAILABLE_TRANSITIONS)?,
            graph: server(node, ns, &GET_TRANSITION_GRAPH)?,
            events: publisher(node, ns, &TRANSITION_EVENT, &qos_reliable())?,
        })
    }

    /// Publishes that `via` took the node from `from` to `to`, at `now_ns`.
    pub fn announce(
        &self,
        via: &Transition,
        from: State,
        to: State,
        now_ns: u64,
    ) -> Result<(), RosError> {
        self.events
            .publish(TransitionEvent {
                timestamp: now_ns,
                transition: via.msg(),
                start_state: from.msg(),
                goal_state: to.msg(),
            })
            .map_err(dds("publish a transition event"))
    }
}

/// `get_state`'s answer.
pub fn state_of(l: &Lifecycle) -> GetStateResponse {
    GetStateResponse {
        current_state: l.state().msg(),
    }
}

/// `get_available_states`' answer: every state.
pub fn all_states() -> GetAvailableStatesResponse {
    GetAvailableStatesResponse {
        available_states: State::ALL.iter().map(|s| s.msg()).collect(),
    }
}

/// `get_available_transitions`' answer: those from the current state.
pub fn transitions_of(l: &Lifecycle) -> GetAvailableTransitionsResponse {
    GetAvailableTransitionsResponse {
        available_transitions: l.available().map(Transition::description).collect(),
    }
}

/// `get_transition_graph`'s answer: every transition.
pub fn graph() -> GetAvailableTransitionsResponse {
    GetAvailableTransitionsResponse {
        available_transitions: GRAPH.iter().map(Transition::description).collect(),
    }
}
