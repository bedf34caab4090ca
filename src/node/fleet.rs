//! The node's side of a fleet (docs/fleet.md): its labels and forgets become records, the
//! records of the other nodes are journalled and learned, and every record held is handed to
//! the DDS side to be written again for nodes that join later. The rules: a record is
//! journalled durably before it is learned or written out; a class's expert is brought to the
//! records held only between grasps, saved, then put in place; a label is acknowledged only
//! once its record and its expert are on disk.

use super::store::{ExpertStore, StoreError};
use super::{error_chain, ForgetRefused, LabelRefused, Learned, NodeCore};
use crate::classifier::GraspRecord;
use crate::fleet::{self, Change, FleetRecord, Hlc, RecordId, Replica, Settled, Stamp};
use crate::interface::fleet as wire;
use crate::pipeline::LabelError;
use crate::tactile::HandLayout;
use std::collections::BTreeMap;

pub use super::fleet_wire::{from_wire, random_id, to_wire, RecordRefused, MAX_SCORED_CLASSES};

/// What a node starts its fleet side with.
pub struct FleetInit {
    /// The name its records carry.
    pub origin: String,
    /// The records its model directory holds.
    pub records: Vec<FleetRecord>,
    /// Which teachings each saved expert learned (class → [`fleet::digest`]).
    pub learned: BTreeMap<String, u64>,
    /// Makes a fleet-unique record id (a random UUID).
    pub new_id: Box<dyn FnMut() -> RecordId + Send>,
    /// The wall clock, nanoseconds since the epoch (the hybrid logical clock's physical part).
    pub wall_ns: fn() -> u64,
}

/// What the fleet side has done, for `/diagnostics`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FleetCounters {
    /// Records received from the fleet topic.
    pub received: u64,
    /// Of them, records held already (by id).
    pub duplicates: u64,
    /// Of them, records of another hand profile, refused.
    pub other_hand: u64,
    /// Of them, records that do not decode or break a rule (a label's), refused.
    pub malformed: u64,
    /// Of them, records that could not be journalled (not taken; a summary brings them again).
    pub not_kept: u64,
    /// New records of other nodes taken in.
    pub taken: u64,
    /// Classes learned again from their first teaching (a record out of order, a tombstone).
    pub rebuilt: u64,
    /// Records handed to the DDS side to write.
    pub handed_out: u64,
}

/// The fleet state of a node.
pub(super) struct FleetState {
    replica: Replica,
    hlc: Hlc,
    origin: String,
    hand: HandLayout,
    learned: BTreeMap<String, u64>,
    outbox: Vec<FleetRecord>,
    counters: FleetCounters,
    new_id: Box<dyn FnMut() -> RecordId + Send>,
    wall_ns: fn() -> u64,
}

impl FleetState {
    /// The fleet state of `init`, for a node of `hand`.
    pub(super) fn new(init: FleetInit, hand: HandLayout) -> Self {
        let mut replica = Replica::new();
        let mut hlc = Hlc::new();
        for r in init.records {
            hlc.observe(r.stamp);
            replica.accept(r);
        }
        Self {
            replica,
            hlc,
            origin: init.origin,
            hand,
            learned: init.learned,
            outbox: Vec::new(),
            counters: FleetCounters::default(),
            new_id: init.new_id,
            wall_ns: init.wall_ns,
        }
    }

    /// Which teachings each saved expert learned.
    pub(super) fn learned(&self) -> &BTreeMap<String, u64> {
        &self.learned
    }

    /// Whether this node's record of grasp `grasp` teaches `label`.
    pub(super) fn taught(&self, grasp: u64, label: &str) -> bool {
        self.replica.in_order().iter().any(|r| {
            r.origin == self.origin
                && r.origin_grasp == grasp
                && matches!(&r.change, Change::Teach { label: l, .. } if l == label)
        })
    }

    fn record(&mut self, origin_grasp: u64, change: Change) -> FleetRecord {
        let now = (self.wall_ns)();
        FleetRecord {
            id: (self.new_id)(),
            origin: self.origin.clone(),
            origin_grasp,
            stamp: self.hlc.tick(now),
            change,
        }
    }
}

impl<S: ExpertStore> NodeCore<S> {
    /// Whether the node shares its teaching with a fleet.
    pub fn fleet_enabled(&self) -> bool {
        self.fleet.is_some()
    }

