//! The node's fleet side without DDS: records made, exchanged in any order, refused, survived
//! across a restart, and held back during a grasp.

use super::super::tests::{grasp, MemoryStore};
use super::*;
use crate::config::Config;
use crate::interface::fleet as wire;

fn config() -> Config {
    Config::from_yaml("expert: {capacity: 20}\nfleet: {enabled: true}").unwrap()
}

fn init(origin: &str, records: Vec<FleetRecord>, learned: BTreeMap<String, u64>) -> FleetInit {
    let seed = origin.len() as u64 * 1_000_003 + origin.bytes().map(u64::from).sum::<u64>();
    let mut n = 0u64;
    FleetInit {
        origin: origin.to_string(),
        records,
        learned,
        new_id: Box::new(move || {
            n += 1;
            let mut id = [0u8; 16];
            id[..8].copy_from_slice(&seed.to_le_bytes());
            id[8..].copy_from_slice(&n.to_le_bytes());
            id
        }),
        wall_ns: || 1_000_000,
    }
}

fn fleet_node(origin: &str) -> NodeCore<MemoryStore> {
    let init = init(origin, Vec::new(), BTreeMap::new());
    let (core, left_out) = NodeCore::with_fleet(
        &config(),
        MemoryStore::default(),
        vec![],
        vec![],
        Some(init),
    );
    assert!(left_out.is_empty());
    core
}

/// Each class's expert, as the CRC-32 of its bytes, by class.
fn experts(core: &NodeCore<MemoryStore>) -> Vec<(String, u32)> {
    let mut all: Vec<_> = core
        .pipeline()
        .classifier()
        .registry()
        .experts()
        .iter()
        .map(|e| {
            (
                e.name().to_string(),
                crate::model_file::crc32(&e.to_bytes()),
            )
        })
        .collect();
    all.sort();
    all
}

/// Teaches `core` grasps `ids` of `label` (taxels by `k`), returning its outbox.
fn teach(
    core: &mut NodeCore<MemoryStore>,
    ids: &[u64],
    label: &str,
    k: f64,
) -> Vec<wire::FleetRecord> {
    for &id in ids {
        grasp(core, id, k + id as f64 * 0.01, id as f64 * 10.0);
        core.label(id, label).unwrap();
    }
    core.fleet_outbox()
}

#[test]
fn two_nodes_taught_apart_hold_the_same_experts_whatever_the_order() {
    let mut a = fleet_node("/robot_a/stork");
    let mut b = fleet_node("/robot_b/stork");
    let from_a = teach(&mut a, &[1, 2, 3], "book", 0.0);
    let from_b = teach(&mut b, &[1, 2], "mug", 1.0);
    assert_eq!((from_a.len(), from_b.len()), (3, 2));
    assert_eq!(from_a[0].origin, "/robot_a/stork");
    assert_eq!(from_a[0].label, "book");
    for m in from_b.iter().rev() {
        assert!(a.receive_record(m).unwrap());
    }
    for m in &from_a {
        assert!(b.receive_record(m).unwrap());
    }
    assert_eq!(experts(&a), experts(&b));
    assert_eq!(a.list().classes.len(), 2);
    // Received records are handed out again; a duplicate is dropped.
    assert_eq!(a.fleet_outbox().len(), 2);
    assert!(!a.receive_record(&from_b[0]).unwrap());
    let c = a.fleet_counters();
    assert_eq!((c.received, c.duplicates, c.taken), (3, 1, 2));
    // A third node taking them all, out of order, holds the same experts too.
    let mut c3 = fleet_node("/robot_c/stork");
    for m in from_a.iter().rev().chain(from_b.iter()) {
        c3.receive_record(m).unwrap();
    }
    assert_eq!(experts(&c3), experts(&a));
    assert!(
        c3.fleet_counters().rebuilt > 0,
        "a record out of order rebuilds its class"
    );
}

