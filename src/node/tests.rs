//! The node's rules without DDS: a label is learned only once saved, a refused one changes
//! nothing, forgetting removes the file first, and every refusal has its reason.

use super::store::{ExpertStore, StoreError};
use super::*;
use crate::interface::msg::{ChannelFloat32, GraspEvent, Header, JointState, TactileState, Time};
use crate::pipeline::{Input, InputError, Output};
use crate::tactile::{ICUB_FINGERS, ICUB_JOINTS};
use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Experts and journalled grasps in memory; `fail` makes every write and removal fail as a
/// full disk would, `fail_experts` only the writes of experts.
#[derive(Default)]
pub(super) struct MemoryStore {
    pub(super) saved: RefCell<BTreeMap<String, usize>>,
    pub(super) journal: RefCell<BTreeMap<u64, JournalEntry>>,
    pub(super) records: RefCell<BTreeMap<crate::fleet::RecordId, crate::fleet::FleetRecord>>,
    pub(super) learned: RefCell<BTreeMap<String, u64>>,
    pub(super) fail: Cell<bool>,
    pub(super) fail_experts: Cell<bool>,
}

impl MemoryStore {
    fn error(&self, what: &'static str) -> Result<(), StoreError> {
        if self.fail.get() {
            return Err(StoreError::Io {
                what,
                path: PathBuf::from("/memory"),
                source: std::io::Error::other("no space left"),
            });
        }
        Ok(())
    }
}

impl ExpertStore for MemoryStore {
    fn save(&self, e: &Expert) -> Result<(), StoreError> {
        self.error("write")?;
        if self.fail_experts.get() {
            self.fail.set(true);
            let e = self.error("write");
            self.fail.set(false);
            e?;
        }
        self.saved
            .borrow_mut()
            .insert(e.name().to_string(), e.grasps_learned() as usize);
        Ok(())
    }
    fn remove(&self, label: &str) -> Result<(), StoreError> {
        self.error("remove")?;
        self.saved.borrow_mut().remove(label);
        Ok(())
    }
    fn journal(&self, entry: &JournalEntry) -> Result<(), StoreError> {
        self.error("write")?;
        self.journal.borrow_mut().insert(entry.seq, entry.clone());
        Ok(())
    }
    fn unjournal(&self, seq: u64) -> Result<(), StoreError> {
        self.error("remove")?;
        self.journal.borrow_mut().remove(&seq);
        Ok(())
    }
    fn keep_record(&self, r: &crate::fleet::FleetRecord) -> Result<(), StoreError> {
        self.error("write")?;
        self.records.borrow_mut().insert(r.id, r.clone());
        Ok(())
    }
    fn drop_record(&self, id: &crate::fleet::RecordId) -> Result<(), StoreError> {
        self.error("remove")?;
        self.records.borrow_mut().remove(id);
        Ok(())
    }
    fn save_learned(&self, learned: &BTreeMap<String, u64>) -> Result<(), StoreError> {
        self.error("write")?;
        *self.learned.borrow_mut() = learned.clone();
        Ok(())
    }
    fn load(&self, label: &str) -> Result<Expert, StoreError> {
        Err(StoreError::Unreadable {
            path: PathBuf::from("/memory").join(label),
            reason: "only grasp counts are kept".into(),
        })
    }
    fn keeps_experts(&self) -> bool {
        false
    }
    fn location(&self) -> String {
        "memory".into()
    }
}

pub(super) fn header(t: f64) -> Header {
    Header {
        stamp: Time::from_secs_f64(t),
        frame_id: String::new(),
    }
}

/// A node of small experts, and a grasp `id` of `steps` steps whose taxels depend on `k`.
pub(super) fn node() -> NodeCore<MemoryStore> {
    let config = Config::from_yaml("expert: {capacity: 20}").unwrap();
    let (core, left_out) = NodeCore::new(&config, MemoryStore::default(), Vec::new(), Vec::new());
    assert!(left_out.is_empty());
    core
}

pub(super) fn grasp<S: ExpertStore>(
    core: &mut NodeCore<S>,
    id: u64,
    k: f64,
    t0: f64,
) -> Vec<Output> {
    let mut out = Vec::new();
    let event = |t, event| GraspEvent {
        header: header(t),
        event,
        grasp_id: id,
    };
    core.take(Input::GraspEvent(&event(t0, GraspEvent::START)), &mut out)
        .unwrap();
    for s in 0..6 {
        let t = t0 + 0.1 * (s + 1) as f64;
        let joints = JointState {
            header: header(t),
            name: ICUB_JOINTS.map(String::from).to_vec(),
            position: (0..9).map(|j| k * 3.0 + (j + s) as f64).collect(),
            ..Default::default()
        };
        core.take(Input::JointState(&joints), &mut out).unwrap();
        let tactile = TactileState {
            header: header(t),
            sensors: ICUB_FINGERS
                .iter()
                .enumerate()
                .map(|(f, n)| ChannelFloat32 {
                    name: n.to_string(),
                    values: (0..12)
                        .map(|x| (200.0 - k * 40.0 - (f * x + s) as f64) as f32)
                        .collect(),
                })
                .collect(),
        };
        core.take(Input::Tactile(&tactile), &mut out).unwrap();
    }
    core.take(
        Input::GraspEvent(&event(t0 + 1.0, GraspEvent::END)),
        &mut out,
    )
    .unwrap();
    out
}

