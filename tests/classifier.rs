//! STORK-TC on the real iCub data: features against the reference file, the dataset parser, the
//! classifier's life cycle (grow, forget, save/load) and a short evaluation.

mod common;

use stork::classifier::{DecisionConfig, ExpertRegistry, StorkTc};
use stork::config::Config;
use stork::dataset::Dataset;
use stork::evaluation::{run_repeat, EvalSettings, Perturbation, TrialSplit};
use stork::tactile::{FeatureExtractor, HandProfile, Observation, TaxelConvention};

use common::dataset;

fn observations(ds: &Dataset, class: &str, trial: u32, differenced: bool) -> Vec<Observation> {
    let g = ds
        .grasps()
        .iter()
        .find(|g| g.class == class && g.trial == trial)
        .unwrap();
    let mut fx = FeatureExtractor::new(
        HandProfile::icub(TaxelConvention::DATASET),
        None,
        differenced,
    );
    fx.start_grasp();
    g.slices.iter().map(|s| fx.observe(s).unwrap()).collect()
}

#[test]
fn features_match_the_reference_file() {
    let ds = dataset();
    let table = common::reference_table("input_icub_book_features.csv");
    let ours: Vec<Observation> = (1..=5)
        .flat_map(|t| observations(&ds, "book", t, false))
        .collect();
    assert_eq!(ours.len(), table.rows());
    for (t, o) in ours.iter().enumerate() {
        for (k, &v) in o.iter().enumerate() {
            let r = table.row(t)[k];
            assert!(
                (v - r).abs() <= 1e-9 * r.abs().max(1.0),
                "row {t} feature {k}: ours {v}, reference {r}"
            );
        }
    }
}

#[test]
fn whole_dataset_parses_into_the_papers_selection() {
    let ds = dataset();
    assert_eq!(ds.grasps().len(), 230);
    let paper = ds.paper_selection(20);
    assert_eq!(paper.classes().len(), 10);
    assert_eq!(paper.grasps().len(), 200);
    let lens: Vec<usize> = paper.grasps().iter().map(|g| g.slices.len()).collect();
    assert!(lens.iter().all(|&n| (4..=24).contains(&n)), "{lens:?}");
}

fn classifier() -> StorkTc {
    let cfg = Config::from_yaml("expert: {capacity: 60}").unwrap();
    StorkTc::new(cfg.expert().clone(), cfg.decision())
}

/// Classifies one grasp; checks the posterior sums to 1 after every step.
fn classify(
    tc: &mut StorkTc,
    obs: &[Observation],
) -> (String, Vec<Vec<f64>>, stork::classifier::GraspRecord) {
    tc.start_grasp().unwrap();
    let mut posteriors = Vec::new();
    for o in obs {
        tc.observe(o).unwrap();
        let p = tc.filter().posterior();
        if !p.is_empty() {
            assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{p:?}");
        }
        posteriors.push(p.to_vec());
    }
    let (d, record) = tc.end_grasp().unwrap();
    (d.label, posteriors, record)
}

