//! The online evaluation protocol of docs/algorithm.md §5 (paper Table II, Fig. 7) over an
//! in-memory dataset, with STORK-TC and the nearest-class-mean baseline run side by side on the
//! same presentation order and the same (optionally perturbed) sensor streams.
//!
//! Per repeat: phase 1 presents one random grasp of each class (in random class order) and
//! labels it; phase 2 presents the remaining grasps stratified: in rounds holding one grasp of
//! every class that has grasps left, each round in random order. Each phase-2 grasp is
//! classified, then its true label is taught. With unknown classes, some classes chosen at random
//! per repeat are never taught: their phase-1 grasp is left out and their phase-2 grasps are
//! classified (and scored for novelty) but never labelled.

pub mod baseline;
pub mod calibration;
pub mod offline;

use crate::classifier::{ClassifyError, DecisionConfig, StorkTc};
use crate::dataset::{Dataset, Grasp};
use crate::gp::{Precision, StorkConfig};
use crate::rng::SplitMix64;
use crate::tactile::FeatureSettings;
use crate::tactile::{FeatureError, Observation, RawSlice};
use baseline::{average_observation, NearestClassMean};
use calibration::Scored;
use std::time::Instant;
use thiserror::Error;

/// Fractions of each grasp used for the "first part of the grasp" accuracies.
pub const FIRST_FRACTIONS: [f64; 3] = [0.2, 0.3, 0.5];
/// Phase-2 trials per block of the accuracy-by-block curve.
pub const BLOCK_TRIALS: usize = 10;

/// Sensor perturbations applied to the raw streams (raw taxel units).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Perturbation {
    /// Standard deviation of white noise added to every raw taxel reading.
    pub taxel_noise_sd: f64,
    /// Baseline drift of every raw taxel over the whole session, growing linearly with the
    /// presentation index (negative: readings sink, i.e. apparent pressure rises).
    pub taxel_drift: f64,
}

/// Settings of an evaluation.
#[derive(Clone, Debug)]
pub struct EvalSettings {
    /// Repeats (shuffles).
    pub repeats: usize,
    /// Seed of the first repeat; repeat r uses `seed + r`.
    pub seed: u64,
    /// Feature settings (differenced mode among them).
    pub features: FeatureSettings,
    /// Configuration of every expert.
    pub expert: StorkConfig,
    /// The precision of the copy of each expert's model that its predictions read.
    pub prediction_precision: Precision,
    /// Decision settings.
    pub decision: DecisionConfig,
    /// Sensor perturbations.
    pub perturbation: Perturbation,
    /// Number of grasps whose posterior over time is kept from the first repeat.
    pub traces: usize,
    /// Classes never taught in each repeat (chosen at random per repeat).
    pub unknown_classes: usize,
    /// Teach early, test late: the protocol teaches only the grasps of `teach` trials, then
    /// presents those of `test` trials, never labelled (`None`: the protocol of every trial).
    pub split: Option<TrialSplit>,
}

/// The trials a teach-early, test-late repeat teaches and tests (inclusive ranges).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TrialSplit {
    /// Trials taught, first and last.
    pub teach: (u32, u32),
    /// Trials tested (never labelled), first and last.
    pub test: (u32, u32),
}