    /// What the fleet side has done (zeros without a fleet).
    pub fn fleet_counters(&self) -> FleetCounters {
        self.fleet.as_ref().map(|f| f.counters).unwrap_or_default()
    }

    /// Records held (0 without a fleet).
    pub fn fleet_records(&self) -> usize {
        self.fleet.as_ref().map_or(0, |f| f.replica.len())
    }

    /// Classes waiting to follow their records (a grasp is in progress, or a save failed).
    pub fn fleet_waiting(&self) -> usize {
        self.fleet.as_ref().map_or(0, |f| f.replica.dirty().len())
    }

    /// The records to write on the fleet topic, in their wire form (own records, records
    /// taken from others, and those a summary showed missing), oldest handed first.
    pub fn fleet_outbox(&mut self) -> Vec<wire::FleetRecord> {
        let Some(f) = self.fleet.as_mut() else {
            return Vec::new();
        };
        let out: Vec<_> = f.outbox.drain(..).map(|r| to_wire(&r, &f.hand)).collect();
        f.counters.handed_out += out.len() as u64;
        out
    }

    /// Hands every record held to the DDS side, in the canonical order (at start: the node is
    /// then a writer of all it holds, for nodes that join later).
    pub fn fleet_hand_out_all(&mut self) {
        if let Some(f) = self.fleet.as_mut() {
            f.outbox = f.replica.in_order().into_iter().cloned().collect();
        }
    }

    /// Takes in a record from the fleet topic: refused if of another hand or malformed, dropped
    /// if held already, else journalled durably, handed out again, and learned (now, or at the
    /// end of the grasp in progress).
    pub fn receive_record(&mut self, m: &wire::FleetRecord) -> Result<bool, RecordRefused> {
        let Some(f) = self.fleet.as_mut() else {
            return Ok(false);
        };
        f.counters.received += 1;
        let record = match from_wire(m, &f.hand) {
            Ok(r) => r,
            Err(e) => {
                match e {
                    RecordRefused::OtherHand { .. } => f.counters.other_hand += 1,
                    RecordRefused::Malformed { .. } => f.counters.malformed += 1,
                }
                return Err(e);
            }
        };
        if f.replica.contains(&record.id) {
            f.counters.duplicates += 1;
            return Ok(false);
        }
        if let Err(e) = self.writes.note(self.store.keep_record(&record)) {
            let f = self.fleet.as_mut().expect("a fleet");
            f.counters.not_kept += 1;
            log::warn!(
                "fleet record {} from {} not journalled, so not taken (a summary brings it again): {}",
                m.id,
                record.origin,
                error_chain(&e)
            );
            return Ok(false);
        }
        let f = self.fleet.as_mut().expect("a fleet");
        f.hlc.observe(record.stamp);
        f.counters.taken += 1;
        f.outbox.push(record.clone());
        f.replica.accept(record);
        self.settle_fleet();
        Ok(true)
    }

    /// Brings every class waiting to follow its records up to date, unless a grasp is in
    /// progress: each expert is computed aside, saved (or its file removed), then put in
    /// place. A class whose save fails waits for the next call.
    pub fn settle_fleet(&mut self) {
        let waiting = match &self.fleet {
            Some(f) if !f.replica.is_settled() && self.pipeline.active_grasp().is_none() => {
                f.replica.dirty()
            }
            _ => return,
        };
        for class in waiting {
            if let Err(e) = self.settle_class(&class) {
                log::warn!(
                    "class {class:?} does not yet follow the fleet's records: {}",
                    error_chain(&e)
                );
            }
        }
    }

    /// Settles one class: computes, saves, installs, records.
    fn settle_class(&mut self, class: &str) -> Result<Settled, StoreError> {
        self.restore_training_state(class)?;
        let f = self.fleet.as_ref().expect("a fleet");
        let s = f.replica.settle(self.pipeline.classifier(), class);
        let put = self.put_settled(&s);
        self.release_training_state(class);
        put.map(|()| s)
    }

