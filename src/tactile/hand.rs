//! The hand a configuration names ([`HandProfile`]): its joints and tactile patches in
//! observation order, each patch with its raw-taxel convention, and the layout a saved model
//! records of it ([`HandLayout`]).

use super::{icub::*, FeatureError, RawSlice, MOMENTS_PER_PATCH, MOMENT_NAMES};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// How a raw taxel reading maps to a pressure.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaxelConvention {
    /// Lower reading = more pressure; pressure = `full_scale - raw` (the iCub dataset, 255).
    Inverted {
        /// The reading of no pressure at all.
        full_scale: f64,
    },
    /// Reading already is the pressure, 0 = untouched (the iCub compensated skin port).
    Compensated,
}

impl TaxelConvention {
    /// The dataset's convention: pressure = 255 - raw.
    pub const DATASET: Self = Self::Inverted { full_scale: 255.0 };

    /// Pressure of one raw reading.
    #[inline]
    pub fn pressure(&self, raw: f64) -> f64 {
        match *self {
            Self::Inverted { full_scale } => full_scale - raw,
            Self::Compensated => raw,
        }
    }
}

/// One tactile patch of a hand: a fingertip, a palm, a pad.
#[derive(Clone, Debug, PartialEq)]
pub struct Patch {
    /// Its name in `TactileState.sensors[].name`.
    pub name: String,
    /// Taxels it reports, at least 1.
    pub taxels: usize,
    /// How its raw readings map to pressure.
    pub convention: TaxelConvention,
    /// Where its taxels sit: one `[x, y, z]` per taxel, in taxel order, in metres in the
    /// patch's own frame (`None`: not known). For drawing only: it is no part of the
    /// [`HandLayout`] a saved model records.
    pub positions: Option<Vec<[f64; 3]>>,
    /// The pressures (under its convention) its heat map spans, `(low, high)` with
    /// `low < high` (`None`: the lowest to the highest pressure seen). For drawing only.
    pub pressure_range: Option<(f64, f64)>,
}

impl Patch {
    /// A patch of `taxels` taxels under `convention`, without positions or pressure range.
    pub fn new(name: &str, taxels: usize, convention: TaxelConvention) -> Self {
        Self {
            name: name.to_string(),
            taxels,
            convention,
            positions: None,
            pressure_range: None,
        }
    }
}

/// What a saved model records of the hand it learned from: the profile's name, its joints and
/// its patches with their taxel counts. Models learned under one layout do not load under
/// another.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct HandLayout {
    /// Profile name.
    pub name: String,
    /// Joint names, in observation order.
    pub joints: Vec<String>,
    /// Patch names and taxel counts, in observation order.
    pub patches: Vec<(String, u32)>,
}

impl HandLayout {
    /// The layout of the default profile, the iCub right hand.
    pub fn icub() -> Self {
        HandProfile::icub(TaxelConvention::DATASET).layout()
    }

    /// Values per observation: joints + 5 per patch.
    pub fn obs_dim(&self) -> usize {
        self.joints.len() + MOMENTS_PER_PATCH * self.patches.len()
    }
}

impl std::fmt::Display for HandLayout {
    /// `three_finger (6 joints, 21 values; patches thumb 12, index 12, middle 12)`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({} joints, {} values; patches",
            self.name,
            self.joints.len(),
            self.obs_dim()
        )?;
        if self.patches.is_empty() {
            write!(f, " none")?;
        }
        for (i, (name, taxels)) in self.patches.iter().enumerate() {
            let sep = if i == 0 { " " } else { ", " };
            write!(f, "{sep}{name} {taxels}")?;
        }
        write!(f, ")")
    }
}

/// A hand profile that cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ProfileError {
    /// The profile's name is empty.
    #[error("the profile needs a name")]
    NoName,
    /// No joint and no patch: the observation would be empty.
    #[error("a profile needs at least one joint or one patch")]
    Empty,
    /// A joint or patch name is empty or listed twice.
    #[error("{list} {rule}")]
    Names {
        /// `joint` or `patch`.
        list: &'static str,
        /// The rule and the name.
        rule: String,
    },
    /// A patch with no taxels.
    #[error("patch {0:?} has 0 taxels, a patch has at least 1")]
    NoTaxels(String),
    /// Taxel positions that are not one per taxel.
    #[error("patch {patch:?} has {taxels} taxels but {positions} taxel positions: one per taxel")]
    PositionCount {
        /// The patch.
        patch: String,
        /// Its taxels.
        taxels: usize,
        /// The positions given.
        positions: usize,
    },
    /// A taxel position with a coordinate that is not finite.
    #[error("patch {patch:?}: taxel {taxel} is at {position:?}, coordinates must be finite")]
    PositionNotFinite {
        /// The patch.
        patch: String,
        /// The taxel (0-based).
        taxel: usize,
        /// Its position as given.
        position: [f64; 3],
    },
    /// A pressure range that is not finite and increasing.
    #[error("patch {patch:?}: pressure range [{low}, {high}] must be finite with low < high")]
    PressureRange {
        /// The patch.
        patch: String,
        /// Its low end.
        low: f64,
        /// Its high end.
        high: f64,
    },
}

