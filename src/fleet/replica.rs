//! The records a node holds and what its experts have learned of them.

use super::{Change, FleetRecord, Key, RecordId};
use crate::classifier::{ClassifyError, Expert, StorkTc};
use std::collections::{BTreeMap, BTreeSet};
use std::ops::Bound;

/// One class's teachings and its latest tombstone.
#[derive(Clone, Debug, Default)]
struct ClassLog {
    teach: BTreeSet<Key>,
    forgotten: Option<Key>,
}

impl ClassLog {
    /// The teachings after the latest tombstone, in the canonical order.
    fn live(&self) -> Vec<Key> {
        let from = self.forgotten.map_or(Bound::Unbounded, Bound::Excluded);
        self.teach
            .range((from, Bound::Unbounded))
            .copied()
            .collect()
    }
}

/// What taking in a record did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Arrival {
    /// The record was held already (by id): nothing changed.
    Duplicate,
    /// The record is new; its class's live teachings changed (`changed`) or not (a teaching
    /// stamped before the class's tombstone, or a tombstone older than the latest).
    New {
        /// Its class.
        class: String,
        /// Whether the class's expert must follow.
        changed: bool,
    },
}

/// A class's expert brought to the records held, computed aside: the caller saves it, then
/// puts it in place and tells [`Replica::settled`].
#[derive(Debug)]
pub struct Settled {
    /// The class.
    pub class: String,
    /// Its expert, or `None` when it has none (forgotten, or no teaching could be learned).
    pub expert: Option<Expert>,
    /// The live teachings the expert has taken in, in the canonical order.
    pub learned: Vec<Key>,
    /// Whether the expert was learned again from the class's first teaching (a record arrived
    /// out of order, a tombstone, or an expert of unknown history) rather than extended.
    pub rebuilt: bool,
    /// Training steps run.
    pub steps: usize,
    /// The teachings the expert could not learn (they are skipped on every node alike).
    pub skipped: Vec<(Key, ClassifyError)>,
}

/// The fleet's records a node holds, by id, and for each class the teachings its expert has
/// learned. Each class's expert is kept equal to the live teachings learned one after another
/// in the canonical order ([`settle`](Self::settle)).
#[derive(Clone, Debug, Default)]
pub struct Replica {
    records: BTreeMap<RecordId, FleetRecord>,
    classes: BTreeMap<String, ClassLog>,
    /// Per class, the live teachings its installed expert learned (absent: not known, so the
    /// expert is learned again from the first).
    learned: BTreeMap<String, Vec<Key>>,
    dirty: BTreeSet<String>,
}

/// A 64-bit FNV-1a digest of a sequence of keys: what an expert file's companion records to
/// tell, after a restart, which teachings the expert holds.
pub fn digest(keys: &[Key]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(&(keys.len() as u64).to_le_bytes());
    for (stamp, id) in keys {
        eat(&stamp.physical_ns.to_le_bytes());
        eat(&stamp.counter.to_le_bytes());
        eat(id);
    }
    h
}

impl Replica {
    /// A replica holding nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records held.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// Whether it holds no record.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// Whether the record `id` is held.
    pub fn contains(&self, id: &RecordId) -> bool {
        self.records.contains_key(id)
    }

    /// The record `id`.
    pub fn get(&self, id: &RecordId) -> Option<&FleetRecord> {
        self.records.get(id)
    }

    /// Every record held, in the canonical order.
    pub fn in_order(&self) -> Vec<&FleetRecord> {
        let mut all: Vec<&FleetRecord> = self.records.values().collect();
        all.sort_by_key(|r| r.key());
        all
    }

    /// The classes with records, in name order.
    pub fn classes(&self) -> impl Iterator<Item = &str> {
        self.classes.keys().map(String::as_str)
    }

    /// A class's live teachings (after its latest tombstone), in the canonical order.
    pub fn live(&self, class: &str) -> Vec<Key> {
        self.classes
            .get(class)
            .map(ClassLog::live)
            .unwrap_or_default()
    }

    /// Takes in a record (a duplicate id changes nothing); its class is marked for
    /// [`settle`](Self::settle) when its live teachings changed.
    pub fn accept(&mut self, record: FleetRecord) -> Arrival {
        if self.records.contains_key(&record.id) {
            return Arrival::Duplicate;
        }
        let class = record.change.label().to_string();
        let key = record.key();
        let log = self.classes.entry(class.clone()).or_default();
        let before = log.live();
        match &record.change {
            Change::Teach { .. } => {
                log.teach.insert(key);
            }
            Change::Forget { .. } => {
                if log.forgotten.is_none_or(|f| key > f) {
                    log.forgotten = Some(key);
                }
            }
        }
        let changed = log.live() != before;
        self.records.insert(record.id, record);
        if changed {
            self.dirty.insert(class.clone());
        }
        Arrival::New { class, changed }
    }

