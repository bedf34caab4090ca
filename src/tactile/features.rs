//! Raw slices to observations: the five moments of each patch's pressures, the optional
//! fixed-range normalisation and the differenced mode ([`FeatureExtractor`]), with the checked
//! settings they come from ([`FeatureSettings`]).

use super::{HandProfile, Observation, RawSlice, MOMENTS_PER_PATCH};
use crate::rule::{Invalid, Rule};
use serde::{Deserialize, Serialize};
use thiserror::Error;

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

/// The checked feature settings (`hand:` and `features:`): the hand profile, each patch with its
/// raw-taxel convention, the optional normalisation and the differenced mode.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureSettings {
    hand: HandProfile,
    normalisation: Option<Normalisation>,
    differenced: bool,
}

impl FeatureSettings {
    /// The settings, once the normalisation's ranges are each `[lo, hi]` with finite `lo < hi`
    /// (keys under `features.`).
    pub fn new(
        hand: HandProfile,
        normalisation: Option<Normalisation>,
        differenced: bool,
    ) -> Result<Self, Invalid> {
        if let Some(n) = &normalisation {
            for (key, [lo, hi]) in [
                ("normalisation.encoder_range", n.encoder_range),
                ("normalisation.pressure_range", n.pressure_range),
            ] {
                if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                    return Err(Invalid::new(key, Rule::Range { lo, hi }));
                }
            }
        }
        Ok(Self {
            hand,
            normalisation,
            differenced,
        })
    }

    /// The hand profile.
    pub fn hand(&self) -> &HandProfile {
        &self.hand
    }

    /// The fixed-range normalisation, if any.
    pub fn normalisation(&self) -> Option<Normalisation> {
        self.normalisation
    }

    /// Whether observations are relative to the grasp's first one.
    pub fn differenced(&self) -> bool {
        self.differenced
    }

    /// A feature extractor with these settings.
    pub fn extractor(&self) -> FeatureExtractor {
        FeatureExtractor::new(self.hand.clone(), self.normalisation, self.differenced)
    }
}