/// Checks a list of names: each non-empty, none twice.
fn distinct(list: &'static str, names: &[String]) -> Result<(), ProfileError> {
    for (i, n) in names.iter().enumerate() {
        let rule = if n.trim().is_empty() {
            format!("name {} is empty", i + 1)
        } else if names[..i].contains(n) {
            format!("{n:?} is listed twice")
        } else {
            continue;
        };
        return Err(ProfileError::Names { list, rule });
    }
    Ok(())
}

/// Checks a patch's taxel positions (one per taxel, finite) and pressure range (finite,
/// increasing).
fn check_drawing(p: &Patch) -> Result<(), ProfileError> {
    if let Some(positions) = &p.positions {
        if positions.len() != p.taxels {
            return Err(ProfileError::PositionCount {
                patch: p.name.clone(),
                taxels: p.taxels,
                positions: positions.len(),
            });
        }
        if let Some((taxel, &position)) = positions
            .iter()
            .enumerate()
            .find(|(_, x)| !x.iter().all(|c| c.is_finite()))
        {
            return Err(ProfileError::PositionNotFinite {
                patch: p.name.clone(),
                taxel,
                position,
            });
        }
    }
    if let Some((low, high)) = p.pressure_range {
        if !(low.is_finite() && high.is_finite() && low < high) {
            return Err(ProfileError::PressureRange {
                patch: p.name.clone(),
                low,
                high,
            });
        }
    }
    Ok(())
}

/// The hand a configuration names: its joints and tactile patches, in observation order.
#[derive(Clone, Debug, PartialEq)]
pub struct HandProfile {
    pub(super) name: String,
    pub(super) joints: Vec<String>,
    pub(super) patches: Vec<Patch>,
}

impl HandProfile {
    /// A checked profile: a name, distinct non-empty joint and patch names (zero joints or zero
    /// patches allowed, not both), every patch at least one taxel.
    pub fn new(name: &str, joints: Vec<String>, patches: Vec<Patch>) -> Result<Self, ProfileError> {
        if name.trim().is_empty() {
            return Err(ProfileError::NoName);
        }
        if joints.is_empty() && patches.is_empty() {
            return Err(ProfileError::Empty);
        }
        distinct("joint", &joints)?;
        let names: Vec<String> = patches.iter().map(|p| p.name.clone()).collect();
        distinct("patch", &names)?;
        if let Some(p) = patches.iter().find(|p| p.taxels == 0) {
            return Err(ProfileError::NoTaxels(p.name.clone()));
        }
        for p in &patches {
            check_drawing(p)?;
        }
        Ok(Self {
            name: name.to_string(),
            joints,
            patches,
        })
    }

    /// The iCub right hand: joints 7-15 and five fingertips of 12 taxels, all in `convention`,
    /// each with the taxel positions [`ICUB_TAXEL_POSITIONS`].
    pub fn icub(convention: TaxelConvention) -> Self {
        let patches = ICUB_FINGERS
            .iter()
            .map(|f| Patch {
                positions: Some(ICUB_TAXEL_POSITIONS.to_vec()),
                ..Patch::new(f, ICUB_TAXELS, convention)
            })
            .collect();
        Self::new(
            ICUB_PROFILE,
            ICUB_JOINTS.map(String::from).to_vec(),
            patches,
        )
        .expect("the iCub profile is valid")
    }

    /// The profile's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Joint names, in observation order.
    pub fn joints(&self) -> &[String] {
        &self.joints
    }

    /// Patches, in observation order, each with its taxel positions and pressure range when
    /// the profile gives them.
    pub fn patches(&self) -> &[Patch] {
        &self.patches
    }

    /// Values per observation: joints + 5 moments per patch.
    pub fn obs_dim(&self) -> usize {
        self.joints.len() + MOMENTS_PER_PATCH * self.patches.len()
    }

    /// What a saved model records of this profile.
    pub fn layout(&self) -> HandLayout {
        HandLayout {
            name: self.name.clone(),
            joints: self.joints.clone(),
            patches: self
                .patches
                .iter()
                .map(|p| (p.name.clone(), p.taxels as u32))
                .collect(),
        }
    }

    /// Checks that a slice has this profile's joints, patches and taxel counts.
    pub fn check_slice(&self, slice: &RawSlice) -> Result<(), FeatureError> {
        let p = self;
        let shape = |what: String, expected, found| FeatureError::Shape {
            what,
            profile: p.name.clone(),
            expected,
            found,
        };
        if slice.encoders.len() != p.joints.len() {
            return Err(shape("joints".into(), p.joints.len(), slice.encoders.len()));
        }
        if slice.taxels.len() != p.patches.len() {
            return Err(shape("patches".into(), p.patches.len(), slice.taxels.len()));
        }
        for (raw, patch) in slice.taxels.iter().zip(&p.patches) {
            if raw.len() != patch.taxels {
                let what = format!("taxels of patch {}", patch.name);
                return Err(shape(what, patch.taxels, raw.len()));
            }
        }
        Ok(())
    }

    /// The names of the observation's values: the joint names, then `<patch>_<moment>`, e.g.
    /// `index_skewness`.
    pub fn feature_names(&self) -> Vec<String> {
        let mut names = self.joints.clone();
        for p in &self.patches {
            names.extend(MOMENT_NAMES.iter().map(|m| format!("{}_{m}", p.name)));
        }
        names
    }
}
