//! A short run of `stork bench regression`: the table, the JSON keys, the plots, and clear
//! errors. (The full 4000-step run is a benchmark, not a test: see docs/benchmarks.md.)

mod common;

use std::process::Command;

fn stork() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stork"))
}

#[test]
fn short_regression_run_prints_the_table_and_writes_json_and_plots() {
    let json = common::tmp("bench.json");
    let plots = common::tmp("plots");
    let o = stork()
        .args([
            "bench",
            "regression",
            "--steps",
            "150",
            "--search-evals",
            "3",
        ])
        .args(["--fit", "search", "--problems", "lorenz,henon_ir", "--json"])
        .arg(&json)
        .arg("--plot-dir")
        .arg(&plots)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "paper Table I",
        "Lorenz ",
        "Henon IR",
        "STORK-GP",
        "OESGP",
        "search",
    ] {
        assert!(stdout.contains(needle), "`{needle}` missing:\n{stdout}");
    }
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(rows.len(), 2 * 5);
    let models: Vec<&str> = rows.iter().map(|r| r["model"].as_str().unwrap()).collect();
    for m in ["stork_gp", "sogp", "sogp_window", "rls_esn", "oesgp"] {
        assert!(models.contains(&m), "{m}");
    }
    assert_eq!(rows[0]["problem"], "lorenz");
    assert_eq!(rows[9]["problem"], "henon_ir");
    for r in &rows {
        for key in [
            "mnae_all",
            "rmse_all",
            "mnae_last_half",
            "rmse_last_half",
            "seconds_per_step",
        ] {
            let v = r[key].as_f64().unwrap_or_else(|| panic!("{key} in {r}"));
            assert!(v.is_finite() && v >= 0.0, "{key} = {v}");
        }
    }
    for png in [
        "convergence_lorenz.png",
        "convergence_henon_ir.png",
        "lorenz_tracking.png",
    ] {
        let bytes = std::fs::read(plots.join(png)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
    }
}

#[test]
fn marginal_likelihood_fits_are_reported() {
    // Default: ML-II, then the search from its optimum; `--fit ml`: ML-II alone.
    for (fit, label) in [(None, "ML+srch"), (Some("ml"), "ML-II")] {
        let mut cmd = stork();
        cmd.args([
            "bench",
            "regression",
            "--steps",
            "60",
            "--search-evals",
            "2",
        ])
        .args(["--problems", "henon"]);
        if let Some(f) = fit {
            cmd.args(["--fit", f]);
        }
        let o = cmd.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stdout = String::from_utf8_lossy(&o.stdout);
        let stork_row = stdout
            .lines()
            .find(|l| l.contains("STORK-GP") && l.contains(label));
        assert!(stork_row.is_some(), "{label}:\n{stdout}");
        let esn_row = stdout.lines().find(|l| l.contains("RLS-ESN")).unwrap();
        assert!(esn_row.contains("search"), "{esn_row}");
    }
}

#[test]
fn bad_arguments_name_the_flag() {
    let o = stork()
        .args(["bench", "regression", "--problems", "rossler"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--problems: `rossler` is not one of mackey_glass"),
        "{err}"
    );
    let o = stork()
        .args(["bench", "regression", "--steps", "7000"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--steps 7000") && err.contains("--series generated"),
        "{err}"
    );
}

#[test]
fn short_speed_run_prints_every_figure_and_writes_json() {
    let json = common::tmp("speed.json");
    let o = stork()
        .args([
            "bench",
            "speed",
            "--repeats",
            "2",
            "--basis",
            "12,20",
            "--experts",
            "--ten-experts-basis",
            "16",
        ])
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "predict (push + predict), 20 BVs",
        "predict right after training, 20 BVs",
        "train, full update with deletion, 12 BVs",
        "train, sparse update, 20 BVs",
        "one-step: predict after training, 12 BVs",
        "one-step: predict, no training between, 20 BVs",
    ] {
        assert!(stdout.contains(needle), "`{needle}` missing:\n{stdout}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for key in [
        "predict_us",
        "predict_after_train_us",
        "train_full_us",
        "train_sparse_us",
        "one_step_predict_after_train_us",
        "one_step_predict_us",
    ] {
        for n in ["12", "20"] {
            let us = v[key][n]
                .as_f64()
                .unwrap_or_else(|| panic!("{key}[{n}] in {v}"));
            assert!(us.is_finite() && us > 0.0, "{key}[{n}] = {us}");
        }
    }
    // A batch at so few basis vectors may hold no update of a kind: 0 then.
    for key in ["one_step_train_full_us", "one_step_train_sparse_us"] {
        for n in ["12", "20"] {
            let us = v[key][n].as_f64().unwrap_or(f64::NAN);
            assert!(us.is_finite() && us >= 0.0, "{key}[{n}] in {v}");
        }
    }
    assert_eq!(v["classify_us"], serde_json::json!({}));
    assert!(
        stdout.contains("classify one observation, 10 experts of 16 BVs"),
        "{stdout}"
    );
    let us = v["classify_10_experts_us"]["16"].as_f64().unwrap();
    assert!(us.is_finite() && us > 0.0, "{v}");
}

#[test]
fn refits_are_reported_and_can_be_turned_off() {
    let json = common::tmp("refits.json");
    let run = |every: &str| {
        let o = stork()
            .args([
                "bench",
                "regression",
                "--steps",
                "700",
                "--search-evals",
                "2",
            ])
            .args(["--refit-evals", "2", "--refit-every", every])
            .args(["--fit", "search", "--problems", "henon", "--json"])
            .arg(&json)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let rows: Vec<serde_json::Value> =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        (String::from_utf8_lossy(&o.stdout).into_owned(), rows)
    };
    // The first fit uses 500 steps: with 300 between refits, one refit falls at step 600.
    let (stdout, rows) = run("300");
    assert!(stdout.contains("from 600"), "{stdout}");
    for r in &rows {
        let refits = r["refits"].as_array().unwrap();
        assert_eq!(refits.len(), 1, "{r}");
        assert_eq!(refits[0]["step"], 600);
        assert!(refits[0]["params"].is_object(), "{r}");
        assert!(r["refit_seconds"].as_f64().unwrap() >= 0.0);
    }
    let (stdout, rows) = run("0");
    assert!(!stdout.contains("from "), "{stdout}");
    assert!(rows
        .iter()
        .all(|r| r["refits"].as_array().unwrap().is_empty()));
    let o = stork()
        .args(["bench", "regression", "--refit-evals", "0"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--refit-evals"));
}

#[test]
fn a_short_many_classes_run_compares_both_ways_and_writes_json() {
    let json = common::tmp("classes.json");
    let o = stork()
        .args(["bench", "classes", "--classes", "12", "--basis", "20"])
        .args(["--grasps", "4", "--dataset"])
        .arg(common::dataset_dir())
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "12 synthetic classes",
        "every expert",
        "pruned",
        "decisions differing 0 of 4",
        "RSS",
    ] {
        assert!(stdout.contains(needle), "{needle} missing:\n{stdout}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["classes"], 12);
    assert_eq!(v["exhaustive"]["experts_per_observation"], 12.0);
    assert!(v["pruned"]["p99_ms"].as_f64().unwrap() > 0.0);
    let bad = stork()
        .args(["bench", "classes", "--gain", "-1"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr)
        .contains("--gain must be finite and non-negative, got -1"));
}
