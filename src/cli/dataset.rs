//! Reading the iCub grasp dataset from a directory of `<class>_<trial>.txt` files.

use anyhow::{Context, Result};
use std::path::Path;
use stork::dataset::{parse_grasp_file, Dataset};

/// Loads every `*.txt` grasp file of `dir` (other files are ignored).
pub fn load_dataset(dir: &Path) -> Result<Dataset> {
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read the dataset directory {}", dir.display()))?;
    let mut grasps = Vec::new();
    for entry in entries {
        let path = entry
            .with_context(|| format!("cannot list {}", dir.display()))?
            .path();
        if path.extension().and_then(|e| e.to_str()) != Some("txt") {
            continue;
        }
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default();
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        grasps
            .push(parse_grasp_file(name, &text).with_context(|| format!("in {}", dir.display()))?);
    }
    anyhow::ensure!(
        !grasps.is_empty(),
        "{} holds no grasp file (<class>_<trial>.txt)",
        dir.display()
    );
    Ok(Dataset::new(grasps))
}
