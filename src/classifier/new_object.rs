//! The hypothesis "an object not yet taught" (docs/algorithm.md §6.5): the Bayes filter weighs
//! it beside the taught classes from the first step of the first grasp.
//!
//! - Its prior is the Chinese-restaurant process's `alpha / (n + alpha)` after `n` labelled
//!   grasps ([`new_object_prior`]), with `alpha` fitted to how many of them named a new class
//!   ([`fit_concentration`]).
//! - Its likelihood is that of a model that knows no object: the next observation is where the
//!   last one was, each output give or take `spread` times the mean squared one-step change of
//!   the grasps labelled so far ([`ChangeScale`]), scored by the same density as the experts.

use super::expert::Residuals;
use super::tempering::golden_section_min;
use super::OutputDensity;
use serde::{Deserialize, Serialize};

/// The name under which the new-object hypothesis appears in a grasp's scores and evidence: no
/// class can have it (a label must not be empty).
pub const NEW_OBJECT: &str = "";

/// Settings of the new-object hypothesis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NewObjectParams {
    /// Whether the filter weighs the hypothesis at all (false: the posterior is over the taught
    /// classes only, as the paper's).
    pub enabled: bool,
    /// How many mean squared one-step changes each output's scale under the hypothesis spans.
    pub spread: f64,
}

impl Default for NewObjectParams {
    fn default() -> Self {
        Self {
            enabled: true,
            spread: 50.0,
        }
    }
}

/// Lower and upper bounds of the fitted concentration `alpha`.
const CONCENTRATION_BOUNDS: (f64, f64) = (1e-3, 1e3);

/// The concentration `alpha` of the Chinese-restaurant process that best explains `labels`
/// labelled grasps having named `classes` distinct classes: the maximiser of
/// `classes ln alpha + ln Gamma(alpha) - ln Gamma(alpha + labels)` (the process's probability of
/// the label sequence, up to terms without `alpha`), plus a unit-variance Gaussian prior on
/// `ln alpha` centred on 0, worth one grasp, which keeps a history of new classes only (the
/// first grasps of every robot) from sending `alpha` to infinity. 1 without labels.
pub fn fit_concentration(labels: u64, classes: usize) -> f64 {
    if labels == 0 {
        return 1.0;
    }
    let (n, k) = (labels as f64, classes as f64);
    let objective = |u: f64| {
        let a = u.exp();
        -(k * u + super::ln_gamma(a) - super::ln_gamma(a + n)) + 0.5 * u * u
    };
    let (lo, hi) = CONCENTRATION_BOUNDS;
    golden_section_min(objective, lo.ln(), hi.ln()).exp()
}

/// The prior probability that the next grasp is of an object not yet taught, after `labels`
/// labelled grasps of `classes` classes: `alpha / (labels + alpha)` with `alpha` from
/// [`fit_concentration`]; 1 with no class taught.
pub fn new_object_prior(labels: u64, classes: usize) -> f64 {
    if classes == 0 {
        return 1.0;
    }
    let a = fit_concentration(labels, classes);
    a / (labels as f64 + a)
}

/// Each output's scale under the new-object hypothesis: `spread` times the mean squared one-step
/// change of that output over the grasps labelled so far (pooled over classes), plus `floor`
/// (the experts' noise variance), so that an output that never moved still has a scale.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ChangeScale {
    scale: Vec<f64>,
}

impl ChangeScale {
    /// The scale from the one-step changes of every class's labelled grasps.
    pub fn pooled<'a>(
        changes: impl IntoIterator<Item = &'a Residuals>,
        dim: usize,
        spread: f64,
        floor: f64,
    ) -> Self {
        let mut sum = vec![0.0; dim];
        let mut steps = 0u64;
        for c in changes {
            if c.steps() == 0 || c.dim() != dim {
                continue;
            }
            for (k, s) in sum.iter_mut().enumerate() {
                *s += c.sum_sq(k);
            }
            steps += c.steps();
        }
        let scale = sum
            .iter()
            .map(|s| match steps {
                0 => floor,
                n => spread * s / n as f64 + floor,
            })
            .collect();
        Self { scale }
    }

    /// The scale of every output.
    pub fn scale(&self) -> &[f64] {
        &self.scale
    }

    /// The log-likelihood of `observation` under the hypothesis, `previous` being the grasp's
    /// observation before it: `density` centred on `previous` with these scales.
    pub fn log_likelihood(
        &self,
        density: &OutputDensity,
        observation: &[f64],
        previous: &[f64],
    ) -> f64 {
        density.log_likelihood(observation, previous, 0.0, &self.scale)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_prior_follows_how_often_labels_named_a_new_class() {
        assert_eq!(new_object_prior(0, 0), 1.0);
        assert_eq!(new_object_prior(5, 0), 1.0);
        // Every label a new class: alpha large, the next grasp more likely new than not.
        let all_new = new_object_prior(10, 10);
        assert!(all_new > 0.5 && all_new < 1.0, "{all_new}");
        // 10 classes in 200 labels: about the rate seen.
        let settled = new_object_prior(200, 10);
        assert!(settled > 0.005 && settled < 0.05, "{settled}");
        // One class over and over: the prior falls with every label.
        let (a, b) = (new_object_prior(5, 1), new_object_prior(50, 1));
        assert!(b < a && b < 0.05, "{a} {b}");
    }

    #[test]
    fn the_concentration_maximises_the_penalised_likelihood() {
        for (n, k) in [(1u64, 1usize), (10, 10), (40, 7), (200, 10)] {
            let f = |a: f64| {
                k as f64 * a.ln() + super::super::ln_gamma(a)
                    - super::super::ln_gamma(a + n as f64)
                    - 0.5 * a.ln() * a.ln()
            };
            let a = fit_concentration(n, k);
            for b in [a * 0.9, a * 1.1] {
                assert!(f(a) >= f(b) - 1e-9, "n {n} k {k}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn the_scale_pools_the_changes_of_every_class() {
        let mut a = Residuals::default();
        a.add(&[4.0, 0.0], 2);
        let mut b = Residuals::default();
        b.add(&[8.0, 0.0], 2);
        let s = ChangeScale::pooled([&a, &b, &Residuals::default()], 2, 10.0, 0.1);
        assert_eq!(s.scale(), [10.0 * 12.0 / 4.0 + 0.1, 0.1]);
        // Nothing labelled: the floor alone.
        let none = ChangeScale::pooled([], 2, 10.0, 0.1);
        assert_eq!(none.scale(), [0.1, 0.1]);
        // Centred on the previous observation.
        let d = OutputDensity::student_t(1.0);
        let at = s.log_likelihood(&d, &[1.0, 2.0], &[1.0, 2.0]);
        let off = s.log_likelihood(&d, &[2.0, 2.0], &[1.0, 2.0]);
        assert!(at > off);
        assert_eq!(
            at,
            d.log_likelihood(&[0.0, 0.0], &[0.0, 0.0], 0.0, s.scale())
        );
    }
}
