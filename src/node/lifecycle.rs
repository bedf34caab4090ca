//! The managed-node state machine of ROS 2, with rclcpp_lifecycle's states, transitions, ids
//! and labels: primary states (unconfigured, inactive, active, finalized), the transition state
//! each request passes through, and the outcome of its work (success, failure, error) choosing
//! the state it ends in. What each transition does is the caller's: this only says where the
//! node is and where a request may lead.

use crate::interface::lifecycle::{
    State as StateMsg, Transition as TransitionMsg, TransitionDescription,
};
use thiserror::Error;

/// A lifecycle state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    /// Not a state the node is in (listed, as rcl lists it).
    Unknown,
    /// Started, not configured: no model directory open, no topic.
    Unconfigured,
    /// Configured, not taking input.
    Inactive,
    /// Taking input and publishing.
    Active,
    /// Shut down; only the lifecycle services answer.
    Finalized,
    /// Configuring.
    Configuring,
    /// Cleaning up.
    CleaningUp,
    /// Shutting down.
    ShuttingDown,
    /// Activating.
    Activating,
    /// Deactivating.
    Deactivating,
    /// Recovering from an error in a transition.
    ErrorProcessing,
}

impl State {
    /// Every state, in rcl's order.
    pub const ALL: [State; 11] = [
        State::Unknown,
        State::Unconfigured,
        State::Inactive,
        State::Active,
        State::Finalized,
        State::Configuring,
        State::CleaningUp,
        State::ShuttingDown,
        State::Activating,
        State::Deactivating,
        State::ErrorProcessing,
    ];

    /// Its id (`lifecycle_msgs/State`).
    pub fn id(self) -> u8 {
        match self {
            State::Unknown => 0,
            State::Unconfigured => 1,
            State::Inactive => 2,
            State::Active => 3,
            State::Finalized => 4,
            State::Configuring => 10,
            State::CleaningUp => 11,
            State::ShuttingDown => 12,
            State::Activating => 13,
            State::Deactivating => 14,
            State::ErrorProcessing => 15,
        }
    }

    /// Its label.
    pub fn label(self) -> &'static str {
        match self {
            State::Unknown => "unknown",
            State::Unconfigured => "unconfigured",
            State::Inactive => "inactive",
            State::Active => "active",
            State::Finalized => "finalized",
            State::Configuring => "configuring",
            State::CleaningUp => "cleaningup",
            State::ShuttingDown => "shuttingdown",
            State::Activating => "activating",
            State::Deactivating => "deactivating",
            State::ErrorProcessing => "errorprocessing",
        }
    }

    /// As a message.
    pub fn msg(self) -> StateMsg {
        StateMsg {
            id: self.id(),
            label: self.label().to_string(),
        }
    }
}

impl std::fmt::Display for State {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

/// An edge of the state machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Transition {
    /// Its id (`lifecycle_msgs/Transition`).
    pub id: u8,
    /// Its label.
    pub label: &'static str,
    /// The state it leaves.
    pub start: State,
    /// The state it enters.
    pub goal: State,
}

impl Transition {
    /// As a message.
    pub fn msg(&self) -> TransitionMsg {
        TransitionMsg {
            id: self.id,
            label: self.label.to_string(),
        }
    }

    /// As a description (`get_available_transitions`).
    pub fn description(&self) -> TransitionDescription {
        TransitionDescription {
            transition: self.msg(),
            start_state: self.start.msg(),
            goal_state: self.goal.msg(),
        }
    }
}

const fn t(id: u8, label: &'static str, start: State, goal: State) -> Transition {
    Transition {
        id,
        label,
        start,
        goal,
    }
}

use State as S;

/// The whole graph, in rcl's order: each request from a primary state to its transition
/// state, then the three outcomes from that transition state.
pub const GRAPH: [Transition; 25] = [
    t(1, "configure", S::Unconfigured, S::Configuring),
    t(10, "transition_success", S::Configuring, S::Inactive),
    t(11, "transition_failure", S::Configuring, S::Unconfigured),
    t(12, "transition_error", S::Configuring, S::ErrorProcessing),
    t(2, "cleanup", S::Inactive, S::CleaningUp),
    t(20, "transition_success", S::CleaningUp, S::Unconfigured),
    t(21, "transition_failure", S::CleaningUp, S::Inactive),
    t(22, "transition_error", S::CleaningUp, S::ErrorProcessing),
    t(3, "activate", S::Inactive, S::Activating),
    t(30, "transition_success", S::Activating, S::Active),
    t(31, "transition_failure", S::Activating, S::Inactive),
    t(32, "transition_error", S::Activating, S::ErrorProcessing),
    t(4, "deactivate", S::Active, S::Deactivating),
    t(40, "transition_success", S::Deactivating, S::Inactive),
    t(41, "transition_failure", S::Deactivating, S::Active),
    t(42, "transition_error", S::Deactivating, S::ErrorProcessing),
    t(5, "shutdown", S::Unconfigured, S::ShuttingDown),
    t(6, "shutdown", S::Inactive, S::ShuttingDown),
    t(7, "shutdown", S::Active, S::ShuttingDown),
    t(50, "transition_success", S::ShuttingDown, S::Finalized),
    t(51, "transition_failure", S::ShuttingDown, S::Finalized),
    t(52, "transition_error", S::ShuttingDown, S::ErrorProcessing),
    t(
        60,
        "transition_success",
        S::ErrorProcessing,
        S::Unconfigured,
    ),
    t(61, "transition_failure", S::ErrorProcessing, S::Finalized),
    t(62, "transition_error", S::ErrorProcessing, S::Finalized),
];

