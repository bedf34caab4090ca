//! The novelty z-score of a grasp: how badly the best expert explains it, against how well
//! experts explained their own classes' grasps before learning them (docs/algorithm.md §6.2).
//! It is published beside the posterior, and a score above `decision.novelty.threshold` flags a
//! grasp novel as the filter's new-object hypothesis does ([`super::new_object`]): the score
//! follows the experts as they learn, the hypothesis is there from the first grasp.
//!
//! The score is a robust z-value: `(median - x) / max(1.4826 MAD, min_sd)`, with `x` the best
//! class's mean per-step log-likelihood over the grasp, and the median and the median absolute
//! deviation (MAD) taken over the own-grasp scores of every class pooled. Pooled, because a
//! class's own few grasps say little about its spread; robust, because the early grasps of each
//! class, scored by an expert that knew one or two grasps, form a long lower tail that would
//! inflate a standard deviation.

use serde::{Deserialize, Serialize};

/// Running mean and variance (Welford's algorithm).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunningStats {
    n: u32,
    mean: f64,
    m2: f64,
}

impl RunningStats {
    /// Adds one value.
    pub fn push(&mut self, x: f64) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
    }

    /// Merges another set of values into this one (Chan et al.'s pairwise update).
    pub fn merge(&mut self, other: &Self) {
        if other.n == 0 {
            return;
        }
        let n = self.n + other.n;
        let d = other.mean - self.mean;
        self.m2 += other.m2 + d * d * self.n as f64 * other.n as f64 / n as f64;
        self.mean += d * other.n as f64 / n as f64;
        self.n = n;
    }

    /// Number of values.
    pub fn count(&self) -> u32 {
        self.n
    }

    /// Mean (0 without values).
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// Sample standard deviation (n - 1; 0 with fewer than two values).
    pub fn sd(&self) -> f64 {
        if self.n < 2 {
            0.0
        } else {
            (self.m2 / (self.n - 1) as f64).sqrt()
        }
    }
}

/// The reference the novelty score compares a grasp with: median and robust spread of the
/// pooled own-grasp scores.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NoveltyReference {
    /// Scores pooled.
    pub count: usize,
    /// Their median.
    pub median: f64,
    /// 1.4826 times their median absolute deviation (the standard deviation for Gaussian
    /// scores).
    pub spread: f64,
}

impl NoveltyReference {
    /// The reference of `scores`, using `scratch` (cleared) to sort; the default (count 0) for
    /// no scores.
    pub fn of_scores<'a>(
        scores: impl IntoIterator<Item = &'a f64>,
        scratch: &mut Vec<f64>,
    ) -> Self {
        scratch.clear();
        scratch.extend(scores.into_iter().filter(|v| v.is_finite()));
        if scratch.is_empty() {
            return Self::default();
        }
        let median = median_in_place(scratch);
        scratch.iter_mut().for_each(|v| *v = (*v - median).abs());
        let mad = median_in_place(scratch);
        Self {
            count: scratch.len(),
            median,
            spread: 1.4826 * mad,
        }
    }
}

/// The median of non-empty finite `values` (reordered).
fn median_in_place(values: &mut [f64]) -> f64 {
    values.sort_unstable_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Settings of the novelty test.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoveltyParams {
    /// Own-grasp scores, pooled over the classes, needed before any grasp can be flagged.
    pub min_history: u32,
    /// Floor on the reference's robust spread, nats per step.
    pub min_sd: f64,
    /// A grasp whose score exceeds this is flagged novel (and passed) whatever the new-object
    /// hypothesis's posterior.
    pub threshold: f64,
}

impl Default for NoveltyParams {
    fn default() -> Self {
        Self {
            min_history: 3,
            min_sd: 1.0,
            threshold: 3.5,
        }
    }
}

/// The novelty z-score of a grasp whose best class explained it with `mean_step_ll` nats per
/// step, against `reference`. `None` while the reference has fewer than `min_history` scores.
pub fn novelty_score(
    params: &NoveltyParams,
    mean_step_ll: f64,
    reference: &NoveltyReference,
) -> Option<f64> {
    (reference.count >= params.min_history as usize)
        .then(|| (reference.median - mean_step_ll) / reference.spread.max(params.min_sd))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welford_and_merge_match_direct_formulas() {
        let xs = [3.0, -1.0, 4.5, 10.0, 2.0];
        let mut all = RunningStats::default();
        xs.iter().for_each(|&x| all.push(x));
        let mean = xs.iter().sum::<f64>() / 5.0;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 4.0;
        assert!((all.mean() - mean).abs() < 1e-14 && (all.sd() - var.sqrt()).abs() < 1e-14);
        let (mut a, mut b) = (RunningStats::default(), RunningStats::default());
        xs[..2].iter().for_each(|&x| a.push(x));
        xs[2..].iter().for_each(|&x| b.push(x));
        a.merge(&b);
        assert_eq!(a.count(), 5);
        assert!((a.mean() - mean).abs() < 1e-14 && (a.sd() - var.sqrt()).abs() < 1e-13);
    }

    #[test]
    fn score_is_a_robust_z_against_the_pooled_scores() {
        let p = NoveltyParams::default();
        let mut scratch = Vec::new();
        let none = NoveltyReference::of_scores(&[], &mut scratch);
        assert_eq!(novelty_score(&p, -10.0, &none), None);
        // Median -2.5, absolute deviations [1.5, 0.5, 0.5, 96.5]: MAD 1; the outlier -99 moves
        // neither, and NaN is left out.
        let r = NoveltyReference::of_scores(&[-1.0, -2.0, -3.0, -99.0, f64::NAN], &mut scratch);
        assert_eq!((r.count, r.median), (4, -2.5));
        assert!((r.spread - 1.4826).abs() < 1e-12, "{r:?}");
        let z = novelty_score(&p, -10.0, &r).unwrap();
        assert!((z - 7.5 / 1.4826).abs() < 1e-12, "{z}");
        // A spread below min_sd is floored.
        let tight = NoveltyReference::of_scores(&[-5.0; 4], &mut scratch);
        assert_eq!(novelty_score(&p, -7.0, &tight), Some(2.0));
    }
}