#[test]
fn labels_grow_classes_forgetting_removes_them_and_snapshots_keep_decisions() {
    let ds = dataset();
    let mut tc = classifier();
    let classes = ["book", "blue_bear", "lotion"];
    for (i, c) in classes.iter().enumerate() {
        let (_, _, record) = classify(&mut tc, &observations(&ds, c, 1, false));
        let out = tc.learn(c, &record).unwrap();
        assert!(
            out.created && out.num_classes == i + 1 && out.steps == record.observations.len() - 1
        );
        assert!(out.basis_vectors > 0);
    }
    let (_, _, record) = classify(&mut tc, &observations(&ds, "book", 2, false));
    // The three classes and the new-object hypothesis.
    assert_eq!(record.scores.len(), 4);
    assert_eq!(record.scored_steps as usize, record.observations.len() - 1);
    assert_eq!(tc.registry().experts()[0].residuals().steps(), 0);
    let out = tc.learn("book", &record).unwrap();
    assert!(!out.created && out.num_classes == 3);
    let book = &tc.registry().experts()[0];
    assert_eq!(book.grasps_learned(), 2);
    // The grasp was scored before learning: its errors and log-likelihood are book's history.
    assert_eq!(book.residuals().steps(), u64::from(record.scored_steps));
    assert_eq!(book.history().count(), 1);
    assert_eq!(tc.registry().experts()[1].residuals().steps(), 0);

    // Save and load: every posterior of a new grasp is bit-identical.
    let bytes = tc.registry().to_bytes();
    let template = tc.registry().template().clone();
    let mut loaded = StorkTc::with_registry(
        ExpertRegistry::from_bytes(template.clone(), &bytes).unwrap(),
        *tc.params(),
    );
    let probe = observations(&ds, "lotion", 3, false);
    let (a, pa, _) = classify(&mut tc, &probe);
    let (b, pb, _) = classify(&mut loaded, &probe);
    assert_eq!((a.as_str(), pa), (b.as_str(), pb));
    assert_eq!(a, "lotion");
    assert!(ExpertRegistry::from_bytes(template, &bytes[..bytes.len() / 2]).is_err());

    tc.forget("lotion").unwrap();
    assert_eq!(tc.classes().collect::<Vec<_>>(), ["book", "blue_bear"]);
    assert!(tc
        .forget("lotion")
        .unwrap_err()
        .to_string()
        .contains("no class is named \"lotion\""));
}

#[test]
fn misuse_gets_clear_errors_and_changes_nothing() {
    let ds = dataset();
    let mut tc = classifier();
    let obs = observations(&ds, "none", 1, false);
    assert!(tc
        .observe(&obs[0])
        .unwrap_err()
        .to_string()
        .contains("no grasp is in progress"));
    assert!(tc.end_grasp().is_err());
    let (_, _, record) = classify(&mut tc, &obs);
    for bad in ["", " none", "a/b"] {
        assert!(tc.learn(bad, &record).is_err());
    }
    assert_eq!(tc.registry().len(), 0);
    tc.start_grasp().unwrap();
    assert!(tc
        .start_grasp()
        .unwrap_err()
        .to_string()
        .contains("already in progress"));
    let e = tc.learn("none", &record).unwrap_err().to_string();
    assert!(e.contains("already in progress"), "{e}");
    let mut nan = obs[0].clone();
    nan[3] = f64::NAN;
    assert!(tc
        .observe(&nan)
        .unwrap_err()
        .to_string()
        .contains("value 3 is NaN"));
    tc.abort_grasp();
    let short = stork::classifier::GraspRecord {
        observations: vec![obs[0].clone()],
        ..Default::default()
    };
    assert!(tc
        .learn("none", &short)
        .unwrap_err()
        .to_string()
        .contains("at least 2"));
    assert_eq!(tc.registry().len(), 0);
}

/// 5 classes x 6 grasps of the dataset.
fn five_classes_six_grasps() -> Dataset {
    let keep = ["book", "blue_bear", "empty_coke", "lotion", "none"];
    dataset().filter(|g| keep.contains(&g.class.as_str()) && g.trial <= 6)
}

/// One shuffle (seed 3) of the protocol with the default configuration.
fn one_shuffle(differenced: bool, traces: usize, unknown_classes: usize) -> EvalSettings {
    let cfg = Config::from_yaml(&format!("features: {{differenced: {differenced}}}")).unwrap();
    EvalSettings {
        repeats: 1,
        seed: 3,
        features: cfg.features().clone(),
        expert: cfg.expert().clone(),
        prediction_precision: cfg.prediction_precision(),
        decision: DecisionConfig::default(),
        perturbation: Perturbation::default(),
        traces,
        unknown_classes,
        split: None,
    }
}

#[test]
fn short_evaluation_reaches_a_stated_accuracy() {
    // 5 classes x 6 grasps, one shuffle: 25 phase-2 trials.
    let ds = five_classes_six_grasps();
    for differenced in [false, true] {
        let settings = one_shuffle(differenced, 2, 0);
        let mut calls = 0;
        let r = run_repeat(&ds, &settings, 0, |_, _| calls += 1).unwrap();
        assert_eq!(calls, 30);
        let total: u32 = r.confusion.iter().flatten().sum();
        assert_eq!(total, 25);
        assert_eq!(r.traces.len(), 2);
        let floor = if differenced { 0.7 } else { 0.9 };
        assert!(r.stork.all >= floor, "differenced {differenced}: {r:?}");
        assert!(r.novelty_recall.is_nan() && r.unknown.is_empty());
    }
}

