//! Observations from the hand (docs/algorithm.md §1): 9 joint encoders and 5 x 12 fingertip
//! taxels reduced to one 34-value observation per time step.
//!
//! Per finger (thumb, index, middle, ring, little) the 12 pressures give five moments: mean,
//! standard deviation (n - 1), skewness (population), max and min. The raw-taxel convention, an
//! optional fixed-range normalisation and the differenced mode (o_t - o_first) are options of
//! [`FeatureExtractor`].

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Joint encoders per observation (iCub right hand, arm joints 7-15).
pub const N_ENCODERS: usize = 9;
/// Fingertips per hand.
pub const N_FINGERS: usize = 5;
/// Taxels per fingertip.
pub const TAXELS_PER_FINGER: usize = 12;
/// Moments per fingertip: mean, std, skewness, max, min.
pub const MOMENTS_PER_FINGER: usize = 5;
/// Values per observation: encoders, then the moments of each finger.
pub const OBS_DIM: usize = N_ENCODERS + N_FINGERS * MOMENTS_PER_FINGER;
/// Default fingertip names, in observation order.
pub const FINGER_NAMES: [&str; N_FINGERS] = ["thumb", "index", "middle", "ring", "little"];
/// Names of the five moments, in observation order.
pub const MOMENT_NAMES: [&str; MOMENTS_PER_FINGER] = ["mean", "std", "skewness", "max", "min"];

/// One observation of the hand: 34 features.
pub type Observation = [f64; OBS_DIM];

/// One time slice as the hand reports it: encoder values and raw taxel readings.
#[derive(Clone, Debug, PartialEq)]
pub struct RawSlice {
    /// Joint encoder values, degrees.
    pub encoders: [f64; N_ENCODERS],
    /// Raw taxel readings per finger, thumb first.
    pub taxels: [[f64; TAXELS_PER_FINGER]; N_FINGERS],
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
        /// Encoder index, 0-8.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A taxel reading is NaN or infinite.
    #[error("taxel {taxel} of finger {finger} is {value}: taxel readings must be finite")]
    NonFiniteTaxel {
        /// Finger name.
        finger: &'static str,
        /// Taxel index, 0-11.
        taxel: usize,
        /// The value.
        value: f64,
    },
}

/// The five moments of one fingertip's pressures: mean, standard deviation (n - 1 denominator),
/// skewness (population: m3 / m2^(3/2)), max, min. A non-finite moment becomes 0
/// (docs/algorithm.md §1).
pub fn finger_moments(p: &[f64; TAXELS_PER_FINGER]) -> [f64; MOMENTS_PER_FINGER] {
    moments(p)
}

/// Mean, standard deviation (n - 1), population skewness, max and min of any non-empty list
/// of values; a non-finite moment (one value, equal values) becomes 0.
pub fn moments(values: &[f64]) -> [f64; MOMENTS_PER_FINGER] {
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
    convention: TaxelConvention,
    normalisation: Option<Normalisation>,
    differenced: bool,
    first: Option<Observation>,
}

impl FeatureExtractor {
    /// A new extractor; call [`start_grasp`](Self::start_grasp) before each grasp.
    pub fn new(
        convention: TaxelConvention,
        normalisation: Option<Normalisation>,
        differenced: bool,
    ) -> Self {
        Self {
            convention,
            normalisation,
            differenced,
            first: None,
        }
    }

    /// The raw-taxel convention.
    pub fn convention(&self) -> TaxelConvention {
        self.convention
    }

    /// Whether observations are differenced against the grasp's first one.
    pub fn differenced(&self) -> bool {
        self.differenced
    }

    /// Forgets the grasp's first observation (the differenced mode's origin).
    pub fn start_grasp(&mut self) {
        self.first = None;
    }

    /// The observation of one slice (docs/algorithm.md §1): encoders, then each finger's
    /// moments; normalised if configured; minus the grasp's first observation in the
    /// differenced mode.
    pub fn observe(&mut self, slice: &RawSlice) -> Result<Observation, FeatureError> {
        let mut o = self.absolute(slice)?;
        if self.differenced {
            match &self.first {
                None => {
                    self.first = Some(o);
                    o = [0.0; OBS_DIM];
                }
                Some(first) => o.iter_mut().zip(first).for_each(|(v, f)| *v -= f),
            }
        }
        Ok(o)
    }

