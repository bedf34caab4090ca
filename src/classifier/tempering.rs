//! The fitted likelihood temperature (docs/algorithm.md §6.1): eq. 18 treats the 34 outputs of an
//! observation as independent and every step as new evidence, so the log-likelihood sums of a
//! grasp count the same evidence many times over. The posterior uses them scaled by an inverse
//! temperature `beta` in (0, 1], fitted to the log loss of the true labels of grasps already
//! labelled, at several points of each grasp.
//!
//! What a labelled grasp leaves for the fit is its [`Evidence`]: for every other class, the
//! cumulative log-likelihood minus the true class's, at each [checkpoint](checkpoint_slot).

use serde::{Deserialize, Serialize};

/// Checkpoints kept per grasp: after 1, 2, 4, ... 2^(N-2) filter updates, and at the grasp's end.
pub const CHECKPOINTS: usize = 18;
/// Lower bound of the fitted inverse temperature.
pub const MIN_INVERSE_TEMPERATURE: f64 = 1e-6;
/// Weight, in grasps, of the prior on `ln beta` (a unit-variance Gaussian around
/// `ln(1 / outputs)`): with no labelled grasp the fit gives `1 / outputs`, one output's worth of
/// evidence per step; a few grasps outweigh it.
pub const PRIOR_WEIGHT: f64 = 1.0;
/// Labelled grasps of evidence each expert keeps (the most recent).
pub const EVIDENCE_KEPT: usize = 64;
/// Other classes a grasp's evidence keeps: those it came closest to taking the grasp (the largest
/// margins). With more classes known, the others' terms of the log loss are the smallest, and
/// keeping them all would make the evidence grow with the square of the classes.
pub const EVIDENCE_CLASSES: usize = 32;
/// Labelled grasps the fit reads at most, shared among the experts (each its most recent, at
/// least [`MIN_FIT_GRASPS_PER_CLASS`] and at most [`EVIDENCE_KEPT`]): with up to 64 classes,
/// every grasp kept.
pub const FIT_GRASPS: usize = 4096;
/// Labelled grasps of each expert the fit reads at least.
pub const MIN_FIT_GRASPS_PER_CLASS: usize = 4;

/// The most recent grasps of evidence of each of `classes` experts the fit reads.
pub fn fit_grasps_per_class(classes: usize) -> usize {
    (FIT_GRASPS / classes.max(1)).clamp(MIN_FIT_GRASPS_PER_CLASS, EVIDENCE_KEPT)
}

/// The checkpoint slot reached after `updates` filter updates, if it is one: update counts 1, 2,
/// 4, ... fill slots 0, 1, 2, ...; the last slot is the grasp's end.
pub fn checkpoint_slot(updates: u32) -> Option<usize> {
    let slot = updates.checked_ilog2()? as usize;
    (updates.is_power_of_two() && slot < CHECKPOINTS - 1).then_some(slot)
}

/// The checkpoints a grasp of `updates` filter updates (at least 1) has reached: the slots
/// filled, and whether its end is a checkpoint of its own (it is not when the last update filled
/// a slot).
pub fn checkpoints_reached(updates: u32) -> (usize, bool) {
    let filled = (updates.ilog2() as usize + 1).min(CHECKPOINTS - 1);
    (filled, checkpoint_slot(updates).is_none())
}

/// What one labelled grasp says about the classifier's confidence: for each other class known
/// when it was decided, its cumulative log-likelihood minus the true class's at each checkpoint
/// reached (the last value at the grasp's end).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Evidence {
    /// `(class, margins)`: one margin per checkpoint reached, the same count for every class.
    pub others: Vec<(String, Vec<f64>)>,
}

impl Evidence {
    /// Bytes of its labels and margins.
    pub fn bytes(&self) -> usize {
        let f64s = |v: &Vec<f64>| std::mem::size_of_val(v.as_slice());
        self.others.iter().map(|(c, v)| c.len() + f64s(v)).sum()
    }

