//! The node's core without ROS: a [`NodeCore`] owns the [`Pipeline`] and the store of learned
//! experts and serves what the node's services ask (`label`, `forget`, `save`, `list`) with
//! typed results. Its rules: a label is trained aside, saved durably, then put in place (a
//! crash never loses an acknowledged label, and a refused one changes nothing); forgetting
//! removes the file first, then the expert; saving writes every expert. Each finished grasp is
//! journalled durably before its decision is published (the most recent
//! `node.finished_grasps_kept`), so a label sent after a restart still trains it, and a label
//! repeated after a restart is still recognised.
//!
//! The DDS event loop (`ros::event_loop`) only translates messages and calls it; its
//! parameters ([`params`]), ROS arguments ([`ros_args`]) and diagnostics ([`diagnostics`]) are
//! here too, so everything the node decides can be tested without DDS.

pub mod classify;
pub mod diagnostics;
pub mod fleet;
mod fleet_wire;
pub mod lifecycle;
pub mod markers;
pub mod params;
mod refusals;
pub mod ros_args;
mod serve;
pub mod store;
mod training_state;

pub use refusals::{ForgetRefused, LabelReason, LabelRefused, Learned};
pub use serve::Observer;

use crate::classifier::{ClassifyError, Expert, ExpertRegistry, StorkTc};
use crate::config::Config;
use crate::grasp_journal::{JournalEntry, Labelling};
use crate::interface::msg::{
    ForgetClassResponse, LabelFeedbackResponse, ListClassesResponse, SaveModelsResponse,
};
use crate::pipeline::Pipeline;
use std::collections::VecDeque;
use store::{ExpertStore, StoreError, StoreHealth};

/// An error and its causes, as one line: `outer: cause: its cause`.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(": ");
        text.push_str(&c.to_string());
        cause = c.source();
    }
    text
}

/// A saved expert that does not fit the registry (a duplicate, another shape), left out.
#[derive(Debug)]
pub struct LeftOut {
    /// Its class.
    pub label: String,
    /// Why.
    pub error: ClassifyError,
}

/// The node's state: the pipeline, where its experts persist, and the journal of the finished
/// grasps kept for a label.
pub struct NodeCore<S> {
    pipeline: Pipeline,
    store: S,
    /// How the writes to `store` went.
    writes: StoreHealth,
    /// The finished grasps journalled, oldest first (at most `keep`).
    journal: VecDeque<JournalEntry>,
    /// Sequence numbers of entries whose file still holds a label this node dropped (the
    /// rewrite failed): no label is learned until they are rewritten.
    stale: Vec<u64>,
    keep: usize,
    next_seq: u64,
    /// [`Pipeline::grasps_finished`] when the journal last caught up.
    finished_seen: u64,
    /// The fleet side, when teaching is shared.
    fleet: Option<fleet::FleetState>,
}

impl<S: ExpertStore> NodeCore<S> {
    /// A node with the configuration, its store, the experts loaded from it (those that do not
    /// fit are left out and returned) and the journal's finished grasps (oldest first): each is
    /// kept for a label again, labelled if its label was being learned and its expert, as
    /// loaded, has learned it.
    pub fn new(
        config: &Config,
        store: S,
        experts: Vec<Expert>,
        grasps: Vec<JournalEntry>,
    ) -> (Self, Vec<LeftOut>) {
        Self::with_fleet(config, store, experts, grasps, None)
    }

    /// [`new`](Self::new), sharing its teaching with a fleet when `fleet` is given: the
    /// classes of its records are brought up to date before the node takes any input
    /// (docs/fleet.md).
    pub fn with_fleet(
        config: &Config,
        store: S,
        experts: Vec<Expert>,
        grasps: Vec<JournalEntry>,
        fleet: Option<fleet::FleetInit>,
    ) -> (Self, Vec<LeftOut>) {
        let mut registry = ExpertRegistry::new(config.expert().clone());
        // Empty, the registry takes any precision; experts loaded without their training state
        // are at this one already.
        let _ = registry.set_prediction_precision(config.prediction_precision());
        let mut left_out = Vec::new();
        for e in experts {
            let label = e.name().to_string();
            if let Err(err) = registry.insert(e) {
                left_out.push(LeftOut {
                    label,
                    error: err.into(),
                });
            }
        }
        let tc = StorkTc::with_registry(registry, config.decision());
        let mut core = Self {
            pipeline: Pipeline::new(config.pipeline(), tc),
            store,
            writes: StoreHealth::default(),
            journal: VecDeque::new(),
            keep: config.pipeline().finished_grasps_kept(),
            stale: Vec::new(),
            next_seq: grasps.iter().map(|g| g.seq + 1).max().unwrap_or(0),
            finished_seen: 0,
            fleet: fleet.map(|f| fleet::FleetState::new(f, config.features().hand().layout())),
        };
        core.start_fleet();
        core.restore(grasps);
        (core, left_out)
    }