/// An evaluation that cannot run.
#[derive(Debug, Error)]
pub enum EvalError {
    /// Fewer than two classes.
    #[error("the dataset has {0} class(es): the protocol needs at least 2")]
    TooFewClasses(usize),
    /// Too many unknown classes: at least two must be taught.
    #[error("{unknown} unknown classes of {classes}: at least 2 classes must be taught")]
    TooManyUnknown {
        /// Unknown classes asked for.
        unknown: usize,
        /// Classes in the dataset.
        classes: usize,
    },
    /// A class has a single grasp: nothing is left for phase 2.
    #[error("class {0:?} has one grasp: the protocol needs at least 2 per class")]
    TooFewGrasps(String),
    /// A slice gives no observation.
    #[error("{class}_{trial}, slice {slice}: {source}")]
    Feature {
        /// Class of the grasp.
        class: String,
        /// Trial number.
        trial: u32,
        /// Slice index, 0-based.
        slice: usize,
        /// The feature error.
        source: FeatureError,
    },
    /// The classifier refused a step.
    #[error(transparent)]
    Classify(#[from] ClassifyError),
}

/// One model's accuracy figures for one repeat.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Accuracies {
    /// Accuracy over all of phase 2.
    pub all: f64,
    /// Accuracy over the final 20% of phase 2.
    pub final20: f64,
    /// Accuracy using only the first 20%, 30%, 50% of each grasp.
    pub first: [f64; 3],
    /// Accuracy per block of [`BLOCK_TRIALS`] phase-2 trials.
    pub blocks: Vec<f64>,
}

/// The posterior over time of one grasp.
#[derive(Clone, Debug, PartialEq)]
pub struct PosteriorTrace {
    /// True class.
    pub class: String,
    /// Trial number.
    pub trial: u32,
    /// The classes, in posterior order.
    pub classes: Vec<String>,
    /// Posterior after each observation.
    pub posteriors: Vec<Vec<f64>>,
}

/// What the classifier decided on one grasp of a repeat (every grasp, both phases).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GraspOutcome {
    /// The grasp's true class.
    pub class: String,
    /// Its trial number.
    pub trial: u32,
    /// Presented in phase 2.
    pub phase2: bool,
    /// Its class is never taught in this repeat.
    pub unknown: bool,
    /// Its class had no expert when it was presented, and another class had one: an object not
    /// yet taught (every grasp of a never-taught class, the first of each other class but the
    /// first grasp of all).
    pub new: bool,
    /// The posterior probability the classifier gave to an object not yet taught.
    pub new_probability: f64,
    /// The decision at the end of the grasp.
    pub label: String,
    /// The posterior of `label` (over the taught classes and an object not yet taught).
    pub confidence: f64,
    /// Passed on (confidence below the threshold).
    pub passed: bool,
    /// Flagged as an unknown object.
    pub novel: bool,
    /// The novelty score.
    pub novelty: f64,
    /// The early decision, if one was made: its label and the observations seen.
    pub early: Option<(String, u32)>,
    /// The final posterior of the taught classes, in the order of `classes`.
    pub posterior: Vec<f64>,
    /// The classes known during the grasp.
    pub classes: Vec<String>,
}

