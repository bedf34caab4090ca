//! Observations from the hand (docs/algorithm.md §1): the joints and tactile patches a
//! [`HandProfile`] names, reduced to one observation per time step: the joint values in the
//! profile's order, then five moments of each patch's pressures.
//!
//! Per patch the pressures give five moments: mean, standard deviation (n - 1), skewness
//! (population), max and min. Each patch's raw-taxel convention, an optional fixed-range
//! normalisation and the differenced mode (o_t - o_first) are options of
//! [`FeatureExtractor`]. The iCub right hand (9 joints, 5 fingertips of 12 taxels: 34 values)
//! is the default profile and the layout of the iCub dataset; [`IcubSelection`] derives the
//! slices of another profile from it.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Moments per patch: mean, std, skewness, max, min.
pub const MOMENTS_PER_PATCH: usize = 5;
/// Names of the five moments, in observation order.
pub const MOMENT_NAMES: [&str; MOMENTS_PER_PATCH] = ["mean", "std", "skewness", "max", "min"];

/// The iCub right hand's joints 7-15, in the dataset's (and the default profile's) order.
pub const ICUB_JOINTS: [&str; 9] = [
    "r_hand_finger",
    "r_thumb_oppose",
    "r_thumb_proximal",
    "r_thumb_distal",
    "r_index_proximal",
    "r_index_distal",
    "r_middle_proximal",
    "r_middle_distal",
    "r_pinky",
];
/// The iCub fingertips, in the dataset's (and the default profile's) order.
pub const ICUB_FINGERS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];
/// Taxels per iCub fingertip.
pub const ICUB_TAXELS: usize = 12;
/// Values per observation of the iCub right hand: 9 joints + 5 x 5 moments.
pub const ICUB_OBS_DIM: usize = ICUB_JOINTS.len() + ICUB_FINGERS.len() * MOMENTS_PER_PATCH;
/// Name of the default profile.
pub const ICUB_PROFILE: &str = "icub_right_hand";

/// One observation of the hand: the profile's joint values, then 5 moments per patch.
pub type Observation = Vec<f64>;

/// One time slice as the hand reports it, in the profile's order.
#[derive(Clone, Debug, PartialEq)]
pub struct RawSlice {
    /// Joint values, one per profile joint (degrees on the iCub).
    pub encoders: Vec<f64>,
    /// Raw taxel readings, one list per patch with the patch's taxel count.
    pub taxels: Vec<Vec<f64>>,
}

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

