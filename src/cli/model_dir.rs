//! Opening a model directory for a node's core (`stork node`, `stork replay --dashboard`).

use anyhow::Result;
use stork::config::Config;
use stork::node::store::ModelStore;
use stork::node::NodeCore;

/// A node's core on the model directory `dir`: files that do not load are moved aside and
/// experts that do not fit left out, each logged. Returns it and the grasps journalled.
pub fn open_core(config: &Config, dir: &std::path::Path) -> Result<(NodeCore<ModelStore>, usize)> {
    let stork::node::store::Opened {
        store,
        experts,
        grasps,
        rejected,
    } = ModelStore::open(
        dir,
        &config.features().hand().layout(),
        stork::clock::system_now(),
    )?;
    for r in &rejected {
        log::error!(
            "file {} does not load ({}); moved to {}",
            r.path.display(),
            r.reason,
            r.moved_to.display()
        );
    }
    let journalled = grasps.len();
    let (core, left_out) = NodeCore::new(config, store, experts, grasps);
    for l in &left_out {
        log::error!("model of class {:?} left out: {}", l.label, l.error);
    }
    Ok((core, journalled))
}
