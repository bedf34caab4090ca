//! Grasps and labels: the grasp in progress, grasp ids, the finished grasps kept for a label,
//! and labels trained aside until they are committed.

use super::input::InputError;
use crate::classifier::{ClassifyError, Expert, GraspRecord, LearnOutcome};
use std::collections::VecDeque;
use thiserror::Error;

/// A label that cannot be learned.
#[derive(Debug, Error)]
pub enum LabelError {
    /// No finished grasp has this id (never seen, or no longer kept).
    #[error("no finished grasp {0} is kept (unknown or expired)")]
    UnknownGrasp(u64),
    /// No grasp has finished yet.
    #[error("no grasp has finished yet")]
    NoFinishedGrasp,
    /// The grasp is still in progress.
    #[error("grasp {0} is in progress: label it after it ends")]
    InProgress(u64),
    /// The grasp was labelled already.
    #[error("grasp {grasp} is already labelled {label:?}")]
    AlreadyLabelled {
        /// Grasp id.
        grasp: u64,
        /// Its label.
        label: String,
    },
    /// The grasp was labelled already, with this same label (a repeated request).
    #[error("grasp {grasp} is already labelled {label:?}")]
    Repeated {
        /// Grasp id.
        grasp: u64,
        /// Its label.
        label: String,
    },
    /// The classifier refused (label rules, grasp in progress, grasp too short).
    #[error(transparent)]
    Classify(#[from] ClassifyError),
}

/// A label trained aside, waiting to be saved and committed.
#[derive(Debug)]
pub struct PendingLabel {
    pub(super) grasp: u64,
    pub(super) expert: Expert,
    pub(super) outcome: LearnOutcome,
}

impl PendingLabel {
    /// The trained expert, to save.
    pub fn expert(&self) -> &Expert {
        &self.expert
    }

    /// What learning did.
    pub fn outcome(&self) -> &LearnOutcome {
        &self.outcome
    }

    /// The grasp labelled.
    pub fn grasp(&self) -> u64 {
        self.grasp
    }
}

/// The grasp in progress.
pub(super) struct Active {
    pub(super) id: u64,
    /// Its START's stamp, seconds (0 when unset).
    pub(super) start: f64,
    /// An early decision was made.
    pub(super) decided: bool,
    /// Started by contact (automatic boundaries), so it also ends by them.
    pub(super) automatic: bool,
}

/// A finished grasp kept for a label.
pub(super) struct Finished {
    pub(super) id: u64,
    pub(super) record: GraspRecord,
    pub(super) label: Option<String>,
    /// Kept from before a restart: a START naming its id replaces it.
    restored: bool,
}

/// Grasp ids and the grasps kept.
pub(super) struct Grasps {
    pub(super) active: Option<Active>,
    finished: VecDeque<Finished>,
    used_ids: u64,
    pub(super) keep: usize,
}

impl Grasps {
    pub(super) fn new(keep: usize) -> Self {
        Self {
            active: None,
            finished: VecDeque::new(),
            used_ids: 0,
            keep,
        }
    }

    fn known(&self, id: u64) -> bool {
        self.finished.iter().any(|f| f.id == id)
    }

    /// The id a START asking for `requested` gets (0 = the next free id after the last one,
    /// skipping 0 and the ids still kept); refused during a grasp or for the id of a grasp kept
    /// since this run began (one kept from before a restart is replaced, see
    /// [`begin`](Self::begin)).
    pub(super) fn start_id(&self, requested: u64) -> Result<u64, InputError> {
        if let Some(a) = &self.active {
            return Err(InputError::NestedStart {
                current: a.id,
                new: requested,
            });
        }
        let id = if requested == 0 {
            let mut id = self.used_ids.wrapping_add(1);
            while id == 0 || self.known(id) {
                id = id.wrapping_add(1);
            }
            id
        } else {
            requested
        };
        if self.finished.iter().any(|f| f.id == id && !f.restored) {
            return Err(InputError::ReusedId(id));
        }
        Ok(id)
    }

    /// Starts grasp `id` (from [`start_id`](Self::start_id)) at stamp `start`; a grasp kept from
    /// before a restart under that id is no longer kept (its label can no longer be given).
    pub(super) fn begin(&mut self, id: u64, start: f64) {
        let before = self.finished.len();
        self.finished.retain(|f| f.id != id);
        if self.finished.len() < before {
            log::warn!(
                "grasp id {id}, kept from before the restart, is taken by a new grasp: the earlier grasp can no longer be labelled"
            );
        }
        self.used_ids = id;
        self.active = Some(Active {
            id,
            start,
            decided: false,
            automatic: false,
        });
    }

    /// The grasp an END naming `requested` ends (0 = the one in progress).
    pub(super) fn end_id(&self, requested: u64) -> Result<u64, InputError> {
        let Some(a) = &self.active else {
            return Err(InputError::EndWithoutStart(requested));
        };
        if requested != 0 && requested != a.id {
            return Err(InputError::WrongEnd {
                current: a.id,
                ended: requested,
            });
        }
        Ok(a.id)
    }

    /// Keeps a finished grasp for a label (forgetting the oldest beyond `keep`).
    pub(super) fn finish(&mut self, id: u64, record: GraspRecord) {
        self.finished.push_back(Finished {
            id,
            record,
            label: None,
            restored: false,
        });
        while self.finished.len() > self.keep {
            self.finished.pop_front();
        }
    }

    /// The finished grasp a label names (0 = the most recent), if it can still be labelled.
    pub(super) fn to_label(&self, grasp_id: u64) -> Result<&Finished, LabelError> {
        if let Some(a) = self.active.as_ref().filter(|a| a.id == grasp_id) {
            return Err(LabelError::InProgress(a.id));
        }
        let f = if grasp_id == 0 {
            self.finished.back().ok_or(LabelError::NoFinishedGrasp)?
        } else {
            self.finished
                .iter()
                .find(|f| f.id == grasp_id)
                .ok_or(LabelError::UnknownGrasp(grasp_id))?
        };
        if let Some(l) = &f.label {
            return Err(LabelError::AlreadyLabelled {
                grasp: f.id,
                label: l.clone(),
            });
        }
        Ok(f)
    }

    /// The record of a finished grasp (0 = the most recent), writable.
    pub(super) fn record_mut(&mut self, grasp_id: u64) -> Option<&mut GraspRecord> {
        let f = match grasp_id {
            0 => self.finished.back_mut(),
            id => self.finished.iter_mut().find(|f| f.id == id),
        };
        f.map(|f| &mut f.record)
    }

    /// The most recent finished grasp.
    pub(super) fn last_finished(&self) -> Option<&Finished> {
        self.finished.back()
    }

    /// Keeps a finished grasp restored after a restart (ids given from now on continue after
    /// it), labelled or not.
    pub(super) fn restore(&mut self, id: u64, record: GraspRecord, label: Option<String>) {
        self.finish(id, record);
        if let Some(f) = self.finished.back_mut() {
            f.restored = true;
            f.label = label;
        }
        self.used_ids = self.used_ids.max(id);
    }

    /// Marks a finished grasp labelled.
    pub(super) fn mark_labelled(&mut self, id: u64, label: String) {
        if let Some(f) = self.finished.iter_mut().find(|f| f.id == id) {
            f.label = Some(label);
        }
    }
}
