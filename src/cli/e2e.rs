//! End-to-end node latency for `stork bench speed --e2e`: runs the rclpy measurement
//! (`launch_scripts/e2e_latency.py`) against this binary inside a loopback-only network
//! namespace (`launch_scripts/in_loopback_ns.sh`) and returns its figures.

use anyhow::{bail, Context, Result};
use serde_json::{Map, Value};
use std::path::PathBuf;
use std::process::Command;

/// The checkout the binary was built from (the scripts and the ROS venv live there).
fn checkout() -> Result<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    if !root.join("launch_scripts/in_loopback_ns.sh").is_file() {
        bail!(
            "--e2e needs the stork checkout this binary was built from ({} has no launch_scripts)",
            root.display()
        );
    }
    Ok(root)
}

/// Runs the measurement for `seconds` per rate at `rates` (Hz); the JSON keys are
/// `e2e_p50_ms` and `e2e_p99_ms` (maps from rate) and `e2e` (details per rate).
pub fn run(seconds: f64, rates: &[f64]) -> Result<Map<String, Value>> {
    let root = checkout()?;
    let json = std::env::temp_dir().join(format!("stork-e2e-{}.json", std::process::id()));
    let exe = std::env::current_exe().context("cannot find this binary's path")?;
    let status = Command::new("bash")
        .arg(root.join("launch_scripts/in_loopback_ns.sh"))
        .arg("python")
        .arg(root.join("launch_scripts/e2e_latency.py"))
        .arg("--seconds")
        .arg(seconds.to_string())
        .arg("--rates")
        .args(rates.iter().map(f64::to_string))
        .arg("--json")
        .arg(&json)
        .env("STORK_BIN", exe)
        .status()
        .context("cannot run launch_scripts/in_loopback_ns.sh (bash)")?;
    if !status.success() {
        bail!("the end-to-end measurement failed ({status}); see its output above");
    }
    let text = std::fs::read_to_string(&json)
        .with_context(|| format!("no figures in {}", json.display()))?;
    let _ = std::fs::remove_file(&json);
    match serde_json::from_str(&text).context("unreadable end-to-end figures")? {
        Value::Object(m) => Ok(m),
        other => bail!("end-to-end figures are not a JSON object: {other}"),
    }
}
