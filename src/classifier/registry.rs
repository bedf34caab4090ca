//! The expert registry: one STORK-GP expert per class name, created when a label is first seen,
//! trained on each labelled grasp, listed, forgotten, saved and loaded.

use super::novelty::RunningStats;
use super::tempering::{Evidence, EVIDENCE_KEPT};
use crate::gp::{Precision, SnapshotError, StorkConfig, StorkGp, TrainOutcome};
use crate::tactile::Observation;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Longest class label accepted, in bytes.
pub const MAX_LABEL_BYTES: usize = 128;
/// Format version of [`Expert::to_bytes`] and [`ExpertRegistry::to_bytes`]; versions 1 (no own
/// scores, no evidence) and 2 (no one-step changes) still load.
pub const EXPERT_FORMAT_VERSION: u32 = 3;
/// Own-grasp scores each expert keeps for the novelty test (the most recent).
pub const OWN_SCORES_KEPT: usize = 256;

/// Why the registry refused a request.
#[derive(Debug, Error)]
pub enum RegistryError {
    /// The label breaks a naming rule.
    #[error("label {label:?} is not valid: {rule}")]
    InvalidLabel {
        /// The label (cut to 64 characters).
        label: String,
        /// The rule it breaks.
        rule: &'static str,
    },
    /// No expert has this label.
    #[error("no class is named {0:?}")]
    UnknownClass(String),
    /// A grasp needs at least two observations to train on (o_t predicts o_t+1).
    #[error("a grasp of {0} observation(s) cannot train an expert: at least 2 are needed")]
    GraspTooShort(usize),
    /// A saved expert or registry does not load.
    #[error("saved experts do not load: {0}")]
    Snapshot(#[from] SnapshotError),
    /// A saved expert is for another model shape than the configured one.
    #[error("saved expert {label:?} has {found} inputs and outputs, the configuration {expected}")]
    Shape {
        /// The expert's label.
        label: String,
        /// Observation size configured.
        expected: usize,
        /// Observation size of the saved expert.
        found: usize,
    },
    /// Two saved experts share a label.
    #[error("saved experts hold the label {0:?} twice")]
    DuplicateLabel(String),
    /// Training would leave a non-finite value in the expert's model (it could not be saved and
    /// loaded again); the grasp was not learned.
    #[error("learning this grasp would make expert {0:?} non-finite: the grasp is refused")]
    NonFiniteModel(String),
}

/// Longest label once written as a file name (bytes outside `[A-Za-z0-9_.-]` take 3).
pub const MAX_ESCAPED_BYTES: usize = 160;

/// Length of a label written as a file name (see `model_file::file_name`).
fn escaped_len(label: &str) -> usize {
    label
        .bytes()
        .enumerate()
        .map(|(i, b)| {
            let plain = b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || (b == b'.' && i > 0);
            if plain {
                1
            } else {
                3
            }
        })
        .sum()
}

/// Checks a class label: 1-128 bytes, no control characters, no '/' and no surrounding spaces.
pub fn validate_label(label: &str) -> Result<(), RegistryError> {
    let rule = if label.is_empty() {
        Some("it must not be empty")
    } else if label.len() > MAX_LABEL_BYTES {
        Some("it must be at most 128 bytes long")
    } else if escaped_len(label) > MAX_ESCAPED_BYTES {
        Some("it must fit a file name: at most 160 bytes once every byte other than ASCII letters, digits, '_', '-' and '.' counts 3")
    } else if label.chars().any(char::is_control) {
        Some("it must not hold control characters")
    } else if label.contains('/') {
        Some("it must not hold '/'")
    } else if label.trim() != label {
        Some("it must not start or end with white space")
    } else {
        None
    };
    match rule {
        Some(rule) => Err(RegistryError::InvalidLabel {
            label: label.chars().take(64).collect(),
            rule,
        }),
        None => Ok(()),
    }
}

/// One class's expert and what is known about it.
#[derive(Clone, Debug)]
pub struct Expert {
    name: String,
    model: StorkGp,
    grasps_learned: u32,
    history: RunningStats,
    own_scores: Vec<f64>,
    evidence: Vec<Evidence>,
    residuals: Residuals,
    changes: Residuals,
    creation_evidence: Option<Evidence>,
}

/// Per-output mean squared one-step error of an expert on its own class's grasps, scored before
/// learning them: the part of the real error its predictive variance does not see.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Residuals {
    sum_sq: Vec<f64>,
    steps: u64,
}