#[test]
fn unknown_classes_are_presented_but_never_taught() {
    let ds = five_classes_six_grasps();
    let settings = one_shuffle(false, 0, 2);
    let mut calls = 0;
    let r = run_repeat(&ds, &settings, 0, |_, _| calls += 1).unwrap();
    // The unknown classes' phase-1 grasps are left out; their 10 phase-2 grasps are presented.
    assert_eq!(calls, 28);
    assert_eq!(r.unknown.len(), 2);
    let known: Vec<usize> = (0..5)
        .filter(|&i| !r.unknown.contains(&ds.classes()[i]))
        .collect();
    for (i, row) in r.confusion.iter().enumerate() {
        let taught = known.contains(&i);
        assert_eq!(row.iter().sum::<u32>(), if taught { 5 } else { 0 }, "{r:?}");
        // Nothing is ever decided as an unknown class: it has no expert.
        assert!(known.iter().all(|&k| r.confusion[k][i] == 0) || taught);
    }
    assert!((0.0..=1.0).contains(&r.novelty_recall), "{r:?}");
    assert!((0.0..=1.0).contains(&r.novelty_auroc), "{r:?}");
    let too_many = EvalSettings {
        unknown_classes: 4,
        ..settings
    };
    let e = run_repeat(&ds, &too_many, 0, |_, _| ()).unwrap_err();
    assert!(e.to_string().contains("4 unknown classes of 5"), "{e}");
}

/// What a run shows of its probe grasp: the posterior and the novelty z-score after every step,
/// the inverse temperature and the new-object prior it was classified with, and the registry
/// right after its label was learned; and the records and labels of the grasps before it.
struct ProbeRun {
    posteriors: Vec<Vec<f64>>,
    novelty: Vec<Option<f64>>,
    /// The best class's cumulative log-likelihood and the filter's updates after every step.
    best_log_likelihood: Vec<Option<(f64, u32)>>,
    inverse_temperature: f64,
    new_object_prior: f64,
    registry_after: Vec<u8>,
    earlier: Vec<(String, stork::classifier::GraspRecord)>,
}

