//! The configuration file (`config/stork.yaml`), in two stages: [`RawConfig`] mirrors the YAML
//! (every key optional, defaults as the shipped file), [`Config`] is the checked form the rest of
//! the code trusts. Errors name the key and the rule, or the YAML line and column.

use crate::classifier::{DecisionParams, NoveltyParams};
use crate::gp::{StorkConfig, StorkParams};
use crate::tactile::{FeatureExtractor, Normalisation, TaxelConvention, OBS_DIM};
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

/// `expert:` section: the hyper-parameters every new class's STORK-GP gets (input and output
/// are the 34-value observation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawExpert {
    /// Window length.
    pub tau: usize,
    /// Basis-vector capacity.
    pub capacity: usize,
    /// One shared length scale, or one per observation value (34).
    pub length_scales: Vec<f64>,
    /// Recursive kernel's rho (paper convention).
    pub rho: f64,
    /// Signal variance.
    pub signal_variance: f64,
    /// Noise variance sigma^2.
    pub noise_variance: f64,
    /// Relative novelty threshold of the sparse GP.
    pub novelty_eps: f64,
}

impl Default for RawExpert {
    /// The paper's classifier settings (SPEC §5), except a noise variance of 0.1 (see
    /// `config/stork.yaml`).
    fn default() -> Self {
        Self {
            tau: 5,
            capacity: 500,
            length_scales: vec![100.0],
            rho: 0.99,
            signal_variance: 1.0,
            noise_variance: 0.1,
            novelty_eps: 1e-4,
        }
    }
}

/// The whole file as written.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawConfig {
    /// Observation features.
    pub features: RawFeatures,
    /// Expert hyper-parameters.
    pub expert: RawExpert,
    /// Decisions and novelty.
    pub decision: DecisionParams,
}

/// Checked feature settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeatureConfig {
    /// Raw-taxel convention.
    pub convention: TaxelConvention,
    /// Optional normalisation.
    pub normalisation: Option<Normalisation>,
    /// Differenced mode.
    pub differenced: bool,
}

impl FeatureConfig {
    /// A feature extractor with these settings.
    pub fn extractor(&self) -> FeatureExtractor {
        FeatureExtractor::new(self.convention, self.normalisation, self.differenced)
    }
}

/// The checked configuration.
#[derive(Clone, Debug)]
pub struct Config {
    /// Feature settings.
    pub features: FeatureConfig,
    /// New experts' configuration.
    pub expert: StorkConfig,
    /// Decisions and novelty.
    pub decision: DecisionParams,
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
        let convention = match f.taxel_convention {
            RawTaxelConvention::Compensated => TaxelConvention::Compensated,
            RawTaxelConvention::Inverted => {
                if !f.taxel_full_scale.is_finite() {
                    return Err(invalid(
                        "features.taxel_full_scale",
                        format!("must be finite, got {}", f.taxel_full_scale),
                    ));
                }
                TaxelConvention::Inverted {
                    full_scale: f.taxel_full_scale,
                }
            }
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
        let e = &self.expert;
        let expert = StorkParams {
            input_dim: OBS_DIM,
            output_dim: OBS_DIM,
            tau: e.tau,
            capacity: e.capacity,
            length_scales: e.length_scales.clone(),
            rho: e.rho,
            signal_variance: e.signal_variance,
            noise_variance: e.noise_variance,
            novelty_eps: e.novelty_eps,
        }
        .validate()
        .map_err(|err| invalid(&format!("expert.{}", err.field()), err.to_string()))?;
        let d = &self.decision;
        if !(d.confidence_threshold > 0.0 && d.confidence_threshold <= 1.0) {
            return Err(invalid(
                "decision.confidence_threshold",
                format!("must be in (0, 1], got {}", d.confidence_threshold),
            ));
        }
        if d.early_decision_steps == 0 {
            return Err(invalid(
                "decision.early_decision_steps",
                "must be at least 1, got 0",
            ));
        }
        if d.max_grasp_steps < 2 {
            return Err(invalid(
                "decision.max_grasp_steps",
                format!("must be at least 2, got {}", d.max_grasp_steps),
            ));
        }
        if !(d.calibration_prior_steps.is_finite() && d.calibration_prior_steps >= 0.0) {
            return Err(invalid(
                "decision.calibration_prior_steps",
                format!(
                    "must be finite and non-negative, got {}",
                    d.calibration_prior_steps
                ),
            ));
        }
        let NoveltyParams {
            min_sd, threshold, ..
        } = d.novelty;
        if !(min_sd.is_finite() && min_sd > 0.0) {
            return Err(invalid(
                "decision.novelty.min_sd",
                format!("must be positive and finite, got {min_sd}"),
            ));
        }
        if !threshold.is_finite() {
            return Err(invalid(
                "decision.novelty.threshold",
                format!("must be finite, got {threshold}"),
            ));
        }
        Ok(Config {
            features: FeatureConfig {
                convention,
                normalisation: f.normalisation,
                differenced: f.differenced,
            },
            expert,
            decision: *d,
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
    fn empty_text_gives_the_paper_defaults() {
        let c = Config::from_yaml("").unwrap();
        assert_eq!(c.expert.capacity(), 500);
        assert_eq!(c.expert.length_scales(), &[100.0; OBS_DIM][..]);
        assert_eq!(c.features.convention, TaxelConvention::DATASET);
        assert_eq!(c.decision.confidence_threshold, 0.99);
        let shipped = include_str!("../config/stork.yaml");
        assert_eq!(RawConfig::from_yaml(shipped).unwrap(), RawConfig::default());
        let differenced = include_str!("../config/stork_differenced.yaml");
        let mut expected = RawConfig::default();
        expected.features.differenced = true;
        expected.decision.calibrated_variance = true;
        assert_eq!(RawConfig::from_yaml(differenced).unwrap(), expected);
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
