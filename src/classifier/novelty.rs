//! Novelty of a grasp: how badly the best expert explains it, against how well experts explained
//! their own classes' grasps before learning them (docs/algorithm.md §6).
//!
//! The score is a z-value: `(mean_history - x) / max(sd_history, min_sd)`, with `x` the best
//! class's mean per-step log-likelihood over the grasp. The best class's own history is used
//! once it has `min_history` grasps, otherwise the history of every class pooled.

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

/// Settings of the novelty test.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoveltyParams {
    /// Grasps of history needed before a class's own history is used (and, pooled, before any
    /// grasp can be flagged).
    pub min_history: u32,
    /// Floor on the history's standard deviation, nats per step.
    pub min_sd: f64,
    /// A grasp whose score exceeds this is flagged as a probably unknown object.
    pub threshold: f64,
}

impl Default for NoveltyParams {
    fn default() -> Self {
        Self {
            min_history: 3,
            min_sd: 1.0,
            threshold: 4.0,
        }
    }
}

/// The novelty z-score of a grasp whose best class explained it with `mean_step_ll` nats per
/// step, against `own` (that class's history) or `pooled` (every class's). `None` when neither
/// history has `min_history` values.
pub fn novelty_score(
    params: &NoveltyParams,
    mean_step_ll: f64,
    own: &RunningStats,
    pooled: &RunningStats,
) -> Option<f64> {
    let reference = if own.count() >= params.min_history {
        own
    } else if pooled.count() >= params.min_history {
        pooled
    } else {
        return None;
    };
    Some((reference.mean() - mean_step_ll) / reference.sd().max(params.min_sd))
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
    fn score_uses_own_then_pooled_history() {
        let p = NoveltyParams::default();
        let mut own = RunningStats::default();
        let mut pooled = RunningStats::default();
        assert_eq!(novelty_score(&p, -10.0, &own, &pooled), None);
        [-1.0, -2.0, -3.0].iter().for_each(|&x| pooled.push(x));
        // pooled mean -2, sd 1: a grasp at -10 is 8 sd below.
        assert_eq!(novelty_score(&p, -10.0, &own, &pooled), Some(8.0));
        [-20.0, -20.0, -20.0].iter().for_each(|&x| own.push(x));
        // own history: mean -20, sd 0 floored to 1: the grasp is better than usual.
        assert_eq!(novelty_score(&p, -10.0, &own, &pooled), Some(-10.0));
    }
}
