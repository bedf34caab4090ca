//! Tests of the replica: the experts follow the set of records held, whatever order, repeats
//! and tombstones they arrive with.

use super::super::{Change, FleetRecord, Stamp};
use super::*;
use crate::classifier::small_config;
use crate::classifier::{ClassScore, GraspRecord, StorkTc};
use crate::rng::SplitMix64;
use proptest::prelude::*;

const CLASSES: [&str; 3] = ["book", "mug", "sponge"];

/// A grasp of `steps` observations around a class's level, with a score of each class the
/// origin knew (`known`).
fn grasp(rng: &mut SplitMix64, class: usize, steps: usize, known: usize) -> GraspRecord {
    let level = 10.0 * class as f64;
    let observations = (0..steps)
        .map(|t| {
            (0..34)
                .map(|_| level + t as f64 * 0.3 + rng.uniform_in(-1.0, 1.0))
                .collect()
        })
        .collect();
    let scores = CLASSES[..known]
        .iter()
        .map(|c| ClassScore {
            class: c.to_string(),
            mean_log_likelihood: rng.uniform_in(-9.0, -1.0),
            squared_errors: (0..34).map(|_| rng.uniform_in(0.0, 2.0)).collect(),
            checkpoints: vec![rng.uniform_in(-3.0, -1.0), rng.uniform_in(-9.0, -3.0)],
        })
        .collect();
    GraspRecord {
        observations,
        scored_steps: steps.saturating_sub(1) as u32,
        scores,
    }
}

/// `n` records of the three classes from seed `seed`: teachings (some too short to learn) and,
/// if `tombstones`, two forgets of "book" partway and one of "mug" at the end.
fn records(seed: u64, n: usize, tombstones: bool) -> Vec<FleetRecord> {
    let mut rng = SplitMix64::new(seed);
    let mut out = Vec::new();
    for k in 0..n {
        let class = rng.below(3);
        let steps = if rng.below(8) == 0 {
            1
        } else {
            3 + rng.below(4)
        };
        let known = rng.below(4);
        let mut id = [0u8; 16];
        id[..8].copy_from_slice(&rng.next_u64().to_le_bytes());
        out.push(FleetRecord {
            id,
            origin: format!("/robot_{}/stork", rng.below(3)),
            origin_grasp: k as u64,
            // Some stamps tie, so the id orders them.
            stamp: Stamp {
                physical_ns: 1000 + (k as u64 / 2) * 10,
                counter: 0,
            },
            change: Change::Teach {
                label: CLASSES[class].to_string(),
                grasp: grasp(&mut rng, class, steps, known),
            },
        });
    }
    if tombstones {
        let n = n as u64;
        let forgets = [
            ("book", 1000 + n * 2),
            ("book", 1000 + n * 4),
            ("mug", 1000 + n * 20),
        ];
        for (k, (label, at)) in forgets.into_iter().enumerate() {
            let mut id = [0xffu8; 16];
            id[0] = k as u8;
            out.push(FleetRecord {
                id,
                origin: "/robot_0/stork".into(),
                origin_grasp: 0,
                stamp: Stamp {
                    physical_ns: at,
                    counter: 1,
                },
                change: Change::Forget {
                    label: label.to_string(),
                },
            });
        }
    }
    out
}

/// Puts a settled expert in place as a node does.
fn apply(tc: &mut StorkTc, replica: &mut Replica, class: &str) {
    let s = replica.settle(tc, class);
    match &s.expert {
        Some(e) => {
            tc.install(e.clone()).unwrap();
        }
        None => {
            if tc.registry().index_of(class).is_some() {
                tc.forget(class).unwrap();
            }
        }
    }
    replica.settled(&s);
}

/// Each class's expert bytes, by class name.
fn experts(tc: &StorkTc) -> Vec<(String, Vec<u8>)> {
    let mut all: Vec<_> = tc
        .registry()
        .experts()
        .iter()
        .map(|e| (e.name().to_string(), e.to_bytes()))
        .collect();
    all.sort();
    all
}

/// The experts computed straight from the set: each class's live teachings, sorted by stamp
/// then id, learned from a new expert.
fn reference(records: &[FleetRecord]) -> Vec<(String, Vec<u8>)> {
    let tc = StorkTc::new(small_config(), Default::default());
    let mut sorted: Vec<&FleetRecord> = records.iter().collect();
    sorted.sort_by_key(|r| r.key());
    let mut out = Vec::new();
    for class in CLASSES {
        let forgotten = sorted
            .iter()
            .filter(|r| matches!(&r.change, Change::Forget { label } if label == class))
            .map(|r| r.key())
            .max();
        let grasps = sorted.iter().filter_map(|r| match &r.change {
            Change::Teach { label, grasp }
                if label == class && forgotten.is_none_or(|f| r.key() > f) =>
            {
                Some(grasp)
            }
            _ => None,
        });
        if let (Some(e), _) = tc.learn_sequence(class, None, grasps) {
            out.push((class.to_string(), e.to_bytes()));
        }
    }
    out.sort();
    out
}

