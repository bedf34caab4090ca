//! The `stork evaluate` command: a short run writes every figure of the report (those of
//! docs/benchmarks.md); bad input names the file and line, or the key.

use std::path::{Path, PathBuf};
use std::process::Command;

fn stork() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stork"))
}

fn dataset() -> String {
    format!(
        "{}/data/icub_grasp_dataset/iCubGraspDataset",
        env!("CARGO_MANIFEST_DIR")
    )
}

/// The grasps counted in a report's confusion matrix.
fn confusion_total(v: &serde_json::Value) -> u64 {
    v["confusion"]["counts"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap())
        .map(|c| c.as_u64().unwrap())
        .sum()
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("stork-eval-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// The expected calibration error (15 equal-width bins of the top posterior) and the mean Brier
/// score of the phase-2 grasps of taught classes of a `--decisions` file, from each grasp's final
/// posterior over the taught classes and "not yet taught" (its `posterior`, then its
/// `new_probability`: the default configuration weighs that hypothesis), and the number of those
/// grasps.
fn calibration_of_decisions(text: &str) -> (f64, f64, usize) {
    const BINS: usize = 15;
    let (mut count, mut confidence, mut right) = ([0usize; BINS], [0.0; BINS], [0.0; BINS]);
    let (mut brier, mut n) = (0.0, 0);
    for line in text.lines() {
        let g: serde_json::Value = serde_json::from_str(line).unwrap();
        let classes: Vec<&str> = g["classes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_str().unwrap())
            .collect();
        let truth = classes
            .iter()
            .position(|c| *c == g["class"].as_str().unwrap());
        let (Some(truth), true) = (truth, g["phase2"].as_bool().unwrap()) else {
            continue;
        };
        let mut open: Vec<f64> = g["posterior"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p.as_f64().unwrap())
            .collect();
        open.push(g["new_probability"].as_f64().unwrap());
        let (top, &p) = open
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap();
        let b = ((p * BINS as f64) as usize).min(BINS - 1);
        count[b] += 1;
        confidence[b] += p;
        right[b] += f64::from(u8::from(top == truth));
        brier += open
            .iter()
            .enumerate()
            .map(|(k, &q)| (q - f64::from(u8::from(k == truth))).powi(2))
            .sum::<f64>();
        n += 1;
    }
    let ece = (0..BINS)
        .filter(|&b| count[b] > 0)
        .map(|b| (right[b] - confidence[b]).abs())
        .sum::<f64>()
        / n as f64;
    (ece, brier / n as f64, n)
}

/// The one repeat's ECE and Brier score in a report are those of the `grasps` phase-2 grasps of
/// taught classes in its `--decisions` file.
fn assert_calibration_of_decisions(v: &serde_json::Value, decisions: &Path, grasps: usize) {
    let text = std::fs::read_to_string(decisions).unwrap();
    let (ece, brier, scored) = calibration_of_decisions(&text);
    assert_eq!(scored, grasps);
    let json_ece = v["expected_calibration_error"]["mean"].as_f64().unwrap();
    let json_brier = v["brier"]["mean"].as_f64().unwrap();
    // Relative: the ECE of grasps decided right at nearly 1 is a small difference of sums.
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * b.abs() + 1e-13;
    assert!(
        close(json_ece, ece),
        "ECE {json_ece}, from the decisions {ece}"
    );
    assert!(
        close(json_brier, brier),
        "Brier {json_brier}, from the decisions {brier}"
    );
}

#[test]
fn short_run_prints_and_writes_every_figure() {
    let json = tmp("eval.json");
    let plots = tmp("plots");
    let decisions = tmp("eval.jsonl");
    let out = stork()
        .args([
            "evaluate",
            "--dataset",
            &dataset(),
            "--repeats",
            "1",
            "--max-trial",
            "3",
        ])
        .args(["--json", json.to_str().unwrap(), "--taxel-noise", "1"])
        .args(["--plot-dir", plots.to_str().unwrap()])
        .args(["--decisions", decisions.to_str().unwrap()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("accuracy, all of phase 2"), "{stdout}");
    assert!(stdout.contains("nearest class mean"), "{stdout}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for key in [
        "accuracy_all",
        "accuracy_final20",
        "accuracy_thresholded",
        "coverage_thresholded",
        "accuracy_first20",
        "accuracy_first30",
        "accuracy_first50",
        "seconds_per_observation",
        "seconds_per_train_step",
        "expected_calibration_error",
        "brier",
        "log_loss",
    ] {
        let m = v[key]["mean"]
            .as_f64()
            .unwrap_or_else(|| panic!("{key}: {v}"));
        assert!(m.is_finite() && m >= 0.0, "{key} = {m}");
        assert!(v[key]["sd"].as_f64().is_some(), "{key}");
    }
    // The open-world figures: 9 new objects (phase 1 but its first grasp), each a fraction.
    assert_eq!(v["new_objects"]["mean"].as_f64(), Some(9.0), "{v}");
    for key in ["new_object_recall", "new_object_claimed", "known_flagged"] {
        let m = v[key]["mean"]
            .as_f64()
            .unwrap_or_else(|| panic!("{key}: {v}"));
        assert!((0.0..=1.0).contains(&m), "{key} = {m}");
    }
    let open = &v["open_world_calibration"];
    for key in ["expected_calibration_error", "brier", "log_loss"] {
        let m = open[key]["mean"]
            .as_f64()
            .unwrap_or_else(|| panic!("{key}: {v}"));
        assert!(m.is_finite() && m >= 0.0, "open-world {key} = {m}");
    }
    assert!(
        stdout.contains("new objects flagged new (recall)"),
        "{stdout}"
    );
    assert_calibration_of_decisions(&v, &decisions, 20);
    assert!(stdout.contains("expected calibration error"), "{stdout}");
    assert_eq!(v["confusion"]["classes"].as_array().unwrap().len(), 10);
    let counts = confusion_total(&v);
    assert_eq!(counts, 20, "10 classes x 3 trials, 2 per class in phase 2");
    assert_eq!(v["hand"], "icub_right_hand", "{v}");
    assert_eq!(v["observation_size"], 34, "{v}");
    for png in [
        "accuracy_by_block.png",
        "reliability.png",
        "risk_coverage.png",
    ] {
        let bytes = std::fs::read(plots.join(png)).unwrap_or_else(|e| panic!("{png}: {e}"));
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
    }
}

#[test]
fn bad_files_and_settings_are_named() {
    let dir = tmp("bad_dataset");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("book_1.txt"), "-10000\n1 2 3\n").unwrap();
    let out = stork()
        .args([
            "evaluate",
            "--dataset",
            dir.to_str().unwrap(),
            "--repeats",
            "1",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        err.contains("book_1.txt:2: expected 9 values (joint encoders), found 3"),
        "{err}"
    );

    let cfg = tmp("bad.yaml");
    std::fs::write(&cfg, "expert:\n  capacity: 0\n").unwrap();
    let out = stork()
        .args([
            "evaluate",
            "--dataset",
            &dataset(),
            "--config",
            cfg.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.yaml") && err.contains("expert.capacity"),
        "{err}"
    );
    let out = stork()
        .args(["evaluate", "--dataset", &dataset(), "--threshold", "1.5"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("with --threshold")
            && err.contains("decision.confidence_threshold: must be in (0, 1], got 1.5"),
        "{err}"
    );
}

/// The interpreter with scikit-learn: `$STORK_PYTHON` (set by scripts/test.sh), else the venv.
fn python() -> String {
    std::env::var("STORK_PYTHON").unwrap_or_else(|_| {
        let venv = format!("{}/.venv/bin/python", env!("CARGO_MANIFEST_DIR"));
        assert!(
            std::path::Path::new(&venv).exists(),
            "no Python venv: run `bash scripts/setup_python.sh` (scripts/test.sh does)"
        );
        venv
    })
}

#[test]
fn offline_baselines_run_through_scikit_learn() {
    let json = tmp("offline.json");
    let out = stork()
        .args([
            "evaluate",
            "--dataset",
            &dataset(),
            "--repeats",
            "1",
            "--max-trial",
            "5",
        ])
        .args([
            "--offline-baselines",
            "--python",
            &python(),
            "--cv-repeats",
            "1",
        ])
        .args(["--json", json.to_str().unwrap()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("RBF SVM"), "{stdout}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for stream in ["normal", "differenced"] {
        for model in ["decision_tree", "svm_rbf"] {
            let r = &v["offline_baselines"][stream][model];
            let m = r["mean"]
                .as_f64()
                .unwrap_or_else(|| panic!("{stream} {model}: {v}"));
            // 10 classes: chance is 0.1; both models are far above it on these features.
            assert!(m > 0.5 && m <= 1.0, "{stream} {model}: {m}");
            assert_eq!(r["folds"], 5);
        }
    }
    let out = stork()
        .args([
            "evaluate",
            "--dataset",
            &dataset(),
            "--repeats",
            "1",
            "--max-trial",
            "3",
        ])
        .args(["--offline-baselines", "--python", "/nonexistent/python"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("scripts/setup_python.sh"), "{err}");
}

#[test]
fn soak_reports_flat_memory_once_experts_are_full() {
    let out = stork()
        .args([
            "bench",
            "soak",
            "--grasps",
            "60",
            "--every",
            "20",
            "--capacity",
            "20",
        ])
        .args(["--dataset", &dataset()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        stdout
            .lines()
            .filter(|l| l.trim_start().starts_with(char::is_numeric))
            .count(),
        3,
        "{stdout}"
    );
    assert!(stdout.contains("every expert at capacity (20)"), "{stdout}");
}

#[test]
fn teach_early_test_late_presents_the_test_trials_unlabelled() {
    let json = tmp("split.json");
    let decisions = tmp("split.jsonl");
    let out = stork()
        .args(["evaluate", "--dataset", &dataset(), "--repeats", "1"])
        .args([
            "--max-trial",
            "5",
            "--teach-trials",
            "1-2",
            "--test-trials",
            "4-5",
        ])
        .args(["--unknown-classes", "2", "--json", json.to_str().unwrap()])
        .args(["--decisions", decisions.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    // The 8 taught classes' test grasps (2 each) are decided; the 2 others are new objects.
    let counts = confusion_total(&v);
    assert_eq!(counts, 16, "{v}");
    let recall = v["novelty_recall"]["mean"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&recall), "{v}");
    assert_calibration_of_decisions(&v, &decisions, 16);
    for (teach, test, rule) in [
        ("1-3", "3-5", "must not overlap"),
        ("1-2", "6-8", "selects no grasp"),
        ("2-1", "4-5", "is not a range of trials"),
    ] {
        let out = stork()
            .args(["evaluate", "--dataset", &dataset(), "--repeats", "1"])
            .args([
                "--max-trial",
                "5",
                "--teach-trials",
                teach,
                "--test-trials",
                test,
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{teach} {test}: {err}");
        assert!(err.contains(rule), "{teach} {test}: {err}");
    }
}
