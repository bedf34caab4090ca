//! The rules a setting can break, shared by every owner of settings (the classifier's
//! decisions, the pipeline's stamps and grasp boundaries, the configuration's hand and node
//! sections), so that an error carries its rule as a value a caller or a test matches on, and
//! its message states the rule and the value found.

use std::fmt;
use thiserror::Error;

/// A rule a setting breaks, with the value found.
#[derive(Clone, Debug, PartialEq)]
pub enum Rule {
    /// Must be a finite number.
    Finite(f64),
    /// Must be finite and greater than 0.
    Positive(f64),
    /// Must be finite and at least 0.
    NonNegative(f64),
    /// Must lie between `lo` and `hi` (`hi` included; `lo` included unless `lo_open`).
    Within {
        /// Lower end.
        lo: f64,
        /// Whether the lower end itself is outside.
        lo_open: bool,
        /// Upper end, included.
        hi: f64,
        /// What the interval's numbers count, or why it ends there (e.g. `" s"`).
        note: &'static str,
        /// The value found.
        got: f64,
    },
    /// A count that must be at least `min`.
    AtLeast {
        /// Smallest allowed count.
        min: u64,
        /// The count found.
        got: u64,
    },
    /// Must not exceed the value of the setting `other` of the same section.
    NotAbove {
        /// The other setting's key.
        other: &'static str,
        /// Its value.
        limit: f64,
        /// The value found.
        got: f64,
    },
    /// A range `[lo, hi]` with finite `lo < hi`.
    Range {
        /// Lower end found.
        lo: f64,
        /// Upper end found.
        hi: f64,
    },
    /// One value for every patch, or one per patch.
    OnePerPatch {
        /// The hand's patches.
        patches: usize,
        /// Values found.
        got: usize,
    },
    /// The size of an observation of the hand, or left out (0).
    ObservationSize {
        /// The hand profile's name.
        hand: String,
        /// The size of its observation.
        size: usize,
        /// The size found.
        got: usize,
    },
    /// A ROS namespace: empty, or starting with `/`.
    Namespace(String),
    /// A tf2 frame id: not empty, no leading `/`, no spaces.
    FrameId(String),
    /// One token of a ROS name: a letter, then letters, digits and `_`.
    RosToken(String),
}

impl fmt::Display for Rule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Finite(v) => write!(f, "must be finite, got {v}"),
            Self::Positive(v) => write!(f, "must be positive and finite, got {v}"),
            Self::NonNegative(v) => write!(f, "must be finite and non-negative, got {v}"),
            Self::Within {
                lo,
                lo_open,
                hi,
                note,
                got,
            } => {
                let open = if *lo_open { '(' } else { '[' };
                write!(f, "must be in {open}{lo}, {hi}]{note}, got {got}")
            }
            Self::AtLeast { min, got } => write!(f, "must be at least {min}, got {got}"),
            Self::NotAbove { other, limit, got } => {
                write!(f, "must not exceed {other} ({limit}), got {got}")
            }
            Self::Range { lo, hi } => {
                write!(f, "must be [lo, hi] with finite lo < hi, got [{lo}, {hi}]")
            }
            Self::OnePerPatch { patches, got } => write!(
                f,
                "needs 1 value (every patch) or one per patch ({patches}), got {got}"
            ),
            Self::ObservationSize { hand, size, got } => write!(
                f,
                "must be {size}, the size of an observation of hand {hand} (or left out), got {got}"
            ),
            Self::Namespace(ns) => write!(f, "must be empty or start with '/', got {ns:?}"),
            Self::FrameId(id) => write!(
                f,
                "must be a frame id (not empty, no leading '/', no spaces), got {id:?}"
            ),
            Self::RosToken(t) => write!(
                f,
                "must be one token of a ROS name (a letter, then letters, digits and '_'), got {t:?}"
            ),
        }
    }
}

impl Rule {
    /// `Positive(v)` unless `v` is finite and greater than 0.
    pub fn positive(v: f64) -> Result<(), Rule> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(Self::Positive(v))
        }
    }

    /// `NonNegative(v)` unless `v` is finite and at least 0.
    pub fn non_negative(v: f64) -> Result<(), Rule> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(Self::NonNegative(v))
        }
    }

    /// `Within` unless `lo <= v <= hi` (`lo < v` with `lo_open`).
    pub fn within(v: f64, lo: f64, lo_open: bool, hi: f64, note: &'static str) -> Result<(), Rule> {
        let above_lo = if lo_open { v > lo } else { v >= lo };
        if above_lo && v <= hi {
            Ok(())
        } else {
            Err(Self::Within {
                lo,
                lo_open,
                hi,
                note,
                got: v,
            })
        }
    }
}

/// A setting that breaks a rule: its key under its owner's section, and the rule.
#[derive(Clone, Debug, PartialEq, Error)]
#[error("{key}: {rule}")]
pub struct Invalid {
    /// The key under the owner's section, e.g. `novelty.min_sd` under `decision.`.
    pub key: &'static str,
    /// The rule broken, with the value found.
    pub rule: Rule,
}

impl Invalid {
    /// The setting `key` breaks `rule`.
    pub fn new(key: &'static str, rule: Rule) -> Self {
        Self { key, rule }
    }
}

/// Names the key of a rule broken.
pub trait AtKey<T> {
    /// The rule broken, at the setting `key`.
    fn at(self, key: &'static str) -> Result<T, Invalid>;
}

impl<T> AtKey<T> for Result<T, Rule> {
    fn at(self, key: &'static str) -> Result<T, Invalid> {
        self.map_err(|rule| Invalid { key, rule })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_state_the_rule_and_the_value() {
        let e = Rule::within(1.5, 0.0, true, 1.0, "").at("confidence_threshold");
        assert_eq!(
            e.unwrap_err().to_string(),
            "confidence_threshold: must be in (0, 1], got 1.5"
        );
        let e = Rule::within(0.0001, 0.001, false, 86_400.0, " s").unwrap_err();
        assert_eq!(e.to_string(), "must be in [0.001, 86400] s, got 0.0001");
        assert_eq!(Rule::within(1.0, 0.0, true, 1.0, ""), Ok(()));
        assert!(Rule::within(0.0, 0.0, true, 1.0, "").is_err());
        assert_eq!(Rule::within(0.0, 0.0, false, 1.0, ""), Ok(()));
    }

    #[test]
    fn the_sign_checks_refuse_what_is_not_finite() {
        for v in [f64::NAN, f64::INFINITY, -1.0] {
            assert!(Rule::non_negative(v).is_err(), "{v}");
            assert!(Rule::positive(v).is_err(), "{v}");
        }
        assert!(Rule::positive(0.0).is_err());
        assert_eq!(Rule::non_negative(0.0), Ok(()));
        assert_eq!(Rule::positive(1e-9), Ok(()));
    }
}