/// A node taking the records in `order` (indices; repeats are duplicates), settling after each
/// arrival or only now and then (as while grasps are in progress).
fn node(records: &[FleetRecord], order: &[usize], settle_every: usize) -> StorkTc {
    let mut tc = StorkTc::new(small_config(), Default::default());
    let mut replica = Replica::new();
    for (k, &i) in order.iter().enumerate() {
        replica.accept(records[i].clone());
        if (k + 1) % settle_every == 0 {
            for class in replica.dirty() {
                apply(&mut tc, &mut replica, &class);
            }
        }
    }
    for class in replica.dirty() {
        apply(&mut tc, &mut replica, &class);
    }
    assert!(replica.dirty().is_empty());
    tc
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Any arrival order, with repeats, and any settling rhythm give the experts of the set.
    #[test]
    fn experts_are_a_function_of_the_records_held(
        seed in 0u64..1_000_000,
        n in 1usize..12,
        tombstones in any::<bool>(),
        shuffle in 0u64..1_000_000,
        repeats in 0usize..6,
        settle_every in 1usize..4,
    ) {
        let recs = records(seed, n, tombstones);
        let mut rng = SplitMix64::new(shuffle);
        let mut order: Vec<usize> = (0..recs.len()).collect();
        rng.shuffle(&mut order);
        for _ in 0..repeats {
            let at = rng.below(order.len() + 1);
            let which = order[rng.below(order.len())];
            order.insert(at, which);
        }
        let want = reference(&recs);
        let in_order: Vec<usize> = {
            let mut o: Vec<usize> = (0..recs.len()).collect();
            o.sort_by_key(|&i| recs[i].key());
            o
        };
        prop_assert_eq!(&experts(&node(&recs, &in_order, 1)), &want);
        prop_assert_eq!(&experts(&node(&recs, &order, settle_every)), &want);
    }
}

#[test]
fn a_record_out_of_order_rebuilds_its_class_and_one_in_order_extends_it() {
    let recs = records(5, 6, false);
    let mut sorted = recs.clone();
    sorted.sort_by_key(|r| r.key());
    let tc = StorkTc::new(small_config(), Default::default());
    let mut replica = Replica::new();
    let mut tc = tc;
    // All but the earliest, then the earliest.
    for r in &sorted[1..] {
        replica.accept(r.clone());
        let class = r.change.label().to_string();
        let s = replica.settle(&tc, &class);
        if let Some(e) = &s.expert {
            tc.install(e.clone()).unwrap();
        }
        replica.settled(&s);
    }
    let late = sorted[0].clone();
    let class = late.change.label().to_string();
    let had = replica.live(&class).len();
    assert_eq!(
        replica.accept(late.clone()),
        Arrival::New {
            class: class.clone(),
            changed: true
        }
    );
    let s = replica.settle(&tc, &class);
    assert_eq!(s.learned.len(), had + 1);
    assert!(
        s.rebuilt || had == 0,
        "an earlier record rebuilds the class"
    );
    assert_eq!(replica.accept(late), Arrival::Duplicate);
}

#[test]
fn a_tombstone_forgets_what_came_before_it_only() {
    let recs = records(9, 6, false);
    let mut replica = Replica::new();
    for r in &recs {
        replica.accept(r.clone());
    }
    let before = replica.live("book").len();
    let forget = |at: u64, byte: u8| FleetRecord {
        id: [byte; 16],
        origin: "/a/stork".into(),
        origin_grasp: 0,
        stamp: Stamp {
            physical_ns: at,
            counter: 0,
        },
        change: Change::Forget {
            label: "book".into(),
        },
    };
    // Before every teaching: nothing changes.
    assert_eq!(
        replica.accept(forget(1, 1)),
        Arrival::New {
            class: "book".into(),
            changed: false
        }
    );
    assert_eq!(replica.live("book").len(), before);
    // After every teaching: the class is empty; an older tombstone after it changes nothing.
    replica.accept(forget(u64::MAX, 2));
    assert!(replica.live("book").is_empty());
    replica.retract(&[2; 16]);
    assert_eq!(replica.live("book").len(), before, "retracted, as before");
}

#[test]
fn the_digest_tells_sequences_apart() {
    let a = (Stamp::default(), [1u8; 16]);
    let b = (
        Stamp {
            physical_ns: 1,
            counter: 0,
        },
        [1u8; 16],
    );
    assert_ne!(digest(&[a, b]), digest(&[b, a]));
    assert_ne!(digest(&[a]), digest(&[a, a]));
    assert_eq!(digest(&[a, b]), digest(&[a, b]));
}

#[test]
fn a_restart_trusts_only_an_expert_whose_digest_matches() {
    let recs = records(3, 5, false);
    let mut replica = Replica::new();
    for r in &recs {
        replica.accept(r.clone());
    }
    let class = recs[0].change.label().to_string();
    let live = replica.live(&class);
    assert!(!replica.assume_learned(&class, digest(&live[..live.len() - 1])));
    assert!(replica.is_dirty(&class));
    assert!(replica.assume_learned(&class, digest(&live)));
    assert!(!replica.is_dirty(&class));
}
