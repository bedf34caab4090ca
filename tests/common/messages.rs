//! Messages of the node's topics, as a robot's drivers send them.

use stork::interface::msg::*;
use stork::tactile::{ICUB_FINGERS as FINGER_NAMES, ICUB_JOINTS as ICUB_RIGHT_HAND_JOINTS};

/// A header stamped `t` seconds.
pub fn header(t: f64) -> Header {
    Header {
        stamp: Time::from_secs_f64(t),
        frame_id: "r_hand".into(),
    }
}

/// A joint state with the hand's joints in reverse order plus one the node must ignore.
pub fn joint_state(t: f64, encoders: &[f64]) -> JointState {
    let mut name: Vec<String> = ICUB_RIGHT_HAND_JOINTS
        .iter()
        .rev()
        .map(|s| s.to_string())
        .collect();
    let mut position: Vec<f64> = encoders.iter().rev().copied().collect();
    name.insert(0, "torso_yaw".into());
    position.insert(0, 12.5);
    JointState {
        header: header(t),
        name,
        position,
        ..Default::default()
    }
}

/// A tactile message of the configured fingertips.
pub fn tactile(t: f64, taxels: &[Vec<f64>]) -> TactileState {
    TactileState {
        header: header(t),
        sensors: FINGER_NAMES
            .iter()
            .zip(taxels)
            .map(|(n, v)| ChannelFloat32 {
                name: n.to_string(),
                values: v.iter().map(|&x| x as f32).collect(),
            })
            .collect(),
    }
}

/// A grasp event.
pub fn event(t: f64, event: u8, grasp_id: u64) -> GraspEvent {
    GraspEvent {
        header: header(t),
        event,
        grasp_id,
    }
}
