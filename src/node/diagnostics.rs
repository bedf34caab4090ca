//! The node's `/diagnostics`: counters of the pipeline, latency percentiles of the tactile
//! handler, and sensor messages lost in transport (from the publishers' sequence numbers).
//! Everything on the hot path is sized once and does not allocate.
//!
//! The status's `hardware_id` is the hand profile's name, and its level follows conditions
//! (the message names each one that holds, the worst first):
//! - ERROR when the latest write to the model directory failed (an expert, a journalled grasp,
//!   a removal; until a write succeeds), or when no sensor message (a joint or tactile state
//!   that could be read, refused or not) has arrived for `node.sensor_timeout` seconds. Until
//!   the first one, silence counts from the node's start: a node started before the robot
//!   reports OK for a timeout's length, then ERROR until the robot publishes.
//! - WARN when sensor messages were lost in transport, or inputs (sensor messages, grasp
//!   events; unreadable ones too) refused, since the previous report.
//! - OK otherwise.
//!
//! Silence is measured on the caller's monotonic clock (seconds since the node started), not
//! on the node's clock: a stopped simulation whose sensors fall silent is reported too.

use super::store::ExpertStore;
use super::NodeCore;
use crate::interface::msg::{DiagnosticArray, DiagnosticStatus, Header, KeyValue, Time};

/// Steps whose figures the diagnostics' percentiles cover.
pub const RECENT_STEPS: usize = 1024;

/// The last [`RECENT_STEPS`] values of a figure, in seconds, and its 99th percentile.
#[derive(Debug)]
pub struct Recent {
    values: Vec<f64>,
    next: usize,
    scratch: Vec<f64>,
}

impl Default for Recent {
    fn default() -> Self {
        Recent {
            values: Vec::with_capacity(RECENT_STEPS),
            next: 0,
            scratch: Vec::with_capacity(RECENT_STEPS),
        }
    }
}

impl Recent {
    /// Adds a value, forgetting the oldest beyond [`RECENT_STEPS`].
    pub fn add(&mut self, s: f64) {
        if self.values.len() < RECENT_STEPS {
            self.values.push(s);
        } else {
            self.values[self.next] = s;
        }
        self.next = (self.next + 1) % RECENT_STEPS;
    }

    /// The 99th percentile (nearest rank), 0 when empty.
    pub fn p99(&mut self) -> f64 {
        if self.values.is_empty() {
            return 0.0;
        }
        self.scratch.clear();
        self.scratch.extend_from_slice(&self.values);
        let rank = (self.scratch.len() * 99).div_ceil(100) - 1;
        *self.scratch.select_nth_unstable_by(rank, f64::total_cmp).1
    }
}

/// Per-step latency figures: the tactile handler's time (since the start, and its recent p99),
/// and the delay from the publisher's DDS source timestamp to the handler's start (recent p99;
/// meaningful when the clocks agree, as on one machine).
#[derive(Debug, Default)]
pub struct Latency {
    count: u64,
    sum: f64,
    max: f64,
    recent: Recent,
    delay: Recent,
}

impl Latency {
    /// Records one handler time, seconds.
    pub fn add(&mut self, s: f64) {
        self.count += 1;
        self.sum += s;
        self.max = self.max.max(s);
        self.recent.add(s);
    }

    /// Records how long before `now` (seconds since the epoch, by the clock the source stamps
    /// with) a message stamped `source_ns` was sent.
    pub fn add_delay(&mut self, source_ns: i64, now: f64) {
        self.delay.add((now - source_ns as f64 * 1e-9).max(0.0));
    }

    fn mean(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum / self.count as f64
        }
    }
}

/// Counts messages lost in transport from per-publisher sequence numbers (DDS numbers each
/// writer's samples 1, 2, 3, ...): a jump from n to n + k means k - 1 were never delivered
/// (dropped by a best-effort reader's full queue, or by the network). A publisher that starts
/// over (a lower number) is followed from its new number.
#[derive(Clone, Debug, Default)]
pub struct SequenceGaps<K> {
    last: Vec<(K, i64)>,
    lost: u64,
}

