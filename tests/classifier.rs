//! STORK-TC on the real iCub data: features against the reference file, the dataset parser, the
//! classifier's life cycle (grow, forget, save/load) and a short evaluation.

mod common;

use stork::classifier::{DecisionConfig, ExpertRegistry, StorkTc};
use stork::config::Config;
use stork::dataset::Dataset;
use stork::evaluation::{run_repeat, EvalSettings, Perturbation};
use stork::tactile::{FeatureExtractor, Observation, TaxelConvention};

use common::dataset;

fn observations(ds: &Dataset, class: &str, trial: u32, differenced: bool) -> Vec<Observation> {
    let g = ds
        .grasps()
        .iter()
        .find(|g| g.class == class && g.trial == trial)
        .unwrap();
    let mut fx = FeatureExtractor::new(TaxelConvention::DATASET, None, differenced);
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
    StorkTc::new(cfg.expert, cfg.decision)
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
    assert_eq!(record.scores.len(), 3);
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
    let mut nan = obs[0];
    nan[3] = f64::NAN;
    assert!(tc
        .observe(&nan)
        .unwrap_err()
        .to_string()
        .contains("value 3 is NaN"));
    tc.abort_grasp();
    let short = stork::classifier::GraspRecord {
        observations: vec![obs[0]],
        ..Default::default()
    };
    assert!(tc
        .learn("none", &short)
        .unwrap_err()
        .to_string()
        .contains("at least 2"));
    assert_eq!(tc.registry().len(), 0);
}

#[test]
fn short_evaluation_reaches_a_stated_accuracy() {
    // 5 classes x 6 grasps, one shuffle: 25 phase-2 trials.
    let keep = ["book", "blue_bear", "empty_coke", "lotion", "none"];
    let ds = dataset().filter(|g| keep.contains(&g.class.as_str()) && g.trial <= 6);
    let cfg = Config::from_yaml("").unwrap();
    for differenced in [false, true] {
        let mut features = cfg.features;
        features.differenced = differenced;
        let settings = EvalSettings {
            repeats: 1,
            seed: 3,
            features,
            expert: cfg.expert.clone(),
            decision: DecisionConfig::default(),
            perturbation: Perturbation::default(),
            traces: 2,
        };
        let mut calls = 0;
        let r = run_repeat(&ds, &settings, 0, |_, _| calls += 1).unwrap();
        assert_eq!(calls, 30);
        let total: u32 = r.confusion.iter().flatten().sum();
        assert_eq!(total, 25);
        assert_eq!(r.traces.len(), 2);
        let floor = if differenced { 0.7 } else { 0.9 };
        assert!(r.stork.all >= floor, "differenced {differenced}: {r:?}");
    }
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
