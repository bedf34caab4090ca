//! What a run of the protocol gives: per-repeat accuracies, posterior traces, and each grasp's
//! outcome with the figures computed from them.

use super::calibration::Scored;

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
    /// Expert predictions per observation of phase 2, replays of skipped classes included
    /// (the number of classes with `decision.prune: false`).
    pub experts_per_observation: f64,
    /// Mean-only predictions of skipped experts per observation of phase 2.
    pub means_per_observation: f64,
    /// Expert predictions replayed to complete the records of phase 2's labels (the classes
    /// skipped at their grasps' ends), per observation of phase 2.
    pub label_replays_per_observation: f64,
    /// Mean seconds per single-expert training step.
    pub seconds_per_train_step: f64,
    /// Posterior traces (first repeat only).
    pub traces: Vec<PosteriorTrace>,
}