/// The results of one repeat.
#[derive(Clone, Debug, PartialEq)]
pub struct RepeatResult {
    /// STORK-TC.
    pub stork: Accuracies,
    /// The nearest-class-mean baseline on the same streams.
    pub baseline: Accuracies,
    /// STORK-TC accuracy over the grasps it did not pass on (confidence threshold).
    pub accuracy_thresholded: f64,
    /// Fraction of grasps not passed on.
    pub coverage_thresholded: f64,
    /// Accuracy of the early decisions made.
    pub early_accuracy: f64,
    /// Fraction of grasps with an early decision.
    pub early_coverage: f64,
    /// Mean fraction of the grasp seen when the early decision was made.
    pub early_fraction: f64,
    /// Fraction of phase-2 grasps of known classes flagged novel: false alarms.
    pub novel_flag_rate: f64,
    /// The fraction of the grasp seen at each early decision.
    pub early_fractions: Vec<f64>,
    /// The classes never taught in this repeat.
    pub unknown: Vec<String>,
    /// Fraction of the grasps of unknown classes flagged novel (NaN without unknown classes).
    pub novelty_recall: f64,
    /// Area under the ROC curve of the novelty score, unknown against known grasps (NaN without
    /// unknown classes).
    pub novelty_auroc: f64,
    /// The true class's mean per-step log-likelihood on the known phase-2 grasps, scored before
    /// learning them (the prequential fit of the experts: labels used, decisions not).
    pub own_log_likelihood: f64,
    /// The inverse temperature of the likelihood at the end of the repeat.
    pub inverse_temperature: f64,
    /// Each phase-2 grasp's final posterior, scored against its true class.
    pub scored: Vec<Scored>,
    /// Grasps of objects not yet taught (see [`GraspOutcome::new`]).
    pub new_objects: usize,
    /// Their fraction flagged novel.
    pub new_object_recall: f64,
    /// Their fraction claimed as a known class: at or above the threshold at the end, or named
    /// by an early decision.
    pub new_object_claimed: f64,
    /// Every grasp presented with at least one class taught, its final posterior over the
    /// taught classes and "not yet taught" scored against its truth (a class, or new).
    pub open_scored: Vec<Scored>,
    /// Expected calibration error of `open_scored`.
    pub open_expected_calibration_error: f64,
    /// Its mean Brier score.
    pub open_brier: f64,
    /// Its log loss.
    pub open_log_loss: f64,
    /// Every grasp's decision, in presentation order.
    pub grasps: Vec<GraspOutcome>,
    /// Expected calibration error of the phase-2 grasps' final confidences.
    pub expected_calibration_error: f64,
    /// Their mean Brier score.
    pub brier: f64,
    /// Their log loss.
    pub log_loss: f64,
    /// Confusion counts, `[true][predicted]`, classes sorted.
    pub confusion: Vec<Vec<u32>>,
    /// Mean seconds per observation (all experts: filter update and prediction).
    pub seconds_per_observation: f64,
    /// Mean seconds per single-expert training step.
    pub seconds_per_train_step: f64,
    /// Posterior traces (first repeat only).
    pub traces: Vec<PosteriorTrace>,
}

/// The observations of a grasp after perturbation and feature extraction.
fn grasp_observations(
    grasp: &Grasp,
    features: &FeatureSettings,
    perturbation: &Perturbation,
    drift: f64,
    rng: &mut SplitMix64,
) -> Result<Vec<Observation>, EvalError> {
    let mut fx = features.extractor();
    fx.start_grasp();
    grasp
        .slices
        .iter()
        .enumerate()
        .map(|(slice, raw)| {
            let perturbed;
            let raw = if perturbation.taxel_noise_sd != 0.0 || drift != 0.0 {
                let mut p: RawSlice = raw.clone();
                for v in p.taxels.iter_mut().flatten() {
                    *v += drift + perturbation.taxel_noise_sd * rng.normal_unpaired();
                }
                perturbed = p;
                &perturbed
            } else {
                raw
            };
            fx.observe(raw).map_err(|source| EvalError::Feature {
                class: grasp.class.clone(),
                trial: grasp.trial,
                slice,
                source,
            })
        })
        .collect()
}

/// The presentation order of one repeat: phase 1 (one grasp per class), then phase 2.
pub fn presentation_order(dataset: &Dataset, rng: &mut SplitMix64) -> (Vec<usize>, Vec<usize>) {
    let classes = dataset.classes();
    let mut per_class: Vec<Vec<usize>> = classes
        .iter()
        .map(|c| {
            let mut idx: Vec<usize> = (0..dataset.grasps().len())
                .filter(|&i| &dataset.grasps()[i].class == c)
                .collect();
            rng.shuffle(&mut idx);
            idx
        })
        .collect();
    let mut phase1: Vec<usize> = per_class.iter_mut().filter_map(|v| v.pop()).collect();
    rng.shuffle(&mut phase1);
    let mut phase2 = Vec::new();
    loop {
        let mut round: Vec<usize> = per_class.iter_mut().filter_map(|v| v.pop()).collect();
        if round.is_empty() {
            break;
        }
        rng.shuffle(&mut round);
        phase2.extend(round);
    }
    (phase1, phase2)
}

fn fraction(hits: usize, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        hits as f64 / n as f64
    }
}

