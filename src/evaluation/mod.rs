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
mod results;
mod settings;

pub use results::{Accuracies, GraspOutcome, PosteriorTrace, RepeatResult};
pub use settings::{EvalError, EvalSettings, Perturbation, TrialSplit};

use crate::classifier::StorkTc;
use crate::dataset::{Dataset, Grasp};
use crate::rng::SplitMix64;
use crate::tactile::FeatureSettings;
use crate::tactile::{Observation, RawSlice};
use baseline::{average_observation, NearestClassMean};
use calibration::Scored;
use std::time::Instant;

/// Fractions of each grasp used for the "first part of the grasp" accuracies.
pub const FIRST_FRACTIONS: [f64; 3] = [0.2, 0.3, 0.5];
/// Phase-2 trials per block of the accuracy-by-block curve.
pub const BLOCK_TRIALS: usize = 10;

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
    tc.set_prediction_precision(settings.prediction_precision)
        .expect("an empty classifier takes any precision");
    let mut ncm = NearestClassMean::new();
    let (mut obs_time, mut obs_count, mut train_time, mut train_steps) = (0.0, 0usize, 0.0, 0usize);
    let (mut predictions, mut screened, mut completing) = (0u64, 0u64, 0u64);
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
        experts_per_observation: 0.0,
        means_per_observation: 0.0,
        label_replays_per_observation: 0.0,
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
        let work = tc.prune_counts();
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
        if in_phase2 {
            let done = tc.prune_counts();
            predictions += done.predictions + done.replayed - work.predictions - work.replayed;
            screened += done.screened - work.screened;
        }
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
            let own = record.scores.iter().find(|s| s.class == grasp.class);
            let exact = match (own, taught) {
                (Some(s), Some(c)) if !s.is_exact() => {
                    tc.exact_score(&tc.registry().experts()[c], &record)
                }
                _ => None,
            };
            if let Some(s) = exact.as_ref().or(own) {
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
            let before = tc.prune_counts().completing;
            let learned = tc.learn(&grasp.class, &record)?;
            train_time += t0.elapsed().as_secs_f64();
            if in_phase2 {
                completing += tc.prune_counts().completing - before;
            }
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
    result.experts_per_observation = predictions as f64 / obs_count.max(1) as f64;
    result.means_per_observation = screened as f64 / obs_count.max(1) as f64;
    result.label_replays_per_observation = completing as f64 / obs_count.max(1) as f64;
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
mod tests;