    /// Restores the journal's grasps (see [`new`](Self::new)); a label that was being learned
    /// but not saved is dropped from its file, so that it can be sent again.
    fn restore(&mut self, grasps: Vec<JournalEntry>) {
        let skip = grasps.len().saturating_sub(self.keep);
        for (k, mut g) in grasps.into_iter().enumerate() {
            if k < skip {
                self.forget_journalled(g.seq);
                continue;
            }
            let learned = g.labelling.as_ref().map(|l| {
                let experts = self.pipeline.classifier().registry();
                let done = match &self.fleet {
                    Some(f) => f.taught(g.id, &l.label),
                    None => experts
                        .index_of(&l.label)
                        .is_some_and(|i| experts.experts()[i].grasps_learned() >= l.learned_after),
                };
                (l.label.clone(), done)
            });
            let label = match learned {
                Some((label, true)) => Some(label),
                Some((label, false)) => {
                    log::warn!(
                        "grasp {}: the label {label:?} was not saved before the node stopped; it can be sent again",
                        g.id
                    );
                    g.labelling = None;
                    self.clear_label(&g);
                    None
                }
                None => None,
            };
            self.pipeline
                .restore_finished(g.id, g.record.clone(), label);
            self.journal.push_back(g);
        }
    }

    /// Journals the grasp that finished since the last call, if one did (a grasp it replaces,
    /// restored under the same id, goes), and forgets the oldest beyond `keep`. [`take`]
    /// runs it after every input message, before its outputs are published: a client that saw
    /// a grasp's decision can then label it after a crash. Its disk writes come only at a
    /// grasp's end.
    ///
    /// [`take`]: Self::take
    fn journal_finished(&mut self) {
        let finished = self.pipeline.grasps_finished();
        if finished == self.finished_seen {
            return;
        }
        self.finished_seen = finished;
        let Some((id, record)) = self.pipeline.last_finished() else {
            return;
        };
        let entry = JournalEntry {
            seq: self.next_seq,
            id,
            record: record.clone(),
            labelling: None,
        };
        self.next_seq += 1;
        while let Some(i) = self.journal.iter().position(|g| g.id == id) {
            if let Some(old) = self.journal.remove(i) {
                self.forget_journalled(old.seq);
            }
        }
        self.write_journal(&entry);
        self.journal.push_back(entry);
        while self.journal.len() > self.keep {
            if let Some(old) = self.journal.pop_front() {
                self.forget_journalled(old.seq);
            }
        }
    }

    /// Writes a journal entry; a failure is logged (the grasp stays labellable while the node
    /// runs, only not after a restart).
    fn write_journal(&mut self, entry: &JournalEntry) {
        if let Err(e) = self.writes.note(self.store.journal(entry)) {
            log::warn!(
                "grasp {} not journalled, so a label after a restart would not find it: {}",
                entry.id,
                error_chain(&e)
            );
        }
    }

    /// Rewrites an entry whose label was dropped; if that fails, the entry is remembered as
    /// stale, so that no label is learned before its file is right (a later save of the same
    /// class could otherwise make a restart read the dropped label as learned).
    fn clear_label(&mut self, entry: &JournalEntry) {
        if self.writes.note(self.store.journal(entry)).is_err() {
            log::warn!(
                "grasp {}: its journal file still holds a label that was not learned; labels wait until it is rewritten",
                entry.id
            );
            self.stale.push(entry.seq);
        }
    }