impl Residuals {
    /// Adds the squared errors summed over `steps` steps (one sum per output).
    pub fn add(&mut self, sum_sq: &[f64], steps: u64) {
        if steps == 0 || sum_sq.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return;
        }
        if self.sum_sq.len() != sum_sq.len() {
            self.sum_sq = vec![0.0; sum_sq.len()];
            self.steps = 0;
        }
        self.sum_sq
            .iter_mut()
            .zip(sum_sq)
            .for_each(|(a, v)| *a += v);
        self.steps += steps;
    }

    /// Steps recorded.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Outputs recorded (0 before any step).
    pub fn dim(&self) -> usize {
        self.sum_sq.len()
    }

    /// The squared errors of output `k` summed over the steps recorded (0 past the outputs).
    pub fn sum_sq(&self, k: usize) -> f64 {
        self.sum_sq.get(k).copied().unwrap_or(0.0)
    }

    /// Mean squared error of output `k` (0 before any step).
    pub fn mean_sq(&self, k: usize) -> f64 {
        match self.sum_sq.get(k) {
            Some(s) if self.steps > 0 => s / self.steps as f64,
            _ => 0.0,
        }
    }

    /// Writes into `out` the mean squared error of every output, shrunk towards 0 by
    /// `prior_steps` pseudo-steps of zero error: `sum / (steps + prior_steps)` (zeros before
    /// any step).
    pub fn shrunk_mean_sq_into(&self, prior_steps: f64, out: &mut [f64]) {
        let n = self.steps as f64 + prior_steps;
        for (k, o) in out.iter_mut().enumerate() {
            *o = match self.sum_sq.get(k) {
                Some(s) if n > 0.0 => s / n,
                _ => 0.0,
            };
        }
    }
}

#[derive(Serialize, Deserialize)]
struct ExpertRecord {
    version: u32,
    name: String,
    grasps_learned: u32,
    history: RunningStats,
    residuals: Residuals,
    own_scores: Vec<f64>,
    evidence: Vec<Evidence>,
    changes: Residuals,
    creation_evidence: Option<Evidence>,
    model: Vec<u8>,
}

/// The layout of format version 2.
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
struct ExpertRecordV2 {
    version: u32,
    name: String,
    grasps_learned: u32,
    history: RunningStats,
    residuals: Residuals,
    own_scores: Vec<f64>,
    evidence: Vec<Evidence>,
    model: Vec<u8>,
}

impl From<ExpertRecordV2> for ExpertRecord {
    fn from(r: ExpertRecordV2) -> Self {
        Self {
            version: r.version,
            name: r.name,
            grasps_learned: r.grasps_learned,
            history: r.history,
            residuals: r.residuals,
            own_scores: r.own_scores,
            evidence: r.evidence,
            changes: Residuals::default(),
            creation_evidence: None,
            model: r.model,
        }
    }
}

/// The layout of format version 1.
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
struct ExpertRecordV1 {
    version: u32,
    name: String,
    grasps_learned: u32,
    history: RunningStats,
    residuals: Residuals,
    model: Vec<u8>,
}

impl From<ExpertRecordV1> for ExpertRecord {
    fn from(r: ExpertRecordV1) -> Self {
        Self {
            version: r.version,
            name: r.name,
            grasps_learned: r.grasps_learned,
            history: r.history,
            residuals: r.residuals,
            own_scores: Vec::new(),
            evidence: Vec::new(),
            changes: Residuals::default(),
            creation_evidence: None,
            model: r.model,
        }
    }
}