    /// Takes back a record accepted but never kept (its journal write or the learning of a
    /// label the node was asked for failed): the replica is as before it came.
    pub fn retract(&mut self, id: &RecordId) {
        let Some(record) = self.records.remove(id) else {
            return;
        };
        let class = record.change.label();
        let key = record.key();
        let Some(log) = self.classes.get_mut(class) else {
            return;
        };
        match record.change {
            Change::Teach { .. } => {
                log.teach.remove(&key);
            }
            Change::Forget { .. } => {
                log.forgotten = self
                    .records
                    .values()
                    .filter(|r| matches!(&r.change, Change::Forget { label } if label == class))
                    .map(FleetRecord::key)
                    .max();
            }
        }
        let unchanged = self.learned.get(class).is_some_and(|l| *l == log.live());
        if log.teach.is_empty() && log.forgotten.is_none() {
            self.classes.remove(class);
        }
        if unchanged {
            self.dirty.remove(class);
        }
    }

    /// Records, after a restart, that `class`'s expert on disk learned the teachings whose
    /// [`digest`] is `learned`: when that is the class's live teachings, the class needs no
    /// settling. Returns whether it was.
    pub fn assume_learned(&mut self, class: &str, learned: u64) -> bool {
        let live = self.live(class);
        if digest(&live) != learned {
            self.dirty.insert(class.to_string());
            return false;
        }
        self.learned.insert(class.to_string(), live);
        self.dirty.remove(class);
        true
    }

    /// Marks a class for settling, its expert's history unknown (e.g. an expert on disk without
    /// a record of what it learned).
    pub fn distrust(&mut self, class: &str) {
        self.learned.remove(class);
        if self.classes.contains_key(class) {
            self.dirty.insert(class.to_string());
        }
    }

    /// The classes whose expert must follow the records, in name order.
    pub fn dirty(&self) -> Vec<String> {
        self.dirty.iter().cloned().collect()
    }

    /// Whether every class's expert follows the records.
    pub fn is_settled(&self) -> bool {
        self.dirty.is_empty()
    }

    /// Whether a class's expert must follow the records.
    pub fn is_dirty(&self, class: &str) -> bool {
        self.dirty.contains(class)
    }

    /// The digest of what a class's expert learned, when known.
    pub fn learned_digest(&self, class: &str) -> Option<u64> {
        self.learned.get(class).map(|l| digest(l))
    }

    /// Computes `class`'s expert for the records held, aside: extended by the teachings after
    /// those it learned when they come after them in the canonical order, else learned again
    /// from the first. `tc` is the classifier the expert goes into (its current expert of the
    /// class, its expert settings).
    pub fn settle(&self, tc: &StorkTc, class: &str) -> Settled {
        let live = self.live(class);
        let registry = tc.registry();
        let current = registry.index_of(class).map(|i| &registry.experts()[i]);
        let extend = self
            .learned
            .get(class)
            .filter(|l| live.starts_with(l))
            .map(Vec::len);
        let (base, from) = match extend {
            Some(n) => (current.cloned(), n),
            None => (None, 0),
        };
        let grasps = live[from..]
            .iter()
            .map(|(_, id)| match &self.records[id].change {
                Change::Teach { grasp, .. } => grasp,
                Change::Forget { .. } => unreachable!("live keys are teachings"),
            });
        let (expert, outcomes) = tc.learn_sequence(class, base, grasps);
        let mut steps = 0;
        let mut skipped = Vec::new();
        for (key, outcome) in live[from..].iter().zip(outcomes) {
            match outcome {
                Ok(n) => steps += n,
                Err(e) => skipped.push((*key, e)),
            }
        }
        // Learned again: an expert (or more than one teaching) was there before these.
        let rebuilt = extend.is_none() && (current.is_some() || live.len() > 1);
        Settled {
            class: class.to_string(),
            expert,
            learned: live,
            rebuilt,
            steps,
            skipped,
        }
    }

    /// Records that a settled expert is in place (saved and installed, or removed).
    pub fn settled(&mut self, s: &Settled) {
        if self.live(&s.class) == s.learned {
            self.dirty.remove(&s.class);
        }
        self.learned.insert(s.class.clone(), s.learned.clone());
    }
}

#[cfg(test)]
#[path = "replica_tests.rs"]
mod tests;
