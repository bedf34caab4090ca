//! Stamps that cannot make the node deaf: malformed and far-future stamps are refused and
//! counted; a topic whose stamps jump back follows the new time base after
//! `node.stamp_reanchor_after` messages; whatever came before, a normal grasp sent after that
//! many idle messages is classified step for step.

mod common;

use common::messages::{event, header, joint_state, tactile};
use proptest::prelude::*;
use std::sync::OnceLock;
use stork::classifier::StorkTc;
use stork::config::Config;
use stork::dataset::Grasp;
use stork::interface::msg::{GraspEvent, Time};
use stork::pipeline::{InputError, Output, Pipeline, RejectReason};

const K: u32 = 3;

fn config() -> Config {
    Config::from_yaml(&format!(
        "expert: {{capacity: 40}}\nnode: {{stamp_reanchor_after: {K}, future_stamp_tolerance: 1.0}}"
    ))
    .unwrap()
}

/// Trial 2 of a class (the dataset read once).
fn grasp(class: &str) -> &'static Grasp {
    static GRASPS: OnceLock<Vec<Grasp>> = OnceLock::new();
    GRASPS
        .get_or_init(|| {
            ["book", "lotion"]
                .into_iter()
                .map(|c| common::grasp(c, 2))
                .collect()
        })
        .iter()
        .find(|g| g.class == class)
        .unwrap()
}

thread_local! {
    /// A classifier taught one grasp each of two classes (built once per test thread).
    static TAUGHT: StorkTc = {
        let cfg = config();
        let mut p = Pipeline::new(cfg.pipeline(), StorkTc::new(cfg.expert().clone(), cfg.decision()));
        let mut out = Vec::new();
        for (k, class) in ["book", "lotion"].into_iter().enumerate() {
            let t0 = 100.0 * (k + 1) as f64;
            send_grasp(&mut p, class, t0, &mut out);
            let pending = p.prepare_label(0, class).unwrap();
            p.commit_label(pending).unwrap();
        }
        p.classifier().clone()
    };
}

/// Sends a grasp of `class` (trial 2) from `t0`: START, a joint state and a tactile message per
/// slice, END; returns how many of its slices were classified.
fn send_grasp(p: &mut Pipeline, class: &str, t0: f64, out: &mut Vec<Output>) -> usize {
    let g = grasp(class);
    out.clear();
    p.on_grasp_event(&event(t0, GraspEvent::START, 0), out)
        .unwrap();
    for (k, s) in g.slices.iter().enumerate() {
        let t = t0 + 0.1 * (k + 1) as f64;
        let _ = p.on_joint_state(&joint_state(t - 0.005, &s.encoders), out);
        let _ = p.on_tactile(&tactile(t, &s.taxels), out);
    }
    let end = t0 + 0.1 * (g.slices.len() + 1) as f64;
    p.on_grasp_event(&event(end, GraspEvent::END, 0), out)
        .unwrap();
    out.iter()
        .filter(|o| matches!(o, Output::Posterior(_)))
        .count()
}

/// `n` idle joint and tactile pairs from `t0` (no grasp), as sensors stream between grasps.
fn idle(p: &mut Pipeline, t0: f64, n: u32, out: &mut Vec<Output>) {
    let s = &grasp("book").slices[0];
    for k in 0..n {
        let t = t0 + 0.1 * k as f64;
        let _ = p.on_joint_state(&joint_state(t - 0.005, &s.encoders), out);
        let _ = p.on_tactile(&tactile(t, &s.taxels), out);
    }
}

fn pipeline() -> Pipeline {
    Pipeline::new(config().pipeline(), TAUGHT.with(StorkTc::clone))
}