    /// The evidence of a grasp from each class's cumulative log-likelihoods at the checkpoints
    /// (`(class, values)`, values per checkpoint reached) and the true class's: the margins of
    /// the [`EVIDENCE_CLASSES`] other classes with the largest (their largest over the
    /// checkpoints; the earlier class first among equals), in the order of `scores`. `None` when
    /// the true class is not among them or no other class is.
    pub fn of_grasp<'a>(
        scores: impl IntoIterator<Item = (&'a str, &'a [f64])> + Clone,
        truth: &str,
    ) -> Option<Self> {
        let own = scores.clone().into_iter().find(|(c, _)| *c == truth)?.1;
        let mut others: Vec<(String, Vec<f64>)> = scores
            .into_iter()
            .filter(|(c, v)| *c != truth && v.len() == own.len())
            .map(|(c, v)| {
                (
                    c.to_string(),
                    v.iter().zip(own).map(|(a, b)| a - b).collect(),
                )
            })
            .filter(|(_, d): &(String, Vec<f64>)| d.iter().all(|x| x.is_finite()))
            .collect();
        if others.len() > EVIDENCE_CLASSES {
            let largest = |d: &[f64]| d.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let mut rank: Vec<usize> = (0..others.len()).collect();
            rank.sort_by(|&a, &b| largest(&others[b].1).total_cmp(&largest(&others[a].1)));
            let mut keep = vec![false; others.len()];
            rank[..EVIDENCE_CLASSES]
                .iter()
                .for_each(|&i| keep[i] = true);
            let mut kept = keep.into_iter();
            others.retain(|_| kept.next().unwrap_or(false));
        }
        (!others.is_empty() && !own.is_empty()).then_some(Self { others })
    }
}

/// Log loss of one checkpoint's margins `d` (other classes minus the true one) at inverse
/// temperature `beta`: `ln(1 + sum_c exp(beta d_c))`, stable for large margins.
fn checkpoint_log_loss(beta: f64, d: impl Iterator<Item = f64> + Clone) -> f64 {
    let max = d.clone().fold(0.0f64, |m, x| m.max(beta * x));
    max + ((-max).exp() + d.map(|x| (beta * x - max).exp()).sum::<f64>()).ln()
}

/// The inverse temperature in `[MIN_INVERSE_TEMPERATURE, 1]` minimising the mean log loss of the
/// true labels over the evidence given (each grasp weighs 1, shared among its checkpoints; the
/// caller reads each expert's most recent [`fit_grasps_per_class`]), plus the
/// prior `PRIOR_WEIGHT / 2 (ln beta - ln(1 / outputs))^2`. Only classes for which `known` is
/// true count. Without evidence: `1 / outputs`.
pub fn fit_inverse_temperature<'a>(
    evidence: impl Iterator<Item = &'a Evidence>,
    known: impl Fn(&str) -> bool,
    outputs: usize,
) -> f64 {
    let prior = -(outputs.max(1) as f64).ln();
    // Each grasp's margins against the classes still known, once for every step of the search.
    let grasps: Vec<Vec<&[f64]>> = evidence
        .map(|e| {
            e.others
                .iter()
                .filter(|(c, _)| known(c))
                .map(|(_, d)| d.as_slice())
                .collect::<Vec<_>>()
        })
        .filter(|others| !others.is_empty())
        .collect();
    let objective = |u: f64| {
        let beta = u.exp();
        let mut loss = 0.5 * PRIOR_WEIGHT * (u - prior) * (u - prior);
        for others in &grasps {
            let n = others[0].len();
            let per_grasp: f64 = (0..n)
                .map(|k| checkpoint_log_loss(beta, others.iter().map(|d| d[k])))
                .sum();
            loss += per_grasp / n as f64;
        }
        loss
    };
    golden_section_min(objective, MIN_INVERSE_TEMPERATURE.ln(), 0.0).exp()
}

