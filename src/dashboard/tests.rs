//! The feed's bookkeeping: what a page sees after posteriors, decisions and labels.

use super::*;
use crate::interface::msg::{ChannelFloat32, ClassPosterior, GraspDecision, LabelRequest};
use crate::tactile::{HandProfile, TaxelConvention};

fn feed() -> (Feed, Watchers) {
    let classes = ListClassesResponse {
        success: true,
        classes: vec!["cup".into(), "book".into()],
        grasps_learned: vec![2, 3],
        basis_vectors: vec![40, 50],
        ..Default::default()
    };
    Feed::new(
        "replay",
        &HandProfile::icub(TaxelConvention::DATASET),
        16,
        0.99,
        "/models".into(),
        &classes,
    )
}

fn posterior(grasp_id: u64, step: u32, p_cup: f64) -> Output {
    posterior_with_new(grasp_id, step, p_cup, 0.0)
}

/// A posterior with `p_new` on an object not yet taught and the rest split `p_cup` : 1 - `p_cup`.
fn posterior_with_new(grasp_id: u64, step: u32, p_cup: f64, p_new: f64) -> Output {
    let (cup, book) = (p_cup * (1.0 - p_new), (1.0 - p_cup) * (1.0 - p_new));
    Output::Posterior(ClassPosterior {
        grasp_id,
        step,
        classes: vec!["cup".into(), "book".into()],
        probabilities: vec![cup, book],
        new_probability: p_new,
        best_class: if p_cup >= 0.5 { "cup" } else { "book" }.into(),
        confidence: cup.max(book),
        ..Default::default()
    })
}

fn decision(grasp_id: u64, label: &str, confidence: f64, early: bool, passed: bool) -> Output {
    Output::Decision(GraspDecision {
        grasp_id,
        label: label.into(),
        confidence,
        passed,
        early,
        steps: 7,
        ..Default::default()
    })
}

fn label_request(grasp_id: u64, novel: bool) -> Output {
    Output::LabelRequest(LabelRequest {
        grasp_id,
        novel,
        passed: true,
        reason: if novel {
            LabelRequest::NEW_OBJECT
        } else {
            LabelRequest::BELOW_THRESHOLD
        }
        .into(),
        ..Default::default()
    })
}

/// The time the tests teach at (seconds since the epoch).
const T: f64 = 1_800_000_000.25;

fn learned(grasp: u64, label: &str, created: bool) -> Result<Learned, LabelRefused> {
    Ok(Learned {
        grasp,
        label: label.into(),
        steps: 7,
        basis_vectors: 10,
        created,
        num_classes: 2,
    })
}

#[test]
fn posteriors_and_decisions_reach_the_page_and_labels_score_them() {
    let (f, w) = feed();
    assert_eq!(w.board.borrow().classes.len(), 2);
    f.outputs(&[posterior(4, 1, 0.6), posterior(4, 2, 0.995)]);
    f.outputs(&[decision(4, "cup", 0.995, true, false)]);
    let live = w.live.borrow().clone();
    assert_eq!((live.grasp_id, live.step, live.active), (Some(4), 2, true));
    assert_eq!(live.probabilities, vec![0.995, 1.0 - 0.995]);
    assert_eq!(live.early.as_ref().map(|e| e.label.as_str()), Some("cup"));
    f.outputs(&[decision(4, "cup", 0.999, false, false)]);
    let (live, board) = f.snapshot();
    assert!(!live.active);
    let e = &board.log[0];
    assert_eq!(
        (e.grasp_id, e.label.as_str(), e.needs_label),
        (4, "cup", false)
    );
    assert_eq!(e.early.as_ref().map(|e| e.steps), Some(7));
    // A passed grasp's label request makes it need a label; a wrong label is scored wrong.
    f.outputs(&[
        posterior(5, 1, 0.4),
        decision(5, "book", 0.6, false, true),
        label_request(5, false),
    ]);
    let board = w.board.borrow().clone();
    assert_eq!(
        board.log.iter().map(|e| e.grasp_id).collect::<Vec<_>>(),
        [5, 4]
    );
    assert!(board.log[0].needs_label && board.log[0].early.is_none());
    let after = ListClassesResponse {
        classes: vec!["cup".into(), "book".into()],
        grasps_learned: vec![3, 3],
        basis_vectors: vec![45, 50],
        ..Default::default()
    };
    f.labelled(&learned(5, "cup", false), &after, T);
    f.labelled(&learned(4, "cup", false), &after, T);
    let board = w.board.borrow().clone();
    assert_eq!(board.log[0].correct, Some(false));
    assert!(!board.log[0].needs_label);
    assert_eq!(board.log[1].correct, Some(true));
    let scored: Vec<(u64, bool)> = board
        .accuracy
        .iter()
        .map(|s| (s.grasp_id, s.correct))
        .collect();
    assert_eq!(scored, [(5, false), (4, true)]);
    assert_eq!(board.classes[0].grasps_learned, 3);
    assert!(board.classes[0].updated.is_some() && board.classes[1].updated.is_none());
}

