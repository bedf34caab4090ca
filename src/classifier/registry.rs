//! The expert registry: one STORK-GP expert per class name ([`Expert`]), created when a label
//! is first seen, trained on each labelled grasp, listed, forgotten, saved and loaded.

use super::expert::{Expert, EXPERT_FORMAT_VERSION};
use super::label::validate_label;
use crate::gp::{Precision, SnapshotError, StorkConfig, StorkGp};
use thiserror::Error;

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
    /// The expert's training state is in its model file, not in memory (see
    /// [`Expert::release_training_state`]): it must be restored before the expert learns,
    /// changes precision or is written.
    #[error(
        "expert {0:?} holds only what it predicts with; its training state is in its model file \
         and must be read back before it learns"
    )]
    TrainingStateReleased(String),
    /// A model file read back to restore an expert's training state does not hold that expert.
    #[error(
        "the saved expert {0:?} is not the one in memory (another grasp count or model): its \
         training state is not taken"
    )]
    NotTheSameExpert(String),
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
    /// every one added later (see [`StorkGp::set_prediction_precision`]). Refused, nothing
    /// changed, if an expert without its training state would need another copy.
    pub fn set_prediction_precision(&mut self, precision: Precision) -> Result<(), RegistryError> {
        self.check_precision(self.experts.iter(), precision)?;
        self.precision = precision;
        for e in &mut self.experts {
            e.model.set_prediction_precision(precision);
        }
        Ok(())
    }

    /// Refuses experts without their training state whose copy is not at `precision`.
    fn check_precision<'a>(
        &self,
        mut experts: impl Iterator<Item = &'a Expert>,
        precision: Precision,
    ) -> Result<(), RegistryError> {
        match experts
            .find(|e| !e.has_training_state() && e.model.prediction_precision() != precision)
        {
            Some(e) => Err(RegistryError::TrainingStateReleased(e.name.clone())),
            None => Ok(()),
        }
    }

    /// Frees the training state of the expert of `label` (see
    /// [`Expert::release_training_state`]), once its bytes are saved.
    pub fn release_training_state(&mut self, label: &str) -> Result<(), RegistryError> {
        let i = self
            .index_of(label)
            .ok_or_else(|| RegistryError::UnknownClass(label.to_string()))?;
        self.experts[i].release_training_state();
        Ok(())
    }

    /// Gives the expert of `saved`'s label its training state back from `saved`, that expert as
    /// loaded from its saved bytes (see [`Expert::restore_training_state`]); at the registry's
    /// precision.
    pub fn restore_training_state(&mut self, mut saved: Expert) -> Result<(), RegistryError> {
        let i = self
            .index_of(&saved.name)
            .ok_or_else(|| RegistryError::UnknownClass(saved.name.clone()))?;
        saved.model.set_prediction_precision(self.precision);
        self.experts[i].restore_training_state(saved)
    }

    /// The classes whose experts hold no training state, in class order.
    pub fn released(&self) -> impl Iterator<Item = &str> {
        self.experts
            .iter()
            .filter(|e| !e.has_training_state())
            .map(|e| e.name.as_str())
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
        self.check_precision(std::iter::once(&expert), self.precision)?;
        let mut expert = expert;
        expert.model.set_prediction_precision(self.precision);
        self.experts.push(expert);
        Ok(self.experts.len() - 1)
    }

    /// Replaces the expert at index `i` (of the same label), at the registry's precision: one
    /// that has its training state (one just learned).
    pub(crate) fn replace(&mut self, i: usize, mut expert: Expert) {
        debug_assert_eq!(self.experts[i].name, expert.name);
        debug_assert!(expert.has_training_state());
        expert.model.set_prediction_precision(self.precision);
        self.experts[i] = expert;
    }

    /// Serialises every expert: a format version, then each expert's bytes.
    ///
    /// # Panics
    /// If an expert holds no training state.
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
