//! Reading the iCub grasp dataset from a directory of `<class>_<trial>.txt` files.

use anyhow::{Context, Result};
use std::path::Path;
use stork::dataset::Dataset;
use stork::tactile::HandProfile;

/// Loads every `*.txt` grasp file of `dir` (other files are ignored), as `hand` would have
/// recorded the grasps (its joints and fingertips picked out of the iCub's).
pub fn load_dataset(dir: &Path, hand: &HandProfile) -> Result<Dataset> {
    stork::dataset::read_dir(dir)
        .with_context(|| format!("in the dataset {}", dir.display()))?
        .for_hand(hand)
        .context("the configured hand")
}