#[test]
fn a_far_future_stamp_is_refused_and_changes_nothing() {
    let mut p = pipeline();
    let mut out = Vec::new();
    let s = &grasp("book").slices[0];
    p.set_clock(Some(1_000.0));
    let e = p
        .on_tactile(&tactile(1_000.0 + 86_400.0, &s.taxels), &mut out)
        .unwrap_err();
    assert!(matches!(e, InputError::FutureStamp { .. }), "{e}");
    assert!(e.to_string().contains("node.future_stamp_tolerance"), "{e}");
    assert!(p
        .on_joint_state(&joint_state(1_200.0, &s.encoders), &mut out)
        .is_err());
    let c = p.counters();
    assert_eq!(c.rejected.get(RejectReason::FutureStamp), 2);
    assert_eq!((c.tactile, c.joint_states), (0, 0), "nothing was taken");
    let steps = grasp("book").slices.len();
    assert_eq!(send_grasp(&mut p, "book", 990.0, &mut out), steps);
    // Without a clock (a replay), the same stamp is taken, and the stream that follows, behind
    // it, moves to its own time base after K messages.
    let mut p = pipeline();
    p.on_tactile(&tactile(1e9, &s.taxels), &mut out).unwrap();
    out.clear();
    idle(&mut p, 50.0, K, &mut out);
    assert_eq!(
        p.counters().rejected.get(RejectReason::BackwardsStamp),
        K as u64 - 1
    );
    assert_eq!(p.counters().reanchored_tactile_states, 1);
    assert!(out.iter().any(
        |o| matches!(o, Output::Reanchored { topic: "tactile_states", from, ended: None, .. } if *from == 1e9)
    ));
    assert_eq!(send_grasp(&mut p, "book", 60.0, &mut out), steps);
}

#[test]
fn nanoseconds_of_a_second_or_more_are_refused() {
    let mut p = pipeline();
    let mut out = Vec::new();
    let s = &grasp("book").slices[0];
    let mut m = tactile(5.0, &s.taxels);
    m.header.stamp = Time {
        sec: 5,
        nanosec: 1_500_000_000,
    };
    let e = p.on_tactile(&m, &mut out).unwrap_err();
    assert!(e.to_string().contains("nanosec 1500000000"), "{e}");
    let mut ev = event(5.0, GraspEvent::START, 0);
    ev.header.stamp.sec = -3;
    assert!(p.on_grasp_event(&ev, &mut out).is_err());
    assert_eq!(p.counters().rejected.get(RejectReason::MalformedStamp), 2);
    assert_eq!(p.active_grasp(), None);
    let steps = grasp("lotion").slices.len();
    let n = send_grasp(&mut p, "lotion", 4.0, &mut out);
    let refused: Vec<String> = out
        .iter()
        .filter_map(|o| match o {
            Output::Refused(e) => Some(e.to_string()),
            _ => None,
        })
        .collect();
    assert_eq!(n, steps, "{refused:?} {:?}", p.counters());
}

#[test]
fn a_grasp_across_a_backward_jump_ends_with_what_it_has() {
    let mut p = pipeline();
    let mut out = Vec::new();
    let g = grasp("book");
    p.on_grasp_event(&event(200_000.0, GraspEvent::START, 0), &mut out)
        .unwrap();
    for (k, s) in g.slices.iter().take(5).enumerate() {
        let t = 200_000.1 + 0.1 * k as f64;
        p.on_joint_state(&joint_state(t - 0.005, &s.encoders), &mut out)
            .unwrap();
        p.on_tactile(&tactile(t, &s.taxels), &mut out).unwrap();
    }
    let id = p.active_grasp().unwrap();
    out.clear();
    // The clock steps back by a day.
    idle(&mut p, 200_000.0 - 86_400.0, K, &mut out);
    assert_eq!(p.active_grasp(), None, "the grasp ended at the jump");
    let d = out
        .iter()
        .find_map(|o| match o {
            Output::Decision(d) => Some(d),
            _ => None,
        })
        .expect("decided from what it had");
    assert_eq!((d.grasp_id, d.steps), (id, 5));
    assert!(out
        .iter()
        .any(|o| matches!(o, Output::Reanchored { ended: Some(g), .. } if *g == id)));
    let c = p.counters();
    assert_eq!(c.grasps_ended_by_jump, 1);
    assert_eq!(
        (c.reanchored_joint_states, c.reanchored_tactile_states),
        (1, 1)
    );
    // It can be labelled, and the next grasp, on the new time base, is classified step for step.
    p.commit_label(p.prepare_label(id, "book").unwrap())
        .unwrap();
    assert_eq!(
        send_grasp(&mut p, "lotion", 200_000.0 - 86_000.0, &mut out),
        grasp("lotion").slices.len()
    );
}

