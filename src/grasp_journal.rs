//! The on-disk format of one finished grasp waiting for its label, so that a label arriving after
//! the node restarted still trains: the grasp's id, its record (observations and class scores)
//! and, while a label is being learned, that label and the grasp count its expert will have
//! once it is saved. Framed like an expert file (magic tag, layout version, payload length,
//! CRC-32), so that a file cut short or bit-flipped is refused. Writing files is the caller's job.

use crate::classifier::{ClassScore, GraspRecord};
use crate::model_file::crc32;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// First bytes of every grasp file.
pub const MAGIC: &[u8; 8] = b"STORKGRS";
/// Version of the layout.
pub const FORMAT_VERSION: u32 = 1;
/// File name extension of grasp files.
pub const EXTENSION: &str = "grasp";
const HEADER_LEN: usize = 8 + 4 + 8 + 4;

/// A label being learned: the grasp is labelled once its class's expert, saved, has learned
/// `learned_after` grasps (a crash before the save leaves it unlabelled).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Labelling {
    /// The label.
    pub label: String,
    /// `grasps_learned` of the class's expert once this grasp is learned.
    pub learned_after: u32,
}

/// One finished grasp of the journal.
#[derive(Clone, Debug, PartialEq)]
pub struct JournalEntry {
    /// Order of finishing (the journal keeps the most recent).
    pub seq: u64,
    /// Grasp id.
    pub id: u64,
    /// What the grasp left for learning.
    pub record: GraspRecord,
    /// The label being learned, if one is.
    pub labelling: Option<Labelling>,
}

/// A grasp file that cannot be trusted.
#[derive(Debug, Error)]
pub enum JournalError {
    /// Not a grasp file.
    #[error("not a stork grasp file (the first bytes are not STORKGRS)")]
    Magic,
    /// A layout this build does not read.
    #[error("grasp file layout version {found}, this build reads version {expected}")]
    Version {
        /// Version found.
        found: u32,
        /// Version read.
        expected: u32,
    },
    /// Shorter or longer than its header says.
    #[error("grasp file has {found} bytes, its header announces {expected}")]
    Length {
        /// Bytes announced.
        expected: u64,
        /// Bytes found.
        found: u64,
    },
    /// The payload does not match its checksum.
    #[error("grasp file is corrupt: CRC-32 {computed:08x}, the header says {stored:08x}")]
    Checksum {
        /// CRC stored.
        stored: u32,
        /// CRC computed.
        computed: u32,
    },
    /// The payload does not decode, or an observation has the wrong length.
    #[error("grasp file payload does not load: {0}")]
    Payload(String),
}

/// The payload as stored (observations as plain vectors).
#[derive(Serialize, Deserialize)]
struct Stored {
    seq: u64,
    id: u64,
    observations: Vec<Vec<f64>>,
    scored_steps: u32,
    scores: Vec<StoredScore>,
    labelling: Option<Labelling>,
}

#[derive(Serialize, Deserialize)]
struct StoredScore {
    class: String,
    mean_log_likelihood: f64,
    squared_errors: Vec<f64>,
    checkpoints: Vec<f64>,
}

impl JournalEntry {
    /// Values per observation of the grasp (0 for a grasp without observations).
    pub fn dim(&self) -> usize {
        self.record.observations.first().map_or(0, Vec::len)
    }
}

/// Checks that every observation and every class's squared errors have `dim` values.
fn same_sizes(s: &Stored, dim: usize) -> Result<(), JournalError> {
    let sizes = s.observations.iter().map(Vec::len);
    let errors = s.scores.iter().map(|c| c.squared_errors.len());
    match sizes.chain(errors).find(|&n| n != dim) {
        Some(n) => Err(JournalError::Payload(format!(
            "the grasp mixes observations of {dim} and {n} values"
        ))),
        None => Ok(()),
    }
}