#[test]
fn a_label_is_saved_before_it_is_learned() {
    let mut core = node();
    grasp(&mut core, 1, 0.0, 10.0);
    let learned = core.label(1, "book").unwrap();
    assert!(learned.created && learned.num_classes == 1 && learned.grasp == 1);
    assert_eq!(core.store().saved.borrow().get("book"), Some(&1));
    assert_eq!(core.list().classes, ["book"]);
    let r = core.label_response(1, "book");
    assert!(!r.success && r.reason == "repeated_label", "{r:?}");
    let r = core.label_response(1, "lotion");
    assert!(!r.success && r.reason == "already_labelled", "{r:?}");
    assert!(r.message.contains("already labelled \"book\""), "{r:?}");
    assert_eq!(core.pipeline().counters().labels, 1);
}

#[test]
fn a_label_that_cannot_be_saved_changes_nothing() {
    let mut core = node();
    grasp(&mut core, 1, 0.0, 10.0);
    core.store().fail.set(true);
    let e = core.label(1, "book").unwrap_err();
    assert_eq!(e.reason(), LabelReason::NotSaved);
    assert!(e.to_string().contains("could not be saved"), "{e}");
    let text = error_chain(&e);
    assert_eq!(
        text, "not learned: the expert could not be saved: cannot write /memory: no space left",
        "each cause once"
    );
    assert_eq!(core.num_classes(), 0, "nothing learned");
    assert_eq!(core.pipeline().counters().labels, 0);
    // The grasp is still unlabelled: once the disk is back, the same label is learned.
    core.store().fail.set(false);
    let r = core.label_response(1, "book");
    assert!(r.success && r.created_class && r.reason.is_empty(), "{r:?}");
}

#[test]
fn every_label_refusal_names_its_reason() {
    let mut core = node();
    let r = core.label_response(0, "book");
    assert_eq!(r.reason, "no_finished_grasp", "{r:?}");
    grasp(&mut core, 1, 0.0, 10.0);
    for (id, label, reason) in [
        (9, "book", "unknown_grasp"),
        (1, "", "invalid_label"),
        (1, " book", "invalid_label"),
        (1, "a/b", "invalid_label"),
    ] {
        let r = core.label_response(id, label);
        assert!(!r.success && r.reason == reason, "{id} {label:?}: {r:?}");
        assert_eq!(r.num_classes, 0);
    }
    let mut out = Vec::new();
    let start = GraspEvent {
        header: header(20.0),
        event: GraspEvent::START,
        grasp_id: 2,
    };
    core.take(Input::GraspEvent(&start), &mut out).unwrap();
    let r = core.label_response(2, "book");
    assert_eq!(r.reason, "grasp_in_progress", "{r:?}");
    let r = core.label_response(1, "book");
    assert_eq!(
        r.reason, "grasp_in_progress",
        "a grasp in progress blocks learning: {r:?}"
    );
}

#[test]
fn forgetting_removes_the_file_first() {
    let mut core = node();
    grasp(&mut core, 1, 0.0, 10.0);
    core.label(1, "book").unwrap();
    grasp(&mut core, 2, 1.0, 20.0);
    core.label(2, "lotion").unwrap();
    let e = core.forget("mug").unwrap_err();
    assert_eq!(e.code(), "unknown_class");
    core.store().fail.set(true);
    let r = core.forget_response("book");
    assert!(!r.success && r.reason == "not_removed", "{r:?}");
    assert_eq!(
        core.list().classes,
        ["book", "lotion"],
        "kept while its file is"
    );
    assert!(!core.save_response().success);
    core.store().fail.set(false);
    let r = core.forget_response("book");
    assert!(r.success && r.reason.is_empty(), "{r:?}");
    assert_eq!(core.list().classes, ["lotion"]);
    assert!(!core.store().saved.borrow().contains_key("book"));
    let r = core.save_response();
    assert!(
        r.success && r.message == "1 experts saved" && r.path == "memory",
        "{r:?}"
    );
}