#[test]
fn a_stray_old_message_is_refused_without_moving_the_topic() {
    let mut p = pipeline();
    let mut out = Vec::new();
    let s = &grasp("book").slices[0];
    idle(&mut p, 10.0, 5, &mut out);
    let e = p
        .on_tactile(&tactile(3.0, &s.taxels), &mut out)
        .unwrap_err();
    assert!(e.to_string().contains("2 more in order"), "{e}");
    idle(&mut p, 11.0, 1, &mut out);
    assert_eq!(p.counters().reanchored_tactile_states, 0);
    assert_eq!(p.counters().rejected.get(RejectReason::BackwardsStamp), 1);
}

/// A stamp a driver may send on a bad day.
#[derive(Clone, Debug)]
enum Stamp {
    /// Seconds, as a float.
    At(f64),
    /// Raw fields, possibly malformed.
    Raw(i32, u32),
}

fn stamp() -> impl Strategy<Value = Stamp> {
    prop_oneof![
        4 => (0.0f64..2e5).prop_map(Stamp::At),
        1 => (1e8f64..2e9).prop_map(Stamp::At),
        1 => (any::<i32>(), any::<u32>()).prop_map(|(s, n)| Stamp::Raw(s, n)),
    ]
}

/// One message of the prefix: which topic (0 joint, 1 tactile, 2 START, 3 END) and its stamp.
fn prefix() -> impl Strategy<Value = Vec<(u8, Stamp, bool)>> {
    prop::collection::vec((0u8..4, stamp(), any::<bool>()), 0..60)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Whatever stamps came before, every refusal is counted, and after END, K idle messages
    /// and a START, a grasp is classified step for step.
    #[test]
    fn no_sequence_of_stamps_makes_the_pipeline_deaf(
        steps in prefix(),
        base in 0.0f64..3e5,
        with_clock in any::<bool>(),
    ) {
        let mut p = pipeline();
        let mut out = Vec::new();
        let s = grasp("book").slices[0].clone();
        let end_of_grasp = base + 0.1 * (K as f64 + 40.0);
        if with_clock {
            p.set_clock(Some(end_of_grasp));
        }
        let mut refused = 0u64;
        for (kind, st, repeat) in &steps {
            let mut h = header(0.0);
            h.stamp = match *st {
                Stamp::At(t) => Time::from_secs_f64(t),
                Stamp::Raw(sec, nanosec) => Time { sec, nanosec },
            };
            for _ in 0..1 + usize::from(*repeat) {
                let r = match kind {
                    0 => {
                        let mut m = joint_state(0.0, &s.encoders);
                        m.header = h.clone();
                        p.on_joint_state(&m, &mut out)
                    }
                    1 => {
                        let mut m = tactile(0.0, &s.taxels);
                        m.header = h.clone();
                        p.on_tactile(&m, &mut out)
                    }
                    k => {
                        let mut m = event(0.0, if *k == 2 { GraspEvent::START } else { GraspEvent::END }, 0);
                        m.header = h.clone();
                        p.on_grasp_event(&m, &mut out)
                    }
                };
                refused += u64::from(r.is_err());
            }
        }
        refused += out.iter().filter(|o| matches!(o, Output::Refused(_))).count() as u64;
        prop_assert_eq!(p.counters().rejected_total(), refused, "every refusal is counted");
        // END whatever is in progress, stream K idle messages, then a grasp.
        let _ = p.on_grasp_event(&event(base, GraspEvent::END, 0), &mut out);
        idle(&mut p, base, K, &mut out);
        let n = send_grasp(&mut p, "book", base + 0.1 * K as f64, &mut out);
        prop_assert_eq!(n, grasp("book").slices.len());
    }
}