/// The bytes of a grasp file.
pub fn encode(e: &JournalEntry) -> Vec<u8> {
    let stored = Stored {
        seq: e.seq,
        id: e.id,
        observations: e.record.observations.clone(),
        scored_steps: e.record.scored_steps,
        scores: e
            .record
            .scores
            .iter()
            .map(|s| StoredScore {
                class: s.class.clone(),
                mean_log_likelihood: s.mean_log_likelihood,
                squared_errors: s.squared_errors.clone(),
                checkpoints: s.checkpoints.clone(),
            })
            .collect(),
        labelling: e.labelling.clone(),
    };
    let payload = postcard::to_stdvec(&stored).expect("serialising to memory cannot fail");
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    out
}

/// Checks and decodes a grasp file.
pub fn decode(bytes: &[u8]) -> Result<JournalEntry, JournalError> {
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(JournalError::Magic);
    }
    if bytes.len() < HEADER_LEN {
        return Err(JournalError::Length {
            expected: HEADER_LEN as u64,
            found: bytes.len() as u64,
        });
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(JournalError::Version {
            found: version,
            expected: FORMAT_VERSION,
        });
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let stored_crc = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
    let body = &bytes[HEADER_LEN..];
    if body.len() as u64 != len {
        return Err(JournalError::Length {
            expected: (HEADER_LEN as u64).saturating_add(len),
            found: bytes.len() as u64,
        });
    }
    let computed = crc32(body);
    if computed != stored_crc {
        return Err(JournalError::Checksum {
            stored: stored_crc,
            computed,
        });
    }
    let s: Stored = postcard::from_bytes(body).map_err(|e| JournalError::Payload(e.to_string()))?;
    same_sizes(&s, s.observations.first().map_or(0, Vec::len))?;
    let observations = s.observations;
    let scores = s
        .scores
        .into_iter()
        .map(|c| ClassScore {
            class: c.class,
            mean_log_likelihood: c.mean_log_likelihood,
            squared_errors: c.squared_errors,
            checkpoints: c.checkpoints,
        })
        .collect();
    Ok(JournalEntry {
        seq: s.seq,
        id: s.id,
        record: GraspRecord {
            observations,
            scored_steps: s.scored_steps,
            scores,
        },
        labelling: s.labelling,
    })
}

/// The file name of the grasp finished `seq`-th: `grasp-<seq, 20 digits>.grasp`, so that names
/// sort in finishing order.
pub fn file_name(seq: u64) -> String {
    format!("grasp-{seq:020}.{EXTENSION}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry() -> JournalEntry {
        JournalEntry {
            seq: 7,
            id: 42,
            record: GraspRecord {
                observations: (0..3).map(|t| vec![t as f64 + 0.25; 34]).collect(),
                scored_steps: 2,
                scores: vec![ClassScore {
                    class: "book".into(),
                    mean_log_likelihood: -3.5,
                    squared_errors: vec![0.5; 34],
                    checkpoints: vec![-1.0, -7.0],
                }],
            },
            labelling: Some(Labelling {
                label: "book".into(),
                learned_after: 3,
            }),
        }
    }

    #[test]
    fn entries_round_trip_and_damage_is_refused() {
        let e = entry();
        let bytes = encode(&e);
        assert_eq!(decode(&bytes).unwrap(), e);
        let mut flipped = bytes.clone();
        let n = flipped.len();
        flipped[n - 5] ^= 4;
        assert!(matches!(
            decode(&flipped),
            Err(JournalError::Checksum { .. })
        ));
        assert!(matches!(
            decode(&bytes[..n - 1]),
            Err(JournalError::Length { .. })
        ));
        assert!(matches!(decode(b"STORKEXP...."), Err(JournalError::Magic)));
        let mut version = bytes.clone();
        version[8] = 9;
        let msg = decode(&version).unwrap_err().to_string();
        assert!(msg.contains("version 9"), "{msg}");
        let mut mixed = entry();
        mixed.record.scores[0].squared_errors.pop();
        let msg = decode(&encode(&mixed)).unwrap_err().to_string();
        assert!(
            msg.contains("mixes observations of 34 and 33 values"),
            "{msg}"
        );
        assert_eq!(e.dim(), 34);
    }

    #[test]
    fn file_names_sort_in_finishing_order() {
        assert_eq!(file_name(3), "grasp-00000000000000000003.grasp");
        assert!(file_name(9) < file_name(10));
    }
}