/// Pushes `value` onto `list`, dropping the oldest beyond `kept`.
fn push_bounded<T>(list: &mut Vec<T>, value: T, kept: usize) {
    if list.len() >= kept {
        list.drain(..=list.len() - kept);
    }
    list.push(value);
}

impl Expert {
    /// An expert for `label` around an existing model (no grasps learned, no history), e.g. an
    /// imported or a benchmark model.
    pub fn new(label: &str, model: StorkGp) -> Result<Self, RegistryError> {
        validate_label(label)?;
        Ok(Self {
            name: label.to_string(),
            model,
            grasps_learned: 0,
            history: RunningStats::default(),
            own_scores: Vec::new(),
            evidence: Vec::new(),
            residuals: Residuals::default(),
            changes: Residuals::default(),
            creation_evidence: None,
        })
    }

    /// The class label.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The STORK-GP model.
    pub fn model(&self) -> &StorkGp {
        &self.model
    }

    /// Mutable access to the model (prediction needs it: the window lives in the model).
    pub fn model_mut(&mut self) -> &mut StorkGp {
        &mut self.model
    }

    /// Grasps this expert was trained on.
    pub fn grasps_learned(&self) -> u32 {
        self.grasps_learned
    }

    /// Mean per-step log-likelihood of this class's own grasps, scored before learning them.
    pub fn history(&self) -> &RunningStats {
        &self.history
    }

    /// Records how well this expert explained one of its own grasps before learning it.
    pub fn record_own_score(&mut self, mean_step_log_likelihood: f64) {
        if mean_step_log_likelihood.is_finite() {
            self.history.push(mean_step_log_likelihood);
            push_bounded(
                &mut self.own_scores,
                mean_step_log_likelihood,
                OWN_SCORES_KEPT,
            );
        }
    }

    /// The most recent mean per-step log-likelihoods of its own grasps, scored before learning
    /// them (at most [`OWN_SCORES_KEPT`]), oldest first.
    pub fn own_scores(&self) -> &[f64] {
        &self.own_scores
    }

    /// The evidence of its own most recent labelled grasps (at most [`EVIDENCE_KEPT`]): how the
    /// other classes scored against it, for the temperature fit.
    pub fn evidence(&self) -> &[Evidence] {
        &self.evidence
    }

    /// Records the evidence of one of its own grasps, decided before learning it.
    pub fn record_evidence(&mut self, evidence: Evidence) {
        push_bounded(&mut self.evidence, evidence, EVIDENCE_KEPT);
    }

    /// Per-output squared one-step errors on its own grasps, scored before learning them.
    pub fn residuals(&self) -> &Residuals {
        &self.residuals
    }

    /// Records the squared one-step errors (summed per output over `steps` steps) this expert
    /// made on one of its own grasps before learning it.
    pub fn record_own_errors(&mut self, sum_sq: &[f64], steps: u64) {
        self.residuals.add(sum_sq, steps);
    }

    /// The one-step changes of its own labelled grasps (squared, summed per output): what the
    /// new-object hypothesis takes its scale from.
    pub fn changes(&self) -> &Residuals {
        &self.changes
    }

    /// The evidence of the grasp whose label created this class, decided when its truth was "an
    /// object not yet taught": how each class known then scored against that hypothesis.
    pub fn creation_evidence(&self) -> Option<&Evidence> {
        self.creation_evidence.as_ref()
    }

    /// Records the evidence of the grasp that creates this class.
    pub fn record_creation_evidence(&mut self, evidence: Evidence) {
        self.creation_evidence = Some(evidence);
    }

    /// Records the squared one-step changes (summed per output over `steps` steps) of one of
    /// its own grasps.
    pub fn record_changes(&mut self, sum_sq: &[f64], steps: u64) {
        self.changes.add(sum_sq, steps);
    }

