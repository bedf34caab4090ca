//! The configuration file (`config/stork.yaml`), in two stages: [`RawConfig`] mirrors the YAML
//! (every key optional, defaults as the shipped file), [`Config`] is the checked form the rest of
//! the code trusts. Errors name the key and the rule, or the YAML line and column.

use crate::classifier::{DecisionConfig, DecisionParams};
use crate::gp::{Precision, StorkConfig, StorkParams};
use crate::pipeline::StampRules;
use crate::tactile::{
    FeatureExtractor, HandProfile, Normalisation, Patch, TaxelConvention, ICUB_FINGERS,
    ICUB_JOINTS, ICUB_PROFILE, ICUB_TAXELS,
};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A configuration that cannot be used.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The text is not YAML of the expected shape (unknown key, wrong type, syntax).
    #[error("configuration is not valid YAML for stork: {0}")]
    Yaml(String),
    /// A value breaks a rule.
    #[error("configuration key {key}: {rule}")]
    Invalid {
        /// Dotted key, e.g. `expert.rho`.
        key: String,
        /// The rule and the value found.
        rule: String,
    },
}

fn invalid(key: &str, rule: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key: key.to_string(),
        rule: rule.into(),
    }
}

/// How raw taxels map to pressure, as written in YAML.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RawTaxelConvention {
    /// pressure = `taxel_full_scale` - raw (the iCub dataset and the shipped bags).
    Inverted,
    /// pressure = raw (a compensated skin: 0 = no pressure).
    Compensated,
}

/// `hand:` section: the hand's joints and tactile patches, in observation order. The lists are
/// parallel (one entry per patch) so that each is one ROS parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawHand {
    /// Profile name, recorded in every saved model.
    pub name: String,
    /// Joints taken by name from `/joint_states`, any number (zero allowed).
    pub joints: Vec<String>,
    /// Patches by name in `TactileState.sensors[].name` (fingertips, palm, pads).
    pub patches: Vec<String>,
    /// Taxels of each patch: one value for every patch, or one per patch.
    pub taxels: Vec<u32>,
    /// Raw-taxel convention of each patch: empty for `features.taxel_convention` everywhere,
    /// one value for every patch, or one per patch.
    pub conventions: Vec<RawTaxelConvention>,
}

impl Default for RawHand {
    /// The iCub right hand.
    fn default() -> Self {
        Self {
            name: ICUB_PROFILE.to_string(),
            joints: ICUB_JOINTS.map(String::from).to_vec(),
            patches: ICUB_FINGERS.map(String::from).to_vec(),
            taxels: vec![ICUB_TAXELS as u32],
            conventions: Vec::new(),
        }
    }
}

/// One value for every patch, or one per patch, as one per patch.
fn per_patch<T: Clone>(key: &str, values: &[T], patches: usize) -> Result<Vec<T>, ConfigError> {
    match values.len() {
        1 => Ok(vec![values[0].clone(); patches]),
        n if n == patches => Ok(values.to_vec()),
        n => Err(invalid(
            key,
            format!("needs 1 value (every patch) or one per patch ({patches}), got {n}"),
        )),
    }
}

impl RawHand {
    /// The checked profile; patches without a convention of their own take `default`, and
    /// inverted ones `full_scale`.
    fn validate(
        &self,
        default: TaxelConvention,
        full_scale: f64,
    ) -> Result<HandProfile, ConfigError> {
        use crate::tactile::ProfileError;
        let n = self.patches.len();
        let taxels = per_patch("hand.taxels", &self.taxels, n)?;
        let conventions = match self.conventions.as_slice() {
            [] => vec![default; n],
            given => per_patch("hand.conventions", given, n)?
                .into_iter()
                .map(|c| match c {
                    RawTaxelConvention::Compensated => TaxelConvention::Compensated,
                    RawTaxelConvention::Inverted => TaxelConvention::Inverted { full_scale },
                })
                .collect(),
        };
        let patches = self
            .patches
            .iter()
            .zip(taxels)
            .zip(conventions)
            .map(|((name, taxels), convention)| Patch {
                name: name.clone(),
                taxels: taxels as usize,
                convention,
            })
            .collect();
        HandProfile::new(&self.name, self.joints.clone(), patches).map_err(|e| {
            let key = match &e {
                ProfileError::NoName => "hand.name",
                ProfileError::Empty => "hand",
                ProfileError::Names { list: "joint", .. } => "hand.joints",
                ProfileError::Names { .. } => "hand.patches",
                ProfileError::NoTaxels(_) => "hand.taxels",
            };
            invalid(key, e.to_string())
        })
    }
}