/// Publishers followed at once by a [`SequenceGaps`]; the one heard from least recently is
/// forgotten beyond this.
pub const GAP_PUBLISHERS: usize = 16;

impl<K: PartialEq> SequenceGaps<K> {
    /// Notes sample `seq` of `publisher`; returns how many of its samples were skipped.
    pub fn observe(&mut self, publisher: K, seq: i64) -> u64 {
        let skipped = match self.last.iter().position(|(k, _)| *k == publisher) {
            Some(i) => {
                let mut entry = self.last.remove(i);
                let skipped = (seq - entry.1 - 1).max(0) as u64;
                entry.1 = seq;
                self.last.push(entry);
                skipped
            }
            None => {
                if self.last.len() == GAP_PUBLISHERS {
                    self.last.remove(0);
                }
                self.last.push((publisher, seq));
                0
            }
        };
        self.lost += skipped;
        skipped
    }

    /// All samples skipped so far.
    pub fn lost(&self) -> u64 {
        self.lost
    }
}

/// Sensor messages never delivered, per topic, by publisher key `K`.
#[derive(Debug)]
pub struct Lost<K> {
    /// Joint states.
    pub joints: SequenceGaps<K>,
    /// Tactile messages.
    pub tactile: SequenceGaps<K>,
}

impl<K> Default for Lost<K> {
    fn default() -> Self {
        Self {
            joints: SequenceGaps {
                last: Vec::new(),
                lost: 0,
            },
            tactile: SequenceGaps {
                last: Vec::new(),
                lost: 0,
            },
        }
    }
}

/// Status levels of `diagnostic_msgs/DiagnosticStatus`.
pub mod level {
    /// All is well.
    pub const OK: u8 = 0;
    /// Something was lost or refused since the previous report.
    pub const WARN: u8 = 1;
    /// The node cannot do its work: its model directory cannot be written, or its sensors are
    /// silent.
    pub const ERROR: u8 = 2;
}

/// What the diagnostics remember between reports.
#[derive(Debug)]
pub struct Diagnostics<K> {
    /// Handler latency.
    pub latency: Latency,
    /// Messages lost in transport.
    pub lost: Lost<K>,
    rejected_at_last_report: u64,
    lost_at_last_report: u64,
    /// `node.sensor_timeout`, seconds.
    sensor_timeout: f64,
    /// When the latest sensor message arrived, seconds since the node started.
    last_sensor: Option<f64>,
}

impl<K> Diagnostics<K> {
    /// Diagnostics of a node that started at time 0 (seconds of the monotonic clock that
    /// [`sensor_arrived`](Self::sensor_arrived) and [`report`](Self::report) read) and reports
    /// ERROR after `sensor_timeout` seconds without a sensor message.
    pub fn new(sensor_timeout: f64) -> Self {
        Self {
            latency: Latency::default(),
            lost: Lost::default(),
            rejected_at_last_report: 0,
            lost_at_last_report: 0,
            sensor_timeout,
            last_sensor: None,
        }
    }

    /// Notes that a sensor message (a joint or tactile state that could be read, accepted or
    /// refused) arrived at `since_start` seconds.
    pub fn sensor_arrived(&mut self, since_start: f64) {
        self.last_sensor = Some(since_start);
    }
}

/// One report: the message, and how many sensor messages were lost since the previous one.
#[derive(Debug)]
pub struct Report {
    /// The `/diagnostics` message (its level and message follow the conditions in the
    /// [module's documentation](self)).
    pub message: DiagnosticArray,
    /// Sensor messages lost in transport since the previous report.
    pub newly_lost: u64,
    /// ... and in all.
    pub lost: u64,
}