#[test]
fn a_label_that_creates_a_class_is_not_scored_and_a_refused_one_changes_nothing() {
    let (f, w) = feed();
    f.outputs(&[posterior(1, 1, 0.5), decision(1, "cup", 0.5, false, true)]);
    let before = w.board.borrow().clone();
    let refused: Result<Learned, LabelRefused> = Err(LabelRefused::Label(
        crate::pipeline::LabelError::NoFinishedGrasp,
    ));
    f.labelled(&refused, &ListClassesResponse::default(), T);
    assert_eq!(*w.board.borrow(), before);
    let after = ListClassesResponse {
        classes: vec!["cup".into(), "book".into(), "mug".into()],
        grasps_learned: vec![2, 3, 1],
        basis_vectors: vec![40, 50, 6],
        ..Default::default()
    };
    f.labelled(&learned(1, "mug", true), &after, T);
    let board = w.board.borrow().clone();
    let mug = board.classes.iter().find(|c| c.name == "mug").unwrap();
    assert_eq!(mug.updated, Some(T));
    assert_eq!(board.log[0].truth.as_deref(), Some("mug"));
    assert!(board.log[0].created && board.log[0].correct.is_none());
    assert!(board.accuracy.is_empty());
    assert_eq!(board.classes.len(), 3);
}

#[test]
fn the_log_keeps_the_newest_decisions_and_a_replay_waits_for_its_label() {
    let (f, w) = feed();
    for g in 1..=(LOG_KEPT as u64 + 5) {
        f.outputs(&[decision(g, "cup", 0.999, false, false)]);
    }
    let board = w.board.borrow().clone();
    assert_eq!(board.log.len(), LOG_KEPT);
    assert_eq!(
        board.log.front().map(|e| e.grasp_id),
        Some(LOG_KEPT as u64 + 5)
    );
    f.recorded(LOG_KEPT as u64 + 5, "book");
    f.waiting_for_label(Some(LOG_KEPT as u64 + 5));
    let board = w.board.borrow().clone();
    assert_eq!(board.log[0].recorded.as_deref(), Some("book"));
    assert_eq!(board.waiting_for_label, Some(LOG_KEPT as u64 + 5));
    f.labelled(
        &learned(LOG_KEPT as u64 + 5, "book", false),
        &ListClassesResponse::default(),
        T,
    );
    assert_eq!(w.board.borrow().waiting_for_label, None);
    assert!(!w.board.borrow().finished);
    f.finished();
    assert!(w.board.borrow().finished);
}