/// Every estimate behind a grasp's posterior (the experts, the fitted temperature, the novelty
/// reference, the new-object prior) uses only grasps labelled before it. The probe's posterior
/// at every step is bit-identical whether the probe is then labelled right or wrong and whatever
/// follows it; and its temperature, novelty reference and new-object prior are those fitted
/// here to the records of the grasps before it alone (one grasp more or less changes them).
#[test]
fn a_posterior_depends_only_on_grasps_labelled_before_it() {
    use stork::classifier::filter::most_probable;
    use stork::classifier::tempering::{fit_inverse_temperature, Evidence};
    use stork::classifier::{new_object_prior, novelty_score, NoveltyReference, NEW_OBJECT};

    let ds = dataset().filter(|g| g.trial <= 4);
    let cfg = Config::from_yaml("").unwrap();
    let fx = cfg.features();
    let grasps: Vec<(&str, Vec<Vec<f64>>)> = ds
        .grasps()
        .iter()
        .map(|g| {
            let mut ex = fx.extractor();
            ex.start_grasp();
            let obs = g.slices.iter().map(|s| ex.observe(s).unwrap()).collect();
            (g.class.as_str(), obs)
        })
        .collect();
    let probe = 25;
    // Grasps in order, each with the label it is taught.
    let run = |order: &[(usize, &str)]| {
        let mut tc = StorkTc::new(cfg.expert().clone(), cfg.decision());
        let mut out = ProbeRun {
            posteriors: Vec::new(),
            novelty: Vec::new(),
            best_log_likelihood: Vec::new(),
            inverse_temperature: f64::NAN,
            new_object_prior: f64::NAN,
            registry_after: Vec::new(),
            earlier: Vec::new(),
        };
        let mut seen_probe = false;
        for &(i, label) in order {
            tc.start_grasp().unwrap();
            if i == probe {
                out.inverse_temperature = tc.inverse_temperature();
                out.new_object_prior = tc.new_object_prior();
            }
            for o in &grasps[i].1 {
                tc.observe(o).unwrap();
                if i == probe {
                    out.posteriors.push(tc.filter().posterior().to_vec());
                    out.novelty.push(tc.novelty());
                    let best = most_probable(tc.class_posterior())
                        .map(|(c, _)| (tc.class_log_likelihoods()[c], tc.filter().updates()));
                    out.best_log_likelihood.push(best);
                }
            }
            let (_, record) = tc.end_grasp().unwrap();
            tc.learn(label, &record).unwrap();
            if i == probe {
                out.registry_after = tc.registry().to_bytes();
                seen_probe = true;
            } else if !seen_probe {
                out.earlier.push((label.to_string(), record));
            }
        }
        out
    };
    let truth = |i: usize| (i, grasps[i].0);
    // The probe comes 31st, after the same 30 grasps in both runs.
    let others: Vec<usize> = (0..grasps.len()).filter(|&i| i != probe).collect();
    let (before, after) = others.split_at(30);
    let wrong = grasps[before[0]].0;
    assert_ne!(wrong, grasps[probe].0);
    let order_a: Vec<(usize, &str)> = before
        .iter()
        .chain([&probe])
        .chain(after)
        .map(|&i| truth(i))
        .collect();
    // The probe labelled wrong, the later grasps in reverse order.
    let mut order_b: Vec<(usize, &str)> = before.iter().map(|&i| truth(i)).collect();
    order_b.push((probe, wrong));
    order_b.extend(after.iter().rev().map(|&i| truth(i)));
    let (a, b) = (run(&order_a), run(&order_b));
    assert!(a.posteriors.len() > 2);
    assert_ne!(
        a.registry_after, b.registry_after,
        "the labels taught differ"
    );
    assert_eq!(a.posteriors, b.posteriors);
    assert_eq!(a.novelty, b.novelty);
    assert_eq!(
        (a.inverse_temperature, a.new_object_prior),
        (b.inverse_temperature, b.new_object_prior)
    );

    // What the grasps before the probe leave, from their records: an existing class's grasp its
    // evidence and its expert's own score, a grasp that creates a class its evidence against
    // "not yet taught".
    let (mut evidence, mut own_scores, mut classes) = (Vec::new(), Vec::new(), Vec::<&str>::new());
    for (label, record) in &a.earlier {
        let scores = record
            .scores
            .iter()
            .map(|s| (s.class.as_str(), s.checkpoints.as_slice()));
        if classes.contains(&label.as_str()) {
            let own = record.scores.iter().find(|s| s.class == *label).unwrap();
            own_scores.push(own.mean_log_likelihood);
            evidence.extend(Evidence::of_grasp(scores, label));
        } else {
            evidence.extend(Evidence::of_grasp(scores, NEW_OBJECT));
            classes.push(label);
        }
    }
    assert!(own_scores.len() >= 15 && evidence.len() >= own_scores.len());
    let known = |c: &str| c == NEW_OBJECT || classes.contains(&c);
    let dim = grasps[probe].1[0].len();
    let beta = fit_inverse_temperature(evidence.iter(), known, dim);
    assert!(
        (a.inverse_temperature.ln() - beta.ln()).abs() < 1e-5,
        "temperature at the probe {} against the fit to the earlier grasps {beta}",
        a.inverse_temperature
    );
    let labels = a.earlier.len() as u64;
    assert_eq!(a.new_object_prior, new_object_prior(labels, classes.len()));
    let reference = NoveltyReference::of_scores(&own_scores, &mut Vec::new());
    let decision = cfg.decision();
    let novelty = &decision.params().novelty;
    for (z, best) in a.novelty.iter().zip(&a.best_log_likelihood) {
        let expected = best
            .filter(|&(_, n)| n > 0)
            .and_then(|(ll, n)| novelty_score(novelty, ll / f64::from(n), &reference));
        assert_eq!(*z, expected);
    }
    assert!(a.novelty.iter().flatten().count() > 2);
}

