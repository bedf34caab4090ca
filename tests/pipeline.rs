//! The node's logic without ROS: grasps of the real dataset sent as messages come out as one
//! posterior per step and a decision equal to the classifier's own; every bad input is refused
//! with a named error and a counter, and the pipeline keeps working.

mod common;

use common::messages::{event, joint_state, tactile};
use common::{grasp, pipeline, rejected, teach};
use stork::classifier::StorkTc;
use stork::config::Config;
use stork::dataset::Grasp;
use stork::interface::msg::*;
use stork::pipeline::{InputError, Output, Pipeline};

struct Run {
    posteriors: Vec<ClassPosterior>,
    decisions: Vec<GraspDecision>,
    label_requests: Vec<LabelRequest>,
}

/// Sends one grasp (START, joint + tactile per slice, END) from time `t0`.
fn send(p: &mut Pipeline, g: &Grasp, id: u64, t0: f64) -> Run {
    send_with_late_start(p, g, id, t0, 0)
}

#[test]
fn grasps_as_messages_classify_like_the_library() {
    let (cfg, mut p) = pipeline();
    let mut t = 0.0;
    let mut id = 1;
    for (class, trial) in [
        ("book", 1),
        ("lotion", 1),
        ("none", 1),
        ("book", 2),
        ("lotion", 2),
        ("none", 2),
    ] {
        let g = grasp(class, trial);
        send(&mut p, &g, id, t);
        teach(&mut p, class);
        t += 5.0;
        id += 1;
    }
    assert_eq!(p.list_classes().classes, ["book", "lotion", "none"]);
    assert_eq!(p.list_classes().grasps_learned, [2, 2, 2]);

    // The same experts driven directly by the library give the same last posterior.
    let probe = grasp("lotion", 7);
    let mut direct = p.classifier().clone();
    let mut fx = cfg.features().extractor();
    fx.start_grasp();
    direct.start_grasp().unwrap();
    for s in &probe.slices {
        direct.observe(&fx.observe(s).unwrap()).unwrap();
    }
    let expected = direct.class_posterior().to_vec();
    let run = send(&mut p, &probe, 0, t);
    assert_eq!(run.posteriors.len(), probe.slices.len());
    let last = run.posteriors.last().unwrap();
    assert_eq!(last.probabilities, expected);
    assert_eq!(last.new_probability, direct.new_probability());
    assert_eq!(last.novelty, direct.novelty().unwrap_or(0.0));
    assert_eq!(
        last.log_likelihoods,
        direct.filter().cumulative_log_likelihoods()[..3]
    );
    assert_eq!(last.classes, ["book", "lotion", "none"]);
    assert_eq!(last.step as usize, probe.slices.len());
    assert_eq!(last.grasp_id, id, "id 0 takes the next free id");
    assert_eq!(last.best_class, "lotion");
    let end = run.decisions.iter().find(|d| !d.early).unwrap();
    assert_eq!(
        (end.label.as_str(), end.steps as usize),
        ("lotion", probe.slices.len())
    );
    assert_eq!(end.new_probability, last.new_probability);
    assert!(run.posteriors.iter().all(|m| {
        let total = m.probabilities.iter().sum::<f64>() + m.new_probability;
        (total - 1.0).abs() < 1e-12 && m.log_likelihoods.len() == m.classes.len()
    }));
    // A label request follows an end decision exactly when it is passed or novel.
    assert_eq!(
        run.label_requests.len(),
        usize::from(end.passed || end.novel),
        "{end:?}"
    );
    let c = p.counters();
    assert_eq!((c.grasps, c.labels, c.rejected_total()), (7, 6, 0));
}

