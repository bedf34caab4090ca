//! Skipping the experts that cannot matter (`decision.prune`) against every expert at every
//! step, on the real iCub grasps: the same decisions, exact scores for every class evaluated,
//! bounds for the others, and a label of a skipped class learning its exact score.

mod common;

use stork::classifier::{DecisionConfig, DecisionParams, GraspRecord, Likelihood, StorkTc};
use stork::config::Config;
use stork::tactile::{FeatureExtractor, HandProfile, Observation, TaxelConvention};

const CLASSES: [&str; 10] = [
    "blue_bear",
    "book",
    "empty_coke",
    "empty_vitamin_water",
    "full_vitamin_water",
    "lotion",
    "med_coke",
    "med_vitamin_water",
    "monkey_toy",
    "none",
];

fn observations(class: &str, trial: u32) -> Vec<Observation> {
    static DATASET: std::sync::OnceLock<stork::dataset::Dataset> = std::sync::OnceLock::new();
    let ds = DATASET.get_or_init(common::dataset);
    let g = ds
        .grasps()
        .iter()
        .find(|g| g.class == class && g.trial == trial)
        .unwrap();
    let mut fx = FeatureExtractor::new(HandProfile::icub(TaxelConvention::DATASET), None, false);
    fx.start_grasp();
    g.slices.iter().map(|s| fx.observe(s).unwrap()).collect()
}

fn decision(likelihood: Likelihood, prune: bool) -> DecisionConfig {
    DecisionParams {
        likelihood,
        prune,
        ..DecisionParams::default()
    }
    .validate()
    .unwrap()
}

/// Every class taught trials 1 and 2, every expert at every step.
fn taught(likelihood: Likelihood) -> StorkTc {
    let cfg = Config::from_yaml("expert: {capacity: 60}").unwrap();
    let mut tc = StorkTc::new(cfg.expert().clone(), decision(likelihood, false));
    for trial in [1, 2] {
        for c in CLASSES {
            let (_, record, _) = classify(&mut tc, &observations(c, trial));
            tc.learn(c, &record).unwrap();
        }
    }
    tc
}

/// A decision as `scripts/compare_decisions.py` compares it: label, passed, novel, and the
/// steps of the early decision.
type Decided = (String, bool, bool, Option<u32>);

/// A grasp's decision, its record and its final posterior.
fn classify(tc: &mut StorkTc, obs: &[Observation]) -> (Decided, GraspRecord, Vec<f64>) {
    tc.start_grasp().unwrap();
    let mut early = None;
    for o in obs {
        if let Some(d) = tc.observe(o).unwrap().early_decision {
            early = Some(d.steps);
        }
    }
    let posterior = tc.filter().posterior().to_vec();
    let (d, record) = tc.end_grasp().unwrap();
    ((d.label, d.passed, d.novel, early), record, posterior)
}

#[test]
fn pruned_grasps_are_decided_as_with_every_expert() {
    for likelihood in [Likelihood::Fitted, Likelihood::Paper] {
        let mut every = taught(likelihood);
        let mut pruned = every.clone();
        pruned.set_params(decision(likelihood, true));
        for c in CLASSES {
            for trial in 5..9 {
                let obs = observations(c, trial);
                let (a, ra, pa) = classify(&mut every, &obs);
                let (b, rb, pb) = classify(&mut pruned, &obs);
                assert_eq!(a, b, "{c} trial {trial}, {likelihood:?}");
                for (x, y) in pa.iter().zip(&pb) {
                    assert!((x - y).abs() <= 1e-6, "{c} {trial}: {x} {y}");
                }
                for (x, y) in ra.scores.iter().zip(&rb.scores) {
                    assert_eq!(x.class, y.class);
                    if y.is_exact() {
                        assert_eq!(x, y, "{c} {trial}: an evaluated class's score");
                    } else {
                        // A skipped class's values are upper bounds.
                        assert!(y.mean_log_likelihood >= x.mean_log_likelihood);
                        let pairs = x.checkpoints.iter().zip(&y.checkpoints);
                        assert!(pairs.clone().all(|(a, b)| b >= a), "{c} {trial}");
                    }
                }
            }
        }
        let (e, p) = (every.prune_counts(), pruned.prune_counts());
        assert_eq!((e.skipped, e.replayed), (0, 0));
        if likelihood == Likelihood::Paper {
            // Untempered log-likelihoods leave most classes far behind within a few steps.
            assert!(p.skipped > 0 && p.caught_up > 0, "{p:?}");
            assert!(p.predictions + p.replayed < e.predictions, "{p:?} {e:?}");
        }
    }
}

