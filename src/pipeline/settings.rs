//! The pipeline's checked settings: the features, the classifier's settings, and the node's
//! settings the pipeline applies itself (pairing, finished grasps kept, stamp rules, automatic
//! grasp boundaries). The configuration (`config`, a floor above) builds them from the YAML; each part
//! checks its own rules.

use super::segmentation::AutoGrasp;
use super::stamps::StampRules;
use crate::classifier;
use crate::rule::{AtKey, Invalid, Rule};
use crate::tactile::FeatureSettings;

/// What [`Pipeline::new`](super::Pipeline::new) and
/// [`Pipeline::reconfigure`](super::Pipeline::reconfigure) take.
#[derive(Clone, Debug)]
pub struct Settings {
    features: FeatureSettings,
    classifier: classifier::ClassifierSettings,
    sync_tolerance: f64,
    finished_grasps_kept: usize,
    stamp_rules: StampRules,
    auto_grasp: AutoGrasp,
}

/// The node's settings the pipeline applies (keys under `node.`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Handling {
    /// Largest time between a tactile message and the joint state paired with it, seconds.
    pub sync_tolerance: f64,
    /// Finished grasps kept for a later label.
    pub finished_grasps_kept: usize,
    /// The stamp rules.
    pub stamp_rules: StampRules,
    /// Automatic grasp boundaries.
    pub auto_grasp: AutoGrasp,
}

impl Settings {
    /// The settings, once the sync tolerance is finite and non-negative, at least one finished
    /// grasp is kept and the automatic boundaries pass their checks (keys under `node.`).
    pub fn new(
        features: FeatureSettings,
        classifier: classifier::ClassifierSettings,
        handling: Handling,
    ) -> Result<Self, Invalid> {
        let Handling {
            sync_tolerance,
            finished_grasps_kept,
            stamp_rules,
            auto_grasp,
        } = handling;
        Rule::non_negative(sync_tolerance).at("sync_tolerance")?;
        if finished_grasps_kept == 0 {
            return Err(Invalid::new(
                "finished_grasps_kept",
                Rule::AtLeast { min: 1, got: 0 },
            ));
        }
        let auto_grasp = auto_grasp.validate()?;
        Ok(Self {
            features,
            classifier,
            sync_tolerance,
            finished_grasps_kept,
            stamp_rules,
            auto_grasp,
        })
    }

    /// The features of an observation.
    pub fn features(&self) -> &FeatureSettings {
        &self.features
    }

    /// The classifier's settings.
    pub fn classifier(&self) -> &classifier::ClassifierSettings {
        &self.classifier
    }

    /// Largest time between a tactile message and the joint state paired with it, seconds.
    pub fn sync_tolerance(&self) -> f64 {
        self.sync_tolerance
    }

    /// Finished grasps kept for a later label.
    pub fn finished_grasps_kept(&self) -> usize {
        self.finished_grasps_kept
    }

    /// The stamp rules.
    pub fn stamp_rules(&self) -> StampRules {
        self.stamp_rules
    }

    /// Automatic grasp boundaries.
    pub fn auto_grasp(&self) -> AutoGrasp {
        self.auto_grasp
    }
}
