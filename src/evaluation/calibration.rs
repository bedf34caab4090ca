//! How far a classifier's confidences can be trusted, from its final posterior over each
//! grasp: the expected calibration error (equal-width bins of the top posterior), the Brier
//! score and the log loss of the true class, the reliability diagram, and accuracy against
//! coverage as the confidence threshold moves (docs/algorithm.md §5).

/// One decided grasp: its final posterior's top value, whether that class was right, the
/// posterior of the true class, and the Brier term `sum_k (p_k - [k = truth])^2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scored {
    /// The top posterior (the decision's confidence).
    pub confidence: f64,
    /// Whether the top class is the true one.
    pub correct: bool,
    /// The posterior of the true class (0 when it is not among the classes).
    pub p_true: f64,
    /// The Brier term of this grasp.
    pub brier: f64,
}

impl Scored {
    /// The score of a posterior over classes whose true class is `truth` (`None`: a class the
    /// classifier does not know).
    pub fn of_posterior(posterior: &[f64], truth: Option<usize>) -> Self {
        let top = posterior
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(k, &p)| (k, p));
        let brier = posterior
            .iter()
            .enumerate()
            .map(|(k, &p)| {
                let y = if Some(k) == truth { 1.0 } else { 0.0 };
                (p - y) * (p - y)
            })
            .sum::<f64>()
            + if truth.is_none() { 1.0 } else { 0.0 };
        Self {
            confidence: top.map_or(0.0, |(_, p)| p),
            correct: top.is_some_and(|(k, _)| Some(k) == truth),
            p_true: truth.and_then(|k| posterior.get(k)).copied().unwrap_or(0.0),
            brier,
        }
    }

    /// The score of a decision alone (its confidence and whether it was right): enough for the
    /// ECE, the reliability diagram and accuracy against coverage; its Brier term and the
    /// posterior of the true class are unknown (NaN).
    pub fn of_decision(confidence: f64, correct: bool) -> Self {
        Self {
            confidence,
            correct,
            p_true: f64::NAN,
            brier: f64::NAN,
        }
    }
}

/// Bins of the reliability diagram and of the ECE.
pub const CALIBRATION_BINS: usize = 15;

/// Probabilities below this count as this in the log loss (a posterior of exactly 0 for the
/// true class would make it infinite).
pub const LOG_LOSS_FLOOR: f64 = 1e-15;

/// One bin of a reliability diagram: confidences in `[lo, hi)` (the last bin includes 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bin {
    /// Lower edge.
    pub lo: f64,
    /// Upper edge.
    pub hi: f64,
    /// Grasps in the bin.
    pub count: usize,
    /// Their mean confidence (NaN when empty).
    pub confidence: f64,
    /// Their accuracy (NaN when empty).
    pub accuracy: f64,
}

/// The reliability diagram: `bins` equal-width bins of confidence over [0, 1].
pub fn reliability(scored: &[Scored], bins: usize) -> Vec<Bin> {
    let mut out: Vec<Bin> = (0..bins)
        .map(|b| Bin {
            lo: b as f64 / bins as f64,
            hi: (b + 1) as f64 / bins as f64,
            count: 0,
            confidence: 0.0,
            accuracy: 0.0,
        })
        .collect();
    for s in scored {
        let b = ((s.confidence * bins as f64) as usize).min(bins - 1);
        out[b].count += 1;
        out[b].confidence += s.confidence;
        out[b].accuracy += f64::from(u8::from(s.correct));
    }
    for b in &mut out {
        b.confidence /= b.count as f64;
        b.accuracy /= b.count as f64;
    }
    out
}

/// Expected calibration error: the mean over grasps of |accuracy - confidence| of their bin
/// ([`CALIBRATION_BINS`] equal-width bins); 0 without grasps.
pub fn expected_calibration_error(scored: &[Scored]) -> f64 {
    if scored.is_empty() {
        return 0.0;
    }
    reliability(scored, CALIBRATION_BINS)
        .iter()
        .filter(|b| b.count > 0)
        .map(|b| b.count as f64 * (b.accuracy - b.confidence).abs())
        .sum::<f64>()
        / scored.len() as f64
}

/// Mean Brier score (multi-class: sum over classes of the squared error); 0 without grasps.
pub fn brier(scored: &[Scored]) -> f64 {
    mean(scored.iter().map(|s| s.brier))
}

/// Mean negative log posterior of the true class, floored at [`LOG_LOSS_FLOOR`].
pub fn log_loss(scored: &[Scored]) -> f64 {
    mean(scored.iter().map(|s| -s.p_true.max(LOG_LOSS_FLOOR).ln()))
}

fn mean(values: impl ExactSizeIterator<Item = f64>) -> f64 {
    let n = values.len();
    if n == 0 {
        0.0
    } else {
        values.sum::<f64>() / n as f64
    }
}

