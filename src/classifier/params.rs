//! The classifier's decision settings, in two stages: [`DecisionParams`] as written in the
//! configuration, and [`DecisionConfig`], checked, which is all the classifier accepts.

use super::{NewObjectParams, NoveltyParams, OutputDensity};
use crate::gp::{Precision, StorkConfig};
use crate::rule::{AtKey, Invalid, Rule};
use serde::{Deserialize, Serialize};

/// Largest `decision.max_grasp_steps`: the classifier reserves memory for that many
/// observations (272 bytes each) when it is built; 100 000 steps is almost 3 hours at 10 Hz.
pub const MAX_GRASP_STEPS: usize = 100_000;

/// How the posterior weighs each step's log-likelihoods (docs/algorithm.md §6.1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Likelihood {
    /// Eq. 17-18 as the paper: Gaussian outputs, every step's log-likelihoods at full weight.
    Paper,
    /// Student's t outputs (`tail_dof` degrees of freedom), the log-likelihoods scaled by an
    /// inverse temperature fitted to the log loss of the true labels of the grasps labelled so
    /// far.
    #[default]
    Fitted,
}

/// Decision settings as written (the `decision:` section); [`DecisionParams::validate`] checks
/// them into the [`DecisionConfig`] the classifier takes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecisionParams {
    /// A decision whose top posterior is below this is a "pass" (paper: 0.99).
    pub confidence_threshold: f64,
    /// An early decision is made once the same class has stayed at or above the threshold for
    /// this many consecutive steps.
    pub early_decision_steps: u32,
    /// Observations kept per grasp for learning (memory reserved once); later ones are still
    /// classified but not learned from.
    pub max_grasp_steps: usize,
    /// Eq. 18 with a variance per output: each expert's shared predictive variance plus its
    /// measured mean squared error per output on its own past grasps (scored before learning
    /// them). `false`: the shared variance alone, as the reference implementation.
    pub calibrated_variance: bool,
    /// The likelihood of each step: `fitted` (Student's t outputs, an inverse temperature fitted
    /// to the grasps labelled so far) or `paper` (eq. 17-18 as they are).
    pub likelihood: Likelihood,
    /// Degrees of freedom of each output's Student's t with `likelihood: fitted`, in (0, 1e6]
    /// (the larger, the closer to the Gaussian of eq. 18).
    pub tail_dof: f64,
    /// Pseudo-steps of zero error the per-output error estimate starts from, so that a class
    /// with few grasps stays close to the shared variance.
    pub calibration_prior_steps: f64,
    /// The novelty z-score (published with every posterior; above its threshold, a flag).
    pub novelty: NoveltyParams,
    /// The hypothesis "an object not yet taught" (docs/algorithm.md §6.5).
    pub new_object: NewObjectParams,
    /// Skip the experts of classes too far behind to matter, catching them up when they might
    /// (docs/algorithm.md §6.6); `false`: every expert predicts at every step. A change applies
    /// from the next grasp.
    pub prune: bool,
}

impl Default for DecisionParams {
    fn default() -> Self {
        Self {
            confidence_threshold: 0.99,
            early_decision_steps: 2,
            max_grasp_steps: 600,
            calibrated_variance: false,
            likelihood: Likelihood::Fitted,
            tail_dof: 1.0,
            calibration_prior_steps: 100.0,
            novelty: NoveltyParams::default(),
            new_object: NewObjectParams::default(),
            prune: true,
        }
    }
}