    /// Saves a settled expert (or removes its file), records what it learned, puts it in place.
    fn put_settled(&mut self, s: &Settled) -> Result<(), StoreError> {
        match &s.expert {
            Some(e) => self.writes.note(self.store.save(e))?,
            None => self.writes.note(self.store.remove(&s.class))?,
        }
        let f = self.fleet.as_mut().expect("a fleet");
        f.learned.insert(s.class.clone(), fleet::digest(&s.learned));
        if s.rebuilt {
            f.counters.rebuilt += 1;
        }
        if let Err(e) = self.writes.note(self.store.save_learned(&f.learned)) {
            // After a restart the class is learned again from its records: the same expert.
            log::warn!(
                "which teachings the experts learned is not saved: {}",
                error_chain(&e)
            );
        }
        if let Err(e) = self.pipeline.put_expert(&s.class, s.expert.clone()) {
            log::warn!("class {:?} not put in place: {}", s.class, error_chain(&e));
        }
        self.fleet.as_mut().expect("a fleet").replica.settled(s);
        Ok(())
    }

    /// Learns a label as a fleet node: the classes waiting are settled, the grasp's record is
    /// made, journalled, learned and saved, then the grasp is marked labelled and the record
    /// handed out. Refused, nothing is kept.
    pub(super) fn label_fleet(
        &mut self,
        grasp_id: u64,
        label: &str,
    ) -> Result<Learned, LabelRefused> {
        self.settle_fleet();
        self.restore_training_state(label)
            .map_err(LabelRefused::NotLoaded)?;
        let learned = self.label_fleet_restored(grasp_id, label);
        self.release_training_state(label);
        learned
    }

    /// [`label_fleet`](Self::label_fleet) once the label's expert holds its training state.
    fn label_fleet_restored(
        &mut self,
        grasp_id: u64,
        label: &str,
    ) -> Result<Learned, LabelRefused> {
        let (grasp, record) = self.pipeline.label_record(grasp_id, label)?;
        let record = record.clone();
        self.rewrite_stale().map_err(LabelRefused::NotSaved)?;
        // The label goes into the grasp's journal entry first; after a crash, the record
        // journalled tells whether it was learned.
        let at = self.note_labelling(grasp, label, 0)?;
        let learned = self.learn_own(grasp, label, record);
        if learned.is_err() {
            self.drop_labelling(at);
        }
        learned
    }

    /// Makes, journals and learns the record of this node's label of `grasp`.
    fn learn_own(
        &mut self,
        grasp: u64,
        label: &str,
        record: GraspRecord,
    ) -> Result<Learned, LabelRefused> {
        let created = !self.pipeline.has_class(label);
        let f = self.fleet.as_mut().expect("a fleet");
        let rec = f.record(
            grasp,
            Change::Teach {
                label: label.to_string(),
                // The scores its teaching reads: with many classes, a small part of them.
                grasp: record.for_teaching(label),
            },
        );
        let key = rec.key();
        f.replica.accept(rec.clone());
        let mut s = f.replica.settle(self.pipeline.classifier(), label);
        if let Some(at) = s.skipped.iter().position(|(k, _)| *k == key) {
            let (_, e) = s.skipped.swap_remove(at);
            self.fleet
                .as_mut()
                .expect("a fleet")
                .replica
                .retract(&rec.id);
            return Err(LabelError::Classify(e).into());
        }
        self.keep_own(&rec, &s).map_err(LabelRefused::NotSaved)?;
        self.pipeline.mark_labelled(grasp, label);
        let f = self.fleet.as_mut().expect("a fleet");
        f.outbox.push(rec);
        let expert = s.expert.as_ref().expect("the label was learned");
        Ok(Learned {
            grasp,
            label: label.to_string(),
            steps: s.steps,
            basis_vectors: expert.model().n_basis(),
            created,
            num_classes: self.num_classes(),
        })
    }

    /// Journals this node's record, then saves and puts in place the expert it settled; if
    /// either fails, the record is taken back (its file removed, the replica as before).
    fn keep_own(&mut self, rec: &FleetRecord, s: &Settled) -> Result<(), StoreError> {
        let kept = self.writes.note(self.store.keep_record(rec));
        let saved = kept.and_then(|()| self.put_settled(s));
        if saved.is_err() {
            let _ = self.store.drop_record(&rec.id);
            let f = self.fleet.as_mut().expect("a fleet");
            f.replica.retract(&rec.id);
        }
        saved
    }

