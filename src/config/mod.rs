//! The configuration file (`config/stork.yaml`), in two stages: [`RawConfig`] mirrors the YAML
//! (every key optional, defaults as the shipped file), [`Config`] is the checked form the rest of
//! the code trusts. Each section checks itself ([`hand`], [`node`], and the owners' own checks:
//! the expert's hyper-parameters, the classifier's decisions, the pipeline's settings); errors
//! name the key and the rule broken, or the YAML line and column.

pub mod fleet;
pub mod hand;
pub mod node;

pub use fleet::{FleetConfig, RawFleet};
pub use hand::{RawFeatures, RawHand, RawTaxelConvention};
pub use node::{NodeConfig, RawNode, SensorQos, TactileType};

use crate::classifier::{self, DecisionConfig, DecisionParams};
use crate::gp::{HyperParamError, Precision, StorkConfig, StorkParams};
use crate::pipeline;
use crate::rule::{Invalid, Rule};
use crate::tactile::{FeatureSettings, ProfileError};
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
        /// Dotted key, e.g. `node.sync_tolerance`.
        key: String,
        /// The rule broken, with the value found.
        rule: Rule,
    },
    /// The hand profile breaks one of its rules.
    #[error("configuration key {key}: {source}")]
    Hand {
        /// Dotted key, e.g. `hand.joints`.
        key: &'static str,
        /// The profile's rule.
        source: ProfileError,
    },
    /// An expert hyper-parameter breaks one of its rules.
    #[error("configuration key {key}: {source}")]
    Expert {
        /// Dotted key, e.g. `expert.rho`.
        key: String,
        /// The hyper-parameter's rule.
        source: HyperParamError,
    },
}

impl ConfigError {
    /// The setting `key` (dotted from the file's top) breaks `rule`.
    fn invalid(key: &str, rule: Rule) -> Self {
        Self::Invalid {
            key: key.to_string(),
            rule,
        }
    }

    /// A setting of the section `section` breaks a rule.
    fn section(section: &str, e: Invalid) -> Self {
        Self::invalid(&format!("{section}.{}", e.key), e.rule)
    }

    /// The dotted key of the setting that breaks a rule (none for a YAML error).
    pub fn key(&self) -> Option<&str> {
        match self {
            Self::Yaml(_) => None,
            Self::Invalid { key, .. } | Self::Expert { key, .. } => Some(key),
            Self::Hand { key, .. } => Some(key),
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
    /// Teaching shared with a fleet.
    pub fleet: RawFleet,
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
            fleet: RawFleet::default(),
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

impl RawExpert {
    /// The checked expert configuration, its dimensions those of an observation of `hand`.
    fn validate(&self, hand: &crate::tactile::HandProfile) -> Result<StorkConfig, ConfigError> {
        let obs_dim = hand.obs_dim();
        let mut e = self.params.clone();
        for (key, dim) in [
            ("expert.input_dim", &mut e.input_dim),
            ("expert.output_dim", &mut e.output_dim),
        ] {
            match *dim {
                0 => *dim = obs_dim,
                d if d == obs_dim => {}
                got => {
                    return Err(ConfigError::invalid(
                        key,
                        Rule::ObservationSize {
                            hand: hand.name().to_string(),
                            size: obs_dim,
                            got,
                        },
                    ))
                }
            }
        }
        e.validate().map_err(|source| ConfigError::Expert {
            key: format!("expert.{}", source.field()),
            source,
        })
    }
}

/// The checked configuration.
#[derive(Clone, Debug)]
pub struct Config {
    pipeline: pipeline::Settings,
    node: NodeConfig,
    fleet: FleetConfig,
}

impl RawConfig {
    /// Parses YAML text (an empty document gives the defaults).
    pub fn from_yaml(text: &str) -> Result<Self, ConfigError> {
        if text.trim().is_empty() {
            return Ok(Self::default());
        }
        serde_saphyr::from_str(text).map_err(|e| ConfigError::Yaml(e.to_string()))
    }

    /// Checks every section, giving the configuration the rest of the code trusts.
    pub fn validate(&self) -> Result<Config, ConfigError> {
        let features = self.features.validate(&self.hand)?;
        let expert = self.expert.validate(features.hand())?;
        let decision = self
            .decision
            .validate()
            .map_err(|e| ConfigError::section("decision", e))?;
        let classifier =
            classifier::ClassifierSettings::new(expert, decision, self.expert.prediction_precision);
        let (node, pipeline) = self.node.validate(features, classifier)?;
        let fleet = self.fleet.validate()?;
        Ok(Config {
            pipeline,
            node,
            fleet,
        })
    }
}

impl Config {
    /// Parses and checks YAML text.
    pub fn from_yaml(text: &str) -> Result<Self, ConfigError> {
        RawConfig::from_yaml(text)?.validate()
    }

    /// The pipeline's settings (features, classifier, pairing, stamps, grasp boundaries).
    pub fn pipeline(&self) -> &pipeline::Settings {
        &self.pipeline
    }

    /// The classifier's settings.
    pub fn classifier(&self) -> &classifier::ClassifierSettings {
        self.pipeline.classifier()
    }

    /// The feature settings: the hand profile, normalisation, differencing.
    pub fn features(&self) -> &FeatureSettings {
        self.pipeline.features()
    }

    /// The configuration of new experts.
    pub fn expert(&self) -> &StorkConfig {
        self.pipeline.classifier().expert()
    }

    /// The precision of the copy of each expert's model that its predictions read.
    pub fn prediction_precision(&self) -> Precision {
        self.pipeline.classifier().prediction_precision()
    }

    /// Decisions and novelty.
    pub fn decision(&self) -> DecisionConfig {
        self.pipeline.classifier().decision()
    }

    /// The node's settings the DDS side applies.
    pub fn node(&self) -> &NodeConfig {
        &self.node
    }

    /// The fleet settings.
    pub fn fleet(&self) -> &FleetConfig {
        &self.fleet
    }
}

#[cfg(test)]
mod tests;
