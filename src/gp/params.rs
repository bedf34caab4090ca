//! Hyper-parameters of a STORK-GP model: the raw, serde-facing [`StorkParams`] and the checked
//! [`StorkConfig`] that the rest of the code trusts.
//!
//! Convention: `rho` is the paper's (eq. 14 divides `K - 1` by `rho^2`). The reference C++
//! implementation (OTL) divides by its own parameter directly, so `rho_otl = rho^2`; use
//! [`StorkParams::with_otl_rho`] to convert.

use serde::{Deserialize, Serialize};

/// A hyper-parameter that broke a rule; the message names the field and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HyperParamError {
    /// A real parameter that must be finite and strictly positive was not.
    #[error("`{field}` must be finite and > 0, got {value}")]
    NotPositive {
        /// Field name (snake case, as in the YAML config).
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// An integer parameter that must be at least some minimum was not.
    #[error("`{field}` must be at least {min}, got {value}")]
    TooSmall {
        /// Field name.
        field: &'static str,
        /// Smallest allowed value.
        min: usize,
        /// The rejected value.
        value: usize,
    },
    /// The number of length scales is neither 1 (shared) nor the input dimension (ARD).
    #[error(
        "`length_scales` needs 1 value (shared) or one per input dimension ({dim}), got {got}"
    )]
    LengthScaleCount {
        /// Input dimension D.
        dim: usize,
        /// Number of length scales given.
        got: usize,
    },
    /// The model's matrices, allocated at full capacity when it is built, would exceed
    /// [`MAX_MODEL_VALUES`].
    #[error(
        "`{field}` too large: capacity {capacity}, tau {tau}, input_dim {input_dim} and output_dim \
         {output_dim} need more than {max} values (1 GiB) for the model's matrices"
    )]
    TooLarge {
        /// The field that dominates the size: `capacity`, `tau`, `input_dim` or `output_dim`.
        field: &'static str,
        /// Capacity.
        capacity: usize,
        /// Window length.
        tau: usize,
        /// Input dimension D.
        input_dim: usize,
        /// Output dimension P.
        output_dim: usize,
        /// [`MAX_MODEL_VALUES`].
        max: usize,
    },
}

impl HyperParamError {
    /// The field (snake case, as in the YAML config) that broke the rule.
    pub fn field(&self) -> &'static str {
        match self {
            Self::NotPositive { field, .. }
            | Self::TooSmall { field, .. }
            | Self::TooLarge { field, .. } => field,
            Self::LengthScaleCount { .. } => "length_scales",
        }
    }
}

/// Most `f64` values a model may hold (1 GiB): its `S` and `Q` (`(capacity + 1)^2` each), basis
/// vectors (`(capacity + 1) x tau D`), weights (`(capacity + 1) x P`) and window, all allocated
/// when it is built. Capacity 500 with tau 5 and D = P = 34 needs about 0.6 million.
pub const MAX_MODEL_VALUES: usize = 1 << 27;

/// `f64` values a model with these sizes holds ([`MAX_MODEL_VALUES`]), `None` on overflow.
fn model_values(p: &StorkParams) -> Option<usize> {
    let m = p.capacity.checked_add(1)?;
    let state = p.tau.checked_mul(p.input_dim)?;
    m.checked_mul(m)?
        .checked_mul(2)?
        .checked_add(m.checked_mul(state.checked_add(p.output_dim)?)?)?
        .checked_add(state)
}

/// Raw STORK-GP hyper-parameters, as written in a config file or on the command line. Keys
/// left out of a config file take the [`Default`]: the settings of STORK-TC's experts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StorkParams {
    /// Input dimension D of one time step. Left out of a configuration file it is 0, which the
    /// configuration resolves to the size of the hand's observation.
    #[serde(default)]
    pub input_dim: usize,
    /// Output dimension P (number of predicted values); left out of a configuration file, as
    /// `input_dim`.
    #[serde(default)]
    pub output_dim: usize,
    /// Window length tau (number of time steps in the state, newest first).
    pub tau: usize,
    /// Basis-vector capacity.
    pub capacity: usize,
    /// Length scales: one shared value, or one per input dimension (ARD).
    pub length_scales: Vec<f64>,
    /// Recursion parameter rho (paper convention: `(K - 1) / rho^2`).
    pub rho: f64,
    /// Signal variance sf2 = k(x, x) (OTL's `alpha`).
    pub signal_variance: f64,
    /// Observation noise variance sigma^2.
    pub noise_variance: f64,
    /// Relative novelty threshold: a point becomes a basis vector when gamma >= eps * k(x, x).
    pub novelty_eps: f64,
}