/// `features:` section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawFeatures {
    /// `inverted` or `compensated`.
    pub taxel_convention: RawTaxelConvention,
    /// Reading of no pressure for the inverted convention.
    pub taxel_full_scale: f64,
    /// Observations relative to the grasp's first one.
    pub differenced: bool,
    /// Optional fixed-range normalisation.
    pub normalisation: Option<Normalisation>,
}

impl Default for RawFeatures {
    fn default() -> Self {
        Self {
            taxel_convention: RawTaxelConvention::Inverted,
            taxel_full_scale: 255.0,
            differenced: false,
            normalisation: None,
        }
    }
}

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

/// `node.auto_grasp:` grasp boundaries from the sensors instead of `/stork/grasp_event`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutoGrasp {
    /// Detect grasps automatically.
    pub enabled: bool,
    /// A grasp starts when the highest taxel pressure reaches this.
    pub contact_threshold: f64,
    /// It ends when the highest pressure falls below this (contact lost)...
    pub release_threshold: f64,
    /// ...or when no encoder has moved more than `still_tolerance` degrees for this long, s.
    pub still_time: f64,
    /// Encoder movement below this counts as still, degrees.
    pub still_tolerance: f64,
}

impl Default for AutoGrasp {
    fn default() -> Self {
        Self {
            enabled: false,
            contact_threshold: 20.0,
            release_threshold: 15.0,
            still_time: 0.5,
            still_tolerance: 0.5,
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
    /// Seconds a sensor or event stamp may be ahead of the node's clock.
    pub future_stamp_tolerance: f64,
    /// Messages in order behind a topic's last stamp that move it to their time base.
    pub stamp_reanchor_after: u32,
    /// Automatic grasp boundaries.
    pub auto_grasp: AutoGrasp,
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
            future_stamp_tolerance: 1.0,
            stamp_reanchor_after: 3,
            auto_grasp: AutoGrasp::default(),
        }
    }
}

/// The whole file as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawConfig {
    /// The hand: joints and tactile patches.
    pub hand: RawHand,
    /// Observation features.
    pub features: RawFeatures,
    /// Expert settings: STORK-GP's hyper-parameters and the precision its predictions read.
    pub expert: RawExpert,
    /// Decisions and novelty.
    pub decision: DecisionParams,
    /// The ROS 2 node.
    pub node: RawNode,
}

impl Default for RawConfig {
    /// The shipped configuration: the iCub right hand, the expert dimensions left to the hand.
    fn default() -> Self {
        Self {
            hand: RawHand::default(),
            features: RawFeatures::default(),
            expert: RawExpert {
                params: StorkParams {
                    input_dim: 0,
                    output_dim: 0,
                    ..StorkParams::default()
                },
                prediction_precision: default_prediction_precision(),
            },
            decision: DecisionParams::default(),
            node: RawNode::default(),
        }
    }
}

/// The `expert` section as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawExpert {
    /// STORK-GP's own hyper-parameters, as [`StorkParams`] checks them. The dimensions are the
    /// observation's: left out (0), they are set from the hand.
    #[serde(flatten)]
    pub params: StorkParams,
    /// The precision of the copy of each expert's model that its predictions read (`f64` or
    /// `f32`, the default); training and the saved models are in double precision either way.
    #[serde(default = "default_prediction_precision")]
    pub prediction_precision: Precision,
}

/// Single precision: on every shuffle and replay of the shipped data it changes no decision
/// (docs/benchmarks.md), and it reads half the bytes.
fn default_prediction_precision() -> Precision {
    Precision::F32
}

/// Checked feature settings.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureConfig {
    /// The hand profile, each patch with its raw-taxel convention.
    pub hand: HandProfile,
    /// Optional normalisation.
    pub normalisation: Option<Normalisation>,
    /// Differenced mode.
    pub differenced: bool,
}

impl FeatureConfig {
    /// A feature extractor with these settings.
    pub fn extractor(&self) -> FeatureExtractor {
        FeatureExtractor::new(self.hand.clone(), self.normalisation, self.differenced)
    }
}