    /// Rewrites the stale entries (see [`clear_label`](Self::clear_label)).
    fn rewrite_stale(&mut self) -> Result<(), StoreError> {
        while let Some(&seq) = self.stale.last() {
            if let Some(e) = self.journal.iter().find(|g| g.seq == seq) {
                self.writes.note(self.store.journal(e))?;
            }
            self.stale.pop();
        }
        Ok(())
    }

    fn forget_journalled(&mut self, seq: u64) {
        if let Err(e) = self.writes.note(self.store.unjournal(seq)) {
            log::warn!("journalled grasp {seq} not removed: {}", error_chain(&e));
        }
    }

    /// The pipeline.
    pub fn pipeline(&self) -> &Pipeline {
        &self.pipeline
    }

    /// The experts' predictions owed since the last observation (see
    /// [`Pipeline::predict_owed`]).
    pub fn predict_owed(&mut self) {
        self.pipeline.predict_owed();
    }

    /// Abandons the grasp in progress (see [`Pipeline::abandon_grasp`]); returns its id.
    pub fn abandon_grasp(&mut self) -> Option<u64> {
        self.pipeline.abandon_grasp()
    }

    /// The store.
    pub fn store(&self) -> &S {
        &self.store
    }

    /// How the writes to the store went (a failing one makes `/diagnostics` report ERROR).
    pub fn store_health(&self) -> &StoreHealth {
        &self.writes
    }

    /// Sets the node's clock (see [`Pipeline::set_clock`]).
    pub fn set_clock(&mut self, now: Option<f64>) {
        self.pipeline.set_clock(now);
    }

    /// Counts a message that could not be read (see [`Pipeline::count_unreadable`]).
    pub fn count_unreadable(&mut self, reason: crate::pipeline::RejectReason) {
        self.pipeline.count_unreadable(reason);
    }

    /// Applies settings changed while running (see [`Pipeline::reconfigure`]).
    pub fn reconfigure(&mut self, config: &Config) {
        self.pipeline.reconfigure(config.pipeline());
    }

    /// Learns the true label of a finished grasp (0 = the most recent): trains the expert
    /// aside, saves it durably, then puts it in place. Refused, nothing changes.
    pub fn label(&mut self, grasp_id: u64, label: &str) -> Result<Learned, LabelRefused> {
        self.journal_finished();
        // Scores that are bounds (classes skipped at the grasp's end) made exact, so that the
        // label is learned, and shared with a fleet, as without skipping.
        self.pipeline.complete_record(grasp_id);
        if self.fleet.is_some() {
            return self.label_fleet(grasp_id, label);
        }
        self.restore_training_state(label)
            .map_err(LabelRefused::NotLoaded)?;
        let learned = self.learn_label(grasp_id, label);
        self.release_training_state(label);
        learned
    }

    /// [`label`](Self::label) without a fleet, the expert holding its training state.
    fn learn_label(&mut self, grasp_id: u64, label: &str) -> Result<Learned, LabelRefused> {
        let pending = self.pipeline.prepare_label(grasp_id, label)?;
        self.rewrite_stale().map_err(LabelRefused::NotSaved)?;
        let grasp = pending.grasp();
        // The label goes into the grasp's journal entry before the expert is saved: after a
        // crash, the expert's grasp count tells whether the save happened.
        let at = self.note_labelling(grasp, label, pending.expert().grasps_learned())?;
        if let Err(e) = self.writes.note(self.store.save(pending.expert())) {
            self.drop_labelling(at);
            return Err(LabelRefused::NotSaved(e));
        }
        let o = self.pipeline.commit_label(pending)?;
        Ok(Learned {
            grasp,
            label: label.to_string(),
            steps: o.steps,
            basis_vectors: o.basis_vectors,
            created: o.created,
            num_classes: o.num_classes,
        })
    }