impl Default for StorkParams {
    /// The settings of STORK-TC's experts: the paper's classifier settings (docs/algorithm.md
    /// §5) on the iCub hand's 34-value observation, except a noise variance of 0.1 (see
    /// `config/stork.yaml`).
    fn default() -> Self {
        Self {
            input_dim: crate::tactile::ICUB_OBS_DIM,
            output_dim: crate::tactile::ICUB_OBS_DIM,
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

impl StorkParams {
    /// Sets `rho` from OTL's parameter (which divides by it directly): `rho = sqrt(rho_otl)`.
    pub fn with_otl_rho(mut self, rho_otl: f64) -> Self {
        self.rho = rho_otl.sqrt();
        self
    }

    /// Checks every rule and returns the trusted configuration.
    pub fn validate(&self) -> Result<StorkConfig, HyperParamError> {
        let at_least = |field, min, value| {
            if value < min {
                Err(HyperParamError::TooSmall { field, min, value })
            } else {
                Ok(())
            }
        };
        let positive = |field, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(HyperParamError::NotPositive { field, value })
            }
        };
        at_least("input_dim", 1, self.input_dim)?;
        at_least("output_dim", 1, self.output_dim)?;
        at_least("tau", 1, self.tau)?;
        at_least("capacity", 1, self.capacity)?;
        if model_values(self).is_none_or(|v| v > MAX_MODEL_VALUES) {
            let matrices = self.capacity.checked_add(1).and_then(|m| m.checked_mul(m));
            let field = if matrices.is_none_or(|v| v > MAX_MODEL_VALUES / 2) {
                "capacity"
            } else {
                // Otherwise the window's length dominates; ties name tau.
                [
                    ("output_dim", self.output_dim),
                    ("input_dim", self.input_dim),
                    ("tau", self.tau),
                ]
                .into_iter()
                .max_by_key(|&(_, v)| v)
                .map_or("tau", |(f, _)| f)
            };
            return Err(HyperParamError::TooLarge {
                field,
                capacity: self.capacity,
                tau: self.tau,
                input_dim: self.input_dim,
                output_dim: self.output_dim,
                max: MAX_MODEL_VALUES,
            });
        }
        if self.length_scales.len() != 1 && self.length_scales.len() != self.input_dim {
            return Err(HyperParamError::LengthScaleCount {
                dim: self.input_dim,
                got: self.length_scales.len(),
            });
        }
        for &l in &self.length_scales {
            positive("length_scales", l)?;
        }
        positive("rho", self.rho)?;
        positive("signal_variance", self.signal_variance)?;
        positive("noise_variance", self.noise_variance)?;
        positive("novelty_eps", self.novelty_eps)?;
        let length_scales = if self.length_scales.len() == 1 {
            vec![self.length_scales[0]; self.input_dim]
        } else {
            self.length_scales.clone()
        };
        Ok(StorkConfig {
            raw: self.clone(),
            length_scales,
        })
    }
}

/// Checked STORK-GP hyper-parameters; only [`StorkParams::validate`] makes one.
#[derive(Debug, Clone, PartialEq)]
pub struct StorkConfig {
    raw: StorkParams,
    length_scales: Vec<f64>,
}

impl StorkConfig {
    /// The parameters this configuration was checked from.
    pub fn params(&self) -> &StorkParams {
        &self.raw
    }
    /// Input dimension D.
    pub fn input_dim(&self) -> usize {
        self.raw.input_dim
    }
    /// Output dimension P.
    pub fn output_dim(&self) -> usize {
        self.raw.output_dim
    }
    /// Window length tau.
    pub fn tau(&self) -> usize {
        self.raw.tau
    }
    /// Basis-vector capacity.
    pub fn capacity(&self) -> usize {
        self.raw.capacity
    }
    /// One length scale per input dimension (a shared value is expanded).
    pub fn length_scales(&self) -> &[f64] {
        &self.length_scales
    }
    /// rho, paper convention.
    pub fn rho(&self) -> f64 {
        self.raw.rho
    }
    /// Signal variance sf2.
    pub fn signal_variance(&self) -> f64 {
        self.raw.signal_variance
    }
    /// Noise variance sigma^2.
    pub fn noise_variance(&self) -> f64 {
        self.raw.noise_variance
    }
    /// Relative novelty threshold eps.
    pub fn novelty_eps(&self) -> f64 {
        self.raw.novelty_eps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> StorkParams {
        StorkParams {
            input_dim: 2,
            output_dim: 1,
            tau: 3,
            capacity: 10,
            length_scales: vec![1.0],
            rho: 0.99,
            signal_variance: 1.0,
            noise_variance: 0.01,
            novelty_eps: 1e-4,
        }
    }

    #[test]
    fn sizes_that_cannot_be_allocated_are_refused() {
        let mut p = base();
        p.capacity = 100_000_000;
        let e = p.validate().unwrap_err();
        assert_eq!(e.field(), "capacity");
        assert!(e.to_string().contains("capacity 100000000"), "{e}");
        let mut p = base();
        p.tau = usize::MAX / 2;
        assert_eq!(p.validate().unwrap_err().field(), "tau");
        let mut p = base();
        p.tau = 1 << 24;
        assert_eq!(p.validate().unwrap_err().field(), "tau");
        let mut p = base();
        p.input_dim = usize::MAX;
        assert_eq!(p.validate().unwrap_err().field(), "input_dim");
        let mut p = base();
        (p.input_dim, p.output_dim, p.tau, p.capacity) = (34, 34, 5, 8000);
        assert!(p.validate().is_ok(), "capacity 8000 fits");
    }

    #[test]
    fn shared_length_scale_is_expanded() {
        let cfg = base().validate().unwrap();
        assert_eq!(cfg.length_scales(), &[1.0, 1.0]);
    }

    #[test]
    fn errors_name_field_and_value() {
        let mut p = base();
        p.rho = -2.0;
        let e = p.validate().unwrap_err();
        assert_eq!(e.to_string(), "`rho` must be finite and > 0, got -2");
        let mut p = base();
        p.noise_variance = f64::NAN;
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("noise_variance"));
        let mut p = base();
        p.length_scales = vec![1.0, 2.0, 3.0];
        assert_eq!(
            p.validate().unwrap_err(),
            HyperParamError::LengthScaleCount { dim: 2, got: 3 }
        );
        let mut p = base();
        p.tau = 0;
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("`tau` must be at least 1"));
        let mut p = base();
        p.length_scales = vec![1.0, 0.0];
        assert!(p.validate().is_err());
    }

    #[test]
    fn otl_rho_is_converted() {
        let p = base().with_otl_rho(4.0);
        assert_eq!(p.rho, 2.0);
    }
}