#[test]
fn experts_on_two_threads_give_bit_identical_posteriors() {
    let ds = dataset();
    let mut serial = classifier();
    for (i, c) in ["book", "blue_bear", "lotion", "none"].iter().enumerate() {
        let (_, _, record) = classify(&mut serial, &observations(&ds, c, 1 + i as u32 % 2, false));
        serial.learn(c, &record).unwrap();
    }
    let mut parallel = serial.clone();
    serial.set_parallel_min_work(usize::MAX);
    parallel.set_parallel_min_work(0);
    for (c, t) in [("lotion", 5), ("book", 7), ("none", 9)] {
        let probe = observations(&ds, c, t, false);
        let (a, pa, _) = classify(&mut serial, &probe);
        let (b, pb, _) = classify(&mut parallel, &probe);
        assert_eq!((a, pa), (b, pb));
    }
}

/// Three classes taught three grasps each: a grasp of an object never taught is flagged novel and
/// passed (its posterior still there), a grasp of a taught one is decided as usual.
#[test]
fn an_object_never_taught_is_flagged_novel_and_passed() {
    let cfg = Config::from_yaml("").unwrap();
    let ds = dataset();
    let obs = |class: &str, trial: u32| -> Vec<Vec<f64>> {
        let g = ds
            .grasps()
            .iter()
            .find(|g| g.class == class && g.trial == trial)
            .unwrap();
        let mut ex = cfg.features().extractor();
        ex.start_grasp();
        g.slices.iter().map(|s| ex.observe(s).unwrap()).collect()
    };
    let mut tc = StorkTc::new(cfg.expert().clone(), cfg.decision());
    let decide = |tc: &mut StorkTc, class: &str, trial: u32| {
        tc.start_grasp().unwrap();
        for o in &obs(class, trial) {
            tc.observe(o).unwrap();
        }
        tc.end_grasp().unwrap()
    };
    for trial in 1..=3 {
        for class in ["book", "lotion", "blue_bear"] {
            let (_, record) = decide(&mut tc, class, trial);
            tc.learn(class, &record).unwrap();
        }
    }
    for novel in ["monkey_toy", "med_coke"] {
        let (d, _) = decide(&mut tc, novel, 1);
        assert!(
            d.novel && d.passed && d.new_probability > 0.5,
            "{novel}: {d:?}"
        );
        // The classes, then the new-object hypothesis.
        assert_eq!(tc.filter().posterior().len(), 4);
        assert_eq!(tc.class_posterior().len(), 3);
    }
    let (d, _) = decide(&mut tc, "book", 4);
    assert!(d.label == "book" && !d.novel && !d.passed, "{d:?}");
}

/// The filter weighs "an object not yet taught" from the first grasp: with nothing taught it is
/// certain; a second object is flagged new, never named as the first, and no early decision
/// names a class while it is at or above 1 - threshold; a grasp of a taught object is
/// recognised.
#[test]
fn an_object_not_yet_taught_is_a_hypothesis_from_the_first_grasp() {
    let ds = dataset();
    let cfg = Config::from_yaml("").unwrap();
    let threshold = cfg.decision().params().confidence_threshold;
    let mut tc = StorkTc::new(cfg.expert().clone(), cfg.decision());
    let run = |tc: &mut StorkTc, class: &str, trial: u32| {
        tc.start_grasp().unwrap();
        for o in observations(&ds, class, trial, false) {
            let step = tc.observe(&o).unwrap();
            let sum = tc.class_posterior().iter().sum::<f64>() + step.new_probability;
            assert!((sum - 1.0).abs() < 1e-12, "{class}_{trial}: {sum}");
            if let Some(d) = &step.early_decision {
                assert!(
                    step.new_probability < 1.0 - threshold,
                    "{class}_{trial}: {d:?}"
                );
            }
        }
        tc.end_grasp().unwrap()
    };
    let (first, record) = run(&mut tc, "book", 1);
    assert!(
        first.novel && first.passed && first.label.is_empty(),
        "{first:?}"
    );
    assert_eq!(first.new_probability, 1.0);
    assert_eq!(
        record.scores.len(),
        1,
        "only the new-object hypothesis was weighed"
    );
    tc.learn("book", &record).unwrap();
    for (class, trial) in [("lotion", 1), ("empty_coke", 1), ("none", 1)] {
        let (d, _) = run(&mut tc, class, trial);
        assert!(d.novel && d.passed, "{class}_{trial}: {d:?}");
        assert!(d.new_probability > 0.5, "{class}_{trial}: {d:?}");
    }
    let (again, record) = run(&mut tc, "book", 2);
    assert!(!again.novel && again.label == "book", "{again:?}");
    assert!(again.new_probability < 0.5, "{again:?}");
    tc.learn("book", &record).unwrap();
    let (lotion, record) = run(&mut tc, "lotion", 2);
    assert!(lotion.novel, "{lotion:?}");
    let created = tc.learn("lotion", &record).unwrap();
    assert!(created.created);
    // The class's creation is evidence for the temperature: its truth was "not yet taught".
    let lotion_expert = &tc.registry().experts()[created.class];
    assert!(lotion_expert.creation_evidence().is_some());
    assert!(lotion_expert.changes().steps() > 0);
    let (known, _) = run(&mut tc, "lotion", 3);
    assert!(!known.novel && known.label == "lotion", "{known:?}");
}

