//! Every committed fuzz corpus file (`fuzz/corpus/<target>/`) through the same harness the
//! cargo-fuzz targets run (`fuzz/harness/`), on the stable toolchain without sanitizers: the
//! seeds and the reproducers of fixed crashes stay checked in CI.

use std::path::{Path, PathBuf};

#[path = "../fuzz/harness/config_yaml.rs"]
mod config_yaml;
#[path = "../fuzz/harness/dataset_parser.rs"]
mod dataset_parser;
#[path = "../fuzz/harness/grasp_journal.rs"]
mod grasp_journal;
#[path = "../fuzz/harness/message_to_observation.rs"]
mod message_to_observation;
#[path = "../fuzz/harness/model_snapshot.rs"]
mod model_snapshot;

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("a directory entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{} holds no seed", dir.display());
    files
}

/// Runs every file of `target`'s corpus, naming each one that panics.
fn run_corpus(target: &str, run: fn(&[u8])) {
    let files = corpus(target);
    let failed: Vec<String> = files
        .iter()
        .filter(|f| {
            let data = std::fs::read(f).expect("a corpus file is readable");
            std::panic::catch_unwind(|| run(&data)).is_err()
        })
        .map(|f| f.display().to_string())
        .collect();
    assert!(failed.is_empty(), "{target}: panics on {failed:#?}");
    println!("{target}: {} corpus files pass", files.len());
}

#[test]
fn dataset_parser_corpus() {
    run_corpus("dataset_parser", dataset_parser::run);
}

#[test]
fn config_yaml_corpus() {
    run_corpus("config_yaml", config_yaml::run);
}

#[test]
fn model_snapshot_corpus() {
    run_corpus("model_snapshot", model_snapshot::run);
}

#[test]
fn grasp_journal_corpus() {
    run_corpus("grasp_journal", grasp_journal::run);
}

#[test]
fn message_to_observation_corpus() {
    run_corpus("message_to_observation", message_to_observation::run);
}

/// Writes the seeds only the library can make (model files) into `fuzz/corpus/model_snapshot/`:
/// `cargo test --test fuzz_corpus -- --ignored write_model_seeds`.
#[test]
#[ignore = "writes the committed model seeds"]
fn write_model_seeds() {
    use stork::classifier::ExpertRegistry;
    use stork::gp::StorkParams;
    use stork::tactile::{HandLayout, Observation};
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/model_snapshot");
    let write = |name: &str, bytes: &[u8]| std::fs::write(dir.join(name), bytes).unwrap();
    let icub = HandLayout::icub();
    let observation_model = |capacity: usize| {
        let yaml = format!("expert: {{capacity: {capacity}, tau: 2}}");
        stork::config::Config::from_yaml(&yaml)
            .unwrap()
            .expert()
            .clone()
    };
    // An observation expert as the node saves it: taught one short grasp.
    let mut reg = ExpertRegistry::new(observation_model(4));
    reg.get_or_create("book").unwrap();
    let grasp: Vec<Observation> = (0..5)
        .map(|t| (0..34).map(|i| ((t * 34 + i) as f64 * 0.1).sin()).collect())
        .collect();
    reg.experts_mut()[0].learn_grasp(&grasp).unwrap();
    let taught = reg.forget("book").unwrap();
    write(
        "book_taught.expert",
        &stork::model_file::encode(&taught, &icub),
    );
    // A new expert (no basis vector yet).
    reg.get_or_create("blue bear").unwrap();
    let new = reg.forget("blue bear").unwrap();
    write(
        "blue_bear_new.expert",
        &stork::model_file::encode(&new, &icub),
    );
    // A one-dimensional expert (the classifier refuses its shape) trained on a few values.
    let params = StorkParams {
        input_dim: 1,
        output_dim: 1,
        tau: 2,
        capacity: 3,
        length_scales: vec![0.5],
        rho: 0.99,
        signal_variance: 1.0,
        noise_variance: 0.1,
        novelty_eps: 1e-4,
    };
    let mut reg = ExpertRegistry::new(params.validate().unwrap());
    reg.get_or_create("x").unwrap();
    let mut small = reg.forget("x").unwrap();
    for k in 0..6 {
        small.model_mut().push(&[k as f64]);
        small.model_mut().train(&[(k + 1) as f64]);
    }
    write("scalar.expert", &stork::model_file::encode(&small, &icub));
    // A bare STORK-GP snapshot of the same model.
    write("scalar.snapshot", &small.model().to_bytes());
}

/// Writes the seeds of `fuzz/corpus/grasp_journal/`: a journalled grasp, labelled and not:
/// `cargo test --test fuzz_corpus -- --ignored write_grasp_seeds`.
#[test]
#[ignore = "writes the committed grasp seeds"]
fn write_grasp_seeds() {
    use stork::classifier::{ClassScore, GraspRecord};
    use stork::grasp_journal::{encode, JournalEntry, Labelling};
    use stork::tactile::HandLayout;
    let icub = HandLayout::icub();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/grasp_journal");
    std::fs::create_dir_all(&dir).unwrap();
    let observations = (0..4)
        .map(|t| {
            (0..34)
                .map(|i| ((t * 34 + i) as f64 * 0.3).cos() * 50.0)
                .collect()
        })
        .collect();
    let mut entry = JournalEntry {
        seq: 3,
        id: 17,
        record: GraspRecord {
            observations,
            scored_steps: 3,
            scores: vec![ClassScore {
                class: "book".into(),
                mean_log_likelihood: -12.5,
                squared_errors: vec![0.25; 34],
                checkpoints: vec![-4.0, -9.0, -12.5],
            }],
        },
        labelling: None,
    };
    std::fs::write(dir.join("unlabelled.grasp"), encode(&entry, &icub)).unwrap();
    entry.labelling = Some(Labelling {
        label: "blue bear".into(),
        learned_after: 2,
    });
    std::fs::write(dir.join("labelling.grasp"), encode(&entry, &icub)).unwrap();
}
