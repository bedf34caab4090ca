//! The node's interface in one place, at the ground floor of the crate: every topic and service
//! with its type and QoS as typed constants (names relative to the node's namespace), and the
//! serde mirrors of the messages ([`msg`]; the managed-node interface in [`lifecycle`], the
//! classify action in [`action`], RViz markers in [`markers`]). It depends on no other module of
//! the crate.
//!
//! The constants are used by the pipeline, the node, the bag writer, the DDS side
//! (`ros`, a floor above) and the interface checks, so a name or a type is spelled once.

/// A mirror of a ROS message: a serde struct in `.msg` field order, its ROS type name, its
/// fields with their ROS types, and (with the `ros` feature) a `ros2_client::Message`.
macro_rules! ros_struct {
    ($(#[$doc:meta])* $name:ident as $ros:literal { $($(#[$fdoc:meta])* $field:ident : $ty:ty),* $(,)? }) => {
        $(#[$doc])*
        #[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
        pub struct $name {
            $($(#[$fdoc])* pub $field: $ty,)*
        }

        impl $crate::interface::msg::RosType for $name {
            fn ros_name() -> String {
                $ros.to_string()
            }
        }

        #[cfg(feature = "ros")]
        impl ros2_client::Message for $name {}

        impl $crate::interface::msg::RosFields for $name {
            fn ros_fields() -> Vec<(&'static str, String)> {
                vec![$((stringify!($field).trim_start_matches("r#"), <$ty as $crate::interface::msg::RosType>::ros_name())),*]
            }
        }
    };
}

pub mod action;
pub mod fleet;
pub mod lifecycle;
pub mod markers;
pub mod msg;

use lifecycle::{
    ChangeStateRequest, ChangeStateResponse, GetAvailableStatesRequest, GetAvailableStatesResponse,
    GetAvailableTransitionsRequest, GetAvailableTransitionsResponse, GetStateRequest,
    GetStateResponse, TransitionEvent,
};
use markers::MarkerArray;
use msg::{
    ClassPosterior, Clock, DiagnosticArray, ForgetClassRequest, ForgetClassResponse, GraspDecision,
    GraspEvent, JointState, LabelFeedbackRequest, LabelFeedbackResponse, LabelRequest,
    ListClassesRequest, ListClassesResponse, RosType, SaveModelsRequest, SaveModelsResponse,
    StringMsg, TactileState,
};
use std::marker::PhantomData;

/// The node's name.
pub const NODE_NAME: &str = "stork";

/// Messages a topic queues while the state task is busy (a label's training and fsync can take
/// tens of milliseconds; at 100 Hz this is a second of messages).
pub const TOPIC_QUEUE: usize = 100;

/// Requests a service queues (a burst of calls is answered, not dropped).
pub const SERVICE_QUEUE: usize = 2000;

/// The QoS of a topic.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Qos {
    /// The sensor topics: as `node.sensor_qos` says (best effort by default, as ROS's
    /// sensor-data profile), volatile, keep last [`TOPIC_QUEUE`].
    Sensor,
    /// Reliable, volatile, keep last [`TOPIC_QUEUE`].
    Reliable,
    /// Best effort, volatile, keep last 1: the latest only (`/clock`), which matches any
    /// publisher.
    Latest,
    /// Reliable, transient local, keep last `fleet.history_depth`: the fleet's records, which
    /// a node that joins later receives from every writer that holds them.
    Durable,
}

/// A topic: its name under the node's namespace, its message type `M`, its QoS.
pub struct Topic<M> {
    /// Name relative to the node's namespace, e.g. `stork/posterior`.
    pub name: &'static str,
    /// QoS.
    pub qos: Qos,
    message: PhantomData<fn() -> M>,
}

impl<M> Topic<M> {
    const fn new(name: &'static str, qos: Qos) -> Self {
        Self {
            name,
            qos,
            message: PhantomData,
        }
    }

    /// The full name under the namespace `ns` ("" or "/" for the root), e.g. `/joint_states`.
    pub fn full_name(&self, ns: &str) -> String {
        full_name(ns, self.name)
    }
}

impl<M: RosType> Topic<M> {
    /// The message type as DDS names it: package and name, e.g. `("sensor_msgs", "JointState")`.
    pub fn type_parts(&self) -> (String, String) {
        split_type(&M::ros_name(), "")
    }

    /// The message type as rosbag2 and `ros2 topic` write it, e.g. `sensor_msgs/msg/JointState`.
    pub fn type_name(&self) -> String {
        let (package, name) = self.type_parts();
        format!("{package}/msg/{name}")
    }
}

/// A service: its name under the node's namespace and its request and response types.
pub struct Service<Req, Resp> {
    /// Name relative to the node's namespace, e.g. `stork/label`.
    pub name: &'static str,
    types: PhantomData<fn() -> (Req, Resp)>,
}

impl<Req, Resp> Service<Req, Resp> {
    const fn new(name: &'static str) -> Self {
        Self {
            name,
            types: PhantomData,
        }
    }

    /// The full name under the namespace `ns`, e.g. `/stork/label`.
    pub fn full_name(&self, ns: &str) -> String {
        full_name(ns, self.name)
    }
}

impl<Req: RosType, Resp> Service<Req, Resp> {
    /// The service type as DDS names it, e.g. `("stork_msgs", "LabelFeedback")`.
    pub fn type_parts(&self) -> (String, String) {
        split_type(&Req::ros_name(), "_Request")
    }

    /// The service type as `ros2 service` writes it, e.g. `stork_msgs/srv/LabelFeedback`.
    pub fn type_name(&self) -> String {
        let (package, name) = self.type_parts();
        format!("{package}/srv/{name}")
    }
}

/// `package/Name` (less `suffix`) as its two parts.
fn split_type(ros_name: &str, suffix: &str) -> (String, String) {
    let (package, name) = ros_name
        .split_once('/')
        .expect("a mirror's ROS type has a package");
    (
        package.to_string(),
        name.strip_suffix(suffix).unwrap_or(name).to_string(),
    )
}

/// Joint encoders, in.
pub const JOINT_STATES: Topic<JointState> = Topic::new("joint_states", Qos::Sensor);
/// Fingertip taxels, in.
pub const TACTILE_STATES: Topic<TactileState> = Topic::new("tactile_states", Qos::Sensor);
/// Grasp START and END, in.
pub const GRASP_EVENT: Topic<GraspEvent> = Topic::new("stork/grasp_event", Qos::Reliable);
/// The posterior after each observation, out.
pub const POSTERIOR: Topic<ClassPosterior> = Topic::new("stork/posterior", Qos::Reliable);
/// Each grasp's decision (early and at END), out.
pub const DECISION: Topic<GraspDecision> = Topic::new("stork/decision", Qos::Reliable);
/// The label asked for at the end of each grasp whose decision is passed or novel, out.
pub const LABEL_REQUEST: Topic<LabelRequest> = Topic::new("stork/label_request", Qos::Reliable);
/// The node's figures, out.
pub const DIAGNOSTICS: Topic<DiagnosticArray> = Topic::new("diagnostics", Qos::Reliable);
/// Simulated time, in, when `use_sim_time` is true (absolute: `/clock` whatever the namespace).
pub const CLOCK: Topic<Clock> = Topic::new("/clock", Qos::Latest);
/// The true label recorded after each grasp in a bag (the node learns labels from
/// [`LABEL`], not from this topic).
pub const TRUE_LABEL: Topic<StringMsg> = Topic::new("stork/true_label", Qos::Reliable);

/// Text and taxel markers for RViz after each observation, out.
pub const MARKERS: Topic<MarkerArray> = Topic::new("stork/markers", Qos::Reliable);
/// Every change of lifecycle state, out (with `node.lifecycle`).
pub const TRANSITION_EVENT: Topic<TransitionEvent> =
    Topic::new("stork/transition_event", Qos::Reliable);

/// The classify action: its name under the namespace, and its type's package and name.
pub const CLASSIFY_GRASP: (&str, &str, &str) =
    ("stork/classify_grasp", "stork_msgs", "ClassifyGrasp");

/// Requests a lifecycle transition (with `node.lifecycle`).
pub const CHANGE_STATE: Service<ChangeStateRequest, ChangeStateResponse> =
    Service::new("stork/change_state");
/// The lifecycle state.
pub const GET_STATE: Service<GetStateRequest, GetStateResponse> = Service::new("stork/get_state");
/// Every lifecycle state.
pub const GET_AVAILABLE_STATES: Service<GetAvailableStatesRequest, GetAvailableStatesResponse> =
    Service::new("stork/get_available_states");
/// The lifecycle transitions from the current state.
pub const GET_AVAILABLE_TRANSITIONS: Service<
    GetAvailableTransitionsRequest,
    GetAvailableTransitionsResponse,
> = Service::new("stork/get_available_transitions");
/// Every lifecycle transition.
pub const GET_TRANSITION_GRAPH: Service<
    GetAvailableTransitionsRequest,
    GetAvailableTransitionsResponse,
> = Service::new("stork/get_transition_graph");

/// Teaches the true label of a finished grasp.
pub const LABEL: Service<LabelFeedbackRequest, LabelFeedbackResponse> = Service::new("stork/label");
/// Lists the known classes.
pub const LIST_CLASSES: Service<ListClassesRequest, ListClassesResponse> =
    Service::new("stork/list_classes");
/// Forgets a class and its model.
pub const FORGET_CLASS: Service<ForgetClassRequest, ForgetClassResponse> =
    Service::new("stork/forget_class");
/// Saves every model now.
pub const SAVE_MODELS: Service<SaveModelsRequest, SaveModelsResponse> =
    Service::new("stork/save_models");

/// A node's namespace: the configured one, or `/` when it is empty.
pub fn node_namespace(ns: &str) -> &str {
    if ns.is_empty() {
        "/"
    } else {
        ns
    }
}

/// A name relative to the namespace `ns`, made absolute (an absolute name stays as it is).
pub fn full_name(ns: &str, rel: &str) -> String {
    if rel.starts_with('/') {
        return rel.to_string();
    }
    format!("{}/{rel}", ns.trim_end_matches('/'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_types() {
        assert_eq!(JOINT_STATES.full_name(""), "/joint_states");
        assert_eq!(JOINT_STATES.full_name("/"), "/joint_states");
        assert_eq!(
            POSTERIOR.full_name("/right_hand"),
            "/right_hand/stork/posterior"
        );
        assert_eq!(JOINT_STATES.type_name(), "sensor_msgs/msg/JointState");
        assert_eq!(
            TACTILE_STATES.type_parts(),
            ("stork_msgs".to_string(), "TactileState".to_string())
        );
        assert_eq!(LABEL.type_name(), "stork_msgs/srv/LabelFeedback");
        assert_eq!(SAVE_MODELS.full_name("/h/"), "/h/stork/save_models");
        assert_eq!(node_namespace(""), "/");
        assert_eq!(CLOCK.full_name("/right_hand"), "/clock");
        assert_eq!(CLOCK.type_name(), "rosgraph_msgs/msg/Clock");
        assert_eq!(LABEL_REQUEST.full_name(""), "/stork/label_request");
        assert_eq!(LABEL_REQUEST.type_name(), "stork_msgs/msg/LabelRequest");
        assert_eq!(CHANGE_STATE.type_name(), "lifecycle_msgs/srv/ChangeState");
        assert_eq!(
            GET_TRANSITION_GRAPH.type_name(),
            "lifecycle_msgs/srv/GetAvailableTransitions"
        );
        assert_eq!(MARKERS.type_name(), "visualization_msgs/msg/MarkerArray");
        assert_eq!(
            TRANSITION_EVENT.full_name("/h"),
            "/h/stork/transition_event"
        );
    }
}