#[test]
fn the_checked_sensor_values_are_mirrored_in_place() {
    use crate::classifier::StorkTc;
    use crate::config::Config;
    use crate::interface::msg::{Header, JointState, TactileState, Time};
    use crate::pipeline::{Input, Pipeline};
    use crate::tactile::{ICUB_FINGERS, ICUB_JOINTS};
    let (f, w) = feed();
    let cfg = Config::from_yaml("").unwrap();
    let tc = StorkTc::new(cfg.expert().clone(), cfg.decision());
    let mut p = Pipeline::new(cfg.pipeline(), tc);
    let header = |t: f64| Header {
        stamp: Time::from_secs_f64(t),
        frame_id: String::new(),
    };
    let tactile = |t: f64, raw: f32, extra: Option<&str>| TactileState {
        header: header(t),
        sensors: ICUB_FINGERS
            .iter()
            .copied()
            .chain(extra)
            .map(|n| ChannelFloat32 {
                name: n.to_string(),
                values: vec![raw; 12],
            })
            .collect(),
    };
    // Joints by name, in any order, extras ignored: the view shows the profile's, in order.
    let mut names: Vec<String> = ICUB_JOINTS.iter().rev().map(|n| n.to_string()).collect();
    names.push("wrist".into());
    let joints = JointState {
        header: header(1.0),
        position: (0..names.len()).rev().map(|k| k as f64).collect(),
        name: names,
        ..Default::default()
    };
    let mut out = Vec::new();
    p.take(Input::JointState(&joints), &mut out).unwrap();
    // Patches the profile does not name are ignored too.
    p.take(
        Input::Tactile(&tactile(1.01, 252.0, Some("palm"))),
        &mut out,
    )
    .unwrap();
    f.sensors(p.sensors());
    // A refused message (a patch the profile names is missing) changes nothing on the page.
    let mut missing = tactile(1.02, 0.0, None);
    missing.sensors.pop();
    assert!(p.take(Input::Tactile(&missing), &mut out).is_err());
    f.sensors(p.sensors());
    let live = w.live.borrow().clone();
    assert_eq!(live.sensor_messages, 2);
    assert_eq!(live.patches.len(), 5);
    // Pressures under the profile's convention (255 - raw here).
    assert_eq!(live.patches[0].name, "thumb");
    assert_eq!(live.patches[4].values, vec![3.0; 12]);
    assert_eq!(
        live.joints
            .iter()
            .map(|j| (j.name.as_str(), j.position))
            .collect::<Vec<_>>(),
        ICUB_JOINTS
            .iter()
            .enumerate()
            .map(|(k, n)| (*n, (k + 1) as f64))
            .collect::<Vec<_>>()
    );
    f.threshold(0.9);
    assert_eq!(
        (w.live.borrow().threshold, w.board.borrow().threshold),
        (0.9, 0.9)
    );
}

#[test]
fn the_new_object_bar_follows_the_posterior_and_needs_label_follows_the_label_request() {
    let (f, w) = feed();
    f.outputs(&[posterior_with_new(3, 1, 0.5, 0.2)]);
    assert_eq!(w.live.borrow().new_probability, 0.2);
    f.outputs(&[posterior_with_new(3, 2, 0.5, 0.7)]);
    let live = w.live.borrow().clone();
    assert_eq!((live.step, live.new_probability), (2, 0.7));
    assert!((live.probabilities.iter().sum::<f64>() + live.new_probability - 1.0).abs() < 1e-12);
    // The posterior of the next grasp replaces it.
    f.outputs(&[posterior_with_new(4, 1, 0.9, 0.0)]);
    assert_eq!(w.live.borrow().new_probability, 0.0);

    // A passed decision alone does not ask for a label: its label request does.
    let novel = Output::Decision(GraspDecision {
        grasp_id: 4,
        label: "cup".into(),
        confidence: 0.3,
        passed: true,
        novel: true,
        new_probability: 0.7,
        steps: 5,
        ..Default::default()
    });
    f.outputs(&[novel]);
    let e = w.board.borrow().log[0].clone();
    assert_eq!((e.grasp_id, e.new_probability), (4, 0.7));
    assert!(
        e.novel && !e.needs_label && e.label_request.is_none(),
        "{e:?}"
    );
    f.outputs(&[label_request(4, true)]);
    let e = w.board.borrow().log[0].clone();
    assert!(e.needs_label, "{e:?}");
    assert_eq!(e.label_request.as_deref(), Some(LabelRequest::NEW_OBJECT));
    // A request for a grasp not in the log changes nothing.
    let before = w.board.borrow().clone();
    f.outputs(&[label_request(99, false)]);
    assert_eq!(*w.board.borrow(), before);
    // Taught, it no longer needs one; the request's reason stays.
    f.labelled(&learned(4, "mug", true), &ListClassesResponse::default(), T);
    let e = w.board.borrow().log[0].clone();
    assert!(!e.needs_label && e.label_request.is_some(), "{e:?}");
    // Beyond the grasps the node keeps (16 here), a request cannot make a grasp need a label.
    f.outputs(&[decision(6, "cup", 0.6, false, true)]);
    for g in 10..(10 + 16) {
        f.outputs(&[decision(g, "cup", 0.999, false, false)]);
    }
    f.outputs(&[label_request(6, false)]);
    let e = w
        .board
        .borrow()
        .log
        .iter()
        .find(|e| e.grasp_id == 6)
        .cloned();
    let e = e.expect("grasp 6 is in the log");
    assert!(!e.labellable && !e.needs_label, "{e:?}");
}