impl<K: PartialEq> Diagnostics<K> {
    /// The report on `core` now, stamped `now` (seconds, the node's clock), `since_start`
    /// seconds after the node started (the monotonic clock of
    /// [`sensor_arrived`](Self::sensor_arrived)).
    pub fn report<S: ExpertStore>(
        &mut self,
        core: &NodeCore<S>,
        now: f64,
        since_start: f64,
    ) -> Report {
        let p = core.pipeline();
        let c = p.counters();
        let tc = p.classifier();
        let experts = tc.registry().experts();
        let bvs: usize = experts.iter().map(|e| e.model().n_basis()).sum();
        // What the experts hold in memory (their training state is in their files but while
        // a class is taught).
        let bytes: usize = experts
            .iter()
            .map(|e| {
                let (prediction, training, own) = e.memory_bytes();
                prediction + training + own
            })
            .sum();
        // A message that arrived unreadable left a gap in its publisher's numbers too: it was
        // delivered, and is counted as malformed, not as lost.
        use crate::pipeline::RejectReason;
        let lost_joints = (self.lost.joints.lost())
            .saturating_sub(c.rejected.get(RejectReason::MalformedJointState));
        let lost_tactile = (self.lost.tactile.lost())
            .saturating_sub(c.rejected.get(RejectReason::MalformedTactile));
        // Seconds since the latest sensor message, or since the start before the first.
        let silence = (since_start - self.last_sensor.unwrap_or(0.0)).max(0.0);
        let lat = &mut self.latency;
        let mut values = vec![
            ("classes".to_string(), tc.registry().len().to_string()),
            ("basis_vectors".into(), bvs.to_string()),
            (
                "experts_memory_mib".into(),
                format!("{:.1}", bytes as f64 / (1024.0 * 1024.0)),
            ),
            ("observations".into(), c.observations.to_string()),
            ("grasps".into(), c.grasps.to_string()),
            ("labels".into(), c.labels.to_string()),
            ("outside_grasp".into(), c.outside_grasp.to_string()),
            ("ignored_patches".into(), c.ignored_patches.to_string()),
            ("adopted_early".into(), c.adopted.to_string()),
            ("lost_joint_states".into(), lost_joints.to_string()),
            ("lost_tactile".into(), lost_tactile.to_string()),
            (
                "reanchored_joint_states".into(),
                c.reanchored_joint_states.to_string(),
            ),
            (
                "reanchored_tactile_states".into(),
                c.reanchored_tactile_states.to_string(),
            ),
            (
                "grasps_ended_by_jump".into(),
                c.grasps_ended_by_jump.to_string(),
            ),
            (
                "dropped_unpaired".into(),
                c.rejected.get(RejectReason::Unpaired).to_string(),
            ),
            ("rejected".into(), c.rejected_total().to_string()),
            (
                "step_latency_mean_ms".into(),
                format!("{:.3}", lat.mean() * 1e3),
            ),
            (
                "step_latency_max_ms".into(),
                format!("{:.3}", lat.max * 1e3),
            ),
            (
                "step_latency_p99_ms".into(),
                format!("{:.3}", lat.recent.p99() * 1e3),
            ),
            (
                "input_delay_p99_ms".into(),
                format!("{:.3}", lat.delay.p99() * 1e3),
            ),
            ("model_dir".into(), core.store().location()),
            (
                "store_write_failures".into(),
                core.store_health().failures().to_string(),
            ),
            ("sensor_silence_s".into(), format!("{silence:.3}")),
        ];
        if core.fleet_enabled() {
            let f = core.fleet_counters();
            values.extend([
                (
                    "fleet_records".to_string(),
                    core.fleet_records().to_string(),
                ),
                ("fleet_received".into(), f.received.to_string()),
                ("fleet_duplicates".into(), f.duplicates.to_string()),
                ("fleet_taken".into(), f.taken.to_string()),
                ("fleet_refused_other_hand".into(), f.other_hand.to_string()),
                ("fleet_refused_malformed".into(), f.malformed.to_string()),
                ("fleet_not_journalled".into(), f.not_kept.to_string()),
                ("fleet_rebuilt".into(), f.rebuilt.to_string()),
                (
                    "fleet_classes_waiting".into(),
                    core.fleet_waiting().to_string(),
                ),
            ]);
        }
        values.extend(
            c.rejected
                .nonzero()
                .map(|(r, n)| (format!("rejected_{}", r.key()), n.to_string())),
        );
        let newly_rejected = c
            .rejected_total()
            .saturating_sub(self.rejected_at_last_report);
        self.rejected_at_last_report = c.rejected_total();
        let lost = lost_joints + lost_tactile;
        let newly_lost = lost.saturating_sub(self.lost_at_last_report);
        self.lost_at_last_report = lost;
        // The conditions that hold, the worst first.
        let mut conditions: Vec<(u8, String)> = Vec::new();
        if let Some(e) = core.store_health().failing() {
            conditions.push((
                level::ERROR,
                format!("the model directory cannot be written: {e}"),
            ));
        }
        if silence >= self.sensor_timeout {
            let since = match self.last_sensor {
                Some(_) => "",
                None => " since the node started",
            };
            conditions.push((
                level::ERROR,
                format!(
                    "no sensor message for {silence:.1} s{since} (node.sensor_timeout {} s)",
                    self.sensor_timeout
                ),
            ));
        }
        if newly_lost > 0 {
            conditions.push((
                level::WARN,
                format!("{newly_lost} sensor messages lost in transport since the last report"),
            ));
        }
        if newly_rejected > 0 {
            conditions.push((
                level::WARN,
                format!("{newly_rejected} inputs refused since the last report"),
            ));
        }
        let level = conditions
            .iter()
            .map(|(l, _)| *l)
            .max()
            .unwrap_or(level::OK);
        let summary = format!(
            "{} classes, {} observations, {} rejected",
            tc.registry().len(),
            c.observations,
            c.rejected_total()
        );
        let text = if conditions.is_empty() {
            summary
        } else {
            let named: Vec<String> = conditions.into_iter().map(|(_, m)| m).collect();
            format!("{} ({summary})", named.join("; "))
        };
        let message = DiagnosticArray {
            header: Header {
                stamp: Time::from_secs_f64(now),
                frame_id: String::new(),
            },
            status: vec![DiagnosticStatus {
                level,
                name: "stork: classifier".into(),
                message: text,
                hardware_id: p.hand().name().to_string(),
                values: values
                    .into_iter()
                    .map(|(key, value)| KeyValue { key, value })
                    .collect(),
            }],
        };
        Report {
            message,
            newly_lost,
            lost,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recent_p99_is_the_nearest_rank_of_the_last_values() {
        let mut r = Recent::default();
        assert_eq!(r.p99(), 0.0);
        for v in 1..=100 {
            r.add(v as f64);
        }
        assert_eq!(r.p99(), 99.0);
        // Only the last RECENT_STEPS values count: large old values are forgotten.
        for _ in 0..RECENT_STEPS {
            r.add(0.5);
        }
        assert_eq!(r.p99(), 0.5);
        r.add(7.0);
        assert_eq!(r.values.len(), RECENT_STEPS);
        assert_eq!(
            r.p99(),
            0.5,
            "one value in 1024 is above the 99th percentile"
        );
    }

    #[test]
    fn gaps_count_skipped_samples_per_publisher() {
        let mut g = SequenceGaps::default();
        assert_eq!(g.observe(1, 1), 0);
        assert_eq!(g.observe(1, 2), 0);
        assert_eq!(g.observe(2, 7), 0, "a new publisher starts anywhere");
        assert_eq!(g.observe(1, 5), 2);
        assert_eq!(g.observe(2, 8), 0);
        assert_eq!(
            g.observe(1, 1),
            0,
            "a restarted publisher is followed again"
        );
        assert_eq!(g.observe(1, 3), 1);
        assert_eq!(g.lost(), 3);
        for k in 0..GAP_PUBLISHERS as i64 - 1 {
            g.observe(100 + k, 1);
        }
        assert_eq!(g.observe(1, 4), 0, "the most recent publishers are kept");
        g.observe(999, 1);
        assert_eq!(g.observe(2, 10), 0, "the least recent one was forgotten");
    }
}
