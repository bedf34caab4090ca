//! Labels of finished grasps: their records completed, the label's expert trained aside and
//! put in place, or the record handed to a fleet node, which learns it through its records.

use super::{LabelError, PendingLabel, Pipeline};
use crate::classifier::{ClassifyError, Expert, GraspRecord, LearnOutcome, RegistryError};

impl Pipeline {
    /// Makes every score of a finished grasp's record exact (grasp id 0 = the most recent), as
    /// [`StorkTc::complete_record`] does, before it is labelled; between grasps only.
    pub fn complete_record(&mut self, grasp_id: u64) {
        if let Some(record) = self.grasps.record_mut(grasp_id) {
            self.tc.complete_record(record);
        }
    }

    /// Trains the labelled grasp's expert aside (grasp id 0 = the most recent finished grasp);
    /// nothing changes until [`commit_label`](Self::commit_label).
    pub fn prepare_label(&self, grasp_id: u64, label: &str) -> Result<PendingLabel, LabelError> {
        let f = self.grasps.to_label(grasp_id).map_err(|e| match e {
            LabelError::AlreadyLabelled { grasp, label: l } if l == label => {
                LabelError::Repeated { grasp, label: l }
            }
            e => e,
        })?;
        let (expert, outcome) = self.tc.learn_aside(label, &f.record)?;
        Ok(PendingLabel {
            grasp: f.id,
            expert,
            outcome,
        })
    }

    /// Puts a prepared expert in place and marks its grasp labelled.
    pub fn commit_label(&mut self, pending: PendingLabel) -> Result<LearnOutcome, LabelError> {
        let label = pending.expert.name().to_string();
        let class = self.tc.install(pending.expert)?;
        self.grasps.mark_labelled(pending.grasp, label);
        self.counters.labels += 1;
        Ok(LearnOutcome {
            class,
            num_classes: self.tc.registry().len(),
            ..pending.outcome
        })
    }

    /// The labelled grasp's record, if it can be labelled with `label` (grasp id 0 = the most
    /// recent finished grasp): the checks of [`prepare_label`](Self::prepare_label) without
    /// training (a fleet node learns it through its records).
    pub fn label_record(
        &self,
        grasp_id: u64,
        label: &str,
    ) -> Result<(u64, &GraspRecord), LabelError> {
        let f = self.grasps.to_label(grasp_id).map_err(|e| match e {
            LabelError::AlreadyLabelled { grasp, label: l } if l == label => {
                LabelError::Repeated { grasp, label: l }
            }
            e => e,
        })?;
        crate::classifier::validate_label(label).map_err(ClassifyError::from)?;
        if let Some(active) = self.active_grasp() {
            return Err(LabelError::InProgress(active));
        }
        Ok((f.id, &f.record))
    }

    /// Puts a class's expert in place (`None`: the class goes, if it exists). Not during a
    /// grasp.
    pub fn put_expert(&mut self, class: &str, expert: Option<Expert>) -> Result<(), ClassifyError> {
        match expert {
            Some(e) => self.tc.install(e).map(|_| ()),
            None if self.has_class(class) => self.tc.forget(class).map(|_| ()),
            None => Ok(()),
        }
    }

    /// Marks a finished grasp labelled, a label learned (see [`label_record`](Self::label_record)).
    pub fn mark_labelled(&mut self, grasp: u64, label: &str) {
        self.grasps.mark_labelled(grasp, label.to_string());
        self.counters.labels += 1;
    }

    /// Gives the expert of `saved`'s class its training state back from `saved`, that expert as
    /// loaded from its saved bytes (see [`StorkTc::restore_training_state`]).
    pub fn restore_training_state(&mut self, saved: Expert) -> Result<(), RegistryError> {
        self.tc.restore_training_state(saved)
    }

    /// Frees the training state of the expert of `class`, whose bytes are saved (see
    /// [`StorkTc::release_training_state`]).
    pub fn release_training_state(&mut self, class: &str) -> Result<(), RegistryError> {
        self.tc.release_training_state(class)
    }
}
