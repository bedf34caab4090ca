//! Reading the iCub grasp dataset from a directory of `<class>_<trial>.txt` files.

use anyhow::{Context, Result};
use std::path::Path;
use stork::dataset::Dataset;

/// Loads every `*.txt` grasp file of `dir` (other files are ignored).
pub fn load_dataset(dir: &Path) -> Result<Dataset> {
    stork::dataset::read_dir(dir).with_context(|| format!("in the dataset {}", dir.display()))
}