/// Checked node settings.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeConfig {
    /// Namespace, "" for the root.
    pub namespace: String,
    /// Pairing tolerance, seconds.
    pub sync_tolerance: f64,
    /// Sensor QoS.
    pub sensor_qos: SensorQos,
    /// Message type of `/tactile_states`.
    pub tactile_type: TactileType,
    /// Model directory as configured ("" = the default data directory).
    pub model_dir: String,
    /// Finished grasps kept for a label.
    pub finished_grasps_kept: usize,
    /// Diagnostics period, seconds.
    pub diagnostics_period: f64,
    /// Stamp rules.
    pub stamp_rules: StampRules,
    /// Automatic grasp boundaries.
    pub auto_grasp: AutoGrasp,
}

/// The checked configuration.
#[derive(Clone, Debug)]
pub struct Config {
    /// Feature settings.
    pub features: FeatureConfig,
    /// New experts' configuration.
    pub expert: StorkConfig,
    /// The precision of the copy of each expert's model that its predictions read.
    pub prediction_precision: Precision,
    /// Decisions and novelty.
    pub decision: DecisionConfig,
    /// The ROS 2 node.
    pub node: NodeConfig,
}

impl RawConfig {
    /// Parses YAML text (an empty document gives the defaults).
    pub fn from_yaml(text: &str) -> Result<Self, ConfigError> {
        if text.trim().is_empty() {
            return Ok(Self::default());
        }
        serde_saphyr::from_str(text).map_err(|e| ConfigError::Yaml(e.to_string()))
    }

    /// Checks every value, giving the configuration the rest of the code trusts.
    pub fn validate(&self) -> Result<Config, ConfigError> {
        let f = &self.features;
        if !f.taxel_full_scale.is_finite() {
            return Err(invalid(
                "features.taxel_full_scale",
                format!("must be finite, got {}", f.taxel_full_scale),
            ));
        }
        let convention = match f.taxel_convention {
            RawTaxelConvention::Compensated => TaxelConvention::Compensated,
            RawTaxelConvention::Inverted => TaxelConvention::Inverted {
                full_scale: f.taxel_full_scale,
            },
        };
        if let Some(n) = &f.normalisation {
            for (key, [lo, hi]) in [
                ("features.normalisation.encoder_range", n.encoder_range),
                ("features.normalisation.pressure_range", n.pressure_range),
            ] {
                if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                    return Err(invalid(
                        key,
                        format!("must be [lo, hi] with finite lo < hi, got [{lo}, {hi}]"),
                    ));
                }
            }
        }
        let hand = self.hand.validate(convention, f.taxel_full_scale)?;
        let obs_dim = hand.obs_dim();
        let mut e = self.expert.params.clone();
        for (key, dim) in [
            ("expert.input_dim", &mut e.input_dim),
            ("expert.output_dim", &mut e.output_dim),
        ] {
            match *dim {
                0 => *dim = obs_dim,
                d if d == obs_dim => {}
                d => {
                    return Err(invalid(
                        key,
                        format!(
                            "must be {obs_dim}, the size of an observation of hand {} (or left \
                             out), got {d}",
                            hand.name()
                        ),
                    ))
                }
            }
        }
        let expert = e
            .validate()
            .map_err(|err| invalid(&format!("expert.{}", err.field()), err.to_string()))?;
        let decision = self
            .decision
            .validate()
            .map_err(|e| invalid(&format!("decision.{}", e.key), e.rule))?;
        let n = &self.node;
        let node = NodeConfig {
            namespace: n.namespace.clone(),
            sync_tolerance: n.sync_tolerance,
            sensor_qos: n.sensor_qos,
            tactile_type: n.tactile_type,
            model_dir: n.model_dir.clone(),
            finished_grasps_kept: n.finished_grasps_kept,
            diagnostics_period: n.diagnostics_period,
            stamp_rules: StampRules {
                future_tolerance: n.future_stamp_tolerance,
                reanchor_after: n.stamp_reanchor_after,
            },
            auto_grasp: n.auto_grasp,
        };
        if !(n.future_stamp_tolerance.is_finite() && n.future_stamp_tolerance > 0.0) {
            return Err(invalid(
                "node.future_stamp_tolerance",
                format!(
                    "must be positive and finite, got {}",
                    n.future_stamp_tolerance
                ),
            ));
        }
        if !(1..=10_000).contains(&n.stamp_reanchor_after) {
            return Err(invalid(
                "node.stamp_reanchor_after",
                format!(
                    "must be between 1 and 10000 messages, got {}",
                    n.stamp_reanchor_after
                ),
            ));
        }
        let a = &n.auto_grasp;
        for (key, v) in [
            ("node.auto_grasp.contact_threshold", a.contact_threshold),
            ("node.auto_grasp.release_threshold", a.release_threshold),
            ("node.auto_grasp.still_time", a.still_time),
            ("node.auto_grasp.still_tolerance", a.still_tolerance),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(invalid(
                    key,
                    format!("must be finite and non-negative, got {v}"),
                ));
            }
        }
        if a.release_threshold > a.contact_threshold {
            return Err(invalid(
                "node.auto_grasp.release_threshold",
                format!(
                    "must not exceed contact_threshold ({}), got {}",
                    a.contact_threshold, a.release_threshold
                ),
            ));
        }
        if !(n.sync_tolerance.is_finite() && n.sync_tolerance >= 0.0) {
            return Err(invalid(
                "node.sync_tolerance",
                format!("must be finite and non-negative, got {}", n.sync_tolerance),
            ));
        }
        if n.finished_grasps_kept == 0 {
            return Err(invalid(
                "node.finished_grasps_kept",
                "must be at least 1, got 0",
            ));
        }
        if !(0.001..=86_400.0).contains(&n.diagnostics_period) {
            return Err(invalid(
                "node.diagnostics_period",
                format!(
                    "must be between 0.001 and 86400 s, got {}",
                    n.diagnostics_period
                ),
            ));
        }
        if !(n.namespace.is_empty() || n.namespace.starts_with('/')) {
            return Err(invalid(
                "node.namespace",
                format!("must be empty or start with '/', got {:?}", n.namespace),
            ));
        }
        Ok(Config {
            node,
            features: FeatureConfig {
                hand,
                normalisation: f.normalisation,
                differenced: f.differenced,
            },
            expert,
            prediction_precision: self.expert.prediction_precision,
            decision,
        })
    }
}