/// The hand a configuration names: its joints and tactile patches, in observation order.
#[derive(Clone, Debug, PartialEq)]
pub struct HandProfile {
    name: String,
    joints: Vec<String>,
    patches: Vec<Patch>,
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
        Ok(Self {
            name: name.to_string(),
            joints,
            patches,
        })
    }

    /// The iCub right hand: joints 7-15 and five fingertips of 12 taxels, all in `convention`.
    pub fn icub(convention: TaxelConvention) -> Self {
        let patches = ICUB_FINGERS
            .iter()
            .map(|f| Patch {
                name: f.to_string(),
                taxels: ICUB_TAXELS,
                convention,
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

    /// Patches, in observation order.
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

/// Fixed-range normalisation: encoders and pressure-valued moments mapped by their range to
/// about [0, 1]; std scaled by the pressure range; skewness unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalisation {
    /// Encoder range `[lo, hi]`, degrees.
    pub encoder_range: [f64; 2],
    /// Pressure range `[lo, hi]`.
    pub pressure_range: [f64; 2],
}

/// A raw slice that cannot become an observation.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FeatureError {
    /// An encoder value is NaN or infinite.
    #[error("encoder {index} is {value}: encoder values must be finite")]
    NonFiniteEncoder {
        /// Encoder index, in profile order.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A taxel reading is NaN or infinite.
    #[error("taxel {taxel} of patch {patch} is {value}: taxel readings must be finite")]
    NonFiniteTaxel {
        /// Patch name.
        patch: String,
        /// Taxel index.
        taxel: usize,
        /// The value.
        value: f64,
    },
    /// A slice whose shape is not the profile's.
    #[error("{what}: the hand profile {profile} expects {expected}, got {found}")]
    Shape {
        /// Which part of the slice.
        what: String,
        /// The profile's name.
        profile: String,
        /// The count the profile expects.
        expected: usize,
        /// The count found.
        found: usize,
    },
}

/// Mean, standard deviation (n - 1), population skewness, max and min of any non-empty list
/// of pressures (docs/algorithm.md §1); a non-finite moment becomes 0. So a patch of one taxel
/// gives its pressure as mean, max and min, and 0 spread and skewness; a patch of two gives
/// skewness 0 (two values are always symmetric).
pub fn moments(values: &[f64]) -> [f64; MOMENTS_PER_PATCH] {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let (mut m2, mut m3) = (0.0, 0.0);
    let (mut max, mut min) = (f64::NEG_INFINITY, f64::INFINITY);
    for &v in values {
        let d = v - mean;
        m2 += d * d;
        m3 += d * d * d;
        max = max.max(v);
        min = min.min(v);
    }
    let std = (m2 / (n - 1.0)).sqrt();
    let (m2, m3) = (m2 / n, m3 / n);
    let skewness = m3 / m2.powf(1.5);
    [mean, std, skewness, max, min].map(|v| if v.is_finite() { v } else { 0.0 })
}

/// Turns raw slices into observations: pressure convention, normalisation, differencing.
#[derive(Clone, Debug)]
pub struct FeatureExtractor {
    profile: HandProfile,
    normalisation: Option<Normalisation>,
    differenced: bool,
    first: Option<Observation>,
    pressures: Vec<f64>,
}

impl FeatureExtractor {
    /// A new extractor for `profile`'s hand; call [`start_grasp`](Self::start_grasp) before
    /// each grasp.
    pub fn new(
        profile: HandProfile,
        normalisation: Option<Normalisation>,
        differenced: bool,
    ) -> Self {
        Self {
            profile,
            normalisation,
            differenced,
            first: None,
            pressures: Vec::new(),
        }
    }

    /// The hand profile.
    pub fn profile(&self) -> &HandProfile {
        &self.profile
    }

    /// Whether observations are differenced against the grasp's first one.
    pub fn differenced(&self) -> bool {
        self.differenced
    }

    /// Forgets the grasp's first observation (the differenced mode's origin).
    pub fn start_grasp(&mut self) {
        self.first = None;
    }

    /// The highest pressure of any taxel of the patches (`-inf` without taxels).
    pub fn peak_pressure(&self, taxels: &[Vec<f64>]) -> f64 {
        taxels
            .iter()
            .zip(&self.profile.patches)
            .flat_map(|(raw, p)| raw.iter().map(|&r| p.convention.pressure(r)))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The observation of one slice (docs/algorithm.md §1): joint values, then each patch's
    /// moments; normalised if configured; minus the grasp's first observation in the
    /// differenced mode.
    pub fn observe(&mut self, slice: &RawSlice) -> Result<Observation, FeatureError> {
        let mut o = self.absolute(slice)?;
        if self.differenced {
            match &self.first {
                None => {
                    self.first = Some(o.clone());
                    o.iter_mut().for_each(|v| *v = 0.0);
                }
                Some(first) => o.iter_mut().zip(first).for_each(|(v, f)| *v -= f),
            }
        }
        Ok(o)
    }

    /// The observation before differencing.
    fn absolute(&mut self, slice: &RawSlice) -> Result<Observation, FeatureError> {
        self.profile.check_slice(slice)?;
        let mut o = Vec::with_capacity(self.profile.obs_dim());
        for (index, &value) in slice.encoders.iter().enumerate() {
            if !value.is_finite() {
                return Err(FeatureError::NonFiniteEncoder { index, value });
            }
            o.push(value);
        }
        for (raw, patch) in slice.taxels.iter().zip(&self.profile.patches) {
            self.pressures.clear();
            for (taxel, &value) in raw.iter().enumerate() {
                if !value.is_finite() {
                    return Err(FeatureError::NonFiniteTaxel {
                        patch: patch.name.clone(),
                        taxel,
                        value,
                    });
                }
                self.pressures.push(patch.convention.pressure(value));
            }
            o.extend_from_slice(&moments(&self.pressures));
        }
        if let Some(n) = &self.normalisation {
            normalise(n, self.profile.joints.len(), &mut o);
        }
        Ok(o)
    }
}

/// Applies a fixed-range normalisation in place to an observation of `joints` joint values
/// and then the patches' moments.
fn normalise(n: &Normalisation, joints: usize, o: &mut [f64]) {
    let [elo, ehi] = n.encoder_range;
    let [plo, phi] = n.pressure_range;
    for v in &mut o[..joints] {
        *v = (*v - elo) / (ehi - elo);
    }
    for patch in o[joints..].chunks_exact_mut(MOMENTS_PER_PATCH) {
        for (m, v) in patch.iter_mut().enumerate() {
            match m {
                1 => *v /= phi - plo,
                2 => {}
                _ => *v = (*v - plo) / (phi - plo),
            }
        }
    }
}

/// A profile whose joints and patches are all iCub right-hand ones: picks them out of slices
/// in the iCub layout (the dataset, the shipped bags), so a smaller hand can be run on the
/// iCub recordings.
#[derive(Clone, Debug, PartialEq)]
pub struct IcubSelection {
    joints: Vec<usize>,
    fingers: Vec<usize>,
}

/// A profile that cannot be derived from the iCub recordings.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("hand profile {profile} cannot be derived from the iCub recordings: {reason}")]
pub struct NotIcub {
    /// The profile's name.
    pub profile: String,
    /// What does not fit.
    pub reason: String,
}

impl IcubSelection {
    /// The iCub joints and fingertips `profile` names; each patch must be an iCub fingertip
    /// of 12 taxels.
    pub fn new(profile: &HandProfile) -> Result<Self, NotIcub> {
        let not = |reason: String| NotIcub {
            profile: profile.name.clone(),
            reason,
        };
        let joints = profile
            .joints
            .iter()
            .map(|j| {
                ICUB_JOINTS
                    .iter()
                    .position(|n| n == j)
                    .ok_or_else(|| not(format!("joint {j:?} is not one of {ICUB_JOINTS:?}")))
            })
            .collect::<Result<_, _>>()?;
        let fingers = profile
            .patches
            .iter()
            .map(|p| {
                let f = ICUB_FINGERS
                    .iter()
                    .position(|n| *n == p.name)
                    .ok_or_else(|| {
                        not(format!("patch {:?} is not one of {ICUB_FINGERS:?}", p.name))
                    })?;
                match p.taxels {
                    ICUB_TAXELS => Ok(f),
                    n => Err(not(format!(
                        "patch {:?} has {n} taxels, an iCub fingertip {ICUB_TAXELS}",
                        p.name
                    ))),
                }
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { joints, fingers })
    }

    /// Indices of the profile's joints among [`ICUB_JOINTS`].
    pub fn joints(&self) -> &[usize] {
        &self.joints
    }

    /// Indices of the profile's patches among [`ICUB_FINGERS`].
    pub fn fingers(&self) -> &[usize] {
        &self.fingers
    }

    /// The profile's slice of an iCub slice.
    pub fn select(&self, icub: &RawSlice) -> RawSlice {
        RawSlice {
            encoders: self.joints.iter().map(|&j| icub.encoders[j]).collect(),
            taxels: self
                .fingers
                .iter()
                .map(|&f| icub.taxels[f].clone())
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn icub_slice(encoder: f64, taxel: impl Fn(usize) -> f64) -> RawSlice {
        RawSlice {
            encoders: vec![encoder; 9],
            taxels: vec![(0..ICUB_TAXELS).map(&taxel).collect(); 5],
        }
    }

    fn icub() -> FeatureExtractor {
        FeatureExtractor::new(HandProfile::icub(TaxelConvention::DATASET), None, false)
    }

    #[test]
    fn moments_of_a_hand_computed_case() {
        // p = 1..=12: mean 6.5, sum of squared deviations 143, symmetric so skewness 0.
        let p: Vec<f64> = (1..=12).map(f64::from).collect();
        let m = moments(&p);
        assert!((m[0] - 6.5).abs() < 1e-15);
        assert!((m[1] - (143.0f64 / 11.0).sqrt()).abs() < 1e-14);
        assert!(m[2].abs() < 1e-15);
        assert_eq!((m[3], m[4]), (12.0, 1.0));
    }

    #[test]
    fn skewness_is_population_and_equal_values_give_zero() {
        // Eleven zeros and one 12: mean 1, m2 = (11 + 121) / 12 = 11, m3 = (-11 + 1331) / 12 = 110.
        let mut p = [0.0; 12];
        p[0] = 12.0;
        let m = moments(&p);
        assert!((m[2] - 110.0 / 11.0f64.powf(1.5)).abs() < 1e-12);
        assert_eq!(moments(&[240.0; 12]), [240.0, 0.0, 0.0, 240.0, 240.0]);
    }

    #[test]
    fn patches_of_one_and_two_taxels() {
        assert_eq!(moments(&[7.0]), [7.0, 0.0, 0.0, 7.0, 7.0]);
        let m = moments(&[1.0, 3.0]);
        assert_eq!((m[0], m[2], m[3], m[4]), (2.0, 0.0, 3.0, 1.0));
        assert!((m[1] - 2f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn differenced_mode_starts_at_zero() {
        let slice = |shift: f64| icub_slice(10.0 + shift, |i| 240.0 - i as f64 - shift);
        let mut fx = FeatureExtractor::new(HandProfile::icub(TaxelConvention::DATASET), None, true);
        fx.start_grasp();
        assert_eq!(fx.observe(&slice(0.0)).unwrap(), vec![0.0; ICUB_OBS_DIM]);
        let o = fx.observe(&slice(2.0)).unwrap();
        assert_eq!(o[0], 2.0);
        assert_eq!(o[9], 2.0); // thumb mean pressure rose by 2
        assert_eq!(o[10], 0.0); // its spread did not change
    }

    #[test]
    fn conventions_and_errors() {
        assert_eq!(TaxelConvention::DATASET.pressure(240.0), 15.0);
        assert_eq!(TaxelConvention::Compensated.pressure(15.0), 15.0);
        let mut slice = icub_slice(0.0, |_| 240.0);
        slice.taxels[2][7] = f64::NAN;
        let mut fx = icub();
        let err = fx.observe(&slice).unwrap_err().to_string();
        assert!(err.contains("taxel 7 of patch middle"), "{err}");
        slice.taxels[2][7] = 1.0;
        slice.encoders[4] = f64::INFINITY;
        let err = fx.observe(&slice).unwrap_err().to_string();
        assert!(err.contains("encoder 4 is inf"), "{err}");
        slice.encoders[4] = 0.0;
        slice.taxels[1].pop();
        let err = fx.observe(&slice).unwrap_err().to_string();
        assert_eq!(
            err,
            "taxels of patch index: the hand profile icub_right_hand expects 12, got 11"
        );
        slice.taxels.pop();
        let err = fx.observe(&slice).unwrap_err().to_string();
        assert!(err.contains("patches: the hand profile icub_right_hand expects 5, got 4"));
    }

    #[test]
    fn normalisation_maps_ranges() {
        let n = Normalisation {
            encoder_range: [0.0, 100.0],
            pressure_range: [0.0, 200.0],
        };
        let slice = icub_slice(50.0, |i| 255.0 - (i + 1) as f64 * 10.0);
        let profile = HandProfile::icub(TaxelConvention::DATASET);
        let mut fx = FeatureExtractor::new(profile.clone(), Some(n), false);
        let o = fx.observe(&slice).unwrap();
        assert_eq!(o[0], 0.5);
        assert!((o[9] - 65.0 / 200.0).abs() < 1e-15);
        assert_eq!(o[9 + 3], 120.0 / 200.0);
        assert_eq!(profile.feature_names().len(), ICUB_OBS_DIM);
        assert_eq!(profile.feature_names()[10], "thumb_std");
    }

    fn patch(name: &str, taxels: usize, convention: TaxelConvention) -> Patch {
        Patch {
            name: name.into(),
            taxels,
            convention,
        }
    }

    #[test]
    fn any_hand_per_patch_conventions_and_no_joints() {
        // A gripper: two pads, one inverted 4-taxel and one compensated 1-taxel, no joints.
        let pads = vec![
            patch("left", 4, TaxelConvention::DATASET),
            patch("right", 1, TaxelConvention::Compensated),
        ];
        let profile = HandProfile::new("gripper", vec![], pads).unwrap();
        assert_eq!(profile.obs_dim(), 10);
        let mut fx = FeatureExtractor::new(profile.clone(), None, false);
        let slice = RawSlice {
            encoders: vec![],
            taxels: vec![vec![255.0, 254.0, 253.0, 252.0], vec![9.0]],
        };
        let o = fx.observe(&slice).unwrap();
        assert_eq!(o[0], 1.5); // pressures 0, 1, 2, 3
        assert_eq!(&o[5..], &[9.0, 0.0, 0.0, 9.0, 9.0]);
        assert_eq!(fx.peak_pressure(&slice.taxels), 9.0);
        let layout = profile.layout();
        assert_eq!(
            layout.to_string(),
            "gripper (0 joints, 10 values; patches left 4, right 1)"
        );
        assert_eq!(layout.obs_dim(), 10);
    }

    #[test]
    fn profiles_are_checked() {
        let inv = TaxelConvention::DATASET;
        let err = |j: Vec<&str>, p: Vec<Patch>| {
            let joints = j.into_iter().map(String::from).collect();
            HandProfile::new("h", joints, p).unwrap_err().to_string()
        };
        assert!(err(vec![], vec![]).contains("at least one joint or one patch"));
        assert!(err(vec!["a", "a"], vec![]).contains("joint \"a\" is listed twice"));
        assert!(err(vec![""], vec![]).contains("joint name 1 is empty"));
        let two = vec![patch("p", 3, inv), patch("p", 3, inv)];
        assert!(err(vec![], two).contains("patch \"p\" is listed twice"));
        assert!(err(vec![], vec![patch("q", 0, inv)]).contains("patch \"q\" has 0 taxels"));
        assert!(HandProfile::new(" ", vec!["a".into()], vec![]).is_err());
    }

    #[test]
    fn smaller_hands_are_selected_from_icub_slices() {
        let inv = TaxelConvention::DATASET;
        let joints = ["r_thumb_oppose", "r_index_distal"]
            .map(String::from)
            .to_vec();
        let profile = HandProfile::new("two", joints, vec![patch("middle", 12, inv)]).unwrap();
        let sel = IcubSelection::new(&profile).unwrap();
        let mut icub = icub_slice(0.0, |i| i as f64);
        icub.encoders = (0..9).map(f64::from).collect();
        icub.taxels[2] = vec![100.0; 12];
        let s = sel.select(&icub);
        assert_eq!(s.encoders, [1.0, 5.0]);
        assert_eq!(s.taxels, vec![vec![100.0; 12]]);
        let bad = HandProfile::new("x", vec!["wrist".into()], vec![]).unwrap();
        let e = IcubSelection::new(&bad).unwrap_err().to_string();
        assert!(e.contains("joint \"wrist\" is not one of"), "{e}");
        let bad = HandProfile::new("x", vec![], vec![patch("thumb", 16, inv)]).unwrap();
        let e = IcubSelection::new(&bad).unwrap_err().to_string();
        assert!(e.contains("patch \"thumb\" has 16 taxels"), "{e}");
    }
}
