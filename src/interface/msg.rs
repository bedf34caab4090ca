//! Serde mirrors of the ROS 2 interfaces the node speaks: the `stork_msgs` package in `msg/`
//! and the standard messages it uses. Plain data in exactly the `.msg` field order (CDR
//! serialises fields in order), with no ROS dependency; every mirror can list its fields with
//! their ROS types ([`RosFields`]) so tests can check it against the `.msg` files. With the `ros`
//! feature (on by default) each mirror is also a `ros2_client::Message`.

/// The ROS type name of a Rust field type, e.g. `float64[]` for `Vec<f64>`.
pub trait RosType {
    /// The name as a `.msg` file writes it.
    fn ros_name() -> String;
}

macro_rules! primitive {
    ($($t:ty => $n:literal),* $(,)?) => {
        $(impl RosType for $t {
            fn ros_name() -> String {
                $n.to_string()
            }
        })*
    };
}

primitive!(bool => "bool", u8 => "uint8", i8 => "int8", u16 => "uint16", i16 => "int16",
    u32 => "uint32", i32 => "int32", u64 => "uint64", i64 => "int64", f32 => "float32",
    f64 => "float64", String => "string");

impl<T: RosType> RosType for Vec<T> {
    fn ros_name() -> String {
        format!("{}[]", T::ros_name())
    }
}

impl RosType for [u8; 16] {
    fn ros_name() -> String {
        "uint8[16]".to_string()
    }
}

/// A message or service part that can list its fields: `(name, ROS type)` in order.
pub trait RosFields {
    /// The fields, in `.msg` order.
    fn ros_fields() -> Vec<(&'static str, String)>;
}

ros_struct!(
    /// `builtin_interfaces/Time`.
    Time as "builtin_interfaces/Time" {
        /// Seconds.
        sec: i32,
        /// Nanoseconds, 0 to 999 999 999.
        nanosec: u32,
    }
);

impl Time {
    /// Seconds as a float.
    pub fn as_secs_f64(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }

    /// A time from seconds (rounded to the nanosecond; negative clamps to 0).
    pub fn from_secs_f64(t: f64) -> Self {
        let t = t.max(0.0);
        let mut sec = t.floor();
        let mut nanosec = ((t - sec) * 1e9).round();
        if nanosec >= 1e9 {
            sec += 1.0;
            nanosec -= 1e9;
        }
        Self {
            sec: sec.min(i32::MAX as f64) as i32,
            nanosec: nanosec as u32,
        }
    }
}

ros_struct!(
    /// `std_msgs/Header`.
    Header as "std_msgs/Header" {
        /// Time of the data.
        stamp: Time,
        /// Coordinate frame.
        frame_id: String,
    }
);

ros_struct!(
    /// `rosgraph_msgs/Clock`: simulated time, on `/clock`.
    Clock as "rosgraph_msgs/Clock" {
        /// The time.
        clock: Time,
    }
);

ros_struct!(
    /// `std_msgs/String`.
    StringMsg as "std_msgs/String" {
        /// The text.
        data: String,
    }
);

ros_struct!(
    /// `sensor_msgs/ChannelFloat32`: one fingertip's taxels in [`TactileState`].
    ChannelFloat32 as "sensor_msgs/ChannelFloat32" {
        /// Channel (fingertip) name.
        name: String,
        /// Values (12 taxels).
        values: Vec<f32>,
    }
);

ros_struct!(
    /// `sensor_msgs/JointState`.
    JointState as "sensor_msgs/JointState" {
        /// Header.
        header: Header,
        /// Joint names.
        name: Vec<String>,
        /// Positions (degrees for the iCub hand).
        position: Vec<f64>,
        /// Velocities.
        velocity: Vec<f64>,
        /// Efforts.
        effort: Vec<f64>,
    }
);

ros_struct!(
    /// `diagnostic_msgs/KeyValue`.
    KeyValue as "diagnostic_msgs/KeyValue" {
        /// Key.
        key: String,
        /// Value.
        value: String,
    }
);

ros_struct!(
    /// `diagnostic_msgs/DiagnosticStatus`.
    DiagnosticStatus as "diagnostic_msgs/DiagnosticStatus" {
        /// OK = 0, WARN = 1, ERROR = 2, STALE = 3.
        level: u8,
        /// Name of the component.
        name: String,
        /// Summary.
        message: String,
        /// Hardware id.
        hardware_id: String,
        /// Figures.
        values: Vec<KeyValue>,
    }
);

ros_struct!(
    /// `diagnostic_msgs/DiagnosticArray`.
    DiagnosticArray as "diagnostic_msgs/DiagnosticArray" {
        /// Header.
        header: Header,
        /// Statuses.
        status: Vec<DiagnosticStatus>,
    }
);

ros_struct!(
    /// `stork_msgs/TactileState`: fingertip taxels of one hand.
    TactileState as "stork_msgs/TactileState" {
        /// Header.
        header: Header,
        /// One entry per fingertip.
        sensors: Vec<ChannelFloat32>,
    }
);

ros_struct!(
    /// `stork_msgs/GraspEvent`: start or end of a grasp.
    GraspEvent as "stork_msgs/GraspEvent" {
        /// Header.
        header: Header,
        /// [`GraspEvent::START`] or [`GraspEvent::END`].
        event: u8,
        /// Grasp id.
        grasp_id: u64,
    }
);

impl GraspEvent {
    /// A grasp starts.
    pub const START: u8 = 0;
    /// A grasp ends.
    pub const END: u8 = 1;
}

ros_struct!(
    /// `stork_msgs/ClassPosterior`: the posterior after one observation, over the taught classes
    /// and an object not yet taught.
    ClassPosterior as "stork_msgs/ClassPosterior" {
        /// Header.
        header: Header,
        /// Grasp id.
        grasp_id: u64,
        /// Observations of the grasp so far, this one included.
        step: u32,
        /// Taught classes, in posterior order.
        classes: Vec<String>,
        /// Posterior probability of each taught class (with `new_probability`, they sum to 1).
        probabilities: Vec<f64>,
        /// Posterior probability of an object not yet taught (1 with no class taught).
        new_probability: f64,
        /// Cumulative log-likelihoods per class.
        log_likelihoods: Vec<f64>,
        /// Most probable taught class ("" with none).
        best_class: String,
        /// Its probability.
        confidence: f64,
        /// Whether an early decision has been made in the grasp.
        decided: bool,
        /// The running novelty z-score against the best class (0 before enough history).
        novelty: f64,
    }
);

ros_struct!(
    /// `stork_msgs/GraspDecision`.
    GraspDecision as "stork_msgs/GraspDecision" {
        /// Header.
        header: Header,
        /// Grasp id.
        grasp_id: u64,
        /// Most probable taught class ("" with none).
        label: String,
        /// Its posterior probability.
        confidence: f64,
        /// Novel, or below the threshold: the classifier passes.
        passed: bool,
        /// Made before the grasp ended.
        early: bool,
        /// Looks like an object not yet taught (`new_probability` at least the confidence, or
        /// the novelty z-score above its threshold).
        novel: bool,
        /// Posterior probability of an object not yet taught.
        new_probability: f64,
        /// Observations seen.
        steps: u32,
    }
);

ros_struct!(
    /// `stork_msgs/LabelRequest`: a finished grasp whose decision was passed or novel asks for its
    /// true label.
    LabelRequest as "stork_msgs/LabelRequest" {
        /// Header (the grasp's END).
        header: Header,
        /// Grasp id.
        grasp_id: u64,
        /// Most probable taught class at the end ("" with none).
        best_class: String,
        /// Its posterior probability.
        confidence: f64,
        /// Posterior probability of an object not yet taught.
        new_probability: f64,
        /// Looks like an object not yet taught (as [`GraspDecision::novel`]).
        novel: bool,
        /// The classifier passed.
        passed: bool,
        /// Why the label is asked for: [`LabelRequest::NEW_OBJECT`] or
        /// [`LabelRequest::BELOW_THRESHOLD`].
        reason: String,
    }
);

impl LabelRequest {
    /// The reason of a novel grasp.
    pub const NEW_OBJECT: &'static str = "new object";
    /// The reason of a grasp passed for a confidence below the threshold.
    pub const BELOW_THRESHOLD: &'static str = "below the threshold";
}

ros_struct!(
    /// `stork_msgs/LabelFeedback` request.
    LabelFeedbackRequest as "stork_msgs/LabelFeedback_Request" {
        /// Grasp id (0 = the most recent finished grasp).
        grasp_id: u64,
        /// True label.
        label: String,
    }
);

ros_struct!(
    /// `stork_msgs/LabelFeedback` response.
    LabelFeedbackResponse as "stork_msgs/LabelFeedback_Response" {
        /// Whether the label was learned (and durably saved).
        success: bool,
        /// What happened, or why not.
        message: String,
        /// Whether a new class was created.
        created_class: bool,
        /// Classes afterwards.
        num_classes: u32,
        /// Empty on success, else a machine-readable reason (`already_labelled`, ...).
        reason: String,
    }
);

ros_struct!(
    /// `stork_msgs/ListClasses` request (empty; one placeholder byte on the wire).
    ListClassesRequest as "stork_msgs/ListClasses_Request" {
        /// Placeholder for the empty request.
        structure_needs_at_least_one_member: u8,
    }
);

ros_struct!(
    /// `stork_msgs/ListClasses` response.
    ListClassesResponse as "stork_msgs/ListClasses_Response" {
        /// Success.
        success: bool,
        /// Message.
        message: String,
        /// Classes.
        classes: Vec<String>,
        /// Grasps learned per class.
        grasps_learned: Vec<u32>,
        /// Basis vectors per class.
        basis_vectors: Vec<u32>,
    }
);

ros_struct!(
    /// `stork_msgs/ForgetClass` request.
    ForgetClassRequest as "stork_msgs/ForgetClass_Request" {
        /// Class to forget.
        label: String,
    }
);

ros_struct!(
    /// `stork_msgs/ForgetClass` response.
    ForgetClassResponse as "stork_msgs/ForgetClass_Response" {
        /// Success.
        success: bool,
        /// Message.
        message: String,
        /// Empty on success, else a machine-readable reason (`unknown_class`, ...).
        reason: String,
    }
);

ros_struct!(
    /// `stork_msgs/SaveModels` request (empty; one placeholder byte on the wire).
    SaveModelsRequest as "stork_msgs/SaveModels_Request" {
        /// Placeholder for the empty request.
        structure_needs_at_least_one_member: u8,
    }
);

ros_struct!(
    /// `stork_msgs/SaveModels` response.
    SaveModelsResponse as "stork_msgs/SaveModels_Response" {
        /// Success.
        success: bool,
        /// Message.
        message: String,
        /// Model directory.
        path: String,
    }
);

/// The fields a `.msg` file (or one part of a `.srv` file) declares: `(name, type)` in order,
/// constants and comments left out; package-less message types get `default_package/`.
pub fn parse_msg_fields(text: &str, default_package: &str) -> Vec<(String, String)> {
    text.lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty() && !l.contains('='))
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            let (ty, name) = (it.next()?, it.next()?);
            let base = ty.trim_end_matches("[]");
            let primitive = matches!(
                base,
                "bool" | "byte" | "char" | "string" | "float32" | "float64"
            ) || base.starts_with("int")
                || base.starts_with("uint");
            let ty = if primitive || ty.contains('/') {
                ty.to_string()
            } else {
                format!("{default_package}/{ty}")
            };
            Some((name.to_string(), ty))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check<T: RosFields>(text: &str) {
        let declared = parse_msg_fields(text, "stork_msgs");
        let ours: Vec<(String, String)> = T::ros_fields()
            .into_iter()
            .map(|(n, t)| (n.to_string(), t))
            .collect();
        if declared.is_empty() {
            // An empty part: the mirror holds only the placeholder byte.
            assert_eq!(
                ours,
                [("structure_needs_at_least_one_member".into(), "uint8".into())]
            );
        } else {
            assert_eq!(ours, declared);
        }
    }