/// Teach early, test late: only the teach trials are labelled; every test grasp is presented
/// and none is learned.
#[test]
fn a_teach_early_test_late_split_never_labels_its_test_grasps() {
    let ds = five_classes_six_grasps();
    let settings = EvalSettings {
        split: Some(TrialSplit {
            teach: (1, 3),
            test: (5, 6),
        }),
        ..one_shuffle(false, 0, 1)
    };
    let mut calls = 0;
    let r = run_repeat(&ds, &settings, 0, |_, _| calls += 1).unwrap();
    // 4 taught classes x 3 teach trials, then 5 classes x 2 test trials.
    assert_eq!(calls, 12 + 10);
    let total: u32 = r.confusion.iter().flatten().sum();
    assert_eq!(total, 8, "the test grasps of the 4 taught classes: {r:?}");
    let labelled = r.grasps.iter().filter(|g| g.trial <= 3).count();
    assert_eq!(labelled, 12);
    assert!(r.grasps.iter().all(|g| g.trial <= 3 || g.trial >= 5));
    // The never-taught class's test grasps are all new objects.
    let unknown = r.grasps.iter().filter(|g| g.unknown).count();
    assert_eq!(unknown, 2);
    assert!(r.grasps.iter().filter(|g| g.unknown).all(|g| g.new));
    assert!((0.0..=1.0).contains(&r.novelty_recall), "{r:?}");
}

/// Posteriors, decisions and records are the same, bit for bit, whether the experts predict the
/// next observation within `observe` or later (`observe_deferred`, then `predict_owed`, the next
/// observation or the grasp's end), with experts skipped while they cannot matter.
#[test]
fn predictions_deferred_after_the_posterior_change_nothing() {
    let ds = dataset();
    let mut now = classifier();
    let mut params = *now.params().params();
    params.prune = true;
    now.set_params(params.validate().unwrap());
    for (i, c) in ["book", "blue_bear", "lotion", "none", "monkey_toy"]
        .iter()
        .enumerate()
    {
        let (_, _, record) = classify(&mut now, &observations(&ds, c, 1 + i as u32 % 2, false));
        now.learn(c, &record).unwrap();
    }
    let mut later = now.clone();
    for (k, (c, t)) in [("lotion", 5), ("book", 7), ("none", 9), ("monkey_toy", 4)]
        .into_iter()
        .enumerate()
    {
        let probe = observations(&ds, c, t, false);
        let (a, pa, ra) = classify(&mut now, &probe);
        later.start_grasp().unwrap();
        let mut pb = Vec::new();
        for (j, o) in probe.iter().enumerate() {
            let step = later.observe_deferred(o).unwrap();
            assert_eq!(step.step as usize, j + 1);
            pb.push(later.filter().posterior().to_vec());
            // Sometimes made at once, sometimes by the next observation or the end.
            if (j + k) % 3 == 0 {
                later.predict_owed();
            }
        }
        let (d, rb) = later.end_grasp().unwrap();
        assert_eq!((&a, &pa), (&d.label, &pb), "{c} {t}");
        assert_eq!(format!("{ra:?}"), format!("{rb:?}"), "{c} {t}");
        now.learn(c, &ra).unwrap();
        later.learn(c, &rb).unwrap();
    }
    assert_eq!(now.prune_counts(), later.prune_counts());
}
