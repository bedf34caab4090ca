//! What the classifier returns: a grasp's decision (and how it is made from the posterior), the
//! record kept for its label, the report of one step, what learning a label did, and the errors
//! it refuses with.

use super::{novelty_score, RegistryError, StorkTc};
use crate::tactile::Observation;
use thiserror::Error;

/// A decision about one grasp.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// The most probable class (empty when no class is known).
    pub label: String,
    /// Its posterior probability.
    pub confidence: f64,
    /// Whether the confidence is below the threshold (the classifier passes).
    pub passed: bool,
    /// Whether this is an early decision (made before the grasp ended).
    pub early: bool,
    /// Whether the grasp looks like an object not yet taught: the new-object hypothesis has at
    /// least the posterior of the best class (always with no class taught), or the novelty
    /// z-score is above `decision.novelty.threshold`.
    pub novel: bool,
    /// The posterior probability that the grasp is of an object not yet taught (0 with the
    /// hypothesis disabled).
    pub new_probability: f64,
    /// Novelty z-score of the best class (0 while there is not enough history to judge).
    pub novelty: f64,
    /// Observations seen when the decision was made.
    pub steps: u32,
}

/// How well one class's expert explained a grasp.
#[derive(Clone, Debug, PartialEq)]
pub struct ClassScore {
    /// The class.
    pub class: String,
    /// Mean per-step log-likelihood (eq. 18).
    pub mean_log_likelihood: f64,
    /// Squared one-step errors per output, summed over the scored steps; empty for a class
    /// skipped at the grasp's end (`decision.prune`), whose mean log-likelihood and latest
    /// checkpoints are then upper bounds.
    pub squared_errors: Vec<f64>,
    /// Cumulative log-likelihood at each checkpoint reached (after 1, 2, 4, ... filter updates),
    /// then at the grasp's end unless that is a checkpoint already.
    pub checkpoints: Vec<f64>,
}

impl ClassScore {
    /// Whether the score is exact: the class's expert predicted every step of the grasp (or was
    /// caught up), so its values are its own and not bounds.
    pub fn is_exact(&self) -> bool {
        !self.squared_errors.is_empty()
    }
}

/// What a finished grasp leaves for learning: its observations and how well each class explained
/// it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GraspRecord {
    /// The grasp's observations (at most `max_grasp_steps`).
    pub observations: Vec<Observation>,
    /// Steps scored by the filter.
    pub scored_steps: u32,
    /// One score per class known during the grasp, then one of the new-object hypothesis named
    /// [`NEW_OBJECT`] if it was weighed (none without scored steps).
    pub scores: Vec<ClassScore>,
}

/// What one observation produced.
#[derive(Clone, Debug, PartialEq)]
pub struct StepReport {
    /// Observations seen in this grasp, this one included.
    pub step: u32,
    /// The most probable class index and its probability (`None` without classes).
    pub best: Option<(usize, f64)>,
    /// The posterior probability of an object not yet taught.
    pub new_probability: f64,
    /// The early decision, at the one step where it is made.
    pub early_decision: Option<Decision>,
}

/// The outcome of learning one labelled grasp.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnOutcome {
    /// Whether the label was new and an expert was created for it.
    pub created: bool,
    /// The class index.
    pub class: usize,
    /// Training steps run (observations - 1).
    pub steps: usize,
    /// Steps whose update was refused as numerically unsafe (counted in the model's health).
    pub refused: usize,
    /// Basis vectors of the expert afterwards.
    pub basis_vectors: usize,
    /// Number of classes afterwards.
    pub num_classes: usize,
}

/// A request the classifier cannot serve in its current state.
#[derive(Debug, Error)]
pub enum ClassifyError {
    /// An observation arrived with no grasp in progress.
    #[error("no grasp is in progress: start one before sending observations")]
    NoGrasp,
    /// A grasp was started while one is in progress.
    #[error("a grasp is already in progress ({steps} observations): end it first")]
    GraspInProgress {
        /// Observations of the grasp in progress.
        steps: u32,
    },
    /// An observation has a non-finite value.
    #[error("observation value {index} is {value}: observations must be finite")]
    NonFinite {
        /// Index in the observation.
        index: usize,
        /// The value.
        value: f64,
    },
    /// An observation of another size than the experts'.
    #[error("an observation has {found} values, the experts take {expected}")]
    Dimension {
        /// The experts' dimension.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// The registry refused.
    #[error(transparent)]
    Registry(#[from] RegistryError),
}

/// Decisions and the novelty score, from the filter's current posterior.
impl StorkTc {
    /// The decision from the current posterior.
    pub(super) fn decide(&self, early: bool, steps: u32) -> Decision {
        let new_probability = self.new_probability();
        let Some((best, confidence)) = self.best_class() else {
            return Decision {
                label: String::new(),
                confidence: 0.0,
                passed: true,
                early,
                novel: true,
                new_probability,
                novelty: f64::INFINITY,
                steps,
            };
        };
        let novelty = self.novelty_of(best);
        let novel = self.weighs_new() && new_probability >= confidence || self.flags_novel(novelty);
        Decision {
            label: self.registry.experts()[best].name().to_string(),
            confidence,
            passed: novel || confidence < self.params.params().confidence_threshold,
            early,
            novel,
            new_probability,
            novelty: novelty.unwrap_or(0.0),
            steps,
        }
    }

    /// Whether a novelty z-score flags the grasp.
    pub(super) fn flags_novel(&self, novelty: Option<f64>) -> bool {
        novelty.is_some_and(|z| z > self.params.params().novelty.threshold)
    }

    /// The novelty z-score of the grasp so far against its best class (`None` before the first
    /// update, without classes, or while the reference is too small).
    pub fn novelty(&self) -> Option<f64> {
        self.best_class().and_then(|(c, _)| self.novelty_of(c))
    }

    /// The novelty z-score of the grasp so far if `class` is its best class (`None` before the
    /// first update or while the reference is too small).
    pub(super) fn novelty_of(&self, class: usize) -> Option<f64> {
        match self.filter.updates() {
            0 => None,
            n => {
                let mean_ll = self.filter.cumulative_log_likelihoods()[class] / n as f64;
                novelty_score(
                    &self.params.params().novelty,
                    mean_ll,
                    &self.novelty_reference,
                )
            }
        }
    }
}
