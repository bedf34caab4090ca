//! Tests of the node's diagnostics report: counters by reason, the hand, the level of each condition.

use super::*;

/// A value of a diagnostics report.
fn value(r: &diagnostics::Report, key: &str) -> Option<String> {
    r.message.status[0]
        .values
        .iter()
        .find(|v| v.key == key)
        .map(|v| v.value.clone())
}

#[test]
fn diagnostics_report_counters_by_reason() {
    let mut core = node();
    grasp(&mut core, 1, 0.0, 10.0);
    let mut out = Vec::new();
    let end = GraspEvent {
        header: header(30.0),
        event: GraspEvent::END,
        grasp_id: 7,
    };
    assert!(core.take(Input::GraspEvent(&end), &mut out).is_err());
    let mut d = diagnostics::Diagnostics::<u8>::new(5.0);
    let r = d.report(&core, 5.0, 0.0);
    let status = &r.message.status[0];
    let get = |k: &str| value(&r, k);
    assert_eq!(status.level, 1, "WARN after a refusal");
    assert_eq!(get("grasps").as_deref(), Some("1"));
    assert_eq!(get("observations").as_deref(), Some("6"));
    assert_eq!(get("rejected_end_without_start").as_deref(), Some("1"));
    assert_eq!(get("rejected_unpaired"), None, "only reasons that happened");
    assert_eq!(get("model_dir").as_deref(), Some("memory"));
    assert_eq!(r.message.header.stamp.sec, 5);
    assert_eq!(get("reanchored_tactile_states").as_deref(), Some("0"));
    assert_eq!(get("grasps_ended_by_jump").as_deref(), Some("0"));
    assert_eq!(get("ignored_patches").as_deref(), Some("0"));
    assert_eq!(get("store_write_failures").as_deref(), Some("0"));
    assert_eq!(
        get("experts_memory_mib").as_deref(),
        Some("0.0"),
        "no class yet"
    );
    let again = d.report(&core, 6.0, 1.0);
    assert_eq!(again.message.status[0].level, 0, "no new refusal");
    // Two samples missing from a publisher's numbers, one of which arrived unreadable: one lost.
    d.lost.tactile.observe(1, 1);
    d.lost.tactile.observe(1, 4);
    core.count_unreadable(crate::pipeline::RejectReason::MalformedTactile);
    let r = d.report(&core, 7.0, 2.0);
    let get = |k: &str| value(&r, k);
    assert_eq!(get("lost_tactile").as_deref(), Some("1"));
    assert_eq!(
        get("rejected_malformed_tactile_states").as_deref(),
        Some("1")
    );
    assert_eq!((r.newly_lost, r.lost), (1, 1));
    // One expert, whole (the store keeps nothing).
    core.label(1, "book").unwrap();
    let r = d.report(&core, 8.0, 3.0);
    let (p, t, o) = core.pipeline().classifier().registry().experts()[0].memory_bytes();
    let want = format!("{:.1}", (p + t + o) as f64 / (1024.0 * 1024.0));
    assert_eq!(value(&r, "experts_memory_mib"), Some(want));
    assert!(t > 0);
}

/// The status of a report: its level and message.
fn level(r: &diagnostics::Report) -> (u8, &str) {
    let s = &r.message.status[0];
    (s.level, s.message.as_str())
}

#[test]
fn diagnostics_name_the_hand_and_each_condition_sets_its_level() {
    use diagnostics::level::{ERROR, OK, WARN};
    let mut core = node();
    let mut d = diagnostics::Diagnostics::<u8>::new(5.0);
    let r = d.report(&core, 100.0, 4.9);
    assert_eq!(r.message.status[0].hardware_id, "icub_right_hand");
    assert_eq!(
        level(&r),
        (OK, "0 classes, 0 observations, 0 rejected"),
        "silent since the start, for less than the timeout"
    );
    let r = d.report(&core, 101.0, 5.0);
    assert_eq!(
        level(&r),
        (
            ERROR,
            "no sensor message for 5.0 s since the node started (node.sensor_timeout 5 s) \
             (0 classes, 0 observations, 0 rejected)"
        )
    );
    d.sensor_arrived(6.0);
    let r = d.report(&core, 102.0, 7.0);
    assert_eq!(level(&r).0, OK);
    assert_eq!(value(&r, "sensor_silence_s").as_deref(), Some("1.000"));
    let r = d.report(&core, 103.0, 11.5);
    assert_eq!(level(&r).0, ERROR);
    assert!(
        level(&r)
            .1
            .starts_with("no sensor message for 5.5 s (node.sensor_timeout 5 s)"),
        "{}",
        level(&r).1
    );
    d.sensor_arrived(12.0);
    assert_eq!(level(&d.report(&core, 104.0, 12.0)).0, OK);

    // Lost in transport since the previous report: WARN, once.
    d.lost.joints.observe(1, 1);
    d.lost.joints.observe(1, 3);
    let r = d.report(&core, 105.0, 12.5);
    assert_eq!(level(&r).0, WARN);
    assert!(
        level(&r)
            .1
            .starts_with("1 sensor messages lost in transport since the last report"),
        "{}",
        level(&r).1
    );
    assert_eq!(level(&d.report(&core, 106.0, 13.0)).0, OK);

    // Refused since the previous report: WARN, once.
    let end = GraspEvent {
        header: header(3.0),
        event: GraspEvent::END,
        grasp_id: 9,
    };
    assert!(core.take(Input::GraspEvent(&end), &mut Vec::new()).is_err());
    let r = d.report(&core, 107.0, 13.5);
    assert_eq!(
        level(&r),
        (
            WARN,
            "1 inputs refused since the last report (0 classes, 0 observations, 1 rejected)"
        )
    );
    assert_eq!(level(&d.report(&core, 108.0, 14.0)).0, OK);

    // A write to the model directory fails (a grasp's journal entry): ERROR until one succeeds.
    core.store().fail.set(true);
    grasp(&mut core, 1, 0.0, 10.0);
    d.sensor_arrived(14.5);
    let r = d.report(&core, 109.0, 15.0);
    assert_eq!(level(&r).0, ERROR);
    assert!(
        level(&r).1.starts_with(
            "the model directory cannot be written: cannot write /memory: no space left"
        ),
        "{}",
        level(&r).1
    );
    assert_eq!(value(&r, "store_write_failures").as_deref(), Some("1"));
    assert_eq!(
        level(&d.report(&core, 110.0, 15.5)).0,
        ERROR,
        "until a write succeeds"
    );
    // With silent sensors as well, both are named, the write first.
    let r = d.report(&core, 111.0, 30.0);
    let (l, m) = level(&r);
    assert_eq!(l, ERROR);
    assert!(
        m.starts_with("the model directory cannot be written")
            && m.contains("; no sensor message for 15.5 s"),
        "{m}"
    );
    core.store().fail.set(false);
    core.label(1, "book").unwrap();
    d.sensor_arrived(30.0);
    let r = d.report(&core, 112.0, 30.5);
    assert_eq!(level(&r).0, OK, "{}", level(&r).1);
    assert_eq!(value(&r, "store_write_failures").as_deref(), Some("1"));
}
