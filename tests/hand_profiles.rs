//! A hand other than the iCub: the three-finger profile of `config/three_finger.yaml`, its data
//! derived from the iCub recordings, through `stork evaluate`, `stork dataset-to-bag` and
//! `stork replay`; messages of a bigger hand taken (what the profile does not name ignored),
//! those of a smaller one refused with the profile's expectation.

use std::path::PathBuf;
use std::process::{Command, Output};
use stork::bag::{read_bag, BagMessage};

fn stork() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stork"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn path(rel: &str) -> String {
    root().join(rel).to_str().unwrap().to_string()
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("stork-hand-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// The stderr of a command that must fail.
fn fails(o: Output) -> String {
    assert!(
        !o.status.success(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    String::from_utf8_lossy(&o.stderr).to_string()
}

fn ok(o: Output) -> String {
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

const DATASET: &str = "data/icub_grasp_dataset/iCubGraspDataset";
const THREE: &str = "config/three_finger.yaml";

/// A bag of 5 classes x 4 trials written for `config`.
fn bag(name: &str, config: &str) -> PathBuf {
    let out = tmp(name);
    ok(stork()
        .args(["dataset-to-bag", "--dataset", &path(DATASET)])
        .args(["--out", out.to_str().unwrap(), "--max-trial", "4"])
        .args(["--classes", "book,lotion,none,blue_bear,empty_coke"])
        .args(["--config", &path(config)])
        .output()
        .unwrap());
    out
}

fn accuracy(replay_output: &str) -> f64 {
    replay_output
        .lines()
        .find(|l| l.starts_with("accuracy (grasps of known classes)"))
        .and_then(|l| l.split_whitespace().last())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no accuracy in\n{replay_output}"))
}

#[test]
fn a_three_finger_bag_has_its_joints_and_patches_and_replays() {
    let bag = bag("three.mcap", THREE);
    let messages = read_bag(&std::fs::read(&bag).unwrap()).unwrap();
    let joints = ["r_thumb_proximal", "r_thumb_distal", "r_index_proximal"];
    let (mut seen_joints, mut seen_tactile) = (0, 0);
    for m in &messages {
        match &m.message {
            BagMessage::Joint(j) => {
                assert_eq!(j.name.len(), 6);
                assert_eq!(&j.name[..3], joints);
                seen_joints += 1;
            }
            BagMessage::Tactile(t) => {
                let names: Vec<&str> = t.sensors.iter().map(|s| s.name.as_str()).collect();
                assert_eq!(names, ["thumb", "index", "middle"]);
                assert!(t.sensors.iter().all(|s| s.values.len() == 12));
                seen_tactile += 1;
            }
            _ => {}
        }
    }
    assert!(seen_joints > 100 && seen_tactile == seen_joints);
    let out = ok(stork()
        .args(["replay", bag.to_str().unwrap(), "--config", &path(THREE)])
        .output()
        .unwrap());
    assert_eq!(out.lines().filter(|l| l.starts_with("grasp ")).count(), 20);
    assert_eq!(out.matches("[new class]").count(), 5, "{out}");
    assert!(accuracy(&out) >= 0.8, "{out}");
    let refused = out
        .lines()
        .find(|l| l.starts_with("sensor messages refused (skipped)"))
        .and_then(|l| l.split_whitespace().last());
    assert_eq!(refused, Some("0"), "{out}");
}

#[test]
fn a_bag_of_a_bigger_hand_replays_and_one_of_a_smaller_hand_is_refused() {
    // The iCub's joints and fingertips include the three-finger hand's: the others are ignored.
    let icub = bag("icub.mcap", "config/stork.yaml");
    let out = ok(stork()
        .args(["replay", icub.to_str().unwrap(), "--config", &path(THREE)])
        .output()
        .unwrap());
    assert_eq!(out.lines().filter(|l| l.starts_with("grasp ")).count(), 20);
    let refused = out
        .lines()
        .find(|l| l.starts_with("sensor messages refused (skipped)"))
        .and_then(|l| l.split_whitespace().last());
    assert_eq!(refused, Some("0"), "{out}");
    let three = bag("three_for_icub.mcap", THREE);
    let err = fails(
        stork()
            .args(["replay", three.to_str().unwrap()])
            .output()
            .unwrap(),
    );
    assert!(
        err.contains("joint state has no joint \"r_hand_finger\": hand profile icub_right_hand"),
        "{err}"
    );
}

#[test]
fn evaluate_runs_the_three_finger_hand_on_icub_data() {
    let json = tmp("three.json");
    ok(stork()
        .args([
            "evaluate",
            "--dataset",
            &path(DATASET),
            "--config",
            &path(THREE),
        ])
        .args(["--repeats", "2", "--max-trial", "6"])
        .args(["--json", json.to_str().unwrap()])
        .output()
        .unwrap());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    // The profile of --config made the observations: 6 joints and 3 patches of 5 moments.
    assert_eq!(v["hand"], "three_finger", "{v}");
    assert_eq!(v["observation_size"], 6 + 3 * 5, "{v}");
    let acc = v["accuracy_all"]["mean"].as_f64().unwrap();
    assert!(acc > 0.8 && acc <= 1.0, "accuracy {acc}");
}

#[test]
fn a_profile_that_is_not_made_of_icub_parts_cannot_use_the_icub_data() {
    let cfg = tmp("allegro.yaml");
    std::fs::write(
        &cfg,
        "hand: {name: allegro, joints: [joint_0, joint_1], patches: [tip_0], taxels: [16]}\n",
    )
    .unwrap();
    let err = fails(
        stork()
            .args(["evaluate", "--dataset", &path(DATASET)])
            .args(["--config", cfg.to_str().unwrap(), "--repeats", "1"])
            .output()
            .unwrap(),
    );
    assert!(
        err.contains(
            "hand profile allegro cannot be derived from the iCub recordings: joint \"joint_0\""
        ),
        "{err}"
    );
}
