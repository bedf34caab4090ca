//! The on-disk and on-wire bytes of a fleet record: the hand profile's layout it was made with,
//! then the record (id, origin, stamp, and the labelled grasp or the tombstone), framed like an
//! expert file (magic tag, layout version, payload length, CRC-32) so that a file cut short or
//! bit-flipped is refused. A record of another hand than the configured one is refused naming
//! both. Also the small file that tells, per class, which teachings its saved expert learned
//! (a [`digest`](super::digest) of their keys). Writing files is the caller's job.

use super::{Change, FleetRecord, RecordId, Stamp};
use crate::classifier::{ClassScore, GraspRecord};
use crate::grasp_journal::StoredScore;
use crate::model_file::crc32;
use crate::tactile::HandLayout;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use thiserror::Error;

/// First bytes of every record file.
pub const MAGIC: &[u8; 8] = b"STORKREC";
/// First bytes of the file of what each class's expert learned.
pub const LEARNED_MAGIC: &[u8; 8] = b"STORKLRN";
/// Version of the layout.
pub const FORMAT_VERSION: u32 = 1;
/// File name extension of record files.
pub const EXTENSION: &str = "record";
const HEADER_LEN: usize = 8 + 4 + 8 + 4;

/// Record bytes that cannot be trusted.
#[derive(Debug, Error)]
pub enum RecordFileError {
    /// Not a record (or learned-state) file.
    #[error("not a stork {what} file (the first bytes are not {magic})")]
    Magic {
        /// What was expected.
        what: &'static str,
        /// The magic tag expected.
        magic: &'static str,
    },
    /// A layout this build does not read.
    #[error("record file layout version {found}, this build reads version {expected}")]
    Version {
        /// Version found.
        found: u32,
        /// Version read.
        expected: u32,
    },
    /// Shorter or longer than its header says.
    #[error("record file has {found} bytes, its header announces {expected}")]
    Length {
        /// Bytes announced.
        expected: u64,
        /// Bytes found.
        found: u64,
    },
    /// The payload does not match its checksum.
    #[error("record file is corrupt: CRC-32 {computed:08x}, the header says {stored:08x}")]
    Checksum {
        /// CRC stored.
        stored: u32,
        /// CRC computed.
        computed: u32,
    },
    /// The payload does not decode, or an observation has the wrong length.
    #[error("record payload does not load: {0}")]
    Payload(String),
    /// The record was made with another hand than the configured one.
    #[error(
        "record made with hand profile {saved}, the configuration's hand profile is {configured}"
    )]
    Hand {
        /// The record's hand.
        saved: Box<HandLayout>,
        /// The configured hand.
        configured: Box<HandLayout>,
    },
}

#[derive(Serialize, Deserialize)]
enum StoredChange {
    Teach {
        label: String,
        observations: Vec<Vec<f64>>,
        scored_steps: u32,
        scores: Vec<StoredScore>,
    },
    Forget {
        label: String,
    },
}

#[derive(Serialize, Deserialize)]
struct Stored {
    hand: HandLayout,
    id: RecordId,
    origin: String,
    origin_grasp: u64,
    stamp: Stamp,
    change: StoredChange,
}

fn framed(magic: &[u8; 8], payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(magic);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

fn unframed<'a>(
    bytes: &'a [u8],
    magic: &'static [u8; 8],
    what: &'static str,
) -> Result<&'a [u8], RecordFileError> {
    if bytes.len() < magic.len() || &bytes[..magic.len()] != magic {
        return Err(RecordFileError::Magic {
            what,
            magic: std::str::from_utf8(magic).expect("ASCII"),
        });
    }
    if bytes.len() < HEADER_LEN {
        return Err(RecordFileError::Length {
            expected: HEADER_LEN as u64,
            found: bytes.len() as u64,
        });
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(RecordFileError::Version {
            found: version,
            expected: FORMAT_VERSION,
        });
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let stored = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
    let body = &bytes[HEADER_LEN..];
    if body.len() as u64 != len {
        return Err(RecordFileError::Length {
            expected: (HEADER_LEN as u64).saturating_add(len),
            found: bytes.len() as u64,
        });
    }
    let computed = crc32(body);
    if computed != stored {
        return Err(RecordFileError::Checksum { stored, computed });
    }
    Ok(body)
}

/// The bytes of a record made with `hand`.
pub fn encode(r: &FleetRecord, hand: &HandLayout) -> Vec<u8> {
    let change = match &r.change {
        Change::Teach { label, grasp } => StoredChange::Teach {
            label: label.clone(),
            observations: grasp.observations.clone(),
            scored_steps: grasp.scored_steps,
            scores: grasp.scores.iter().map(StoredScore::from).collect(),
        },
        Change::Forget { label } => StoredChange::Forget {
            label: label.clone(),
        },
    };
    let stored = Stored {
        hand: hand.clone(),
        id: r.id,
        origin: r.origin.clone(),
        origin_grasp: r.origin_grasp,
        stamp: r.stamp,
        change,
    };
    let payload = postcard::to_stdvec(&stored).expect("serialising to memory cannot fail");
    framed(MAGIC, &payload)
}

