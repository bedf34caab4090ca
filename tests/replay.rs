//! Bags and native replay: the dataset converted to MCAP, read back by our reader and by the
//! `rosbags` Python package, and replayed through the node's pipeline.

use std::path::PathBuf;
use std::process::Command;

fn stork() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stork"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("stork-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Runs a command that must succeed; returns its stdout.
fn run_ok(cmd: &mut Command) -> String {
    let o = cmd.output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

fn make_bag(name: &str, extra: &[&str]) -> PathBuf {
    let out = tmp(name);
    let dataset = root().join("data/icub_grasp_dataset/iCubGraspDataset");
    run_ok(
        stork()
            .args(["dataset-to-bag", "--dataset", dataset.to_str().unwrap()])
            .args(["--out", out.to_str().unwrap()])
            .args(extra),
    );
    out
}

#[test]
fn replay_decides_every_grasp_and_teaches_the_labels() {
    let bag = make_bag(
        "five.mcap",
        &[
            "--max-trial",
            "4",
            "--classes",
            "book,lotion,none,blue_bear,empty_coke",
        ],
    );
    for order in ["as-recorded", "shuffled"] {
        let o = stork()
            .args([
                "replay",
                bag.to_str().unwrap(),
                "--order",
                order,
                "--seed",
                "5",
            ])
            .args([
                "--config",
                root().join("config/stork.yaml").to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{out}\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(
            out.lines().filter(|l| l.starts_with("grasp ")).count(),
            20,
            "{out}"
        );
        assert_eq!(out.matches("[new class]").count(), 5, "{out}");
        let acc: f64 = out
            .lines()
            .find(|l| l.starts_with("accuracy (grasps of known classes)"))
            .and_then(|l| l.split_whitespace().last())
            .and_then(|v| v.parse().ok())
            .unwrap();
        assert!(acc >= 0.9, "{order}: accuracy {acc}\n{out}");
    }
}

#[test]
fn broken_bags_are_named() {
    let bad = tmp("bad.mcap");
    std::fs::write(&bad, b"this is not an mcap file").unwrap();
    let o = stork()
        .args(["replay", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.mcap") && err.contains("MCAP"), "{err}");
    let o = stork()
        .args([
            "dataset-to-bag",
            "--dataset",
            root()
                .join("data/icub_grasp_dataset/iCubGraspDataset")
                .to_str()
                .unwrap(),
        ])
        .args([
            "--out",
            tmp("x.mcap").to_str().unwrap(),
            "--classes",
            "teapot",
        ])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("no class \"teapot\""));
}

#[test]
fn rosbags_opens_our_bags() {
    let bag = make_bag(
        "small.mcap",
        &["--max-trial", "2", "--classes", "book,lotion"],
    );
    let venv = std::env::var("STORK_ROS_VENV")
        .unwrap_or_else(|_| root().join(".venv-ros").display().to_string());
    let py = format!("{venv}/bin/python");
    assert!(
        std::path::Path::new(&py).exists(),
        "{py} is missing: run `bash launch_scripts/setup_ros_env.sh` (scripts/test.sh does)"
    );
    let script = r#"
import sys
from pathlib import Path
from rosbags.highlevel import AnyReader
with AnyReader([Path(sys.argv[1])]) as r:
    counts = {}
    for c, t, raw in r.messages():
        m = r.deserialize(raw, c.msgtype)
        counts[c.topic] = counts.get(c.topic, 0) + 1
        if c.topic == "/tactile_states":
            assert [s.name for s in m.sensors] == ["thumb", "index", "middle", "ring", "little"]
            assert all(len(s.values) == 12 for s in m.sensors)
        if c.topic == "/joint_states":
            assert len(m.name) == 9 and m.name[0] == "r_hand_finger" and len(m.position) == 9
    print(sorted(counts.items()))
"#;
    let out = run_ok(Command::new(&py).args(["-c", script, bag.to_str().unwrap()]));
    // book_1, book_2, lotion_1, lotion_2: 4 grasps, START + END each, one label each.
    assert!(
        out.contains("('/stork/grasp_event', 8)") && out.contains("('/stork/true_label', 4)"),
        "{out}"
    );
}

#[test]
fn a_recording_holds_the_inputs_posteriors_decisions_and_label_requests_and_replays_alike() {
    let bag = make_bag(
        "three.mcap",
        &["--max-trial", "3", "--classes", "book,lotion,none"],
    );
    let (rec, first, again) = (tmp("rec.mcap"), tmp("first.json"), tmp("again.json"));
    let config = root().join("config/stork.yaml");
    let replay = |input: &PathBuf, json: &PathBuf, record: Option<&PathBuf>| {
        let mut cmd = stork();
        cmd.args(["replay", input.to_str().unwrap(), "--verbose", "false"])
            .args(["--config", config.to_str().unwrap()])
            .args(["--json", json.to_str().unwrap()]);
        if let Some(r) = record {
            cmd.args(["--record", r.to_str().unwrap()]);
        }
        run_ok(&mut cmd)
    };
    let out = replay(&bag, &first, Some(&rec));
    assert!(out.contains("recording"), "{out}");
    let bytes = std::fs::read(&rec).unwrap();
    let mut count = std::collections::BTreeMap::<String, usize>::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "cdr");
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "ros2msg");
        *count.entry(m.channel.topic.clone()).or_default() += 1;
    }
    let decisions: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&first).unwrap()).unwrap();
    assert_eq!(decisions.len(), 9);
    assert_eq!(count["/stork/grasp_event"], 18);
    assert_eq!(count["/stork/true_label"], 9);
    assert_eq!(count["/stork/posterior"], count["/tactile_states"]);
    let early = decisions
        .iter()
        .filter(|d| !d["early_label"].is_null())
        .count();
    assert_eq!(count["/stork/decision"], 9 + early);
    // A label request per grasp whose end decision is passed or novel (the first always is).
    let asked = decisions
        .iter()
        .filter(|d| d["passed"] == true || d["novel"] == true)
        .count();
    assert!(asked >= 1);
    assert_eq!(count.get("/stork/label_request").copied(), Some(asked));
    // The recording's inputs are the bag's, re-timed: replayed, they decide alike.
    replay(&rec, &again, None);
    assert_eq!(
        std::fs::read_to_string(&first).unwrap(),
        std::fs::read_to_string(&again).unwrap()
    );
}