    /// Writes the label being learned into grasp `grasp`'s journal entry (if it is journalled),
    /// its expert to have learned `learned_after` grasps once saved; returns the entry's place.
    fn note_labelling(
        &mut self,
        grasp: u64,
        label: &str,
        learned_after: u32,
    ) -> Result<Option<usize>, LabelRefused> {
        let at = self.journal.iter().position(|g| g.id == grasp);
        if let Some(i) = at {
            let mut entry = self.journal[i].clone();
            entry.labelling = Some(Labelling {
                label: label.to_string(),
                learned_after,
            });
            self.writes
                .note(self.store.journal(&entry))
                .map_err(LabelRefused::NotSaved)?;
            self.journal[i] = entry;
        }
        Ok(at)
    }

    /// Takes back a label written by [`note_labelling`](Self::note_labelling) that was not
    /// learned.
    fn drop_labelling(&mut self, at: Option<usize>) {
        if let Some(i) = at {
            self.journal[i].labelling = None;
            let entry = self.journal[i].clone();
            self.clear_label(&entry);
        }
    }

    /// Forgets a class: removes its file durably, then its expert. Not during a grasp.
    pub fn forget(&mut self, label: &str) -> Result<(), ForgetRefused> {
        if !self.pipeline.has_class(label) {
            return Err(ForgetRefused::UnknownClass(label.to_string()));
        }
        if let Some(g) = self.pipeline.active_grasp() {
            return Err(ForgetRefused::InProgress(g));
        }
        if self.fleet.is_some() {
            return self.forget_fleet(label);
        }
        self.writes
            .note(self.store.remove(label))
            .map_err(ForgetRefused::NotRemoved)?;
        self.pipeline.forget(label)?;
        Ok(())
    }

    /// Saves every expert (those that gave up their training state are in their files as they
    /// are); returns how many. Stops at the first that cannot be saved.
    pub fn save(&mut self) -> Result<usize, StoreError> {
        let experts = self.pipeline.classifier().registry().experts();
        for e in experts.iter().filter(|e| e.has_training_state()) {
            self.writes.note(self.store.save(e))?;
        }
        if let Some(f) = &self.fleet {
            self.writes.note(self.store.save_learned(f.learned()))?;
        }
        Ok(experts.len())
    }

    /// The classes, grasps learned and basis vectors.
    pub fn list(&self) -> ListClassesResponse {
        self.pipeline.list_classes()
    }

    /// Classes known now.
    pub fn num_classes(&self) -> usize {
        self.pipeline.classifier().registry().len()
    }

    /// [`label`](Self::label) as the `stork/label` service answers it.
    pub fn label_response(&mut self, grasp_id: u64, label: &str) -> LabelFeedbackResponse {
        let result = self.label(grasp_id, label);
        self.label_answer(&result)
    }

    /// The `stork/label` response for the result of a [`label`](Self::label).
    pub fn label_answer(&self, result: &Result<Learned, LabelRefused>) -> LabelFeedbackResponse {
        match result {
            Ok(l) => LabelFeedbackResponse {
                success: true,
                message: format!(
                    "grasp {} learned as {:?} ({} steps, {} basis vectors){}",
                    l.grasp,
                    l.label,
                    l.steps,
                    l.basis_vectors,
                    if l.created { ", new class" } else { "" }
                ),
                created_class: l.created,
                num_classes: l.num_classes as u32,
                reason: String::new(),
            },
            Err(e) => LabelFeedbackResponse {
                success: false,
                message: error_chain(e),
                created_class: false,
                num_classes: self.num_classes() as u32,
                reason: e.reason().code().to_string(),
            },
        }
    }

    /// [`forget`](Self::forget) as the `stork/forget_class` service answers it.
    pub fn forget_response(&mut self, label: &str) -> ForgetClassResponse {
        match self.forget(label) {
            Ok(()) => ForgetClassResponse {
                success: true,
                message: format!("class {label:?} forgotten"),
                reason: String::new(),
            },
            Err(e) => ForgetClassResponse {
                success: false,
                message: error_chain(&e),
                reason: e.code().to_string(),
            },
        }
    }

    /// [`save`](Self::save) as the `stork/save_models` service answers it.
    pub fn save_response(&mut self) -> SaveModelsResponse {
        let (success, message) = match self.save() {
            Ok(n) => (true, format!("{n} experts saved")),
            Err(e) => (false, error_chain(&e)),
        };
        SaveModelsResponse {
            success,
            message,
            path: self.store.location(),
        }
    }
}

#[cfg(test)]
mod tests;
