//! The pipeline refuses every kind of bad input with a named error and a counter, and keeps
//! working: nothing half-applied, the next good grasp classified as before.

mod common;

use common::messages::{event, joint_state, tactile};
use common::{grasp, pipeline, rejected, teach};
use stork::interface::msg::*;
use stork::pipeline::{InputError, LabelError, Output};

#[test]
fn bad_input_is_refused_named_and_counted() {
    let (_, mut p) = pipeline();
    let g = grasp("book", 3);
    let s = &g.slices[0];
    let mut out = Vec::new();

    // Joint states.
    let mut js = joint_state(1.0, &s.encoders);
    js.name.retain(|n| n != "r_pinky");
    js.position.truncate(js.name.len());
    let e = p.on_joint_state(&js, &mut Vec::new()).unwrap_err();
    assert!(
        matches!(&e, InputError::MissingJoint { joint: j, .. } if j == "r_pinky"),
        "{e}"
    );
    let mut js = joint_state(1.0, &s.encoders);
    js.position[3] = f64::NAN;
    assert!(p
        .on_joint_state(&js, &mut Vec::new())
        .unwrap_err()
        .to_string()
        .contains("is NaN"));
    let mut js = joint_state(1.0, &s.encoders);
    js.position.pop();
    assert!(matches!(
        p.on_joint_state(&js, &mut Vec::new()),
        Err(InputError::JointLengths { .. })
    ));
    p.on_joint_state(&joint_state(2.0, &s.encoders), &mut Vec::new())
        .unwrap();
    let e = p
        .on_joint_state(&joint_state(1.5, &s.encoders), &mut Vec::new())
        .unwrap_err()
        .to_string();
    assert!(e.contains("earlier than the previous one"), "{e}");

    // Grasp events.
    let e = p
        .on_grasp_event(&event(2.0, GraspEvent::END, 4), &mut out)
        .unwrap_err();
    assert!(matches!(e, InputError::EndWithoutStart(4)), "{e}");
    assert!(matches!(
        p.on_grasp_event(&event(2.0, 7, 1), &mut out),
        Err(InputError::UnknownEvent(7))
    ));
    p.on_grasp_event(&event(2.0, GraspEvent::START, 10), &mut out)
        .unwrap();
    let e = p
        .on_grasp_event(&event(2.0, GraspEvent::START, 11), &mut out)
        .unwrap_err();
    assert!(
        matches!(
            e,
            InputError::NestedStart {
                current: 10,
                new: 11
            }
        ),
        "{e}"
    );

    // Tactile states.
    // A patch the profile does not name is ignored: standing in for one it names, that one
    // is missing.
    let mut ts = tactile(2.0, &s.taxels);
    ts.sensors[1].name = "pinkie".into();
    let e = p.on_tactile(&ts, &mut out).unwrap_err();
    assert!(
        matches!(&e, InputError::MissingFinger { patch: f, .. } if f == "index"),
        "{e}"
    );
    let mut ts = tactile(2.0, &s.taxels);
    ts.sensors[2].values.pop();
    assert!(p
        .on_tactile(&ts, &mut out)
        .unwrap_err()
        .to_string()
        .contains("has 11 taxels, hand profile icub_right_hand expects 12"));
    let mut ts = tactile(2.0, &s.taxels);
    ts.sensors[4].values[0] = f32::INFINITY;
    assert!(p
        .on_tactile(&ts, &mut out)
        .unwrap_err()
        .to_string()
        .contains("taxel 0 of patch \"little\""));
    let mut ts = tactile(2.0, &s.taxels);
    ts.sensors.pop();
    let e = p.on_tactile(&ts, &mut out).unwrap_err();
    assert!(
        matches!(&e, InputError::MissingFinger { patch: f, .. } if f == "little"),
        "{e}"
    );
    let mut ts = tactile(2.0, &s.taxels);
    ts.sensors[4].name = "thumb".into();
    let e = p.on_tactile(&ts, &mut out).unwrap_err();
    assert!(
        matches!(&e, InputError::DuplicateFinger(f) if f == "thumb"),
        "{e}"
    );
    assert!(out.is_empty(), "nothing published for refused input");
    // A joint state 1 s old is too old: the message waits for a newer one, and is refused
    // when one comes stamped beyond its tolerance.
    let mut held = tactile(3.0, &s.taxels);
    held.sensors.insert(
        0,
        ChannelFloat32 {
            name: "palm".into(),
            values: vec![1.0; 48],
        },
    );
    p.on_tactile(&held, &mut out).unwrap();
    assert!(out.is_empty(), "held while its joint state may come");

    // A label while the grasp is in progress, then for unknown or labelled grasps.
    for (k, sl) in g.slices.iter().enumerate() {
        let t = 4.0 + 0.1 * k as f64;
        p.on_joint_state(&joint_state(t, &sl.encoders), &mut out)
            .unwrap();
        if k == 0 {
            assert!(
                matches!(
                    out.as_slice(),
                    [Output::Refused(InputError::Unpaired { .. })]
                ),
                "{out:?}"
            );
        }
        p.on_tactile(&tactile(t, &sl.taxels), &mut out).unwrap();
    }
    // The last tactile message again: a repeat, not a new step.
    let last = 4.0 + 0.1 * (g.slices.len() - 1) as f64;
    let steps = p.counters().observations;
    assert!(matches!(
        p.on_tactile(&tactile(last, &s.taxels), &mut out),
        Err(InputError::DuplicateStamp { .. })
    ));
    assert_eq!(p.counters().observations, steps);
    assert!(matches!(
        p.prepare_label(0, "book"),
        Err(LabelError::NoFinishedGrasp)
    ));
    p.on_grasp_event(&event(9.0, GraspEvent::END, 10), &mut out)
        .unwrap();
    assert!(matches!(
        p.prepare_label(99, "book"),
        Err(LabelError::UnknownGrasp(99))
    ));
    assert!(p
        .prepare_label(10, "")
        .unwrap_err()
        .to_string()
        .contains("must not be empty"));
    assert!(p.prepare_label(10, &"x".repeat(1 << 20)).is_err());
    teach(&mut p, "book");
    let e = p.prepare_label(10, "lotion").unwrap_err().to_string();
    assert!(e.contains("already labelled \"book\""), "{e}");
    let e = p
        .on_grasp_event(&event(9.5, GraspEvent::START, 10), &mut out)
        .unwrap_err();
    assert!(matches!(e, InputError::ReusedId(10)), "{e}");
    p.on_grasp_event(&event(9.5, GraspEvent::START, 0), &mut out)
        .unwrap();
    assert_eq!(p.active_grasp(), Some(11));
    assert!(p
        .prepare_label(10, "x")
        .unwrap_err()
        .to_string()
        .contains("already labelled"));

    for (key, n) in [
        ("missing_joint", 1),
        ("non_finite", 2),
        ("joint_lengths", 1),
        ("backwards_stamp", 1),
        ("duplicate_stamp", 1),
        ("end_without_start", 1),
        ("unknown_event", 1),
        ("nested_start", 1),
        ("taxel_count", 1),
        ("missing_finger", 2),
        ("duplicate_finger", 1),
        ("unpaired", 1),
        ("reused_grasp_id", 1),
    ] {
        assert_eq!(rejected(&p, key), n, "{key}");
    }
    assert_eq!(
        p.counters().ignored_patches,
        1,
        "patches of refused messages are not counted, only the one of the message at 3 s"
    );
    assert_eq!(p.list_classes().classes, ["book"]);
}