#[test]
fn automatic_boundaries_follow_contact_and_stillness() {
    let cfg = Config::from_yaml(
        "expert: {capacity: 80}\nnode: {auto_grasp: {enabled: true, contact_threshold: 10, \
         release_threshold: 5, still_time: 0.5, still_tolerance: 0.5}}",
    )
    .unwrap();
    let mut p = Pipeline::new(
        cfg.pipeline(),
        StorkTc::new(cfg.expert().clone(), cfg.decision()),
    );
    let g = grasp("book", 4);
    let untouched = vec![vec![252.0; 12]; 5]; // pressure 3: no contact
    let mut out = Vec::new();
    let mut t = 0.0;
    let mut step = |p: &mut Pipeline, enc: &[f64], taxels: &[Vec<f64>], out: &mut Vec<Output>| {
        t += 0.1;
        p.on_joint_state(&joint_state(t, enc), &mut Vec::new())
            .unwrap();
        p.on_tactile(&tactile(t, taxels), out).unwrap();
    };
    let rest = g.slices[0].encoders.clone();
    for _ in 0..3 {
        step(&mut p, &rest, &untouched, &mut out);
    }
    assert_eq!(p.active_grasp(), None);
    for s in &g.slices {
        step(&mut p, &s.encoders, &s.taxels, &mut out);
    }
    assert_eq!(p.active_grasp(), Some(1), "contact started grasp 1");
    step(&mut p, &rest, &untouched, &mut out);
    assert_eq!(p.active_grasp(), None, "release ended it");
    let decisions: Vec<&GraspDecision> = out
        .iter()
        .filter_map(|o| match o {
            Output::Decision(d) if !d.early => Some(d),
            _ => None,
        })
        .collect();
    assert_eq!(decisions.len(), 1);
    assert_eq!(decisions[0].steps as usize, g.slices.len());

    // Contact held with the hand still: the grasp ends after still_time and does not restart
    // until the contact is released.
    let held = g.slices[g.slices.len() - 1].clone();
    for _ in 0..12 {
        step(&mut p, &held.encoders, &held.taxels, &mut out);
    }
    assert_eq!(p.active_grasp(), None);
    assert_eq!(p.counters().grasps, 2);
    step(&mut p, &rest, &untouched, &mut out);
    step(&mut p, &held.encoders, &held.taxels, &mut out);
    assert_eq!(
        p.active_grasp(),
        Some(3),
        "a new contact after release starts grasp 3"
    );
}

/// Sends `g` with its first `overtaking` slices (joint state and tactile message) arriving
/// before the START they are stamped after, as unordered topics can deliver them.
fn send_with_late_start(p: &mut Pipeline, g: &Grasp, id: u64, t0: f64, overtaking: usize) -> Run {
    let mut out = Vec::new();
    let slice = |p: &mut Pipeline, k: usize, out: &mut Vec<Output>| {
        let t = t0 + 0.1 * (k + 1) as f64;
        p.on_joint_state(&joint_state(t - 0.01, &g.slices[k].encoders), out)
            .unwrap();
        p.on_tactile(&tactile(t, &g.slices[k].taxels), out).unwrap();
    };
    for k in 0..overtaking {
        slice(p, k, &mut out);
    }
    p.on_grasp_event(&event(t0, GraspEvent::START, id), &mut out)
        .unwrap();
    for k in overtaking..g.slices.len() {
        slice(p, k, &mut out);
    }
    let end = t0 + 0.1 * (g.slices.len() + 1) as f64;
    p.on_grasp_event(&event(end, GraspEvent::END, id), &mut out)
        .unwrap();
    let (posteriors, decisions, label_requests, refused) = split(out);
    assert!(refused.is_empty(), "{refused:?}");
    Run {
        posteriors,
        decisions,
        label_requests,
    }
}

/// Two pipelines taught the same: trial 1 of each class, grasp k + 1 from time 10 (k + 1) s.
fn twins(classes: &[&str]) -> (Pipeline, Pipeline) {
    let (_, mut a) = pipeline();
    let (_, mut b) = pipeline();
    for p in [&mut a, &mut b] {
        for (k, c) in classes.iter().enumerate() {
            send(p, &grasp(c, 1), k as u64 + 1, 10.0 * (k + 1) as f64);
            teach(p, c);
        }
    }
    (a, b)
}

#[test]
fn messages_that_overtake_their_start_are_adopted_by_it() {
    let (mut inorder, mut overtaken) = twins(&["book", "lotion"]);
    let g = grasp("lotion", 2);
    let a = send(&mut inorder, &g, 3, 30.0);
    let b = send_with_late_start(&mut overtaken, &g, 3, 30.0, 3);
    assert_eq!(a.posteriors.len(), g.slices.len());
    assert_eq!(a.posteriors, b.posteriors);
    assert_eq!(a.decisions, b.decisions);
    assert_eq!(overtaken.counters().adopted, 3);
    assert_eq!(overtaken.counters().outside_grasp, 0);
    assert_eq!(
        overtaken.counters().observations,
        inorder.counters().observations
    );

    // Only messages stamped at or after the START, and at most the last EARLY_KEPT of them.
    let g = grasp("book", 2);
    let before = overtaken.counters().clone();
    let mut out = Vec::new();
    overtaken
        .on_joint_state(&joint_state(39.9, &g.slices[0].encoders), &mut Vec::new())
        .unwrap();
    overtaken
        .on_tactile(&tactile(39.95, &g.slices[0].taxels), &mut out)
        .unwrap();
    overtaken
        .on_grasp_event(&event(40.0, GraspEvent::START, 4), &mut out)
        .unwrap();
    assert!(
        out.is_empty(),
        "a message stamped before START is not adopted"
    );
    overtaken
        .on_grasp_event(&event(41.0, GraspEvent::END, 4), &mut out)
        .unwrap();
    let c = overtaken.counters();
    assert_eq!(c.outside_grasp, before.outside_grasp + 1);
    assert_eq!(c.adopted, before.adopted);

    let n = stork::pipeline::EARLY_KEPT + 3;
    let run = send_with_late_start(&mut overtaken, &g, 5, 50.0, n);
    assert_eq!(run.posteriors.len(), g.slices.len() - 3);
    assert_eq!(run.posteriors[0].step, 1);
}

