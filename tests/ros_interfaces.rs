//! The Rust mirrors of `stork_msgs` against the Python classes that a real rosidl/colcon build
//! of `msg/` generates (`launch_scripts/setup_ros_env.sh`; scripts/test.sh runs it first). No DDS
//! participant is opened.

use serde_json::{json, Map, Value};
use std::process::Command;
use stork::interface::action::{
    CancelGoalRequest, ClassifyGraspFeedback, ClassifyGraspGoal, ClassifyGraspResult, GoalInfo,
    Uuid,
};
use stork::interface::fleet::{FleetRecord, FleetSummary};
use stork::interface::lifecycle::*;
use stork::interface::markers::*;
use stork::interface::msg::*;

fn entry<T: RosType + RosFields>(map: &mut Map<String, Value>) {
    let fields: Vec<Value> = T::ros_fields()
        .into_iter()
        .map(|(n, t)| json!([n, t]))
        .collect();
    map.insert(T::ros_name(), Value::Array(fields));
}

#[test]
fn mirrors_match_the_generated_python_classes() {
    let root = env!("CARGO_MANIFEST_DIR");
    let venv = std::env::var("STORK_ROS_VENV").unwrap_or_else(|_| format!("{root}/.venv-ros"));
    let build = std::env::var("STORK_ROS_BUILD").unwrap_or_else(|_| format!("{root}/target/ros"));
    let setup = format!("{build}/install/setup.bash");
    assert!(
        std::path::Path::new(&setup).exists(),
        "{setup} is missing: run `bash launch_scripts/setup_ros_env.sh` (scripts/test.sh does)"
    );
    let mut map = Map::new();
    entry::<TactileState>(&mut map);
    entry::<GraspEvent>(&mut map);
    entry::<ClassPosterior>(&mut map);
    entry::<GraspDecision>(&mut map);
    entry::<LabelRequest>(&mut map);
    entry::<FleetRecord>(&mut map);
    entry::<FleetSummary>(&mut map);
    entry::<LabelFeedbackRequest>(&mut map);
    entry::<LabelFeedbackResponse>(&mut map);
    entry::<ListClassesRequest>(&mut map);
    entry::<ListClassesResponse>(&mut map);
    entry::<ForgetClassRequest>(&mut map);
    entry::<ForgetClassResponse>(&mut map);
    entry::<SaveModelsRequest>(&mut map);
    entry::<SaveModelsResponse>(&mut map);
    entry::<JointState>(&mut map);
    entry::<DiagnosticArray>(&mut map);
    entry::<DiagnosticStatus>(&mut map);
    entry::<KeyValue>(&mut map);
    entry::<ChannelFloat32>(&mut map);
    entry::<Header>(&mut map);
    entry::<Time>(&mut map);
    entry::<StringMsg>(&mut map);
    entry::<Clock>(&mut map);
    entry::<ClassifyGraspGoal>(&mut map);
    entry::<ClassifyGraspResult>(&mut map);
    entry::<ClassifyGraspFeedback>(&mut map);
    entry::<Uuid>(&mut map);
    entry::<GoalInfo>(&mut map);
    entry::<CancelGoalRequest>(&mut map);
    entry::<State>(&mut map);
    entry::<Transition>(&mut map);
    entry::<TransitionDescription>(&mut map);
    entry::<TransitionEvent>(&mut map);
    entry::<ChangeStateRequest>(&mut map);
    entry::<ChangeStateResponse>(&mut map);
    entry::<GetStateRequest>(&mut map);
    entry::<GetStateResponse>(&mut map);
    entry::<GetAvailableStatesRequest>(&mut map);
    entry::<GetAvailableStatesResponse>(&mut map);
    entry::<GetAvailableTransitionsRequest>(&mut map);
    entry::<GetAvailableTransitionsResponse>(&mut map);
    entry::<Marker>(&mut map);
    entry::<MarkerArray>(&mut map);
    entry::<Pose>(&mut map);
    entry::<Point>(&mut map);
    entry::<Quaternion>(&mut map);
    entry::<Vector3>(&mut map);
    entry::<ColorRgba>(&mut map);
    entry::<Duration>(&mut map);
    entry::<CompressedImage>(&mut map);
    entry::<UvCoordinate>(&mut map);
    entry::<MeshFile>(&mut map);
    let checked = map.len();
    let input = tmp_file(&Value::Object(map).to_string());
    let script = format!(
        "set +u; source '{venv}/bin/activate'; source '{setup}'; set -u; \
         python '{root}/launch_scripts/check_interfaces.py' < '{}'",
        input.display()
    );
    let out = Command::new("bash").args(["-c", &script]).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        stdout.lines().filter(|l| l.starts_with("ok ")).count(),
        checked,
        "{stdout}"
    );
}

fn tmp_file(text: &str) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!("stork-interfaces-{}.json", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}