    fn parts(srv: &str) -> (&str, &str) {
        srv.split_once("\n---\n")
            .or_else(|| srv.strip_prefix("---\n").map(|r| ("", r)))
            .expect("a .srv file has a --- line")
    }

    #[test]
    fn mirrors_match_the_interface_files_field_by_field() {
        check::<TactileState>(include_str!("../../msg/msg/TactileState.msg"));
        check::<GraspEvent>(include_str!("../../msg/msg/GraspEvent.msg"));
        check::<ClassPosterior>(include_str!("../../msg/msg/ClassPosterior.msg"));
        check::<GraspDecision>(include_str!("../../msg/msg/GraspDecision.msg"));
        check::<LabelRequest>(include_str!("../../msg/msg/LabelRequest.msg"));
        let (req, res) = parts(include_str!("../../msg/srv/LabelFeedback.srv"));
        check::<LabelFeedbackRequest>(req);
        check::<LabelFeedbackResponse>(res);
        let (req, res) = parts(include_str!("../../msg/srv/ListClasses.srv"));
        check::<ListClassesRequest>(req);
        check::<ListClassesResponse>(res);
        let (req, res) = parts(include_str!("../../msg/srv/ForgetClass.srv"));
        check::<ForgetClassRequest>(req);
        check::<ForgetClassResponse>(res);
        let (req, res) = parts(include_str!("../../msg/srv/SaveModels.srv"));
        check::<SaveModelsRequest>(req);
        check::<SaveModelsResponse>(res);
        let ev = include_str!("../../msg/msg/GraspEvent.msg");
        assert!(ev.contains("uint8 START=0") && ev.contains("uint8 END=1"));
        assert_eq!((GraspEvent::START, GraspEvent::END), (0, 1));
    }

    #[test]
    fn parser_and_time() {
        let f = parse_msg_fields("# c\nHeader header\nuint8 A=1\nfloat64[] x # y\n", "p");
        assert_eq!(
            f,
            [
                ("header".into(), "p/Header".into()),
                ("x".into(), "float64[]".into())
            ]
        );
        assert_eq!(
            Time::from_secs_f64(1.5),
            Time {
                sec: 1,
                nanosec: 500_000_000
            }
        );
        assert_eq!(Time::from_secs_f64(-3.0), Time::default());
        assert_eq!(
            Time {
                sec: 2,
                nanosec: 250_000_000
            }
            .as_secs_f64(),
            2.25
        );
    }
}