    /// Trains on one grasp (window reset, then for each t: push o_t, train on o_t+1); returns
    /// the outcome of each step. A grasp that would leave a non-finite value in the model (finite
    /// observations near `f64::MAX`) is refused and the expert left as it was.
    pub fn learn_grasp(
        &mut self,
        grasp: &[Observation],
    ) -> Result<Vec<TrainOutcome>, RegistryError> {
        let before = self.model.clone();
        let learned = self.learn_grasp_unguarded(grasp);
        if learned.is_err() {
            self.model = before;
        }
        learned
    }

    /// [`learn_grasp`](Self::learn_grasp) without the copy that undoes a refused grasp: on an
    /// error the model may be left part-trained, so this is for an expert that is itself a copy,
    /// dropped on error.
    pub(crate) fn learn_grasp_unguarded(
        &mut self,
        grasp: &[Observation],
    ) -> Result<Vec<TrainOutcome>, RegistryError> {
        if grasp.len() < 2 {
            return Err(RegistryError::GraspTooShort(grasp.len()));
        }
        self.model.reset_window();
        let outcomes = grasp
            .windows(2)
            .map(|w| {
                self.model.push(&w[0]);
                self.model.train(&w[1])
            })
            .collect();
        self.model.reset_window();
        if !self.model.is_finite() {
            return Err(RegistryError::NonFiniteModel(self.name.clone()));
        }
        // Here, off the classification path, rather than at the expert's next prediction.
        self.model.refresh_predictor();
        self.grasps_learned += 1;
        Ok(outcomes)
    }

    /// Serialises the expert (label, counts, history and model) with a leading format version.
    pub fn to_bytes(&self) -> Vec<u8> {
        postcard::to_stdvec(&ExpertRecord {
            version: EXPERT_FORMAT_VERSION,
            name: self.name.clone(),
            grasps_learned: self.grasps_learned,
            history: self.history.clone(),
            residuals: self.residuals.clone(),
            own_scores: self.own_scores.clone(),
            evidence: self.evidence.clone(),
            changes: self.changes.clone(),
            creation_evidence: self.creation_evidence.clone(),
            model: self.model.to_bytes(),
        })
        .expect("serialising to memory cannot fail")
    }

    /// Loads an expert saved by [`to_bytes`](Self::to_bytes).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, RegistryError> {
        let decode = |e| RegistryError::Snapshot(SnapshotError::Decode(e));
        let (version, _) = postcard::take_from_bytes::<u32>(bytes).map_err(decode)?;
        let rec: ExpertRecord = match version {
            1 => postcard::from_bytes::<ExpertRecordV1>(bytes)
                .map_err(decode)?
                .into(),
            2 => postcard::from_bytes::<ExpertRecordV2>(bytes)
                .map_err(decode)?
                .into(),
            EXPERT_FORMAT_VERSION => postcard::from_bytes(bytes).map_err(decode)?,
            found => {
                return Err(RegistryError::Snapshot(SnapshotError::Version {
                    found,
                    expected: EXPERT_FORMAT_VERSION,
                }))
            }
        };
        if rec.own_scores.len() > OWN_SCORES_KEPT
            || rec.evidence.len() > EVIDENCE_KEPT
            || rec.own_scores.iter().any(|v| !v.is_finite())
        {
            return Err(RegistryError::Snapshot(SnapshotError::State(format!(
                "{} own scores (at most {OWN_SCORES_KEPT}, all finite) and {} grasps of evidence (at most {EVIDENCE_KEPT})",
                rec.own_scores.len(),
                rec.evidence.len()
            ))));
        }
        validate_label(&rec.name)?;
        Ok(Self {
            model: StorkGp::from_bytes(&rec.model)?,
            name: rec.name,
            grasps_learned: rec.grasps_learned,
            history: rec.history,
            own_scores: rec.own_scores,
            evidence: rec.evidence,
            residuals: rec.residuals,
            changes: rec.changes,
            creation_evidence: rec.creation_evidence,
        })
    }
}

/// The experts, in the order their classes were first seen.
#[derive(Clone, Debug)]
pub struct ExpertRegistry {
    template: StorkConfig,
    experts: Vec<Expert>,
    precision: Precision,
}