#[test]
fn a_tombstone_forgets_the_class_on_every_node() {
    let mut a = fleet_node("/robot_a/stork");
    let mut b = fleet_node("/robot_b/stork");
    for m in teach(&mut a, &[1, 2], "book", 0.0) {
        b.receive_record(&m).unwrap();
    }
    assert!(b.pipeline().has_class("book"));
    a.forget("book").unwrap();
    let out = a.fleet_outbox();
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].kind, wire::FleetRecord::FORGET);
    b.receive_record(&out[0]).unwrap();
    assert!(!b.pipeline().has_class("book") && !a.pipeline().has_class("book"));
    assert_eq!(
        b.store().saved.borrow().get("book"),
        None,
        "its file removed"
    );
}

#[test]
fn records_of_another_hand_or_malformed_are_refused_and_counted() {
    let mut a = fleet_node("/robot_a/stork");
    let mut b = fleet_node("/robot_b/stork");
    let mut m = teach(&mut a, &[1], "book", 0.0).remove(0);
    let mut other = HandLayout::icub();
    other.name = "shadow_lite".into();
    m.hand_layout = crate::model_file::hand_record(&other);
    let e = b.receive_record(&m).unwrap_err().to_string();
    assert!(
        e.contains("was made with hand profile shadow_lite")
            && e.contains("this node's is icub_right_hand"),
        "{e}"
    );
    let good = teach(&mut a, &[2], "book", 0.0).remove(0);
    let mut cut = good.clone();
    cut.observations.pop();
    let e = b.receive_record(&cut).unwrap_err().to_string();
    assert!(e.contains("are not rows of 34"), "{e}");
    let mut kind = good.clone();
    kind.kind = 7;
    assert!(b
        .receive_record(&kind)
        .unwrap_err()
        .to_string()
        .contains("kind 7"));
    let c = b.fleet_counters();
    assert_eq!((c.other_hand, c.malformed, c.taken), (1, 2, 0));
    assert_eq!(b.num_classes(), 0);
}

#[test]
fn a_label_whose_record_cannot_be_journalled_is_not_learned_nor_sent() {
    let mut a = fleet_node("/robot_a/stork");
    grasp(&mut a, 1, 0.0, 10.0);
    a.store().fail.set(true);
    let e = a.label(1, "book").unwrap_err();
    assert_eq!(e.reason(), super::super::LabelReason::NotSaved);
    a.store().fail.set(false);
    assert_eq!(a.num_classes(), 0);
    assert!(a.fleet_outbox().is_empty());
    assert_eq!(a.fleet_records(), 0);
    assert!(a.store().records.borrow().is_empty());
    // The same label, the disk back, is learned.
    a.label(1, "book").unwrap();
    assert_eq!(a.fleet_outbox().len(), 1);
}

#[test]
fn a_restart_trusts_saved_experts_or_learns_them_again_alike() {
    let mut a = fleet_node("/robot_a/stork");
    teach(&mut a, &[1, 2, 3], "book", 0.0);
    teach(&mut a, &[4], "mug", 1.0);
    let records: Vec<FleetRecord> = a.store().records.borrow().values().cloned().collect();
    let learned = a.store().learned.borrow().clone();
    assert_eq!(learned.len(), 2);
    let saved = a.pipeline().classifier().registry().experts().to_vec();
    let restart = |learned: BTreeMap<String, u64>, experts: Vec<crate::classifier::Expert>| {
        let init = init("/robot_a/stork", records.clone(), learned);
        NodeCore::with_fleet(
            &config(),
            MemoryStore::default(),
            experts,
            vec![],
            Some(init),
        )
        .0
    };
    let trusted = restart(learned.clone(), saved.clone());
    assert_eq!(experts(&trusted), experts(&a));
    assert_eq!(
        trusted.fleet_counters().rebuilt,
        0,
        "the saved experts are trusted"
    );
    // No record of what the experts learned (a crash before it was written): learned again.
    let again = restart(BTreeMap::new(), saved.clone());
    assert_eq!(experts(&again), experts(&a));
    assert_eq!(again.fleet_counters().rebuilt, 2);
    // An expert missing (moved aside as corrupt): learned again from its records.
    let missing = restart(learned, saved[..1].to_vec());
    assert_eq!(experts(&missing), experts(&a));
}