    /// The observation before differencing.
    fn absolute(&self, slice: &RawSlice) -> Result<Observation, FeatureError> {
        let mut o = [0.0; OBS_DIM];
        for (index, &value) in slice.encoders.iter().enumerate() {
            if !value.is_finite() {
                return Err(FeatureError::NonFiniteEncoder { index, value });
            }
            o[index] = value;
        }
        for (f, raw) in slice.taxels.iter().enumerate() {
            let mut p = [0.0; TAXELS_PER_FINGER];
            for (taxel, (&value, out)) in raw.iter().zip(&mut p).enumerate() {
                if !value.is_finite() {
                    return Err(FeatureError::NonFiniteTaxel {
                        finger: FINGER_NAMES[f],
                        taxel,
                        value,
                    });
                }
                *out = self.convention.pressure(value);
            }
            let base = N_ENCODERS + f * MOMENTS_PER_FINGER;
            o[base..base + MOMENTS_PER_FINGER].copy_from_slice(&finger_moments(&p));
        }
        if let Some(n) = &self.normalisation {
            normalise(n, &mut o);
        }
        Ok(o)
    }
}

/// Applies a fixed-range normalisation in place.
fn normalise(n: &Normalisation, o: &mut Observation) {
    let [elo, ehi] = n.encoder_range;
    let [plo, phi] = n.pressure_range;
    for v in &mut o[..N_ENCODERS] {
        *v = (*v - elo) / (ehi - elo);
    }
    for finger in o[N_ENCODERS..].chunks_exact_mut(MOMENTS_PER_FINGER) {
        for (m, v) in finger.iter_mut().enumerate() {
            match m {
                1 => *v /= phi - plo,
                2 => {}
                _ => *v = (*v - plo) / (phi - plo),
            }
        }
    }
}

/// The names of the 34 features, e.g. `encoder3`, `index_skewness`.
pub fn feature_names() -> Vec<String> {
    let mut names: Vec<String> = (0..N_ENCODERS).map(|i| format!("encoder{i}")).collect();
    for finger in FINGER_NAMES {
        names.extend(MOMENT_NAMES.iter().map(|m| format!("{finger}_{m}")));
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_of_a_hand_computed_case() {
        // p = 1..=12: mean 6.5, sum of squared deviations 143, symmetric so skewness 0.
        let p: [f64; 12] = std::array::from_fn(|i| (i + 1) as f64);
        let m = finger_moments(&p);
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
        let m = finger_moments(&p);
        assert!((m[2] - 110.0 / 11.0f64.powf(1.5)).abs() < 1e-12);
        let flat = finger_moments(&[240.0; 12]);
        assert_eq!(flat, [240.0, 0.0, 0.0, 240.0, 240.0]);
    }

    #[test]
    fn differenced_mode_starts_at_zero() {
        let slice = |shift: f64| RawSlice {
            encoders: [10.0 + shift; 9],
            taxels: [std::array::from_fn(|i| 240.0 - i as f64 - shift); 5],
        };
        let mut fx = FeatureExtractor::new(TaxelConvention::DATASET, None, true);
        fx.start_grasp();
        assert_eq!(fx.observe(&slice(0.0)).unwrap(), [0.0; OBS_DIM]);
        let o = fx.observe(&slice(2.0)).unwrap();
        assert_eq!(o[0], 2.0);
        assert_eq!(o[N_ENCODERS], 2.0); // thumb mean pressure rose by 2
        assert_eq!(o[N_ENCODERS + 1], 0.0); // its spread did not change
    }

    #[test]
    fn conventions_and_errors() {
        assert_eq!(TaxelConvention::DATASET.pressure(240.0), 15.0);
        assert_eq!(TaxelConvention::Compensated.pressure(15.0), 15.0);
        let mut slice = RawSlice {
            encoders: [0.0; 9],
            taxels: [[240.0; 12]; 5],
        };
        slice.taxels[2][7] = f64::NAN;
        let mut fx = FeatureExtractor::new(TaxelConvention::DATASET, None, false);
        let err = fx.observe(&slice).unwrap_err().to_string();
        assert!(err.contains("taxel 7 of finger middle"), "{err}");
        slice.taxels[2][7] = 1.0;
        slice.encoders[4] = f64::INFINITY;
        let err = fx.observe(&slice).unwrap_err().to_string();
        assert!(err.contains("encoder 4 is inf"), "{err}");
    }

    #[test]
    fn normalisation_maps_ranges() {
        let n = Normalisation {
            encoder_range: [0.0, 100.0],
            pressure_range: [0.0, 200.0],
        };
        let slice = RawSlice {
            encoders: [50.0; 9],
            taxels: [std::array::from_fn(|i| 255.0 - (i + 1) as f64 * 10.0); 5],
        };
        let mut fx = FeatureExtractor::new(TaxelConvention::DATASET, Some(n), false);
        let o = fx.observe(&slice).unwrap();
        assert_eq!(o[0], 0.5);
        assert!((o[N_ENCODERS] - 65.0 / 200.0).abs() < 1e-15);
        assert_eq!(o[N_ENCODERS + 3], 120.0 / 200.0);
        assert_eq!(feature_names().len(), OBS_DIM);
    }
}
