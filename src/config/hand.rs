//! The `hand:` and `features:` sections: the hand profile as written, and the checked feature
//! settings ([`FeatureSettings`]) built from both.

use super::ConfigError;
use crate::rule::Rule;
use crate::tactile::{
    FeatureSettings, HandProfile, Normalisation, Patch, ProfileError, TaxelConvention,
    ICUB_FINGERS, ICUB_JOINTS, ICUB_PROFILE, ICUB_TAXELS, ICUB_TAXEL_POSITIONS,
};
use serde::{Deserialize, Serialize};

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
    /// The pressures each patch's heat map spans on the station, `[low, high]`: empty for 0 to
    /// the highest pressure seen, one range for every patch, or one per patch.
    pub pressure_ranges: Vec<[f64; 2]>,
    /// Where each patch's taxels sit, one `[x, y, z]` per taxel in metres in the patch's frame
    /// (the station draws them there): empty for none (a grid), one list for every patch, or
    /// one per patch. Left out of a `hand:` section, none (the iCub's belong to the iCub
    /// profile, the default without a `hand:` section).
    #[serde(default)]
    pub taxel_positions: Vec<Vec<[f64; 3]>>,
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
            pressure_ranges: Vec::new(),
            taxel_positions: vec![ICUB_TAXEL_POSITIONS.to_vec()],
        }
    }
}

/// One value for every patch, or one per patch, as one per patch.
fn per_patch<T: Clone>(
    key: &'static str,
    values: &[T],
    patches: usize,
) -> Result<Vec<T>, ConfigError> {
    match values.len() {
        1 => Ok(vec![values[0].clone(); patches]),
        n if n == patches => Ok(values.to_vec()),
        got => Err(ConfigError::invalid(
            key,
            Rule::OnePerPatch { patches, got },
        )),
    }
}

impl RawHand {
    /// The checked profile; patches without a convention of their own take `default`, and
    /// inverted ones `full_scale`.
    pub(super) fn validate(
        &self,
        default: TaxelConvention,
        full_scale: f64,
    ) -> Result<HandProfile, ConfigError> {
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
        let ranges = match self.pressure_ranges.as_slice() {
            [] => vec![None; n],
            given => per_patch("hand.pressure_ranges", given, n)?
                .into_iter()
                .map(|[low, high]| Some((low, high)))
                .collect(),
        };
        let positions = match self.taxel_positions.as_slice() {
            [] => vec![None; n],
            given => per_patch("hand.taxel_positions", given, n)?
                .into_iter()
                .map(Some)
                .collect(),
        };
        let patches = self
            .patches
            .iter()
            .zip(taxels)
            .zip(conventions)
            .zip(ranges.into_iter().zip(positions))
            .map(|(((name, taxels), convention), (range, positions))| Patch {
                positions,
                pressure_range: range,
                ..Patch::new(name, taxels as usize, convention)
            })
            .collect();
        HandProfile::new(&self.name, self.joints.clone(), patches).map_err(|e| {
            let key = match &e {
                ProfileError::NoName => "hand.name",
                ProfileError::Empty => "hand",
                ProfileError::Names { list: "joint", .. } => "hand.joints",
                ProfileError::Names { .. } => "hand.patches",
                ProfileError::NoTaxels(_) => "hand.taxels",
                ProfileError::PositionCount { .. } | ProfileError::PositionNotFinite { .. } => {
                    "hand.taxel_positions"
                }
                ProfileError::PressureRange { .. } => "hand.pressure_ranges",
            };
            ConfigError::Hand { key, source: e }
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

impl RawFeatures {
    /// The checked feature settings for the hand as written in `hand`.
    pub(super) fn validate(&self, hand: &RawHand) -> Result<FeatureSettings, ConfigError> {
        if !self.taxel_full_scale.is_finite() {
            return Err(ConfigError::invalid(
                "features.taxel_full_scale",
                Rule::Finite(self.taxel_full_scale),
            ));
        }
        let convention = match self.taxel_convention {
            RawTaxelConvention::Compensated => TaxelConvention::Compensated,
            RawTaxelConvention::Inverted => TaxelConvention::Inverted {
                full_scale: self.taxel_full_scale,
            },
        };
        let profile = hand.validate(convention, self.taxel_full_scale)?;
        FeatureSettings::new(profile, self.normalisation, self.differenced)
            .map_err(|e| ConfigError::section("features", e))
    }
}
