//! One class's expert ([`Expert`]): its STORK-GP model, its own-grasp scores and temperature
//! evidence, its one-step residuals and changes, and its checked, versioned byte format.

use super::label::validate_label;
use super::novelty::RunningStats;
use super::tempering::{Evidence, EVIDENCE_KEPT};
use super::RegistryError;
use crate::gp::{SnapshotError, StorkGp, TrainOutcome};
use crate::tactile::Observation;
use serde::{Deserialize, Serialize};

/// Format version of [`Expert::to_bytes`] and [`ExpertRegistry::to_bytes`]; versions 1 (no own
/// scores, no evidence) and 2 (no one-step changes) still load.
pub const EXPERT_FORMAT_VERSION: u32 = 3;
/// Own-grasp scores each expert keeps for the novelty test (the most recent).
pub const OWN_SCORES_KEPT: usize = 256;

/// One class's expert and what is known about it.
#[derive(Clone, Debug)]
pub struct Expert {
    pub(super) name: String,
    pub(super) model: StorkGp,
    pub(super) grasps_learned: u32,
    pub(super) history: RunningStats,
    pub(super) own_scores: Vec<f64>,
    pub(super) evidence: Vec<Evidence>,
    pub(super) residuals: Residuals,
    pub(super) changes: Residuals,
    pub(super) creation_evidence: Option<Evidence>,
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

    /// Whether it holds its model's training state (see
    /// [`release_training_state`](Self::release_training_state)).
    pub fn has_training_state(&self) -> bool {
        self.model.has_training_state()
    }

    /// Frees the model's training state (`S` and `Q`, see
    /// [`StorkGp::release_training_state`]), for an expert whose bytes are saved: it predicts and
    /// scores as before, bit for bit, but cannot learn or be written until
    /// [`restore_training_state`](Self::restore_training_state) takes it back from those bytes.
    pub fn release_training_state(&mut self) {
        self.model.release_training_state();
    }

    /// Takes the training state back from `saved`, this expert as loaded from its saved bytes
    /// (the window in memory kept). Refused, nothing changed, unless `saved` is this expert: same
    /// label, counts, history and evidence, and a model that predicts bit for bit as this one.
    pub fn restore_training_state(&mut self, saved: Expert) -> Result<(), RegistryError> {
        let same = saved.name == self.name
            && saved.grasps_learned == self.grasps_learned
            && saved.history == self.history
            && saved.own_scores == self.own_scores
            && saved.evidence == self.evidence
            && saved.residuals == self.residuals
            && saved.changes == self.changes
            && saved.creation_evidence == self.creation_evidence;
        if !same || self.model.restore_training_state(saved.model).is_err() {
            return Err(RegistryError::NotTheSameExpert(self.name.clone()));
        }
        Ok(())
    }

    /// Bytes of its model's buffers, `(prediction, training)` (see [`StorkGp::memory_bytes`]),
    /// and of what it knows of its own grasps (scores, evidence, residuals).
    pub fn memory_bytes(&self) -> (usize, usize, usize) {
        let (prediction, training) = self.model.memory_bytes();
        let f64s = |n: usize| n * std::mem::size_of::<f64>();
        let evidence: usize = self
            .evidence
            .iter()
            .chain(&self.creation_evidence)
            .map(Evidence::bytes)
            .sum();
        let own = f64s(self.own_scores.len() + self.residuals.dim() + self.changes.dim());
        (prediction, training, own + evidence + self.name.len())
    }

    /// Trains on one grasp (window reset, then for each t: push o_t, train on o_t+1); returns
    /// the outcome of each step. A grasp that would leave a non-finite value in the model (finite
    /// observations near `f64::MAX`) is refused and the expert left as it was. An expert
    /// without its training state refuses ([`RegistryError::TrainingStateReleased`]).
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
        if !self.has_training_state() {
            return Err(RegistryError::TrainingStateReleased(self.name.clone()));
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
    /// The model's window is written at rest: every grasp starts with it reset, so the bytes
    /// are what the expert learned, the same on every node that learned the same grasps.
    ///
    /// # Panics
    /// Once its training state is released (its bytes are where it was released from).
    pub fn to_bytes(&self) -> Vec<u8> {
        self.record_bytes(self.model.to_bytes_at_rest())
    }

    /// [`to_bytes`](Self::to_bytes) without the model: what the expert knows of its grasps.
    /// [`from_head`](Self::from_head) puts it back together with a model.
    pub fn head_bytes(&self) -> Vec<u8> {
        self.record_bytes(Vec::new())
    }

    fn record_bytes(&self, model: Vec<u8>) -> Vec<u8> {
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
            model,
        })
        .expect("serialising to memory cannot fail")
    }

    /// The expert of [`head_bytes`](Self::head_bytes) with `model` (e.g. one without its
    /// training state, from its prediction's bytes).
    pub fn from_head(head: &[u8], model: StorkGp) -> Result<Self, RegistryError> {
        let decode = |e| RegistryError::Snapshot(SnapshotError::Decode(e));
        let (version, _) = postcard::take_from_bytes::<u32>(head).map_err(decode)?;
        if version != EXPERT_FORMAT_VERSION {
            return Err(RegistryError::Snapshot(SnapshotError::Version {
                found: version,
                expected: EXPERT_FORMAT_VERSION,
            }));
        }
        let rec: ExpertRecord = postcard::from_bytes(head).map_err(decode)?;
        Self::from_record(rec, model)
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
        let model = StorkGp::from_bytes(&rec.model)?;
        Self::from_record(rec, model)
    }

    /// The expert of a decoded record, with its model.
    fn from_record(rec: ExpertRecord, model: StorkGp) -> Result<Self, RegistryError> {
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
            model,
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

#[cfg(test)]
#[path = "expert_tests.rs"]
pub(crate) mod tests;