#[test]
fn records_arriving_during_a_grasp_are_learned_at_its_end() {
    let mut a = fleet_node("/robot_a/stork");
    let mut b = fleet_node("/robot_b/stork");
    let out = teach(&mut a, &[1], "book", 0.0);
    let mut msgs = Vec::new();
    let start = crate::interface::msg::GraspEvent {
        header: super::super::tests::header(100.0),
        event: crate::interface::msg::GraspEvent::START,
        grasp_id: 9,
    };
    b.take(crate::pipeline::Input::GraspEvent(&start), &mut msgs)
        .unwrap();
    assert!(b.receive_record(&out[0]).unwrap());
    assert_eq!((b.num_classes(), b.fleet_waiting()), (0, 1), "held back");
    let end = crate::interface::msg::GraspEvent {
        event: crate::interface::msg::GraspEvent::END,
        header: super::super::tests::header(101.0),
        ..start
    };
    b.take(crate::pipeline::Input::GraspEvent(&end), &mut msgs)
        .unwrap();
    assert_eq!((b.num_classes(), b.fleet_waiting()), (1, 0));
}

#[test]
fn a_summary_is_answered_with_what_it_lacks() {
    let mut a = fleet_node("/robot_a/stork");
    let mut b = fleet_node("/robot_b/stork");
    let out = teach(&mut a, &[1, 2, 3], "book", 0.0);
    b.receive_record(&out[0]).unwrap();
    b.fleet_outbox();
    let summary = b.fleet_summary().unwrap();
    assert_eq!(summary.origins, ["/robot_a/stork"]);
    assert_eq!(summary.counts, [1]);
    assert_eq!(a.answer_summary(&summary), 2);
    let answer = a.fleet_outbox();
    assert_eq!(
        answer.iter().map(|m| m.id.clone()).collect::<Vec<_>>(),
        out[1..].iter().map(|m| m.id.clone()).collect::<Vec<_>>()
    );
    for m in &answer {
        b.receive_record(m).unwrap();
    }
    assert_eq!(experts(&a), experts(&b));
    assert_eq!(a.answer_summary(&b.fleet_summary().unwrap()), 0);
    // A gap (b missing a middle record) is answered with every record of that origin.
    let mut c = fleet_node("/robot_c/stork");
    c.receive_record(&out[0]).unwrap();
    c.receive_record(&out[2]).unwrap();
    assert_eq!(a.answer_summary(&c.fleet_summary().unwrap()), 3);
}

#[test]
fn a_record_with_a_bounded_score_crosses_the_wire_whole() {
    use crate::classifier::{ClassScore, GraspRecord};
    let hand = crate::tactile::HandLayout::icub();
    let score = |class: &str, exact: bool| ClassScore {
        class: class.into(),
        mean_log_likelihood: -4.0,
        squared_errors: if exact { vec![0.5; 34] } else { Vec::new() },
        checkpoints: vec![-2.0, -8.0],
    };
    let record = FleetRecord {
        id: [3; 16],
        origin: "/robot_a/stork".into(),
        origin_grasp: 2,
        stamp: crate::fleet::Stamp {
            physical_ns: 5,
            counter: 0,
        },
        change: crate::fleet::Change::Teach {
            label: "book".into(),
            grasp: GraspRecord {
                observations: (0..3).map(|t| vec![t as f64; 34]).collect(),
                scored_steps: 2,
                scores: vec![score("book", true), score("cup", false)],
            },
        },
    };
    let m = super::super::fleet_wire::to_wire(&record, &hand);
    assert_eq!(m.score_bounded, [false, true]);
    assert_eq!(m.score_squared_errors.len(), 2 * 34);
    assert_eq!(
        super::super::fleet_wire::from_wire(&m, &hand).unwrap(),
        record
    );
    let mut short = m.clone();
    short.score_bounded.pop();
    let e = super::super::fleet_wire::from_wire(&short, &hand)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("2 bounded flags; got") && e.contains(" and 1"),
        "{e}"
    );
}