#[test]
fn patches_the_profile_does_not_name_are_ignored_and_counted() {
    let (mut plain, mut driver) = twins(&["book", "lotion"]);
    let g = grasp("lotion", 2);
    let a = send(&mut plain, &g, 3, 30.0);
    // The driver of a bigger hand publishes its palm and phalanges too, among the fingertips
    // the profile names, and one of them with as many taxels as a fingertip.
    let mut out = Vec::new();
    driver
        .on_grasp_event(&event(30.0, GraspEvent::START, 3), &mut out)
        .unwrap();
    for (k, sl) in g.slices.iter().enumerate() {
        let t = 30.0 + 0.1 * (k + 1) as f64;
        driver
            .on_joint_state(&joint_state(t - 0.01, &sl.encoders), &mut out)
            .unwrap();
        let mut m = tactile(t, &sl.taxels);
        let extra = |name: &str, n: usize| ChannelFloat32 {
            name: name.into(),
            values: vec![3.0; n],
        };
        m.sensors.insert(0, extra("palm", 48));
        m.sensors.insert(3, extra("index_proximal", 12));
        m.sensors.push(extra("index_proximal", 12));
        driver.on_tactile(&m, &mut out).unwrap();
    }
    let end = 30.0 + 0.1 * (g.slices.len() + 1) as f64;
    driver
        .on_grasp_event(&event(end, GraspEvent::END, 3), &mut out)
        .unwrap();
    let (posteriors, decisions, _, refused) = split(out);
    assert!(refused.is_empty(), "{refused:?}");
    assert_eq!(posteriors, a.posteriors, "the extra patches change nothing");
    assert_eq!(decisions, a.decisions);
    assert_eq!(driver.counters().ignored_patches, 3 * g.slices.len() as u64);
    assert_eq!(plain.counters().ignored_patches, 0);
    assert_eq!(driver.counters().rejected_total(), 0);

    // A patch the profile names is still needed.
    let mut m = tactile(end + 1.0, &g.slices[0].taxels);
    m.sensors[2].name = "palm".into();
    let e = driver.on_tactile(&m, &mut Vec::new()).unwrap_err();
    assert!(
        e.to_string()
            .contains("tactile state has no patch \"middle\": hand profile icub_right_hand has"),
        "{e}"
    );
    assert_eq!(
        driver.counters().ignored_patches,
        3 * g.slices.len() as u64,
        "a refused message's patches are not counted"
    );
}

#[test]
fn a_start_without_a_stamp_adopts_nothing() {
    let (_, mut p) = pipeline();
    let g = grasp("book", 1);
    // The slices are stamped from 0.1 s, after a START stamped 0 (unset): not adopted.
    let run = send_with_late_start(&mut p, &g, 1, 0.0, 2);
    assert_eq!(run.posteriors.len(), g.slices.len() - 2);
    assert_eq!(p.counters().adopted, 0);
    assert_eq!(p.counters().outside_grasp, 2);
}

/// A pipeline's outputs, split by kind.
type Split = (
    Vec<ClassPosterior>,
    Vec<GraspDecision>,
    Vec<LabelRequest>,
    Vec<InputError>,
);

/// Splits a pipeline's outputs.
fn split(out: Vec<Output>) -> Split {
    let (mut ps, mut ds, mut ls, mut rs) = (vec![], vec![], vec![], vec![]);
    for o in out {
        match o {
            Output::Posterior(m) => ps.push(m),
            Output::Decision(d) => ds.push(d),
            Output::LabelRequest(l) => ls.push(l),
            Output::Refused(e) => rs.push(e),
            Output::Reanchored { topic, .. } => panic!("{topic} re-anchored"),
        }
    }
    (ps, ds, ls, rs)
}

