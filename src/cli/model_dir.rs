//! Opening a model directory for a node's core (`stork node`, `stork replay --dashboard`).

use anyhow::Result;
use stork::config::Config;
use stork::interface::{full_name, node_namespace, NODE_NAME};
use stork::node::fleet::FleetInit;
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
        Some(config.prediction_precision()),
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
    let fleet = match config.fleet().enabled() {
        true => Some(fleet_init(config, &store)?),
        false => None,
    };
    let (core, left_out) = NodeCore::with_fleet(config, store, experts, grasps, fleet);
    for l in &left_out {
        log::error!("model of class {:?} left out: {}", l.label, l.error);
    }
    Ok((core, journalled))
}

/// The fleet side of a node on `store`: its records and which of them each expert learned.
fn fleet_init(config: &Config, store: &ModelStore) -> Result<FleetInit> {
    let opened = store.open_fleet(stork::clock::system_now())?;
    for r in &opened.rejected {
        log::error!(
            "file {} does not load ({}); moved to {}",
            r.path.display(),
            r.reason,
            r.moved_to.display()
        );
    }
    let origin = match config.fleet().origin() {
        "" => full_name(node_namespace(config.node().namespace()), NODE_NAME),
        o => o.to_string(),
    };
    log::info!(
        "fleet {}: {} records held, this node's records from {origin}",
        config.fleet().name(),
        opened.records.len()
    );
    Ok(FleetInit {
        origin,
        records: opened.records,
        learned: opened.learned,
        new_id: Box::new(stork::node::fleet::random_id),
        wall_ns: stork::clock::system_now_ns,
    })
}
