//! The fleet's DDS entities: a reliable, transient-local writer and reader of the records on
//! `/stork_fleet/<fleet.name>/records` (keep last `fleet.history_depth`), and a writer and
//! reader of the summaries on `/stork_fleet/<fleet.name>/summaries`. The writer writes every
//! record the node holds (its own, those taken from others, and those a summary showed
//! missing), so a node that joins later receives them from any live node.

use super::dds::{publisher, qos_durable, qos_reliable, subscribe, RosError};
use super::shell::Shell;
use crate::config::FleetConfig;
use crate::interface::fleet::{namespace, FleetRecord, FleetSummary, RECORDS, SUMMARIES};
use ros2_client::{Node, Publisher, Subscription};
use std::cell::Cell;

/// The fleet's topics, as a node of the fleet holds them.
pub struct FleetEntities {
    /// Writes the records held.
    pub records_pub: Publisher<FleetRecord>,
    /// Reads the fleet's records.
    pub records_sub: Subscription<FleetRecord>,
    /// Writes this node's summaries.
    pub summaries_pub: Publisher<FleetSummary>,
    /// Reads the others' summaries.
    pub summaries_sub: Subscription<FleetSummary>,
    /// Whether the records of the model directory open now were all handed out.
    handed_out: Cell<bool>,
}

impl FleetEntities {
    /// The fleet's entities on `node`, as `fleet` says.
    pub fn new(node: &mut Node, fleet: &FleetConfig) -> Result<Self, RosError> {
        let ns = namespace(fleet.name());
        let durable = qos_durable(fleet.history_depth());
        let summaries = qos_reliable();
        Ok(Self {
            records_pub: publisher(node, &ns, &RECORDS, &durable)?,
            records_sub: subscribe(node, &ns, &RECORDS, &durable)?,
            summaries_pub: publisher(node, &ns, &SUMMARIES, &summaries)?,
            summaries_sub: subscribe(node, &ns, &SUMMARIES, &summaries)?,
            handed_out: Cell::new(false),
        })
    }
}

impl FleetEntities {
    /// Takes a record read from the fleet topic into the core (refusals logged).
    pub(super) fn take_record(&self, sh: &mut Shell<'_>, m: &FleetRecord) {
        let Some(core) = sh.core.as_mut() else {
            return;
        };
        match core.receive_record(m) {
            Ok(true) => say!(
                sh,
                Debug,
                "fleet record {} from {} taken ({:?})",
                m.id,
                m.origin,
                m.label
            ),
            Ok(false) => {}
            Err(e) => say!(sh, Warn, "fleet record refused: {e}"),
        }
    }

    /// Answers another node's summary with the records it lacks.
    pub(super) fn answer(&self, sh: &mut Shell<'_>, s: &FleetSummary) {
        let Some(core) = sh.core.as_mut() else {
            return;
        };
        let n = core.answer_summary(s);
        if n > 0 {
            say!(sh, Info, "{n} fleet records written again for {}", s.origin);
        }
    }

    /// Writes this node's summary.
    pub(super) async fn summarise(&self, sh: &Shell<'_>) {
        let Some(summary) = sh.core.as_ref().and_then(|c| c.fleet_summary()) else {
            return;
        };
        if let Err(e) = self.summaries_pub.async_publish(summary).await {
            say!(sh, Warn, "fleet summary not written: {e:?}");
        }
    }

    /// Writes what the core hands out: once per model directory opened, every record it holds,
    /// then the records made, taken or asked for since. Classes that waited for a grasp to end
    /// are settled first.
    pub(super) async fn write_out(&self, sh: &mut Shell<'_>) {
        let Some(core) = sh.core.as_mut() else {
            self.handed_out.set(false);
            return;
        };
        core.settle_fleet();
        if !self.handed_out.replace(true) {
            core.fleet_hand_out_all();
        }
        let out = core.fleet_outbox();
        for m in out {
            if let Err(e) = self.records_pub.async_publish(m).await {
                say!(sh, Warn, "fleet record not written: {e:?}");
            }
        }
    }
}
