//! Mirrors of the fleet's messages (`stork_msgs/FleetRecord`, `stork_msgs/FleetSummary`) and
//! the names of the fleet's topics, which are absolute (`/stork_fleet/<fleet.name>/...`)
//! rather than under the node's namespace.

use super::{Qos, Topic};

ros_struct!(
    /// `stork_msgs/FleetRecord`: one teaching or tombstone of the fleet.
    FleetRecord as "stork_msgs/FleetRecord" {
        /// Version-4 UUID, 8-4-4-4-12 hexadecimal.
        id: String,
        /// The node that made it.
        origin: String,
        /// The origin's grasp id (0 for a tombstone).
        origin_grasp: u64,
        /// Hybrid logical clock: nanoseconds since the epoch.
        stamp_ns: u64,
        /// Hybrid logical clock: counter.
        stamp_counter: u32,
        /// The hand profile's name.
        hand_profile: String,
        /// The hand profile's layout as expert files record it.
        hand_layout: Vec<u8>,
        /// [`FleetRecord::TEACH`] or [`FleetRecord::FORGET`].
        kind: u8,
        /// The class.
        label: String,
        /// Values per observation.
        observation_size: u32,
        /// The grasp's observations, row after row.
        observations: Vec<f64>,
        /// Steps scored by the origin's filter.
        scored_steps: u32,
        /// The classes the origin scored the grasp with.
        score_classes: Vec<String>,
        /// Their mean per-step log-likelihoods.
        score_mean_log_likelihoods: Vec<f64>,
        /// Their squared one-step errors, `observation_size` per class.
        score_squared_errors: Vec<f64>,
        /// Checkpoints per class.
        score_checkpoint_counts: Vec<u32>,
        /// Their cumulative log-likelihoods at the checkpoints, one class after another.
        score_checkpoints: Vec<f64>,
        /// Per class: its scores are bounds, its squared errors (zeros) not known.
        score_bounded: Vec<bool>,
    }
);

impl FleetRecord {
    /// A teaching.
    pub const TEACH: u8 = 0;
    /// A tombstone.
    pub const FORGET: u8 = 1;
}

ros_struct!(
    /// `stork_msgs/FleetSummary`: what one node holds, per origin.
    FleetSummary as "stork_msgs/FleetSummary" {
        /// The node summarising.
        origin: String,
        /// Origins of the records held.
        origins: Vec<String>,
        /// Records held of each.
        counts: Vec<u32>,
        /// The latest stamp of each: nanoseconds.
        latest_stamp_ns: Vec<u64>,
        /// The latest stamp of each: counter.
        latest_stamp_counter: Vec<u32>,
    }
);

/// The fleet's records, under `/stork_fleet/<fleet.name>`.
pub const RECORDS: Topic<FleetRecord> = Topic::new("records", Qos::Durable);
/// The fleet's summaries, under `/stork_fleet/<fleet.name>`.
pub const SUMMARIES: Topic<FleetSummary> = Topic::new("summaries", Qos::Reliable);

/// The namespace of a fleet's topics: `/stork_fleet/<name>`.
pub fn namespace(fleet_name: &str) -> String {
    format!("/stork_fleet/{fleet_name}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::interface::msg::{parse_msg_fields, RosFields};

    #[test]
    fn mirrors_match_the_interface_files() {
        for (ours, text) in [
            (
                FleetRecord::ros_fields(),
                include_str!("../../msg/msg/FleetRecord.msg"),
            ),
            (
                FleetSummary::ros_fields(),
                include_str!("../../msg/msg/FleetSummary.msg"),
            ),
        ] {
            let ours: Vec<(String, String)> =
                ours.into_iter().map(|(n, t)| (n.to_string(), t)).collect();
            assert_eq!(ours, parse_msg_fields(text, "stork_msgs"));
        }
        let text = include_str!("../../msg/msg/FleetRecord.msg");
        assert!(text.contains("uint8 TEACH=0") && text.contains("uint8 FORGET=1"));
    }
}