/// How the work of a transition ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Done: the transition's goal state.
    Success,
    /// Not done, nothing broken: back where it started.
    Failure,
    /// Broken: error processing.
    Error,
}

/// A transition that cannot be taken.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum LifecycleError {
    /// No such transition from the current state.
    #[error("no transition {requested} from the state {state}: it has {available}")]
    Unavailable {
        /// The transition asked for (label, or id).
        requested: String,
        /// The current state.
        state: State,
        /// The transitions it has.
        available: String,
    },
}

/// Where a managed node is.
#[derive(Clone, Debug)]
pub struct Lifecycle {
    state: State,
}

impl Default for Lifecycle {
    fn default() -> Self {
        Self::new()
    }
}

impl Lifecycle {
    /// A node just created: unconfigured.
    pub fn new() -> Self {
        Self {
            state: State::Unconfigured,
        }
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The transitions a request may ask for from the current state.
    pub fn available(&self) -> impl Iterator<Item = &'static Transition> + '_ {
        let state = self.state;
        GRAPH.iter().filter(move |t| t.start == state && t.id < 10)
    }

    /// The transition a `change_state` request names: by its label when it has one (as
    /// rclcpp_lifecycle does), else by its id.
    pub fn find(&self, id: u8, label: &str) -> Result<&'static Transition, LifecycleError> {
        let label = label.trim();
        let found = if label.is_empty() {
            self.available().find(|t| t.id == id)
        } else {
            self.available().find(|t| t.label == label)
        };
        found.ok_or_else(|| LifecycleError::Unavailable {
            requested: if label.is_empty() {
                format!("id {id}")
            } else {
                format!("{label:?}")
            },
            state: self.state,
            available: {
                let a: Vec<String> = self
                    .available()
                    .map(|t| format!("{} ({})", t.label, t.id))
                    .collect();
                if a.is_empty() {
                    "none".to_string()
                } else {
                    a.join(", ")
                }
            },
        })
    }

    /// Starts `request` (from [`find`](Self::find)): the node is in its transition state.
    pub fn begin(&mut self, request: &Transition) -> State {
        debug_assert_eq!(request.start, self.state);
        self.state = request.goal;
        self.state
    }

    /// Ends the transition in progress with `outcome`: the edge taken from the transition
    /// state, whose goal is the node's state.
    pub fn end(&mut self, outcome: Outcome) -> &'static Transition {
        let index = match outcome {
            Outcome::Success => 0,
            Outcome::Failure => 1,
            Outcome::Error => 2,
        };
        let state = self.state;
        let edge = GRAPH
            .iter()
            .filter(|t| t.start == state)
            .nth(index)
            .expect("a transition state has three outcomes");
        self.state = edge.goal;
        edge
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(l: &Lifecycle) -> Vec<&'static str> {
        l.available().map(|t| t.label).collect()
    }

    #[test]
    fn the_primary_states_offer_rcls_transitions() {
        let mut l = Lifecycle::new();
        assert_eq!(l.state(), State::Unconfigured);
        assert_eq!(labels(&l), ["configure", "shutdown"]);
        let c = l.find(1, "").unwrap();
        assert_eq!(l.begin(c), State::Configuring);
        assert_eq!(l.end(Outcome::Success).id, 10);
        assert_eq!(l.state(), State::Inactive);
        assert_eq!(labels(&l), ["cleanup", "activate", "shutdown"]);
        let a = l.find(0, "activate").unwrap();
        l.begin(a);
        l.end(Outcome::Success);
        assert_eq!(l.state(), State::Active);
        assert_eq!(labels(&l), ["deactivate", "shutdown"]);
        // By label, the shutdown of the current state.
        assert_eq!(l.find(6, "shutdown").unwrap().id, 7);
        let e = l.find(2, "").unwrap_err().to_string();
        assert_eq!(
            e,
            "no transition id 2 from the state active: it has deactivate (4), shutdown (7)"
        );
    }

    #[test]
    fn outcomes_choose_the_state() {
        let mut l = Lifecycle::new();
        l.begin(l.find(1, "").unwrap());
        assert_eq!(l.end(Outcome::Failure).id, 11);
        assert_eq!(l.state(), State::Unconfigured);
        l.begin(l.find(1, "").unwrap());
        assert_eq!(l.end(Outcome::Error).id, 12);
        assert_eq!(l.state(), State::ErrorProcessing);
        assert_eq!(l.end(Outcome::Success).id, 60);
        assert_eq!(l.state(), State::Unconfigured);
        l.begin(l.find(5, "").unwrap());
        assert_eq!(l.end(Outcome::Failure).goal, State::Finalized);
        assert_eq!(labels(&l), Vec::<&str>::new());
        let e = l.find(1, "").unwrap_err().to_string();
        assert!(e.ends_with("it has none"), "{e}");
    }

    #[test]
    fn every_state_once_with_rcls_ids() {
        let ids: Vec<u8> = State::ALL.iter().map(|s| s.id()).collect();
        assert_eq!(ids, [0, 1, 2, 3, 4, 10, 11, 12, 13, 14, 15]);
        // Each transition state has its three outcomes, success first.
        for s in &State::ALL[5..] {
            let out: Vec<&str> = GRAPH
                .iter()
                .filter(|t| t.start == *s)
                .map(|t| t.label)
                .collect();
            assert_eq!(
                out,
                [
                    "transition_success",
                    "transition_failure",
                    "transition_error"
                ]
            );
        }
    }
}