/// Accuracy figures from per-trial hits (`first`: hits with each of [`FIRST_FRACTIONS`]).
fn accuracies(hits: &[bool], first: &[[bool; 3]]) -> Accuracies {
    let n = hits.len();
    let count = |h: &[bool]| h.iter().filter(|&&b| b).count();
    let tail = &hits[n - n.div_ceil(5)..];
    Accuracies {
        all: fraction(count(hits), n),
        final20: fraction(count(tail), tail.len()),
        first: std::array::from_fn(|k| {
            fraction(first.iter().filter(|f| f[k]).count(), first.len())
        }),
        blocks: hits
            .chunks(BLOCK_TRIALS)
            .map(|b| fraction(count(b), b.len()))
            .collect(),
    }
}

/// Observations used when only `f` of a grasp of `len` observations is available: at least 2
/// (one filter update), at most all.
pub fn first_part_len(len: usize, f: f64) -> usize {
    ((f * len as f64).ceil() as usize).clamp(2.min(len), len)
}

/// Runs one repeat of the protocol.
pub fn run_repeat(
    dataset: &Dataset,
    settings: &EvalSettings,
    repeat: usize,
    mut progress: impl FnMut(usize, usize),
) -> Result<RepeatResult, EvalError> {
    let classes = dataset.classes();
    if classes.len() < 2 {
        return Err(EvalError::TooFewClasses(classes.len()));
    }
    for c in &classes {
        if dataset.grasps().iter().filter(|g| &g.class == c).count() < 2 {
            return Err(EvalError::TooFewGrasps(c.clone()));
        }
    }
    if classes.len() < settings.unknown_classes + 2 {
        return Err(EvalError::TooManyUnknown {
            unknown: settings.unknown_classes,
            classes: classes.len(),
        });
    }
    let mut rng = SplitMix64::new(settings.seed.wrapping_add(repeat as u64));
    // A stream of its own, so that the presentation order and the noise do not depend on it.
    let mut pick = SplitMix64::new(!settings.seed.wrapping_add(repeat as u64));
    let mut unknown = classes.clone();
    pick.shuffle(&mut unknown);
    unknown.truncate(settings.unknown_classes);
    unknown.sort();
    let is_unknown = |gi: usize| unknown.contains(&dataset.grasps()[gi].class);
    let (phase1, phase2) = match settings.split {
        None => {
            let (mut phase1, phase2) = presentation_order(dataset, &mut rng);
            phase1.retain(|&gi| !is_unknown(gi));
            (phase1, phase2)
        }
        Some(split) => split_order(dataset, split, &unknown, &mut rng),
    };
    let total = phase1.len() + phase2.len();
    let mut tc = StorkTc::new(settings.expert.clone(), settings.decision);
    tc.set_prediction_precision(settings.prediction_precision);
    let mut ncm = NearestClassMean::new();
    let (mut obs_time, mut obs_count, mut train_time, mut train_steps) = (0.0, 0usize, 0.0, 0usize);
    let mut result = RepeatResult {
        stork: Accuracies::default(),
        baseline: Accuracies::default(),
        accuracy_thresholded: 0.0,
        coverage_thresholded: 0.0,
        early_accuracy: 0.0,
        early_coverage: 0.0,
        early_fraction: 0.0,
        novel_flag_rate: 0.0,
        early_fractions: Vec::new(),
        unknown: unknown.clone(),
        novelty_recall: f64::NAN,
        novelty_auroc: f64::NAN,
        own_log_likelihood: 0.0,
        inverse_temperature: 0.0,
        scored: Vec::with_capacity(phase2.len()),
        new_objects: 0,
        new_object_recall: f64::NAN,
        new_object_claimed: f64::NAN,
        open_scored: Vec::with_capacity(total),
        open_expected_calibration_error: 0.0,
        open_brier: 0.0,
        open_log_loss: 0.0,
        grasps: Vec::with_capacity(total),
        expected_calibration_error: 0.0,
        brier: 0.0,
        log_loss: 0.0,
        confusion: vec![vec![0; classes.len()]; classes.len()],
        seconds_per_observation: 0.0,
        seconds_per_train_step: 0.0,
        traces: Vec::new(),
    };
    let (mut hits, mut first_hits) = (Vec::new(), Vec::new());
    let (mut ncm_hits, mut ncm_first) = (Vec::new(), Vec::new());
    let (mut kept, mut kept_hits, mut early_hits) = (0, 0, 0);
    let (mut novel, mut own_ll, mut own_n) = (0, 0.0, 0usize);
    let (mut known_scores, mut unknown_scores, mut unknown_flagged) = (Vec::new(), Vec::new(), 0);
    let (mut new_flagged, mut new_claimed) = (0, 0);
    let threshold = settings.decision.params().confidence_threshold;
    // In the teach-early, test-late split, phase 2 is the test: every grasp unlabelled.
    let labelled = |k: usize, gi: usize| match settings.split {
        None => !is_unknown(gi),
        Some(_) => k < phase1.len(),
    };
    for (k, &gi) in phase1.iter().chain(&phase2).enumerate() {
        let grasp = &dataset.grasps()[gi];
        let drift = settings.perturbation.taxel_drift * k as f64 / total as f64;
        let obs = grasp_observations(
            grasp,
            &settings.features,
            &settings.perturbation,
            drift,
            &mut rng,
        )?;
        let in_phase2 = k >= phase1.len();
        let never_taught = !labelled(k, gi);
        let taught = tc.classes().position(|c| c == grasp.class);
        let new = taught.is_none() && !tc.registry().is_empty();
        tc.start_grasp()?;
        let mut best_at = Vec::with_capacity(obs.len());
        let mut trace = Vec::new();
        let keep_trace =
            repeat == 0 && in_phase2 && !never_taught && result.traces.len() < settings.traces;
        let mut early = None;
        for o in &obs {
            let t0 = Instant::now();
            let step = tc.observe(o)?;
            if in_phase2 {
                obs_time += t0.elapsed().as_secs_f64();
                obs_count += 1;
            }
            best_at.push(step.best.map(|(c, _)| c));
            if keep_trace {
                trace.push(tc.filter().posterior().to_vec());
            }
            if let Some(d) = step.early_decision {
                early = Some(d);
            }
        }
        let n_classes = tc.registry().len();
        // The posterior over the taught classes and, last, "not yet taught" (when weighed).
        let open = tc.filter().posterior();
        let open_truth = match (taught, open.len() > n_classes) {
            (Some(c), _) => Some(c),
            (None, true) => Some(n_classes),
            (None, false) => None,
        };
        if in_phase2 && taught.is_some() {
            result.scored.push(Scored::of_posterior(open, taught));
        }
        if n_classes > 0 {
            result
                .open_scored
                .push(Scored::of_posterior(open, open_truth));
        }
        let posterior = tc.class_posterior().to_vec();
        let new_log_odds = tc.new_log_odds();
        let (decision, record) = tc.end_grasp()?;
        if new {
            result.new_objects += 1;
            new_flagged += usize::from(decision.novel);
            let claims = claims_a_class(
                decision.novel,
                decision.confidence,
                early.is_some(),
                threshold,
            );
            new_claimed += usize::from(claims);
        }
        result.grasps.push(GraspOutcome {
            class: grasp.class.clone(),
            trial: grasp.trial,
            phase2: in_phase2,
            unknown: is_unknown(gi),
            new,
            new_probability: decision.new_probability,
            label: decision.label.clone(),
            confidence: decision.confidence,
            passed: decision.passed,
            novel: decision.novel,
            novelty: decision.novelty,
            early: early.as_ref().map(|d| (d.label.clone(), d.steps)),
            posterior,
            classes: tc.classes().map(str::to_string).collect(),
        });
        if never_taught && taught.is_none() {
            unknown_scores.push(new_log_odds);
            unknown_flagged += usize::from(decision.novel);
            progress(k + 1, total);
            continue;
        }
        if in_phase2 {
            known_scores.push(new_log_odds);
            if let Some(s) = record.scores.iter().find(|s| s.class == grasp.class) {
                own_ll += s.mean_log_likelihood;
                own_n += 1;
            }
            let name_of = |c: Option<usize>| c.and_then(|c| tc.classes().nth(c));
            let truth = grasp.class.as_str();
            hits.push(decision.label == truth);
            first_hits.push(
                FIRST_FRACTIONS
                    .map(|f| name_of(best_at[first_part_len(obs.len(), f) - 1]) == Some(truth)),
            );
            if !decision.passed {
                kept += 1;
                kept_hits += usize::from(decision.label == truth);
            }
            if let Some(d) = &early {
                early_hits += usize::from(d.label == truth);
                result
                    .early_fractions
                    .push(d.steps as f64 / obs.len() as f64);
            }
            novel += usize::from(decision.novel);
            let ti = classes
                .iter()
                .position(|c| c == truth)
                .expect("known class");
            if let Some(pi) = classes.iter().position(|c| *c == decision.label) {
                result.confusion[ti][pi] += 1;
            }
            let full = average_observation(&obs, obs.len());
            ncm_hits.push(ncm.predict(&full) == Some(truth));
            ncm_first.push(FIRST_FRACTIONS.map(|f| {
                let part = average_observation(&obs, first_part_len(obs.len(), f));
                ncm.predict(&part) == Some(truth)
            }));
            if keep_trace {
                result.traces.push(PosteriorTrace {
                    class: grasp.class.clone(),
                    trial: grasp.trial,
                    classes: tc.classes().map(str::to_string).collect(),
                    posteriors: trace,
                });
            }
        }
        if !never_taught {
            let t0 = Instant::now();
            let learned = tc.learn(&grasp.class, &record)?;
            train_time += t0.elapsed().as_secs_f64();
            train_steps += learned.steps;
            ncm.learn(&grasp.class, &average_observation(&obs, obs.len()));
        }
        progress(k + 1, total);
    }
    let n = hits.len();
    result.stork = accuracies(&hits, &first_hits);
    result.baseline = accuracies(&ncm_hits, &ncm_first);
    result.accuracy_thresholded = fraction(kept_hits, kept);
    result.coverage_thresholded = fraction(kept, n);
    let early_n = result.early_fractions.len();
    result.early_accuracy = fraction(early_hits, early_n);
    result.early_coverage = fraction(early_n, n);
    result.early_fraction = if early_n == 0 {
        0.0
    } else {
        result.early_fractions.iter().sum::<f64>() / early_n as f64
    };
    result.novel_flag_rate = fraction(novel, n);
    if result.new_objects > 0 {
        result.new_object_recall = fraction(new_flagged, result.new_objects);
        result.new_object_claimed = fraction(new_claimed, result.new_objects);
    }
    result.open_expected_calibration_error =
        calibration::expected_calibration_error(&result.open_scored);
    result.open_brier = calibration::brier(&result.open_scored);
    result.open_log_loss = calibration::log_loss(&result.open_scored);
    if !unknown_scores.is_empty() {
        result.novelty_recall = fraction(unknown_flagged, unknown_scores.len());
        result.novelty_auroc = calibration::auroc(&unknown_scores, &known_scores);
    }
    result.own_log_likelihood = own_ll / own_n.max(1) as f64;
    result.inverse_temperature = tc.inverse_temperature();
    result.expected_calibration_error = calibration::expected_calibration_error(&result.scored);
    result.brier = calibration::brier(&result.scored);
    result.log_loss = calibration::log_loss(&result.scored);
    result.seconds_per_observation = obs_time / obs_count.max(1) as f64;
    result.seconds_per_train_step = train_time / train_steps.max(1) as f64;
    Ok(result)
}