    /// Forgets a class as a fleet node: its tombstone is journalled, the class's file removed
    /// and its expert dropped, then the tombstone is handed out.
    pub(super) fn forget_fleet(&mut self, label: &str) -> Result<(), ForgetRefused> {
        let f = self.fleet.as_mut().expect("a fleet");
        let rec = f.record(
            0,
            Change::Forget {
                label: label.to_string(),
            },
        );
        f.replica.accept(rec.clone());
        let s = f.replica.settle(self.pipeline.classifier(), label);
        self.keep_own(&rec, &s).map_err(ForgetRefused::NotRemoved)?;
        self.fleet.as_mut().expect("a fleet").outbox.push(rec);
        Ok(())
    }

    /// Brings every class of the fleet's records up to date at start: a class whose saved
    /// expert learned exactly its live teachings is trusted, the others are learned again.
    pub(super) fn start_fleet(&mut self) {
        let Some(f) = self.fleet.as_mut() else {
            return;
        };
        let classes: Vec<String> = f.replica.classes().map(str::to_string).collect();
        for class in classes {
            let has_expert = self.pipeline.has_class(&class);
            let f = self.fleet.as_mut().expect("a fleet");
            let live = !f.replica.live(&class).is_empty();
            let trusted = match f.learned.get(&class) {
                Some(&d) if has_expert || !live => f.replica.assume_learned(&class, d),
                _ => false,
            };
            if !trusted {
                f.replica.distrust(&class);
            }
        }
        self.settle_fleet();
    }

    /// The summary of what this node holds, per origin.
    pub fn fleet_summary(&self) -> Option<wire::FleetSummary> {
        let f = self.fleet.as_ref()?;
        let mut per: BTreeMap<&str, (u32, Stamp)> = BTreeMap::new();
        for r in f.replica.in_order() {
            let e = per.entry(r.origin.as_str()).or_default();
            e.0 += 1;
            e.1 = e.1.max(r.stamp);
        }
        Some(wire::FleetSummary {
            origin: f.origin.clone(),
            origins: per.keys().map(|o| o.to_string()).collect(),
            counts: per.values().map(|v| v.0).collect(),
            latest_stamp_ns: per.values().map(|v| v.1.physical_ns).collect(),
            latest_stamp_counter: per.values().map(|v| v.1.counter).collect(),
        })
    }

    /// Answers another node's summary: for each origin of which this node holds more records,
    /// hands out those stamped after the summary's latest of that origin (all of them when
    /// that would not be enough, as when the other node missed some in between). Returns how
    /// many records were handed out.
    pub fn answer_summary(&mut self, s: &wire::FleetSummary) -> usize {
        let Some(f) = self.fleet.as_mut() else {
            return 0;
        };
        if s.origin == f.origin {
            return 0;
        }
        let n = s.origins.len();
        if [
            s.counts.len(),
            s.latest_stamp_ns.len(),
            s.latest_stamp_counter.len(),
        ] != [n; 3]
        {
            return 0;
        }
        let theirs: BTreeMap<&str, (u32, Stamp)> = (0..n)
            .map(|k| {
                let stamp = Stamp {
                    physical_ns: s.latest_stamp_ns[k],
                    counter: s.latest_stamp_counter[k],
                };
                (s.origins[k].as_str(), (s.counts[k], stamp))
            })
            .collect();
        let mut mine: BTreeMap<&str, Vec<&FleetRecord>> = BTreeMap::new();
        let ordered = f.replica.in_order();
        for r in &ordered {
            mine.entry(r.origin.as_str()).or_default().push(r);
        }
        let mut answer: Vec<FleetRecord> = Vec::new();
        for (origin, records) in mine {
            let (count, latest) = theirs.get(origin).copied().unwrap_or((0, Stamp::default()));
            if records.len() as u64 <= u64::from(count) {
                continue;
            }
            let newer: Vec<&FleetRecord> = records
                .iter()
                .copied()
                .filter(|r| !theirs.contains_key(origin) || r.stamp > latest)
                .collect();
            let enough = newer.len() as u64 + u64::from(count) >= records.len() as u64;
            let send = if enough { newer } else { records };
            answer.extend(send.into_iter().cloned());
        }
        let k = answer.len();
        f.outbox.extend(answer);
        k
    }
}

#[cfg(test)]
#[path = "fleet_tests.rs"]
mod tests;
