//! Loading `config/stork.yaml`.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use stork::config::Config;

/// The configuration file used when none is named: `config/stork.yaml` under the working
/// directory.
pub fn default_path() -> PathBuf {
    PathBuf::from("config/stork.yaml")
}

/// Loads and checks the configuration at `path`; without a path, the default file if it
/// exists, else the built-in defaults (which equal the shipped file).
pub fn load_config(path: Option<&Path>) -> Result<Config> {
    let path = match path {
        Some(p) => p.to_path_buf(),
        None if default_path().exists() => default_path(),
        None => return Ok(Config::from_yaml("")?),
    };
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read the configuration {}", path.display()))?;
    Config::from_yaml(&text).with_context(|| format!("in {}", path.display()))
}