impl ExpertRegistry {
    /// An empty registry whose new experts take the configuration `template`.
    pub fn new(template: StorkConfig) -> Self {
        Self {
            template,
            experts: Vec::new(),
            precision: Precision::default(),
        }
    }

    /// The configuration new experts get.
    pub fn template(&self) -> &StorkConfig {
        &self.template
    }

    /// Changes the configuration new experts get.
    pub fn set_template(&mut self, template: StorkConfig) {
        self.template = template;
    }

    /// The precision of the copy of each expert's model that its predictions read.
    pub fn prediction_precision(&self) -> Precision {
        self.precision
    }

    /// Sets the precision of the copy each expert's predictions read, for every expert now and
    /// every one added later (see [`StorkGp::set_prediction_precision`]).
    pub fn set_prediction_precision(&mut self, precision: Precision) {
        self.precision = precision;
        for e in &mut self.experts {
            e.model.set_prediction_precision(precision);
        }
    }

    /// Number of classes.
    pub fn len(&self) -> usize {
        self.experts.len()
    }

    /// Whether no class is known.
    pub fn is_empty(&self) -> bool {
        self.experts.is_empty()
    }

    /// The experts, in class order.
    pub fn experts(&self) -> &[Expert] {
        &self.experts
    }

    /// Mutable experts, in class order.
    pub fn experts_mut(&mut self) -> &mut [Expert] {
        &mut self.experts
    }

    /// The experts' vector, for moving them to worker threads and back in the same order.
    pub(crate) fn experts_vec_mut(&mut self) -> &mut Vec<Expert> {
        &mut self.experts
    }

    /// The class labels, in class order.
    pub fn classes(&self) -> impl Iterator<Item = &str> {
        self.experts.iter().map(|e| e.name.as_str())
    }

    /// Index of a class label.
    pub fn index_of(&self, label: &str) -> Option<usize> {
        self.experts.iter().position(|e| e.name == label)
    }

    /// The expert of `label`, created from the template if the label is new; returns its index
    /// and whether it was created.
    pub fn get_or_create(&mut self, label: &str) -> Result<(usize, bool), RegistryError> {
        validate_label(label)?;
        if let Some(i) = self.index_of(label) {
            return Ok((i, false));
        }
        let mut model = StorkGp::new(self.template.clone());
        model.set_prediction_precision(self.precision);
        self.experts.push(Expert::new(label, model)?);
        Ok((self.experts.len() - 1, true))
    }

    /// Removes a class and its expert.
    pub fn forget(&mut self, label: &str) -> Result<Expert, RegistryError> {
        let i = self
            .index_of(label)
            .ok_or_else(|| RegistryError::UnknownClass(label.to_string()))?;
        Ok(self.experts.remove(i))
    }

    /// Adds a loaded expert; it must fit the template's observation size and have a new label.
    pub fn insert(&mut self, expert: Expert) -> Result<usize, RegistryError> {
        let (expected, cfg) = (self.template.input_dim(), expert.model.config());
        if cfg.input_dim() != expected || cfg.output_dim() != expected {
            return Err(RegistryError::Shape {
                label: expert.name,
                expected,
                found: cfg.input_dim(),
            });
        }
        if self.index_of(&expert.name).is_some() {
            return Err(RegistryError::DuplicateLabel(expert.name));
        }
        let mut expert = expert;
        expert.model.set_prediction_precision(self.precision);
        self.experts.push(expert);
        Ok(self.experts.len() - 1)
    }

    /// Replaces the expert at index `i` (of the same label), at the registry's precision.
    pub(crate) fn replace(&mut self, i: usize, mut expert: Expert) {
        debug_assert_eq!(self.experts[i].name, expert.name);
        expert.model.set_prediction_precision(self.precision);
        self.experts[i] = expert;
    }