#[test]
fn nothing_is_forgotten_during_a_grasp() {
    let mut core = node();
    grasp(&mut core, 1, 0.0, 10.0);
    core.label(1, "book").unwrap();
    let mut out = Vec::new();
    let start = GraspEvent {
        header: header(20.0),
        event: GraspEvent::START,
        grasp_id: 0,
    };
    core.take(Input::GraspEvent(&start), &mut out).unwrap();
    let e = core.forget("book").unwrap_err();
    assert_eq!(e.code(), "grasp_in_progress");
    assert!(core.store().saved.borrow().contains_key("book"));
    assert_eq!(core.num_classes(), 1);
}

#[test]
fn saved_experts_that_do_not_fit_are_left_out() {
    let mut core = node();
    grasp(&mut core, 1, 0.0, 10.0);
    core.label(1, "book").unwrap();
    let experts = core.pipeline().classifier().registry().experts().to_vec();
    let twice = [experts.clone(), experts].concat();
    let config = Config::from_yaml("expert: {capacity: 20}").unwrap();
    let (core, left_out) = NodeCore::new(&config, MemoryStore::default(), twice, Vec::new());
    assert_eq!(core.num_classes(), 1);
    assert_eq!(left_out.len(), 1);
    assert_eq!(left_out[0].label, "book");
}

mod reports;
mod training_state;

/// A node restarted from `core`'s experts and journal, as the model directory would give them.
fn restarted(core: &NodeCore<MemoryStore>, yaml: &str) -> NodeCore<MemoryStore> {
    restarted_failing(core, yaml, false)
}

/// [`restarted`], with a store whose writes fail while the node starts if `failing`.
fn restarted_failing(
    core: &NodeCore<MemoryStore>,
    yaml: &str,
    failing: bool,
) -> NodeCore<MemoryStore> {
    let config = Config::from_yaml(yaml).unwrap();
    let experts = core.pipeline().classifier().registry().experts().to_vec();
    let grasps: Vec<JournalEntry> = core.store().journal.borrow().values().cloned().collect();
    let store = MemoryStore {
        journal: RefCell::new(core.store().journal.borrow().clone()),
        ..MemoryStore::default()
    };
    store.fail.set(failing);
    let (new, left_out) = NodeCore::new(&config, store, experts, grasps);
    new.store().fail.set(false);
    assert!(left_out.is_empty());
    new
}

/// A node that learned grasp 1 as "book" and stopped after journalling the label "book" of
/// grasp 2, before saving its expert; returns it and grasp 2's journal sequence number.
fn stopped_before_a_save() -> (NodeCore<MemoryStore>, u64) {
    let mut core = node();
    grasp(&mut core, 0, 0.0, 10.0);
    core.label(1, "book").unwrap();
    grasp(&mut core, 0, 0.1, 20.0);
    let seq = core
        .store()
        .journal
        .borrow()
        .values()
        .find(|g| g.id == 2)
        .unwrap()
        .seq;
    core.store()
        .journal
        .borrow_mut()
        .get_mut(&seq)
        .unwrap()
        .labelling = Some(Labelling {
        label: "book".into(),
        learned_after: 2,
    });
    (core, seq)
}

#[test]
fn a_label_after_a_restart_trains_and_a_repeated_one_is_recognised() {
    let yaml = "expert: {capacity: 20}";
    let mut core = node();
    grasp(&mut core, 0, 0.0, 10.0);
    core.label(1, "book").unwrap();
    grasp(&mut core, 0, 0.1, 20.0);
    assert_eq!(core.store().journal.borrow().len(), 2);
    let mut core = restarted(&core, yaml);
    let r = core.label_response(1, "book");
    assert!(!r.success && r.reason == "repeated_label", "{r:?}");
    let learned = core.label(2, "book").unwrap();
    assert!(!learned.created && learned.grasp == 2, "{learned:?}");
    assert_eq!(core.list().grasps_learned, [2]);
    // Ids continue after the journalled ones.
    let out = grasp(&mut core, 0, 0.2, 30.0);
    let ended = out.iter().find_map(|o| match o {
        Output::Decision(d) if !d.early => Some(d.grasp_id),
        _ => None,
    });
    assert_eq!(ended, Some(3));
    let r = core.label_response(2, "book");
    assert!(!r.success && r.reason == "repeated_label", "{r:?}");
    // A grasp naming the id of one kept from before the restart replaces it, file included.
    grasp(&mut core, 1, 0.3, 40.0);
    assert_eq!(
        core.store()
            .journal
            .borrow()
            .values()
            .filter(|g| g.id == 1)
            .count(),
        1
    );
    assert!(core.label(1, "lotion").unwrap().created);
    // Within a run, an id still kept is refused.
    let mut out = Vec::new();
    let start = GraspEvent {
        header: header(50.0),
        event: GraspEvent::START,
        grasp_id: 1,
    };
    assert!(matches!(
        core.take(Input::GraspEvent(&start), &mut out),
        Err(InputError::ReusedId(1))
    ));
}

