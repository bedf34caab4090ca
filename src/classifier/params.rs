//! The classifier's decision settings, in two stages: [`DecisionParams`] as written in the
//! configuration, and [`DecisionConfig`], checked, which is all the classifier accepts.

use super::{NewObjectParams, NoveltyParams, OutputDensity};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Largest `decision.max_grasp_steps`: the classifier reserves memory for that many
/// observations (272 bytes each) when it is built; 100 000 steps is almost 3 hours at 10 Hz.
pub const MAX_GRASP_STEPS: usize = 100_000;

/// A decision setting that breaks a rule.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{key}: {rule}")]
pub struct DecisionError {
    /// The key under `decision.`, e.g. `novelty.min_sd`.
    pub key: &'static str,
    /// The rule and the value found.
    pub rule: String,
}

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
        }
    }
}

impl DecisionParams {
    /// Checks every rule and returns the settings the classifier trusts.
    pub fn validate(&self) -> Result<DecisionConfig, DecisionError> {
        let bad = |key, rule: String| Err(DecisionError { key, rule });
        let d = self;
        if !(d.confidence_threshold > 0.0 && d.confidence_threshold <= 1.0) {
            return bad(
                "confidence_threshold",
                format!("must be in (0, 1], got {}", d.confidence_threshold),
            );
        }
        if d.early_decision_steps == 0 {
            return bad("early_decision_steps", "must be at least 1, got 0".into());
        }
        if !(2..=MAX_GRASP_STEPS).contains(&d.max_grasp_steps) {
            return bad(
                "max_grasp_steps",
                format!(
                    "must be between 2 and {MAX_GRASP_STEPS} (memory is reserved for them), got {}",
                    d.max_grasp_steps
                ),
            );
        }
        if !(d.tail_dof > 0.0 && d.tail_dof <= 1e6) {
            return bad(
                "tail_dof",
                format!(
                    "must be in (0, 1e6] (1e6 is all but Gaussian), got {}",
                    d.tail_dof
                ),
            );
        }
        if !(d.calibration_prior_steps.is_finite() && d.calibration_prior_steps >= 0.0) {
            return bad(
                "calibration_prior_steps",
                format!(
                    "must be finite and non-negative, got {}",
                    d.calibration_prior_steps
                ),
            );
        }
        let NoveltyParams {
            min_sd, threshold, ..
        } = d.novelty;
        if !(min_sd.is_finite() && min_sd > 0.0) {
            return bad(
                "novelty.min_sd",
                format!("must be positive and finite, got {min_sd}"),
            );
        }
        if !threshold.is_finite() {
            return bad(
                "novelty.threshold",
                format!("must be finite, got {threshold}"),
            );
        }
        let spread = d.new_object.spread;
        if !(spread.is_finite() && spread > 0.0) {
            return bad(
                "new_object.spread",
                format!("must be positive and finite, got {spread}"),
            );
        }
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