    /// Serialises every expert: a format version, then each expert's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let experts: Vec<Vec<u8>> = self.experts.iter().map(Expert::to_bytes).collect();
        postcard::to_stdvec(&(EXPERT_FORMAT_VERSION, experts))
            .expect("serialising to memory cannot fail")
    }

    /// Loads the experts of [`to_bytes`](Self::to_bytes) into a registry with `template`.
    pub fn from_bytes(template: StorkConfig, bytes: &[u8]) -> Result<Self, RegistryError> {
        let (version, experts): (u32, Vec<Vec<u8>>) = postcard::from_bytes(bytes)
            .map_err(|e| RegistryError::Snapshot(SnapshotError::Decode(e)))?;
        if !(1..=EXPERT_FORMAT_VERSION).contains(&version) {
            return Err(RegistryError::Snapshot(SnapshotError::Version {
                found: version,
                expected: EXPERT_FORMAT_VERSION,
            }));
        }
        let mut reg = Self::new(template);
        for bytes in &experts {
            reg.insert(Expert::from_bytes(bytes)?)?;
        }
        Ok(reg)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The configuration of [`overflowing_expert`] (before the damage).
    pub(crate) const OVERFLOWING_YAML: &str =
        "expert: {capacity: 8, tau: 2, signal_variance: 0.123456789}";

    /// A loadable expert "book" (every value finite) whose signal variance is subnormal, as a
    /// damaged file with a valid CRC can hold (a model_snapshot fuzz seed): training divides by
    /// it and overflows on any grasp.
    pub(crate) fn overflowing_expert() -> Expert {
        let cfg = crate::config::Config::from_yaml(OVERFLOWING_YAML).unwrap();
        let mut reg = ExpertRegistry::new(cfg.expert().clone());
        reg.get_or_create("book").unwrap();
        let bytes = reg.forget("book").unwrap().to_bytes();
        let (sf2, tiny) = (
            0.123456789f64.to_le_bytes(),
            1.303759485931873e-309f64.to_le_bytes(),
        );
        let at = bytes.windows(8).position(|w| w == sf2).unwrap();
        let mut damaged = bytes.clone();
        damaged[at..at + 8].copy_from_slice(&tiny);
        Expert::from_bytes(&damaged).unwrap()
    }

    #[test]
    fn older_experts_load_without_what_their_version_lacks_and_save_as_the_current_one() {
        let cfg = crate::config::Config::from_yaml(OVERFLOWING_YAML).unwrap();
        let mut e = Expert::new("cup", StorkGp::new(cfg.expert().clone())).unwrap();
        e.record_own_score(-3.0);
        e.record_evidence(Evidence {
            others: vec![("book".into(), vec![-4.0])],
        });
        let v1 = postcard::to_stdvec(&ExpertRecordV1 {
            version: 1,
            name: "cup".into(),
            grasps_learned: 2,
            history: e.history().clone(),
            residuals: Residuals::default(),
            model: e.model().to_bytes(),
        })
        .unwrap();
        let old = Expert::from_bytes(&v1).unwrap();
        assert_eq!((old.name(), old.grasps_learned()), ("cup", 2));
        assert_eq!(old.history().count(), 1);
        assert!(old.own_scores().is_empty() && old.evidence().is_empty());
        let again = Expert::from_bytes(&e.to_bytes()).unwrap();
        assert_eq!(again.own_scores(), [-3.0]);
        assert_eq!(again.evidence(), e.evidence());
        // A registry of version-1 bytes loads too; an unknown version is refused by number.
        let reg = postcard::to_stdvec(&(1u32, vec![v1.clone()])).unwrap();
        assert_eq!(
            ExpertRegistry::from_bytes(cfg.expert().clone(), &reg)
                .unwrap()
                .len(),
            1
        );
        // Version 2: scores and evidence, no one-step changes.
        e.record_changes(&[1.0; 3], 2);
        let v2 = postcard::to_stdvec(&ExpertRecordV2 {
            version: 2,
            name: "cup".into(),
            grasps_learned: 2,
            history: e.history().clone(),
            residuals: Residuals::default(),
            own_scores: e.own_scores().to_vec(),
            evidence: e.evidence().to_vec(),
            model: e.model().to_bytes(),
        })
        .unwrap();
        let two = Expert::from_bytes(&v2).unwrap();
        assert_eq!(two.own_scores(), [-3.0]);
        assert_eq!(two.changes().steps(), 0);
        let again = Expert::from_bytes(&e.to_bytes()).unwrap();
        assert_eq!(again.changes(), e.changes());
        let mut v4 = v1;
        v4[0] = 4;
        let err = Expert::from_bytes(&v4).unwrap_err().to_string();
        assert!(err.contains("version 4"), "{err}");
    }

    #[test]
    fn own_scores_and_evidence_keep_the_most_recent() {
        let cfg = crate::config::Config::from_yaml(OVERFLOWING_YAML).unwrap();
        let mut e = Expert::new("cup", StorkGp::new(cfg.expert().clone())).unwrap();
        for i in 0..OWN_SCORES_KEPT + 5 {
            e.record_own_score(-(i as f64));
            e.record_evidence(Evidence {
                others: vec![("book".into(), vec![i as f64])],
            });
        }
        e.record_own_score(f64::NAN);
        assert_eq!(e.own_scores().len(), OWN_SCORES_KEPT);
        assert_eq!(e.own_scores()[0], -5.0);
        assert_eq!(e.evidence().len(), EVIDENCE_KEPT);
        let last = (OWN_SCORES_KEPT + 4) as f64;
        assert_eq!(e.evidence().last().unwrap().others[0].1, [last]);
    }

    #[test]
    fn a_grasp_that_would_overflow_the_model_is_refused_and_changes_nothing() {
        let mut e = overflowing_expert();
        let before = e.to_bytes();
        let grasp: Vec<Observation> = (0..4).map(|t| vec![t as f64; 34]).collect();
        let err = e.learn_grasp(&grasp).unwrap_err().to_string();
        assert!(err.contains("non-finite") && err.contains("book"), "{err}");
        assert_eq!(e.to_bytes(), before);
        assert_eq!(e.grasps_learned(), 0);
    }

    #[test]
    fn every_expert_predicts_at_the_registry_precision() {
        let cfg = crate::config::Config::from_yaml("expert: {capacity: 8, tau: 2}").unwrap();
        let mut reg = ExpertRegistry::new(cfg.expert().clone());
        let precisions = |r: &ExpertRegistry| -> Vec<Precision> {
            r.experts()
                .iter()
                .map(|e| e.model().prediction_precision())
                .collect()
        };
        reg.get_or_create("cup").unwrap();
        reg.set_prediction_precision(Precision::F32);
        reg.get_or_create("book").unwrap();
        let saved = reg.experts()[0].to_bytes();
        reg.forget("cup").unwrap();
        reg.insert(Expert::from_bytes(&saved).unwrap()).unwrap();
        assert_eq!(precisions(&reg), [Precision::F32; 2]);
        let mut copy = reg.experts()[0].clone();
        copy.model_mut().set_prediction_precision(Precision::F64);
        reg.replace(0, copy);
        assert_eq!(precisions(&reg), [Precision::F32; 2]);
        reg.set_prediction_precision(Precision::F64);
        assert_eq!(precisions(&reg), [Precision::F64; 2]);
        // Saved models do not carry the setting: they load in double precision.
        assert_eq!(
            Expert::from_bytes(&saved)
                .unwrap()
                .model()
                .prediction_precision(),
            Precision::F64
        );
    }

    #[test]
    fn labels() {
        for ok in ["book", "blue bear", "empty_coke-2", "книга"] {
            validate_label(ok).unwrap();
        }
        let long = "x".repeat(129);
        let cyrillic = "ж".repeat(40); // 80 bytes, 240 once escaped
        validate_label(&"ж".repeat(26)).unwrap(); // 52 bytes, 156 escaped
        for bad in [
            "",
            " book",
            "book\n",
            "a/b",
            long.as_str(),
            cyrillic.as_str(),
        ] {
            let e = validate_label(bad).unwrap_err().to_string();
            assert!(e.contains("is not valid"), "{e}");
        }
    }
}