/// Accuracy against coverage as the threshold moves: for each distinct confidence, from the
/// highest down, the fraction of grasps at or above it and their accuracy (threshold,
/// coverage, accuracy).
pub fn risk_coverage(scored: &[Scored]) -> Vec<(f64, f64, f64)> {
    let mut sorted: Vec<&Scored> = scored.iter().collect();
    sorted.sort_by(|a, b| b.confidence.total_cmp(&a.confidence));
    let n = scored.len() as f64;
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    let mut hits = 0usize;
    for (i, s) in sorted.iter().enumerate() {
        hits += usize::from(s.correct);
        let last_of_its_value = sorted
            .get(i + 1)
            .is_none_or(|next| next.confidence < s.confidence);
        if last_of_its_value {
            let kept = (i + 1) as f64;
            out.push((s.confidence, kept / n, hits as f64 / kept));
        }
    }
    out
}

/// Area under the ROC curve of a score meant to be higher for `positives` than `negatives`: the
/// probability that a random positive scores above a random negative, ties counting one half
/// (NaN if either set is empty).
pub fn auroc(positives: &[f64], negatives: &[f64]) -> f64 {
    if positives.is_empty() || negatives.is_empty() {
        return f64::NAN;
    }
    let mut negatives = negatives.to_vec();
    negatives.sort_unstable_by(f64::total_cmp);
    let wins: f64 = positives
        .iter()
        .map(|p| {
            let below = negatives.partition_point(|n| n < p);
            let not_above = negatives.partition_point(|n| n <= p);
            below as f64 + 0.5 * (not_above - below) as f64
        })
        .sum();
    wins / (positives.len() * negatives.len()) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(confidence: f64, correct: bool) -> Scored {
        Scored {
            confidence,
            correct,
            p_true: if correct { confidence } else { 0.0 },
            brier: 0.0,
        }
    }

    #[test]
    fn a_perfectly_calibrated_set_has_no_error() {
        // Confidence 0.75 (bin 11 of 15), three of four right.
        let set = [s(0.75, true), s(0.75, true), s(0.75, true), s(0.75, false)];
        assert!(expected_calibration_error(&set).abs() < 1e-12);
        // Always certain, half wrong: an error of 0.5.
        let overconfident = [s(1.0, true), s(1.0, false)];
        assert!((expected_calibration_error(&overconfident) - 0.5).abs() < 1e-12);
        assert_eq!(expected_calibration_error(&[]), 0.0);
    }

    #[test]
    fn bins_cover_zero_to_one_and_one_falls_in_the_last() {
        let r = reliability(&[s(1.0, true), s(0.0, false), s(0.5, true)], 15);
        assert_eq!(r.len(), 15);
        assert_eq!((r[0].lo, r[14].hi), (0.0, 1.0));
        assert_eq!((r[0].count, r[7].count, r[14].count), (1, 1, 1));
        assert!(r[3].confidence.is_nan(), "an empty bin has no mean");
    }

    #[test]
    fn brier_and_log_loss_of_posteriors() {
        let right = Scored::of_posterior(&[0.8, 0.2], Some(0));
        assert!(right.correct && (right.confidence - 0.8).abs() < 1e-12);
        assert!((right.brier - (0.04 + 0.04)).abs() < 1e-12);
        let wrong = Scored::of_posterior(&[1.0, 0.0], Some(1));
        assert!(!wrong.correct && (wrong.brier - 2.0).abs() < 1e-12);
        assert!(
            (log_loss(&[wrong]) - -LOG_LOSS_FLOOR.ln()).abs() < 1e-9,
            "floored"
        );
        assert!((log_loss(&[right]) - -(0.8f64.ln())).abs() < 1e-12);
        let unknown = Scored::of_posterior(&[0.6, 0.4], None);
        assert!(!unknown.correct && unknown.p_true == 0.0);
        assert!((unknown.brier - (0.36 + 0.16 + 1.0)).abs() < 1e-12);
    }

    #[test]
    fn coverage_falls_and_accuracy_follows_as_the_threshold_drops() {
        let set = [s(0.99, true), s(0.9, true), s(0.9, false), s(0.6, false)];
        let rc = risk_coverage(&set);
        assert_eq!(
            rc,
            vec![(0.99, 0.25, 1.0), (0.9, 0.75, 2.0 / 3.0), (0.6, 1.0, 0.5)]
        );
    }

    #[test]
    fn auroc_counts_pairs_with_ties_as_half() {
        assert_eq!(auroc(&[3.0, 4.0], &[1.0, 2.0]), 1.0);
        assert_eq!(auroc(&[1.0], &[2.0]), 0.0);
        // Pairs: (2 vs 1) win, (2 vs 2) tie, (0 vs 1) loss, (0 vs 2) loss: 1.5 / 4.
        assert_eq!(auroc(&[2.0, 0.0], &[1.0, 2.0]), 0.375);
        assert!(auroc(&[], &[1.0]).is_nan());
    }
}