#[test]
fn tactile_messages_wait_for_a_joint_state_that_comes_after_them() {
    let (mut inorder, mut swapped) = twins(&["book"]);
    let g = grasp("lotion", 1);
    let a = send(&mut inorder, &g, 2, 20.0);
    // Every tactile message before its joint state; slice 3 never gets one.
    let mut out = Vec::new();
    swapped
        .on_grasp_event(&event(20.0, GraspEvent::START, 2), &mut out)
        .unwrap();
    for (k, sl) in g.slices.iter().enumerate() {
        let t = 20.0 + 0.1 * (k + 1) as f64;
        swapped
            .on_tactile(&tactile(t, &sl.taxels), &mut out)
            .unwrap();
        if k == 0 {
            assert!(out.is_empty(), "held until its joint state comes");
        }
        if k != 3 {
            swapped
                .on_joint_state(&joint_state(t - 0.01, &sl.encoders), &mut out)
                .unwrap();
        }
    }
    let end = 20.0 + 0.1 * (g.slices.len() + 1) as f64;
    swapped
        .on_grasp_event(&event(end, GraspEvent::END, 2), &mut out)
        .unwrap();
    let (ps, ds, _, rs) = split(out);
    assert_eq!(ps.len(), g.slices.len() - 1);
    assert!(
        matches!(rs.as_slice(), [InputError::Unpaired { stamp, .. }] if (stamp - 20.4).abs() < 1e-6),
        "{rs:?}"
    );
    assert_eq!(ds.len(), a.decisions.len());
    assert_eq!(rejected(&swapped, "unpaired"), 1);
    // The steps before the missing joint state are those of the in-order run.
    assert_eq!(ps[..3], a.posteriors[..3]);

    // A tactile message whose joint state never comes is settled at END.
    let mut out = Vec::new();
    swapped
        .on_grasp_event(&event(30.0, GraspEvent::START, 3), &mut out)
        .unwrap();
    swapped
        .on_tactile(&tactile(30.1, &g.slices[0].taxels), &mut out)
        .unwrap();
    swapped
        .on_grasp_event(&event(30.2, GraspEvent::END, 3), &mut out)
        .unwrap();
    let (ps, ds, _, rs) = split(out);
    assert!(ps.is_empty());
    assert_eq!(rs.len(), 1);
    assert_eq!(ds.len(), 1);
    assert_eq!(rejected(&swapped, "unpaired"), 2);
}

/// A gripper with no joints and two pads, one of 4 taxels and one of a single compensated
/// taxel: each tactile message is a step without any joint state.
#[test]
fn a_hand_without_joints_classifies_from_its_pads_alone() {
    let cfg = Config::from_yaml(
        "hand: {name: gripper, joints: [], patches: [left, right], taxels: [4, 1], \
         conventions: [inverted, compensated]}\nexpert: {capacity: 40, length_scales: [20]}",
    )
    .unwrap();
    assert_eq!(cfg.expert().input_dim(), 10);
    let mut p = Pipeline::new(
        cfg.pipeline(),
        StorkTc::new(cfg.expert().clone(), cfg.decision()),
    );
    let pads = |t: f64, left: f32, right: f32| TactileState {
        header: common::messages::header(t),
        sensors: vec![
            ChannelFloat32 {
                name: "left".into(),
                values: vec![255.0 - left, 254.0 - left, 253.0 - left, 252.0 - left],
            },
            ChannelFloat32 {
                name: "right".into(),
                values: vec![right],
            },
        ],
    };
    let mut t = 0.0;
    let mut grasp = |p: &mut Pipeline, id: u64, left: f32, right: f32| {
        let mut out = Vec::new();
        p.on_grasp_event(&event(t, GraspEvent::START, id), &mut out)
            .unwrap();
        for s in 0..8 {
            let k = s as f32;
            t += 0.1;
            p.on_tactile(&pads(t, left + 3.0 * k, right + k), &mut out)
                .unwrap();
        }
        t += 0.1;
        p.on_grasp_event(&event(t, GraspEvent::END, id), &mut out)
            .unwrap();
        t += 1.0;
        out
    };
    grasp(&mut p, 1, 10.0, 50.0);
    teach(&mut p, "soft");
    grasp(&mut p, 2, 80.0, 5.0);
    teach(&mut p, "hard");
    let out = grasp(&mut p, 3, 78.0, 6.0);
    let posteriors = out
        .iter()
        .filter(|o| matches!(o, Output::Posterior(_)))
        .count();
    assert_eq!(posteriors, 8);
    let decision = out
        .iter()
        .rev()
        .find_map(|o| match o {
            Output::Decision(d) if !d.early => Some(d),
            _ => None,
        })
        .unwrap();
    assert_eq!(decision.label, "hard");

    // A pad with another taxel count is refused with the profile's expectation.
    let mut out = Vec::new();
    p.on_grasp_event(&event(t, GraspEvent::START, 4), &mut out)
        .unwrap();
    let mut wrong = pads(t + 0.1, 1.0, 1.0);
    wrong.sensors[0].values.pop();
    let e = p.on_tactile(&wrong, &mut out).unwrap_err().to_string();
    assert_eq!(
        e,
        "patch \"left\" has 3 taxels, hand profile gripper expects 4"
    );
}