/// Checks and decodes a record, refusing one made with another hand than `hand`.
pub fn decode(bytes: &[u8], hand: &HandLayout) -> Result<FleetRecord, RecordFileError> {
    let body = unframed(bytes, MAGIC, "record")?;
    let s: Stored =
        postcard::from_bytes(body).map_err(|e| RecordFileError::Payload(e.to_string()))?;
    if s.hand != *hand {
        return Err(RecordFileError::Hand {
            saved: Box::new(s.hand),
            configured: Box::new(hand.clone()),
        });
    }
    let dim = hand.obs_dim();
    let change = match s.change {
        StoredChange::Teach {
            label,
            observations,
            scored_steps,
            scores,
        } => {
            let rows = observations.iter().map(Vec::len);
            // A class scored by bounds has no squared errors.
            let errors = scores
                .iter()
                .map(StoredScore::errors_len)
                .filter(|&n| n > 0);
            if let Some(n) = rows.chain(errors).find(|&n| n != dim) {
                return Err(RecordFileError::Payload(format!(
                    "the grasp holds a row of {n} values, an observation of hand profile {} \
                     has {dim}",
                    hand.name
                )));
            }
            Change::Teach {
                label,
                grasp: GraspRecord {
                    observations,
                    scored_steps,
                    scores: scores.into_iter().map(ClassScore::from).collect(),
                },
            }
        }
        StoredChange::Forget { label } => Change::Forget { label },
    };
    Ok(FleetRecord {
        id: s.id,
        origin: s.origin,
        origin_grasp: s.origin_grasp,
        stamp: s.stamp,
        change,
    })
}

/// The file name of a record: its id as text, then `.record`.
pub fn file_name(id: &RecordId) -> String {
    format!("{}.{EXTENSION}", super::id_text(id))
}

/// The bytes of the file of what each class's saved expert learned (class → digest).
pub fn encode_learned(learned: &BTreeMap<String, u64>) -> Vec<u8> {
    let payload = postcard::to_stdvec(learned).expect("serialising to memory cannot fail");
    framed(LEARNED_MAGIC, &payload)
}

/// Checks and decodes the file of what each class's saved expert learned.
pub fn decode_learned(bytes: &[u8]) -> Result<BTreeMap<String, u64>, RecordFileError> {
    let body = unframed(bytes, LEARNED_MAGIC, "learned-state")?;
    postcard::from_bytes(body).map_err(|e| RecordFileError::Payload(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn teach() -> FleetRecord {
        FleetRecord {
            id: [7; 16],
            origin: "/robot_a/stork".into(),
            origin_grasp: 3,
            stamp: Stamp {
                physical_ns: 1_700_000_000_000_000_000,
                counter: 2,
            },
            change: Change::Teach {
                label: "book".into(),
                grasp: GraspRecord {
                    observations: (0..4).map(|t| vec![t as f64 + 0.5; 34]).collect(),
                    scored_steps: 3,
                    scores: vec![
                        ClassScore {
                            class: "mug".into(),
                            mean_log_likelihood: -2.0,
                            squared_errors: vec![0.25; 34],
                            checkpoints: vec![-1.0, -4.0],
                        },
                        // Skipped at the grasp's end: bounds, no squared errors.
                        ClassScore {
                            class: "cup".into(),
                            mean_log_likelihood: -20.0,
                            squared_errors: Vec::new(),
                            checkpoints: vec![-3.0, -40.0],
                        },
                    ],
                },
            },
        }
    }

    #[test]
    fn records_round_trip_and_damage_is_refused() {
        let icub = HandLayout::icub();
        for r in [
            teach(),
            FleetRecord {
                change: Change::Forget {
                    label: "book".into(),
                },
                ..teach()
            },
        ] {
            let bytes = encode(&r, &icub);
            assert_eq!(decode(&bytes, &icub).unwrap(), r);
            let mut flipped = bytes.clone();
            let n = flipped.len();
            flipped[n - 3] ^= 1;
            assert!(matches!(
                decode(&flipped, &icub),
                Err(RecordFileError::Checksum { .. })
            ));
            assert!(matches!(
                decode(&bytes[..n - 1], &icub),
                Err(RecordFileError::Length { .. })
            ));
        }
        let e = decode(b"STORKGRS", &icub).unwrap_err().to_string();
        assert_eq!(
            e,
            "not a stork record file (the first bytes are not STORKREC)"
        );
    }

    #[test]
    fn a_record_of_another_hand_is_refused_naming_both() {
        let icub = HandLayout::icub();
        let mut other = icub.clone();
        other.name = "shadow_lite".into();
        let e = decode(&encode(&teach(), &other), &icub).unwrap_err();
        assert!(matches!(e, RecordFileError::Hand { .. }));
        let text = e.to_string();
        assert!(
            text.starts_with("record made with hand profile shadow_lite (9 joints")
                && text.contains("the configuration's hand profile is icub_right_hand"),
            "{text}"
        );
    }

    #[test]
    fn the_learned_state_round_trips() {
        let mut m = BTreeMap::new();
        m.insert("book".to_string(), 42u64);
        m.insert("mug".to_string(), u64::MAX);
        assert_eq!(decode_learned(&encode_learned(&m)).unwrap(), m);
        assert!(decode_learned(&encode_learned(&m)[..10]).is_err());
        assert_eq!(
            file_name(&[0xab; 16]),
            "abababab-abab-abab-abab-abababababab.record"
        );
    }
}
