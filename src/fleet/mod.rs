//! Teaching shared by a fleet of nodes, without I/O: every label a node learns, and every class
//! it forgets, is a [`FleetRecord`] with a fleet-unique id and a hybrid logical clock
//! [`Stamp`]; each node holds the set of records it has seen ([`Replica`]) and keeps each
//! class's expert equal to one function of that set: the class's live teachings (those after
//! its latest tombstone) learned one after another in the canonical order, by stamp then id.
//! Two nodes holding the same records hold bit-identical experts, whatever order the records
//! arrived in (docs/fleet.md).
//!
//! The records' file format is in [`file`]; the node (`node`) journals records, saves the
//! experts [`Replica::settle`] computes, and the DDS side carries the records.

pub mod file;
mod replica;

pub use replica::{digest, Arrival, Replica, Settled};

use crate::classifier::GraspRecord;

/// A fleet-unique record id (a random UUID, version 4).
pub type RecordId = [u8; 16];

/// A hybrid logical clock stamp: wall-clock nanoseconds since the epoch, and a counter that
/// orders stamps of the same nanosecond (or made while the wall clock lagged a stamp seen).
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    serde::Serialize,
    serde::Deserialize,
)]
pub struct Stamp {
    /// Nanoseconds since the epoch (the largest of the wall clock and every stamp seen).
    pub physical_ns: u64,
    /// Orders stamps of equal `physical_ns`.
    pub counter: u32,
}

/// A hybrid logical clock: each stamp it makes is after every stamp it made or saw, and as
/// close to the wall clock as that allows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Hlc {
    last: Stamp,
}

impl Hlc {
    /// A clock that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// The stamp of an event now (`now_ns`: the wall clock), after every stamp made or seen.
    pub fn tick(&mut self, now_ns: u64) -> Stamp {
        self.last = if now_ns > self.last.physical_ns {
            Stamp {
                physical_ns: now_ns,
                counter: 0,
            }
        } else {
            Stamp {
                physical_ns: self.last.physical_ns,
                counter: self.last.counter.saturating_add(1),
            }
        };
        self.last
    }

    /// Takes in a stamp seen (a record received or loaded): later stamps come after it.
    pub fn observe(&mut self, seen: Stamp) {
        self.last = self.last.max(seen);
    }

    /// The latest stamp made or seen.
    pub fn last(&self) -> Stamp {
        self.last
    }
}

/// What a record changes.
#[derive(Clone, Debug, PartialEq)]
pub enum Change {
    /// A labelled grasp: `label`'s expert learns it.
    Teach {
        /// The class.
        label: String,
        /// The grasp as its origin recorded it (observations, and how well each class the
        /// origin knew explained it).
        grasp: GraspRecord,
    },
    /// A tombstone: `label` is forgotten, with every teaching stamped before it.
    Forget {
        /// The class.
        label: String,
    },
}

impl Change {
    /// The class changed.
    pub fn label(&self) -> &str {
        match self {
            Self::Teach { label, .. } | Self::Forget { label } => label,
        }
    }
}

/// One teaching or tombstone of the fleet.
#[derive(Clone, Debug, PartialEq)]
pub struct FleetRecord {
    /// Fleet-unique id.
    pub id: RecordId,
    /// The node that made it (its fully qualified ROS name).
    pub origin: String,
    /// The origin's id of the grasp labelled (0 for a tombstone).
    pub origin_grasp: u64,
    /// When, on the origin's hybrid logical clock.
    pub stamp: Stamp,
    /// What it changes.
    pub change: Change,
}

impl FleetRecord {
    /// Its place in the canonical order: by stamp, then id.
    pub fn key(&self) -> Key {
        (self.stamp, self.id)
    }
}

/// A record's place in the canonical order.
pub type Key = (Stamp, RecordId);

/// A record id as text: the UUID's 8-4-4-4-12 hexadecimal form.
pub fn id_text(id: &RecordId) -> String {
    let hex: String = id.iter().map(|b| format!("{b:02x}")).collect();
    format!(
        "{}-{}-{}-{}-{}",
        &hex[0..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..32]
    )
}

/// A record id from its text form ([`id_text`], hyphens optional).
pub fn parse_id(text: &str) -> Option<RecordId> {
    let hex: Vec<u8> = text.bytes().filter(|&b| b != b'-').collect();
    if hex.len() != 32 || text.len() > 36 {
        return None;
    }
    let mut id = [0u8; 16];
    for (k, pair) in hex.chunks(2).enumerate() {
        let s = std::str::from_utf8(pair).ok()?;
        id[k] = u8::from_str_radix(s, 16).ok()?;
    }
    Some(id)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_moves_forward_past_everything_seen() {
        let mut c = Hlc::new();
        let a = c.tick(100);
        assert_eq!(
            a,
            Stamp {
                physical_ns: 100,
                counter: 0
            }
        );
        let b = c.tick(100);
        assert!(b > a && b.counter == 1);
        let c2 = c.tick(50); // the wall clock went back
        assert!(c2 > b);
        c.observe(Stamp {
            physical_ns: 1000,
            counter: 7,
        });
        let d = c.tick(200);
        assert_eq!(
            d,
            Stamp {
                physical_ns: 1000,
                counter: 8
            }
        );
        assert_eq!(
            c.tick(2000),
            Stamp {
                physical_ns: 2000,
                counter: 0
            }
        );
    }

    #[test]
    fn ids_read_back_from_text() {
        let id: RecordId = std::array::from_fn(|k| (k * 17) as u8);
        let t = id_text(&id);
        assert_eq!(t, "00112233-4455-6677-8899-aabbccddeeff");
        assert_eq!(parse_id(&t), Some(id));
        assert_eq!(parse_id("00112233445566778899aabbccddeeff"), Some(id));
        assert_eq!(parse_id("0011"), None);
        assert_eq!(parse_id("zz112233-4455-6677-8899-aabbccddeeff"), None);
    }
}
