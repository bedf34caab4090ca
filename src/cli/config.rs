//! Loading `config/stork.yaml`.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use stork::config::{Config, RawConfig};

/// The configuration file used when none is named: `config/stork.yaml` under the working
/// directory.
pub fn default_path() -> PathBuf {
    PathBuf::from("config/stork.yaml")
}

/// The file a command reads: `path`, else the default file if it exists (`None`: neither, so
/// the built-in defaults, which equal the shipped file).
fn config_path(path: Option<&Path>) -> Option<PathBuf> {
    match path {
        Some(p) => Some(p.to_path_buf()),
        None => Some(default_path()).filter(|p| p.exists()),
    }
}

/// The configuration as written at `path` (or the default file, or the built-in defaults) and
/// the file it came from, unchecked.
pub fn load_raw_config(path: Option<&Path>) -> Result<(RawConfig, Option<PathBuf>)> {
    let Some(path) = config_path(path) else {
        return Ok((RawConfig::default(), None));
    };
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read the configuration {}", path.display()))?;
    let raw = RawConfig::from_yaml(&text).with_context(|| format!("in {}", path.display()))?;
    Ok((raw, Some(path)))
}

/// Loads and checks the configuration at `path`; without a path, the default file if it
/// exists, else the built-in defaults.
pub fn load_config(path: Option<&Path>) -> Result<Config> {
    load_config_with(path, "", |_| {})
}

/// Loads the configuration at `path` as [`load_config`] does, applies a command's overrides
/// (`overrides` names them, e.g. `--threshold`) to it as written, then checks it once.
pub fn load_config_with(
    path: Option<&Path>,
    overrides: &str,
    apply: impl FnOnce(&mut RawConfig),
) -> Result<Config> {
    let (mut raw, from) = load_raw_config(path)?;
    apply(&mut raw);
    let with = if overrides.is_empty() {
        String::new()
    } else {
        format!(" with {overrides}")
    };
    raw.validate().with_context(|| match from {
        Some(p) => format!("in {}{with}", p.display()),
        None => format!("in the built-in defaults{with}"),
    })
}