impl Config {
    /// Parses and checks YAML text.
    pub fn from_yaml(text: &str) -> Result<Self, ConfigError> {
        RawConfig::from_yaml(text)?.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tactile_type_is_one_of_two_names() {
        assert_eq!(
            Config::from_yaml("").unwrap().node.tactile_type,
            TactileType::Stork
        );
        let c = Config::from_yaml("node: {tactile_type: tactile_msgs/msg/TactileState}").unwrap();
        assert_eq!(c.node.tactile_type, TactileType::TactileMsgs);
        assert_eq!(c.node.tactile_type.package(), "tactile_msgs");
        let e = Config::from_yaml("node: {tactile_type: tactile_msgs/TactileState}")
            .unwrap_err()
            .to_string();
        assert!(e.contains("tactile_msgs/msg/TactileState"), "{e}");
    }

    #[test]
    fn empty_text_gives_the_paper_defaults() {
        let c = Config::from_yaml("").unwrap();
        assert_eq!(c.expert.capacity(), 500);
        assert_eq!(c.expert.length_scales(), &[100.0; 34][..]);
        assert_eq!(c.features.hand, HandProfile::icub(TaxelConvention::DATASET));
        assert_eq!(c.decision.params().confidence_threshold, 0.99);
        let shipped = include_str!("../config/stork.yaml");
        assert_eq!(RawConfig::from_yaml(shipped).unwrap(), RawConfig::default());
    }

    #[test]
    fn errors_name_the_key() {
        let e = Config::from_yaml("expert:\n  rho: -1\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("configuration key expert.rho:"), "{e}");
        let e = Config::from_yaml("decision:\n  confidence_threshold: 1.5\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("decision.confidence_threshold: must be in (0, 1], got 1.5"),
            "{e}"
        );
        let e = Config::from_yaml("decision: {calibration_prior_steps: -1}")
            .unwrap_err()
            .to_string();
        assert!(e.contains("decision.calibration_prior_steps"), "{e}");
        let e = Config::from_yaml("hand: {joints: [a, b, a]}")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("hand.joints: joint \"a\" is listed twice"),
            "{e}"
        );
        let e = Config::from_yaml("hand: {patches: [a, b, c, d, a]}")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("hand.patches: patch \"a\" is listed twice"),
            "{e}"
        );
        let e = Config::from_yaml("hand: {taxels: [12, 12]}")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("hand.taxels: needs 1 value (every patch) or one per patch (5), got 2"),
            "{e}"
        );
        let e = Config::from_yaml("expert: {input_dim: 21}")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(
                "expert.input_dim: must be 34, the size of an observation of hand \
                        icub_right_hand (or left out), got 21"
            ),
            "{e}"
        );
        let e = Config::from_yaml("expert:\n  length_scales: [1, 2]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("expert.length_scales"), "{e}");
        let e = Config::from_yaml(
            "features:\n  normalisation: {encoder_range: [1, 0], pressure_range: [0, 255]}\n",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("features.normalisation.encoder_range"), "{e}");
    }

    #[test]
    fn a_hand_profile_sets_the_observation() {
        let c = Config::from_yaml(
            "hand:\n  name: gripper\n  joints: []\n  patches: [left, right, palm]\n  \
             taxels: [4, 4, 1]\n  conventions: [inverted, inverted, compensated]\n\
             features: {taxel_full_scale: 4095}\n",
        )
        .unwrap();
        let h = &c.features.hand;
        assert_eq!((h.name(), h.obs_dim()), ("gripper", 15));
        assert_eq!(c.expert.input_dim(), 15);
        assert_eq!(c.expert.output_dim(), 15);
        let conv: Vec<_> = h.patches().iter().map(|p| p.convention).collect();
        let inv = TaxelConvention::Inverted { full_scale: 4095.0 };
        assert_eq!(conv, [inv, inv, TaxelConvention::Compensated]);
        assert_eq!(h.patches()[2].taxels, 1);
        let e = Config::from_yaml("hand: {joints: [], patches: []}")
            .unwrap_err()
            .to_string();
        assert!(e.contains("at least one joint or one patch"), "{e}");
        let e = Config::from_yaml("hand: {taxels: [0]}")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("hand.taxels: patch \"thumb\" has 0 taxels"),
            "{e}"
        );
    }

    #[test]
    fn sizes_that_cannot_be_allocated_are_refused() {
        // Reproducers of the config_yaml fuzz target (fuzz/corpus/config_yaml/regression_*):
        // sizes that simple range checks pass but that cannot be allocated when the classifier
        // or an expert is built.
        for (yaml, key, value) in [
            (
                "expert: {capacity: 100000000}",
                "expert.capacity",
                "capacity 100000000",
            ),
            (
                "expert: {capacity: 30000}",
                "expert.capacity",
                "capacity 30000",
            ),
            (
                "expert: {tau: 1000000000000000000}",
                "expert.tau",
                "tau 1000000000000000000",
            ),
            (
                "decision: {max_grasp_steps: 100000000000000}",
                "decision.max_grasp_steps",
                "got 100000000000000",
            ),
        ] {
            let e = Config::from_yaml(yaml).unwrap_err().to_string();
            assert!(e.contains(key) && e.contains(value), "{yaml}: {e}");
        }
        assert!(Config::from_yaml("decision: {max_grasp_steps: 100000}").is_ok());
        assert!(Config::from_yaml("expert: {capacity: 8000}").is_ok());
    }

    #[test]
    fn prediction_precision_is_an_expert_key() {
        for yaml in ["", "expert: {capacity: 50}"] {
            let c = Config::from_yaml(yaml).unwrap();
            assert_eq!(c.prediction_precision, Precision::F32, "{yaml:?}");
        }
        let c = Config::from_yaml("expert: {prediction_precision: f64, capacity: 50}").unwrap();
        assert_eq!(c.prediction_precision, Precision::F64);
        assert_eq!(c.expert.capacity(), 50);
        let e = Config::from_yaml("expert: {prediction_precision: f16}")
            .unwrap_err()
            .to_string();
        assert!(e.contains("f16") && e.contains("f32"), "{e}");
        for typo in ["expert: {prediction_precison: f32}", "expert: {capacty: 5}"] {
            assert!(Config::from_yaml(typo).is_err(), "{typo}");
        }
    }

    #[test]
    fn unknown_keys_and_types_are_refused_with_a_location() {
        let e = Config::from_yaml("expert:\n  tua: 5\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("tua"), "{e}");
        let e = Config::from_yaml("features:\n  differenced: maybe\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") || e.contains("2:"), "{e}");
    }
}