#[test]
fn a_label_not_saved_before_a_restart_can_be_sent_again() {
    let yaml = "expert: {capacity: 20}";
    let (core, seq) = stopped_before_a_save();
    let mut core = restarted(&core, yaml);
    assert!(core.store().journal.borrow()[&seq].labelling.is_none());
    let learned = core.label(2, "book").unwrap();
    assert_eq!(learned.grasp, 2);
    assert_eq!(core.list().grasps_learned, [2]);
}

#[test]
fn the_journal_keeps_the_most_recent_grasps_and_a_failed_save_clears_the_label() {
    let yaml = "expert: {capacity: 20}\nnode: {finished_grasps_kept: 2}";
    let config = Config::from_yaml(yaml).unwrap();
    let (mut core, _) = NodeCore::new(&config, MemoryStore::default(), Vec::new(), Vec::new());
    for k in 0..3 {
        grasp(&mut core, 0, k as f64 * 0.1, 10.0 * (k + 1) as f64);
    }
    let ids: Vec<u64> = core
        .store()
        .journal
        .borrow()
        .values()
        .map(|g| g.id)
        .collect();
    assert_eq!(ids, [2, 3]);
    let mut core = restarted(&core, yaml);
    let r = core.label_response(1, "book");
    assert!(!r.success && r.reason == "unknown_grasp", "{r:?}");
    // A label whose grasp cannot be journalled, or whose expert cannot be saved, is refused and
    // leaves the journalled grasp unlabelled, as it was.
    for experts_only in [false, true] {
        let flag = |c: &NodeCore<MemoryStore>, v| {
            let s = c.store();
            if experts_only {
                &s.fail_experts
            } else {
                &s.fail
            }
            .set(v)
        };
        flag(&core, true);
        assert_eq!(
            core.label(3, "book").unwrap_err().reason(),
            LabelReason::NotSaved
        );
        flag(&core, false);
    }
    assert!(core
        .store()
        .journal
        .borrow()
        .values()
        .all(|g| g.labelling.is_none()));
    // Once the store works again the same label is learned: a new class of one grasp of 6
    // observations (5 training steps), saved and journalled.
    let r = core.label_response(3, "book");
    assert!(r.success && r.created_class && r.num_classes == 1, "{r:?}");
    let list = core.list();
    assert_eq!(
        (list.classes, list.grasps_learned),
        (vec!["book".to_string()], vec![1])
    );
    let basis = list.basis_vectors[0];
    assert!(basis > 0);
    let message =
        format!("grasp 3 learned as \"book\" (5 steps, {basis} basis vectors), new class");
    assert_eq!(r.message, message);
    assert_eq!(core.store().saved.borrow().get("book"), Some(&1));
    let journal = core.store().journal.borrow();
    let entry = journal.values().find(|g| g.id == 3).unwrap();
    let labelling = entry.labelling.as_ref().unwrap();
    assert_eq!(
        (labelling.label.as_str(), labelling.learned_after),
        ("book", 1)
    );
}

#[test]
fn a_dropped_label_that_cannot_be_rewritten_holds_back_labels_until_it_is() {
    let yaml = "expert: {capacity: 20}";
    let (core, seq) = stopped_before_a_save();
    // The restart cannot rewrite grasp 2's file without the label it never learned.
    let mut core = restarted_failing(&core, yaml, true);
    assert!(core.store().journal.borrow()[&seq].labelling.is_some());
    grasp(&mut core, 0, 0.2, 30.0);
    // The next label rewrites it first, so saving "book" cannot make it read as learned.
    core.label(3, "book").unwrap();
    assert!(core.store().journal.borrow()[&seq].labelling.is_none());
    assert_eq!(core.list().grasps_learned, [2]);
    // Grasp 2's label, held back, is learned into the existing class as its third grasp.
    let learned = core.label(2, "book").unwrap();
    assert_eq!((learned.grasp, learned.label.as_str()), (2, "book"));
    assert!(!learned.created && learned.num_classes == 1 && learned.steps == 5);
    assert_eq!(core.list().classes, ["book"]);
    assert_eq!(core.list().grasps_learned, [3]);
    assert_eq!(core.list().basis_vectors, [learned.basis_vectors as u32]);
    assert_eq!(core.store().saved.borrow().get("book"), Some(&3));
    let labelling = core.store().journal.borrow()[&seq]
        .labelling
        .clone()
        .unwrap();
    assert_eq!(
        (labelling.label.as_str(), labelling.learned_after),
        ("book", 3)
    );
}
