//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod messages;

use std::path::PathBuf;
use stork::dataset::{Dataset, Grasp};
use stork::gp::{StorkGp, StorkParams};
use stork::table::Table;

/// A shipped reference table from `data/reference/otl`.
pub fn reference_table(name: &str) -> Table {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data/reference/otl")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Table::parse(&text).unwrap()
}

/// The shipped iCub grasp dataset's directory.
pub fn dataset_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/icub_grasp_dataset/iCubGraspDataset")
}

/// The shipped iCub grasp dataset, every grasp.
pub fn dataset() -> Dataset {
    stork::dataset::read_dir(&dataset_dir()).unwrap()
}

/// One grasp of the shipped dataset.
pub fn grasp(class: &str, trial: u32) -> Grasp {
    dataset()
        .grasps()
        .iter()
        .find(|g| g.class == class && g.trial == trial)
        .unwrap_or_else(|| panic!("no grasp {class}_{trial}"))
        .clone()
}

/// A path in this test process's own temporary folder.
pub fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("stork-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Parameters of the size the tactile classifier uses (D = P = 34, tau = 5).
pub fn tactile_params(capacity: usize) -> StorkParams {
    StorkParams {
        input_dim: 34,
        output_dim: 34,
        tau: 5,
        capacity,
        length_scales: vec![3.0],
        rho: 0.99,
        signal_variance: 1.0,
        noise_variance: 0.01,
        novelty_eps: 1e-4,
    }
}

/// A deterministic pseudo-random observation stream (xorshift), values in [-1, 1].
pub struct Stream(u64);

impl Stream {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
    pub fn fill(&mut self, out: &mut [f64]) {
        for v in out {
            *v = self.next_f64();
        }
    }
}

/// A model trained on `steps` random observations.
pub fn trained_model(params: StorkParams, steps: usize, seed: u64) -> StorkGp {
    let mut model = StorkGp::new(params.validate().unwrap());
    let mut s = Stream::new(seed);
    let d = model.config().input_dim();
    let p = model.config().output_dim();
    let (mut u, mut y, mut mean) = (vec![0.0; d], vec![0.0; p], vec![0.0; p]);
    for _ in 0..steps {
        s.fill(&mut u);
        s.fill(&mut y);
        model.push(&u);
        model.predict(&mut mean);
        model.train(&y);
    }
    model
}

/// The pipeline's count of refusals under the diagnostics key `key` (e.g. `unpaired`).
pub fn rejected(p: &stork::pipeline::Pipeline, key: &str) -> u64 {
    let reason = stork::pipeline::RejectReason::ALL
        .into_iter()
        .find(|r| r.key() == key)
        .unwrap_or_else(|| panic!("{key} is not a rejection key"));
    p.counters().rejected.get(reason)
}

/// A pipeline with the default configuration and experts of 80 basis vectors, no class taught.
pub fn pipeline() -> (stork::config::Config, stork::pipeline::Pipeline) {
    let cfg = stork::config::Config::from_yaml("expert: {capacity: 80}").unwrap();
    let tc = stork::classifier::StorkTc::new(cfg.expert().clone(), cfg.decision());
    let p = stork::pipeline::Pipeline::new(cfg.pipeline(), tc);
    (cfg, p)
}

/// Teaches the most recent finished grasp `label`.
pub fn teach(p: &mut stork::pipeline::Pipeline, label: &str) {
    let pending = p.prepare_label(0, label).unwrap();
    p.commit_label(pending).unwrap();
}