#[test]
fn a_label_of_a_skipped_class_learns_its_exact_score() {
    let mut every = taught(Likelihood::Paper);
    let mut pruned = every.clone();
    pruned.set_params(decision(Likelihood::Paper, true));
    let obs = observations("book", 7);
    let (_, exact, _) = classify(&mut every, &obs);
    let (_, bounded, _) = classify(&mut pruned, &obs);
    let skipped = bounded
        .scores
        .iter()
        .find(|s| !s.is_exact())
        .expect("a class skipped at the grasp's end")
        .class
        .clone();
    let truth = exact.scores.iter().find(|s| s.class == skipped).unwrap();
    let i = pruned.classes().position(|c| c == skipped).unwrap();
    let replayed = pruned
        .exact_score(&pruned.registry().experts()[i], &bounded)
        .unwrap();
    assert_eq!(&replayed, truth);
    // Taught aside with the record as it is, only the label's own score is made exact.
    let (aside, _) = pruned.learn_aside(&skipped, &bounded).unwrap();
    let (exact_aside, _) = every.learn_aside(&skipped, &exact).unwrap();
    assert_eq!(aside.own_scores(), exact_aside.own_scores());
    assert_eq!(aside.residuals(), exact_aside.residuals());
    // Taught as that class, both classifiers record the same own score and errors.
    every.learn(&skipped, &exact).unwrap();
    pruned.learn(&skipped, &bounded).unwrap();
    let (a, b) = (
        &every.registry().experts()[i],
        &pruned.registry().experts()[i],
    );
    assert_eq!(a.own_scores(), b.own_scores());
    assert_eq!(a.residuals(), b.residuals());
    // The record completed first: every class's margin exact in the evidence, so the whole
    // expert is the same.
    assert_eq!(a.to_bytes(), b.to_bytes());
}

#[test]
fn completed_records_are_those_of_every_expert() {
    let mut every = taught(Likelihood::Paper);
    let mut pruned = every.clone();
    pruned.set_params(decision(Likelihood::Paper, true));
    for (c, trial) in [("lotion", 6), ("none", 9), ("book", 5)] {
        let obs = observations(c, trial);
        let (_, exact, _) = classify(&mut every, &obs);
        let (_, bounded, _) = classify(&mut pruned, &obs);
        assert!(bounded.scores.iter().any(|s| !s.is_exact()), "{c} {trial}");
        // Right after the grasp: the skipped experts take up where they stopped.
        let mut resumed = bounded.clone();
        let mut later = pruned.clone();
        let skipped = pruned.complete_record(&mut resumed);
        assert!(skipped > 0);
        assert_eq!(resumed, exact, "{c} {trial}: taken up where they stopped");
        // After another grasp: replayed from the start.
        later.start_grasp().unwrap();
        later.abort_grasp();
        let mut replayed = bounded.clone();
        assert_eq!(later.complete_record(&mut replayed), skipped);
        assert_eq!(replayed, exact, "{c} {trial}: replayed");
    }
}

#[test]
fn every_class_within_the_margin_predicts_in_full() {
    use stork::classifier::pruning::PRUNE_MARGIN;
    let mut tc = taught(Likelihood::Paper);
    tc.set_params(decision(Likelihood::Paper, true));
    let (mut near_total, mut skipped_seen) = (0, 0);
    for c in CLASSES {
        tc.start_grasp().unwrap();
        for o in observations(c, 6) {
            tc.observe(&o).unwrap();
            let lp = tc.filter().log_posterior();
            let on = tc.evaluated();
            let margin = PRUNE_MARGIN + (lp.len() as f64).ln();
            let best = (0..CLASSES.len())
                .filter(|&k| on[k])
                .map(|k| lp[k])
                .fold(f64::NEG_INFINITY, f64::max);
            let near: Vec<usize> = (0..CLASSES.len())
                .filter(|&k| best - lp[k] <= margin)
                .collect();
            assert!(near.iter().all(|&k| on[k]), "{c}: {near:?} {on:?}");
            assert_eq!(tc.classes_within_margin(), near.len(), "{c}");
            near_total += near.len();
            skipped_seen += on.iter().filter(|&&x| !x).count();
        }
        tc.end_grasp().unwrap();
    }
    // The grasps both concentrate the posterior and skip classes.
    assert!(
        skipped_seen > 0 && near_total > 0,
        "{skipped_seen} {near_total}"
    );
}

#[test]
fn experts_tightened_on_two_threads_give_bit_identical_posteriors() {
    let mut serial = taught(Likelihood::Paper);
    serial.set_params(decision(Likelihood::Paper, true));
    let mut parallel = serial.clone();
    serial.set_parallel_min_work(usize::MAX);
    parallel.set_parallel_min_work(0);
    for c in CLASSES {
        let obs = observations(c, 7);
        for tc in [&mut serial, &mut parallel] {
            tc.start_grasp().unwrap();
        }
        for o in &obs {
            serial.observe(o).unwrap();
            parallel.observe(o).unwrap();
            let (a, b) = (
                serial.filter().log_posterior(),
                parallel.filter().log_posterior(),
            );
            assert!(
                a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()),
                "{c}"
            );
        }
        assert_eq!(
            serial.end_grasp().unwrap().0,
            parallel.end_grasp().unwrap().0
        );
    }
    let (s, p) = (serial.prune_counts(), parallel.prune_counts());
    assert_eq!(s, p);
    // Idle classes were tightened (a class predicts its mean alone only once tightened).
    assert!(s.screened > 0, "{s:?}");
}
