//! The `node:` section: the ROS 2 node's settings as written, the checked ones the DDS side
//! applies ([`NodeConfig`]), and the pipeline's own ([`pipeline::Settings`]).

use super::ConfigError;
use crate::classifier;
use crate::pipeline::{self, AutoGrasp, Handling, StampRules};
use crate::rule::{AtKey, Rule};
use crate::tactile::FeatureSettings;
use serde::{Deserialize, Serialize};

/// QoS of the sensor subscriptions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorQos {
    /// Best effort, keep last (ROS sensor-data QoS).
    BestEffort,
    /// Reliable, keep last.
    Reliable,
}

/// The message type of `/tactile_states`: two names for one layout (`std_msgs/Header header`,
/// `sensor_msgs/ChannelFloat32[] sensors`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum TactileType {
    /// This package's own `stork_msgs/msg/TactileState`.
    #[default]
    #[serde(rename = "stork_msgs/msg/TactileState")]
    Stork,
    /// The tactile_toolbox convention, `tactile_msgs/msg/TactileState`.
    #[serde(rename = "tactile_msgs/msg/TactileState")]
    TactileMsgs,
}

impl TactileType {
    /// The interface package that names the type.
    pub fn package(self) -> &'static str {
        match self {
            Self::Stork => "stork_msgs",
            Self::TactileMsgs => "tactile_msgs",
        }
    }
}

/// `node:` section: the ROS 2 node's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawNode {
    /// Node namespace ("" or "/" for the root).
    pub namespace: String,
    /// Largest time between a tactile message and the joint state paired with it, seconds.
    pub sync_tolerance: f64,
    /// QoS of `/joint_states` and `/tactile_states`.
    pub sensor_qos: SensorQos,
    /// Message type of `/tactile_states`.
    pub tactile_type: TactileType,
    /// Model directory ("" = `$XDG_DATA_HOME/stork/models`, else `~/.local/share/stork/models`).
    pub model_dir: String,
    /// Finished grasps kept for a later label.
    pub finished_grasps_kept: usize,
    /// Period of `/diagnostics`, seconds.
    pub diagnostics_period: f64,
    /// Seconds without any sensor message after which `/diagnostics` reports ERROR.
    pub sensor_timeout: f64,
    /// Seconds a sensor or event stamp may be ahead of the node's clock.
    pub future_stamp_tolerance: f64,
    /// Messages in order behind a topic's last stamp that move it to their time base.
    pub stamp_reanchor_after: u32,
    /// Automatic grasp boundaries.
    pub auto_grasp: AutoGrasp,
    /// A managed (lifecycle) node: it starts unconfigured and follows `change_state`.
    pub lifecycle: bool,
    /// Frame of the text marker on `stork/markers`.
    pub marker_frame: String,
}

impl Default for RawNode {
    fn default() -> Self {
        Self {
            namespace: String::new(),
            sync_tolerance: 0.05,
            sensor_qos: SensorQos::BestEffort,
            tactile_type: TactileType::Stork,
            model_dir: String::new(),
            finished_grasps_kept: 16,
            diagnostics_period: 1.0,
            sensor_timeout: 5.0,
            future_stamp_tolerance: 1.0,
            stamp_reanchor_after: 3,
            auto_grasp: AutoGrasp::default(),
            lifecycle: false,
            marker_frame: "base_link".to_string(),
        }
    }
}

/// Checked node settings, those the DDS side applies (the pipeline's own are in
/// [`pipeline::Settings`]).
#[derive(Clone, Debug, PartialEq)]
pub struct NodeConfig {
    namespace: String,
    sensor_qos: SensorQos,
    tactile_type: TactileType,
    model_dir: String,
    diagnostics_period: f64,
    lifecycle: bool,
    marker_frame: String,
    sensor_timeout: f64,
}

impl NodeConfig {
    /// Namespace, "" for the root.
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// QoS of `/joint_states` and `/tactile_states`.
    pub fn sensor_qos(&self) -> SensorQos {
        self.sensor_qos
    }

    /// Message type of `/tactile_states`.
    pub fn tactile_type(&self) -> TactileType {
        self.tactile_type
    }

    /// Model directory as configured ("" = the default data directory).
    pub fn model_dir(&self) -> &str {
        &self.model_dir
    }

    /// Period of `/diagnostics`, seconds.
    pub fn diagnostics_period(&self) -> f64 {
        self.diagnostics_period
    }

    /// Whether the node is a managed (lifecycle) node.
    pub fn lifecycle(&self) -> bool {
        self.lifecycle
    }

    /// Frame of the text marker.
    pub fn marker_frame(&self) -> &str {
        &self.marker_frame
    }

    /// Seconds without a sensor message (joint or tactile state) after which `/diagnostics`
    /// reports ERROR, counted from the node's start until the first one.
    pub fn sensor_timeout(&self) -> f64 {
        self.sensor_timeout
    }
}

impl RawNode {
    /// The checked node settings, and the pipeline's settings with `features` and
    /// `classifier`.
    pub(super) fn validate(
        &self,
        features: FeatureSettings,
        classifier: classifier::ClassifierSettings,
    ) -> Result<(NodeConfig, pipeline::Settings), ConfigError> {
        let n = self;
        let at_node = |e| ConfigError::section("node", e);
        let stamp_rules =
            StampRules::new(n.future_stamp_tolerance, n.stamp_reanchor_after).map_err(at_node)?;
        let handling = Handling {
            sync_tolerance: n.sync_tolerance,
            finished_grasps_kept: n.finished_grasps_kept,
            stamp_rules,
            auto_grasp: n.auto_grasp,
        };
        let settings = pipeline::Settings::new(features, classifier, handling).map_err(at_node)?;
        Rule::within(n.diagnostics_period, 0.001, false, 86_400.0, " s")
            .at("diagnostics_period")
            .map_err(at_node)?;
        Rule::positive(n.sensor_timeout)
            .at("sensor_timeout")
            .map_err(at_node)?;
        if !(n.namespace.is_empty() || n.namespace.starts_with('/')) {
            return Err(ConfigError::invalid(
                "node.namespace",
                Rule::Namespace(n.namespace.clone()),
            ));
        }
        let frame = &n.marker_frame;
        if frame.trim().is_empty() || frame.starts_with('/') || frame.contains(char::is_whitespace)
        {
            return Err(ConfigError::invalid(
                "node.marker_frame",
                Rule::FrameId(frame.clone()),
            ));
        }
        let node = NodeConfig {
            namespace: n.namespace.clone(),
            sensor_qos: n.sensor_qos,
            tactile_type: n.tactile_type,
            model_dir: n.model_dir.clone(),
            diagnostics_period: n.diagnostics_period,
            lifecycle: n.lifecycle,
            marker_frame: n.marker_frame.clone(),
            sensor_timeout: n.sensor_timeout,
        };
        Ok((node, settings))
    }
}