#[test]
fn each_patch_is_scaled_by_its_range_or_the_highest_pressure_seen() {
    use crate::tactile::Patch;
    let c = TaxelConvention::Compensated;
    let hand = HandProfile::new(
        "pads",
        vec![],
        vec![
            Patch::new("left", 3, c),
            Patch {
                pressure_range: Some((5.0, 40.0)),
                ..Patch::new("right", 2, c)
            },
        ],
    )
    .unwrap();
    let (f, w) = Feed::new(
        "node",
        &hand,
        16,
        0.99,
        String::new(),
        &ListClassesResponse::default(),
    );
    let mut scales = Vec::new();
    let messages = [
        ([1.0, 13.0, 2.0], [7.0, 9.0]),
        ([0.0, 4.0, 38.0], [50.0, 0.0]),
        ([3.0, 1.0, 0.0], [1.0, 1.0]),
    ];
    for (k, (left, right)) in messages.into_iter().enumerate() {
        f.show(k as u64 + 1, &[], &[left.to_vec(), right.to_vec()]);
        let live = w.live.borrow().clone();
        scales.push((live.patches[0].scale, live.patches[1].scale));
    }
    // The left patch follows the lowest and highest pressures seen so far, the right keeps
    // its range.
    assert_eq!(
        scales,
        [
            ([1.0, 13.0], [5.0, 40.0]),
            ([0.0, 38.0], [5.0, 40.0]),
            ([0.0, 38.0], [5.0, 40.0])
        ]
    );
}

#[test]
fn taxel_positions_are_laid_out_as_seen_along_their_thinnest_axis() {
    use crate::tactile::ICUB_TAXEL_POSITIONS;
    let (_, w) = feed();
    let board = w.board.borrow().clone();
    assert_eq!(board.patches.len(), 5);
    let at = board.patches[1].positions.clone().expect("iCub positions");
    assert_eq!(board.patches[1].name, "index");
    assert_eq!(at, project(&ICUB_TAXEL_POSITIONS));
    // The iCub fingertip spreads least along y (out of the pad): seen along it, x across
    // (the tip, taxel 11, at the left end; the first row, taxels 0-2, at the right end) and z up.
    assert_eq!(at[11][0], 0.0);
    for (k, p) in at.iter().enumerate().take(3) {
        assert!((p[0] - 1.0).abs() < 1e-12, "{k}: {p:?}");
    }
    assert!(at[3][1] < at[1][1] && at[1][1] < at[4][1], "{at:?}");
    for (i, p) in at.iter().enumerate() {
        assert!(
            (0.0..=1.0).contains(&p[0]) && (0.0..=1.0).contains(&p[1]),
            "{p:?}"
        );
        for q in &at[..i] {
            assert!(
                (p[0] - q[0]).hypot(p[1] - q[1]) > 0.1,
                "{i}: {p:?} near {q:?}"
            );
        }
    }
    // A flat patch in its x-y plane is seen from above; coinciding points all sit at 0.
    assert_eq!(
        project(&[[0.0, 0.0, 1.0], [2.0, 0.0, 1.0], [0.0, 1.0, 1.0]]),
        [[0.0, 0.5], [1.0, 0.5], [0.0, 0.0]]
    );
    assert_eq!(project(&[[1.0, 1.0, 1.0]; 2]), [[0.0, 0.0]; 2]);
    // A profile without positions: a grid.
    let (f, _) = Feed::new(
        "node",
        &HandProfile::new(
            "pads",
            vec![],
            vec![crate::tactile::Patch::new("p", 4, TaxelConvention::DATASET)],
        )
        .unwrap(),
        16,
        0.99,
        String::new(),
        &ListClassesResponse::default(),
    );
    assert_eq!(f.snapshot().1.patches[0].positions, None);
}