/// The minimiser of `f` on `[lo, hi]` by golden-section search (to 1e-6 in the argument).
pub(crate) fn golden_section_min(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (hi - r * (hi - lo), lo + r * (hi - lo));
    let (mut fa, mut fb) = (f(a), f(b));
    while hi - lo > 1e-6 {
        if fa <= fb {
            hi = b;
            (b, fb) = (a, fa);
            a = hi - r * (hi - lo);
            fa = f(a);
        } else {
            lo = a;
            (a, fa) = (b, fb);
            b = lo + r * (hi - lo);
            fb = f(b);
        }
    }
    let mid = 0.5 * (lo + hi);
    // The end points are candidates too: the minimum may sit on a bound.
    [(lo, f(lo)), (mid, f(mid)), (hi, f(hi))]
        .into_iter()
        .fold(
            (mid, f64::INFINITY),
            |best, c| if c.1 < best.1 { c } else { best },
        )
        .0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checkpoints_are_powers_of_two() {
        let slots: Vec<(u32, usize)> = (0..20)
            .filter_map(|u| checkpoint_slot(u).map(|s| (u, s)))
            .collect();
        assert_eq!(slots, [(1, 0), (2, 1), (4, 2), (8, 3), (16, 4)]);
        assert_eq!(checkpoint_slot(1 << 16), Some(16));
        assert_eq!(checkpoint_slot(1 << 17), None); // the last slot is the grasp's end
                                                    // The end is a checkpoint of its own unless the last update filled a slot.
        assert_eq!(checkpoints_reached(1), (1, false));
        assert_eq!(checkpoints_reached(3), (2, true));
        assert_eq!(checkpoints_reached(1 << 16), (17, false));
        assert_eq!(checkpoints_reached((1 << 17) + 5), (17, true));
    }

    #[test]
    fn evidence_is_margins_against_the_truth() {
        let scores = [("a", &[-1.0, -5.0][..]), ("b", &[-2.0, -3.0][..])];
        let e = Evidence::of_grasp(scores.iter().copied(), "b").unwrap();
        assert_eq!(e.others, [("a".to_string(), vec![1.0, -2.0])]);
        assert!(Evidence::of_grasp(scores.iter().copied(), "c").is_none());
        assert!(Evidence::of_grasp(scores[..1].iter().copied(), "a").is_none());
    }

    #[test]
    fn evidence_keeps_the_closest_classes_and_the_fit_a_bounded_share_of_grasps() {
        // 40 other classes: class i scores -i at the first checkpoint and -100 + i at the
        // second, so its largest margin is max(-i, i - 100) against a truth at 0.
        let names: Vec<String> = (0..40).map(|i| format!("c{i:02}")).collect();
        let values: Vec<[f64; 2]> = (0..40)
            .map(|i| [-f64::from(i), f64::from(i) - 100.0])
            .collect();
        let truth = [0.0, 0.0];
        let scores = names
            .iter()
            .zip(&values)
            .map(|(n, v)| (n.as_str(), &v[..]))
            .chain([("truth", &truth[..])]);
        let e = Evidence::of_grasp(scores, "truth").unwrap();
        let kept: Vec<&str> = e.others.iter().map(|(c, _)| c.as_str()).collect();
        // Largest margins: c00 (0), c39 (-1), c01 (-1), c38 (-2), ... 32 of them, in order.
        let largest = |i: i32| (-i).max(i - 100);
        let mut want: Vec<usize> = (0..40).collect();
        want.sort_by_key(|&i| (-largest(i as i32), i));
        want.truncate(EVIDENCE_CLASSES);
        want.sort();
        assert_eq!(
            kept,
            want.iter().map(|&i| names[i].as_str()).collect::<Vec<_>>()
        );
        assert_eq!(e.others[0].1, [0.0, -100.0]);
        // Up to 33 classes, every other class is kept.
        let few = names
            .iter()
            .zip(&values)
            .take(EVIDENCE_CLASSES)
            .map(|(n, v)| (n.as_str(), &v[..]));
        let e = Evidence::of_grasp(few.chain([("truth", &truth[..])]), "truth").unwrap();
        assert_eq!(e.others.len(), EVIDENCE_CLASSES);
        let shares: Vec<usize> = [1, 10, 64, 65, 100, 1000, 100_000]
            .map(fit_grasps_per_class)
            .to_vec();
        assert_eq!(shares, [64, 64, 64, 63, 40, 4, 4]);
    }

    fn grasp(margin: f64) -> Evidence {
        Evidence {
            others: vec![("other".into(), vec![margin])],
        }
    }

    #[test]
    fn no_evidence_gives_the_prior() {
        let beta = fit_inverse_temperature([].iter(), |_| true, 34);
        assert!((beta - 1.0 / 34.0).abs() < 1e-5, "{beta}");
    }

    #[test]
    fn confident_mistakes_lower_the_temperature_fit() {
        // Grasps won by 200 nats, and one lost by 200: the loss is minimised by a beta that
        // keeps that mistake from costing much, far below the prior's 1/34.
        let mut ev: Vec<Evidence> = (0..20).map(|_| grasp(-200.0)).collect();
        ev.push(grasp(200.0));
        let beta = fit_inverse_temperature(ev.iter(), |_| true, 34);
        // The fitted posterior of the true class for the winning grasps: p = 1 / (1 + e^(-200 b)).
        let p_right = 1.0 / (1.0 + (-200.0 * beta).exp());
        assert!(
            beta < 1.0 / 34.0 && p_right > 0.8 && p_right < 0.99,
            "{beta} {p_right}"
        );
        // Grasps that are all right push beta up to its bound of 1.
        let right: Vec<Evidence> = (0..200).map(|_| grasp(-5.0)).collect();
        let beta = fit_inverse_temperature(right.iter(), |_| true, 34);
        assert!(beta > 0.5, "{beta}");
        // Forgotten classes do not count: only the prior is left.
        let beta = fit_inverse_temperature(ev.iter(), |c| c != "other", 34);
        assert!((beta - 1.0 / 34.0).abs() < 1e-5, "{beta}");
    }

    #[test]
    fn the_fit_minimises_the_penalised_log_loss() {
        // Grasps of 1 to 6 checkpoints against 1 to 3 other classes: each grasp weighs 1 whatever
        // its checkpoints (a sum over checkpoints instead of their mean gives beta near 0.096,
        // not 0.063), and each checkpoint's loss sums over the classes. "gone" is forgotten.
        let margins: [&[&[f64]]; 6] = [
            &[&[-2.0, -9.0, -30.0, -61.0], &[3.0, -4.0, -18.0, -40.0]],
            &[&[-1.0, -6.0], &[-5.0, -12.0], &[0.5, -2.0]],
            &[&[4.0, 7.0, -3.0, -20.0, -55.0, -90.0]],
            &[&[-8.0], &[-14.0]],
            &[&[1.0, -3.0, -11.0], &[-2.0, 5.0, 9.0]],
            &[
                &[-20.0, -45.0, -80.0, -150.0, -300.0],
                &[-6.0, -25.0, -60.0, -110.0, -240.0],
                &[-3.0, -1.0, -70.0, -130.0, -260.0],
            ],
        ];
        let mut ev: Vec<Evidence> = margins
            .iter()
            .map(|classes| Evidence {
                others: classes
                    .iter()
                    .enumerate()
                    .map(|(c, d)| (format!("class{c}"), d.to_vec()))
                    .collect(),
            })
            .collect();
        ev[0].others.push(("gone".into(), vec![500.0; 4]));
        let loss = |beta: f64| {
            let u = beta.ln();
            let data: f64 = margins
                .iter()
                .map(|classes| {
                    let n = classes[0].len();
                    let per_checkpoint = (0..n).map(|k| {
                        (1.0 + classes.iter().map(|d| (beta * d[k]).exp()).sum::<f64>()).ln()
                    });
                    per_checkpoint.sum::<f64>() / n as f64
                })
                .sum();
            0.5 * PRIOR_WEIGHT * (u + 34f64.ln()).powi(2) + data
        };
        let beta = fit_inverse_temperature(ev.iter(), |c| c != "gone", 34);
        for b in [beta * 0.99, beta * 1.01, 1e-6, 1.0] {
            assert!(loss(beta) <= loss(b) + 1e-9, "{beta} vs {b}");
        }
        // The minimum of the loss on a grid of ln beta over [ln 1e-6, 0].
        let lo = MIN_INVERSE_TEMPERATURE.ln();
        let grid = (0..=100_000)
            .map(|i| lo - lo * f64::from(i) / 1e5)
            .min_by(|a, b| loss(a.exp()).total_cmp(&loss(b.exp())))
            .unwrap();
        assert!((beta.ln() - grid).abs() < 1e-3, "{beta} vs {}", grid.exp());
        assert!((beta - 0.0634).abs() < 1e-3, "{beta}");
    }
}