/// Whether a decision about a grasp of an object not yet taught claims a taught class for it:
/// not flagged novel and at or above the threshold at the end, or named by an early decision
/// (`new_object_claimed`).
pub fn claims_a_class(novel: bool, confidence: f64, early: bool, threshold: f64) -> bool {
    early || (!novel && confidence >= threshold)
}

/// The presentation order of a teach-early, test-late repeat: the protocol's two phases over the
/// grasps of the `teach` trials of the classes not `unknown` (every one labelled), then every
/// grasp of the `test` trials in random order (none labelled).
fn split_order(
    dataset: &Dataset,
    split: TrialSplit,
    unknown: &[String],
    rng: &mut SplitMix64,
) -> (Vec<usize>, Vec<usize>) {
    let within = |t: u32, (lo, hi): (u32, u32)| (lo..=hi).contains(&t);
    let index: Vec<usize> = (0..dataset.grasps().len())
        .filter(|&i| {
            let g = &dataset.grasps()[i];
            within(g.trial, split.teach) && !unknown.contains(&g.class)
        })
        .collect();
    let teach = Dataset::new(index.iter().map(|&i| dataset.grasps()[i].clone()).collect());
    // Dataset::new keeps the order it was given, sorted as the dataset is: `index` maps back.
    let (p1, p2) = presentation_order(&teach, rng);
    let taught: Vec<usize> = p1.iter().chain(&p2).map(|&i| index[i]).collect();
    let mut test: Vec<usize> = (0..dataset.grasps().len())
        .filter(|&i| within(dataset.grasps()[i].trial, split.test))
        .collect();
    rng.shuffle(&mut test);
    (taught, test)
}