impl DecisionParams {
    /// Checks every rule and returns the settings the classifier trusts.
    pub fn validate(&self) -> Result<DecisionConfig, Invalid> {
        let d = self;
        Rule::within(d.confidence_threshold, 0.0, true, 1.0, "").at("confidence_threshold")?;
        if d.early_decision_steps == 0 {
            return Err(Invalid::new(
                "early_decision_steps",
                Rule::AtLeast { min: 1, got: 0 },
            ));
        }
        Rule::within(
            d.max_grasp_steps as f64,
            2.0,
            false,
            MAX_GRASP_STEPS as f64,
            " (memory is reserved for them)",
        )
        .at("max_grasp_steps")?;
        Rule::within(d.tail_dof, 0.0, true, 1e6, " (1e6 is all but Gaussian)").at("tail_dof")?;
        Rule::non_negative(d.calibration_prior_steps).at("calibration_prior_steps")?;
        let NoveltyParams {
            min_sd, threshold, ..
        } = d.novelty;
        Rule::positive(min_sd).at("novelty.min_sd")?;
        if !threshold.is_finite() {
            return Err(Invalid::new("novelty.threshold", Rule::Finite(threshold)));
        }
        Rule::positive(d.new_object.spread).at("new_object.spread")?;
        Ok(DecisionConfig(*self))
    }
}

/// Checked decision settings; only [`DecisionParams::validate`] makes one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DecisionConfig(DecisionParams);

impl DecisionConfig {
    /// The settings this was checked from.
    pub fn params(&self) -> &DecisionParams {
        &self.0
    }

    /// The per-output density of the one-step errors these settings ask for.
    pub fn output_density(&self) -> OutputDensity {
        match self.0.likelihood {
            Likelihood::Paper => OutputDensity::GAUSSIAN,
            Likelihood::Fitted => OutputDensity::student_t(self.0.tail_dof),
        }
    }
}

impl Default for DecisionConfig {
    /// The defaults, which pass every check.
    fn default() -> Self {
        DecisionConfig(DecisionParams::default())
    }
}

/// The classifier's checked settings: the configuration of the experts it creates, its
/// decision settings, and the precision of the copy of each expert's model its predictions
/// read.
#[derive(Clone, Debug)]
pub struct ClassifierSettings {
    expert: StorkConfig,
    decision: DecisionConfig,
    prediction_precision: Precision,
}

impl ClassifierSettings {
    /// The settings, each part already checked.
    pub fn new(
        expert: StorkConfig,
        decision: DecisionConfig,
        prediction_precision: Precision,
    ) -> Self {
        Self {
            expert,
            decision,
            prediction_precision,
        }
    }

    /// The configuration of the experts created from these settings.
    pub fn expert(&self) -> &StorkConfig {
        &self.expert
    }

    /// The decision settings.
    pub fn decision(&self) -> DecisionConfig {
        self.decision
    }

    /// The precision of the copy of each expert's model that predictions read.
    pub fn prediction_precision(&self) -> Precision {
        self.prediction_precision
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_pass_and_each_rule_names_its_key() {
        assert_eq!(
            DecisionParams::default().validate().unwrap(),
            DecisionConfig::default()
        );
        let d = DecisionParams::default;
        for (params, key) in [
            (
                DecisionParams {
                    confidence_threshold: 0.0,
                    ..d()
                },
                "confidence_threshold",
            ),
            (
                DecisionParams {
                    early_decision_steps: 0,
                    ..d()
                },
                "early_decision_steps",
            ),
            (
                DecisionParams {
                    max_grasp_steps: 1,
                    ..d()
                },
                "max_grasp_steps",
            ),
            (
                DecisionParams {
                    tail_dof: f64::NAN,
                    ..d()
                },
                "tail_dof",
            ),
            (
                DecisionParams {
                    calibration_prior_steps: -1.0,
                    ..d()
                },
                "calibration_prior_steps",
            ),
            (
                DecisionParams {
                    novelty: NoveltyParams {
                        min_sd: 0.0,
                        ..NoveltyParams::default()
                    },
                    ..d()
                },
                "novelty.min_sd",
            ),
            (
                DecisionParams {
                    novelty: NoveltyParams {
                        threshold: f64::INFINITY,
                        ..NoveltyParams::default()
                    },
                    ..d()
                },
                "novelty.threshold",
            ),
            (
                DecisionParams {
                    new_object: NewObjectParams {
                        spread: 0.0,
                        ..NewObjectParams::default()
                    },
                    ..d()
                },
                "new_object.spread",
            ),
        ] {
            assert_eq!(params.validate().unwrap_err().key, key);
        }
    }
}
