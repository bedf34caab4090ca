//! Experts in memory hold what they predict with; their training state (`S` and `Q`, two thirds
//! of an expert or more) stays in their model files, read back only for the class being taught
//! and given up again once the expert learned is saved.

use super::store::{ExpertStore, StoreError};
use super::NodeCore;

impl<S: ExpertStore> NodeCore<S> {
    /// Reads back from its file the training state of `class`'s expert, if it gave it up (a
    /// class not known, or holding it, needs nothing). Refused, nothing changed, when the file
    /// does not load or does not hold the expert in memory.
    pub(super) fn restore_training_state(&mut self, class: &str) -> Result<(), StoreError> {
        let registry = self.pipeline.classifier().registry();
        let released = registry
            .index_of(class)
            .is_some_and(|i| !registry.experts()[i].has_training_state());
        if !released {
            return Ok(());
        }
        let saved = self.store.load(class)?;
        self.pipeline
            .restore_training_state(saved)
            .map_err(|e| StoreError::Unreadable {
                path: self.store.location().into(),
                reason: e.to_string(),
            })
    }

    /// Gives up the training state of `class`'s expert, whose file holds it: after it is saved,
    /// or after a change to it was refused. Kept where the store keeps nothing.
    pub(super) fn release_training_state(&mut self, class: &str) {
        if self.store.keeps_experts() && self.pipeline.has_class(class) {
            // The class is known: releasing cannot fail.
            let _ = self.pipeline.release_training_state(class);
        }
    }
}
