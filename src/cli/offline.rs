//! `stork evaluate --offline-baselines`: Table III features written to CSV, then the paper's
//! offline classifiers (decision tree, RBF SVM) cross-validated by scikit-learn.

use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use stork::dataset::Dataset;
use stork::evaluation::offline::{feature_rows, table_iii_names};
use stork::tactile::FeatureSettings;

/// The scikit-learn script, embedded so the binary works from any directory.
const SCRIPT: &str = include_str!("../../scripts/offline_baselines.py");

/// The interpreter: `--python`, else `$STORK_PYTHON`, else `.venv/bin/python`.
fn python(arg: &Option<PathBuf>) -> PathBuf {
    arg.clone()
        .or_else(|| std::env::var_os("STORK_PYTHON").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from(".venv/bin/python"))
}

/// Writes the feature CSV (normal and differenced streams) of `dataset`.
fn write_csv(path: &Path, dataset: &Dataset, features: &FeatureSettings) -> Result<()> {
    let names = table_iii_names(features.hand());
    let mut text = format!("stream,class,trial,{}\n", names.join(","));
    for differenced in [false, true] {
        let cfg = FeatureSettings::new(
            features.hand().clone(),
            features.normalisation(),
            differenced,
        )?;
        let stream = if differenced { "differenced" } else { "normal" };
        for row in feature_rows(dataset, &cfg)? {
            let values: Vec<String> = row.features.iter().map(|v| format!("{v:e}")).collect();
            text += &format!(
                "{stream},{},{},{}\n",
                row.class,
                row.trial,
                values.join(",")
            );
        }
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Runs the baselines; returns the script's JSON.
pub fn run(
    dataset: &Dataset,
    features: &FeatureSettings,
    python_arg: &Option<PathBuf>,
    seed: u64,
    cv_repeats: u32,
) -> Result<Value> {
    let py = python(python_arg);
    let dir = std::env::temp_dir().join(format!("stork-offline-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let (csv, script) = (dir.join("features.csv"), dir.join("offline_baselines.py"));
    write_csv(&csv, dataset, features)?;
    std::fs::write(&script, SCRIPT)
        .with_context(|| format!("cannot write {}", script.display()))?;
    eprintln!(
        "offline baselines: 5-fold CV x 6 by scikit-learn ({})",
        py.display()
    );
    let out = Command::new(&py)
        .arg(&script)
        .arg(&csv)
        .args(["--seed", &seed.to_string()])
        .args(["--cv-repeats", &cv_repeats.to_string()])
        .output()
        .with_context(|| {
            format!(
                "cannot run {} (the offline baselines need Python with scikit-learn: \
                 run `bash scripts/setup_python.sh`, or pass --python)",
                py.display()
            )
        })?;
    let _ = std::fs::remove_dir_all(&dir);
    if !out.status.success() {
        bail!(
            "the offline baseline script failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    serde_json::from_slice(&out.stdout).context("the offline baseline script printed no JSON")
}

/// Prints the baselines beside the paper's Table II values.
pub fn print(v: &Value) {
    let paper = |stream: &str, model: &str| match (stream, model) {
        ("normal", "decision_tree") => "0.985 (0.012)",
        ("normal", "svm_rbf") => "0.835 (0.068)",
        ("differenced", "decision_tree") => "0.935 (0.037)",
        ("differenced", "svm_rbf") => "0.920 (0.043)",
        _ => "",
    };
    println!("\noffline baselines, Table III features, 5-fold cross-validation");
    println!(
        "{:<14} {:<36} {:>16} {:>16}",
        "streams", "model", "accuracy", "paper"
    );
    for stream in ["normal", "differenced"] {
        for (model, name) in [
            ("decision_tree", "decision tree (entropy, C4.5-like)"),
            ("svm_rbf", "RBF SVM (grid over C, gamma)"),
        ] {
            let r = &v[stream][model];
            let (m, s) = (
                r["mean"].as_f64().unwrap_or(f64::NAN),
                r["sd"].as_f64().unwrap_or(f64::NAN),
            );
            println!(
                "{stream:<14} {name:<36} {:>16} {:>16}",
                format!("{m:.3} ({s:.3})"),
                paper(stream, model)
            );
        }
    }
}