/// Mean and sample standard deviation (n - 1; 0 for one value).
pub fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let sd = if values.len() < 2 {
        0.0
    } else {
        (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    };
    (mean, sd)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tactile::RawSlice;

    fn toy(classes: usize, trials: u32) -> Dataset {
        let mut grasps = Vec::new();
        for c in 0..classes {
            for trial in 1..=trials {
                grasps.push(Grasp {
                    class: format!("c{c}"),
                    trial,
                    slices: vec![
                        RawSlice {
                            encoders: vec![0.0; 9],
                            taxels: vec![vec![240.0; 12]; 5]
                        };
                        3
                    ],
                });
            }
        }
        Dataset::new(grasps)
    }

    #[test]
    fn order_is_one_per_class_then_stratified_rounds() {
        let d = toy(3, 4);
        let (p1, p2) = presentation_order(&d, &mut SplitMix64::new(1));
        let class = |i: &usize| d.grasps()[*i].class.clone();
        let mut c1: Vec<String> = p1.iter().map(class).collect();
        c1.sort();
        assert_eq!(c1, ["c0", "c1", "c2"]);
        assert_eq!(p2.len(), 9);
        for round in p2.chunks(3) {
            let mut c: Vec<String> = round.iter().map(class).collect();
            c.sort();
            assert_eq!(c, ["c0", "c1", "c2"]);
        }
        let mut all: Vec<usize> = p1.iter().chain(&p2).copied().collect();
        all.sort();
        assert_eq!(all, (0..12).collect::<Vec<_>>());
    }

    #[test]
    fn accuracy_helpers() {
        let hits = [
            true, false, true, true, true, true, false, true, true, true, true,
        ];
        let a = accuracies(&hits, &[[true, false, true]; 11]);
        assert!((a.all - 9.0 / 11.0).abs() < 1e-15);
        assert_eq!(a.final20, 1.0); // last 3 trials
        assert_eq!(a.first, [1.0, 0.0, 1.0]);
        assert_eq!(a.blocks, [0.8, 1.0]);
        assert_eq!(first_part_len(10, 0.2), 2);
        assert_eq!(first_part_len(4, 0.2), 2);
        assert_eq!(first_part_len(24, 0.3), 8);
        assert_eq!(first_part_len(1, 0.3), 1);
        assert_eq!(mean_sd(&[1.0, 3.0]), (2.0, 2f64.sqrt()));
    }
}
