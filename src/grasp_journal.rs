//! The on-disk format of one finished grasp waiting for its label, so that a label arriving after
//! the node restarted still trains: the hand profile's layout the grasp was observed with
//! ([`HandLayout`], as an expert file records it), the grasp's id, its record (observations and
//! class scores) and, while a label is being learned, that label and the grasp count its expert
//! will have once it is saved. Framed like an expert file (magic tag, layout version, payload
//! length, CRC-32), so that a file cut short or bit-flipped is refused. A grasp of another hand
//! than the configured one is refused naming both, so that a label never trains one hand's
//! expert on another hand's values. Files of layout version 1 record no hand: they are refused
//! too ([`JournalError::NoHand`]), as nothing tells whose values they hold, and a grasp waiting
//! for its label is little to lose. Writing files is the caller's job.

use crate::classifier::{ClassScore, GraspRecord};
use crate::model_file::crc32;
use crate::tactile::HandLayout;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// First bytes of every grasp file.
pub const MAGIC: &[u8; 8] = b"STORKGRS";
/// Version of the layout: 2, whose payload starts with the hand layout.
pub const FORMAT_VERSION: u32 = 2;
/// The layout version that records no hand.
const VERSION_WITHOUT_HAND: u32 = 1;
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
    /// A file of the layout that records no hand profile.
    #[error(
        "grasp file layout version 1 records no hand profile, so its grasp may be of another \
         hand than {configured}: it is not loaded (this build reads version {expected}, which \
         records it)"
    )]
    NoHand {
        /// The configured hand.
        configured: Box<HandLayout>,
        /// Version read.
        expected: u32,
    },
    /// The grasp was observed with another hand than the configured one.
    #[error(
        "grasp journalled with hand profile {saved}, the configuration's hand profile is \
         {configured}"
    )]
    Hand {
        /// The journalled grasp's hand.
        saved: Box<HandLayout>,
        /// The configured hand.
        configured: Box<HandLayout>,
    },
}

/// The payload as stored (observations as plain vectors), the hand layout first.
#[derive(Serialize, Deserialize)]
struct Stored {
    hand: HandLayout,
    seq: u64,
    id: u64,
    observations: Vec<Vec<f64>>,
    scored_steps: u32,
    scores: Vec<StoredScore>,
    labelling: Option<Labelling>,
}

/// A class's score of a grasp as grasp and record files store it.
#[derive(Serialize, Deserialize)]
pub(crate) struct StoredScore {
    class: String,
    mean_log_likelihood: f64,
    squared_errors: Vec<f64>,
    checkpoints: Vec<f64>,
}

impl From<&ClassScore> for StoredScore {
    fn from(s: &ClassScore) -> Self {
        Self {
            class: s.class.clone(),
            mean_log_likelihood: s.mean_log_likelihood,
            squared_errors: s.squared_errors.clone(),
            checkpoints: s.checkpoints.clone(),
        }
    }
}

impl From<StoredScore> for ClassScore {
    fn from(c: StoredScore) -> Self {
        Self {
            class: c.class,
            mean_log_likelihood: c.mean_log_likelihood,
            squared_errors: c.squared_errors,
            checkpoints: c.checkpoints,
        }
    }
}

impl StoredScore {
    /// Values of the squared errors.
    pub(crate) fn errors_len(&self) -> usize {
        self.squared_errors.len()
    }
}

/// Checks that every observation and every class's squared errors have the values of an
/// observation of `hand`.
fn same_sizes(s: &Stored, hand: &HandLayout) -> Result<(), JournalError> {
    let dim = hand.obs_dim();
    let sizes = s.observations.iter().map(Vec::len);
    // A class scored by bounds has no squared errors.
    let errors = s
        .scores
        .iter()
        .map(|c| c.squared_errors.len())
        .filter(|&n| n > 0);
    match sizes.chain(errors).find(|&n| n != dim) {
        Some(n) => Err(JournalError::Payload(format!(
            "the grasp holds a row of {n} values, an observation of hand profile {} has {dim}",
            hand.name
        ))),
        None => Ok(()),
    }
}

/// The bytes of a grasp file of a grasp observed with `hand`.
pub fn encode(e: &JournalEntry, hand: &HandLayout) -> Vec<u8> {
    let stored = Stored {
        hand: hand.clone(),
        seq: e.seq,
        id: e.id,
        observations: e.record.observations.clone(),
        scored_steps: e.record.scored_steps,
        scores: e.record.scores.iter().map(StoredScore::from).collect(),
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

/// Checks and decodes a grasp file, refusing a grasp observed with another hand than `hand`.
pub fn decode(bytes: &[u8], hand: &HandLayout) -> Result<JournalEntry, JournalError> {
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
    if version == VERSION_WITHOUT_HAND {
        return Err(JournalError::NoHand {
            configured: Box::new(hand.clone()),
            expected: FORMAT_VERSION,
        });
    }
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
    if s.hand != *hand {
        return Err(JournalError::Hand {
            saved: Box::new(s.hand),
            configured: Box::new(hand.clone()),
        });
    }
    same_sizes(&s, hand)?;
    let observations = s.observations;
    let scores = s.scores.into_iter().map(ClassScore::from).collect();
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
                scores: vec![
                    ClassScore {
                        class: "book".into(),
                        mean_log_likelihood: -3.5,
                        squared_errors: vec![0.5; 34],
                        checkpoints: vec![-1.0, -7.0],
                    },
                    // Skipped at the grasp's end: bounds, no squared errors.
                    ClassScore {
                        class: "cup".into(),
                        mean_log_likelihood: -30.0,
                        squared_errors: Vec::new(),
                        checkpoints: vec![-5.0, -60.0],
                    },
                ],
            },
            labelling: Some(Labelling {
                label: "book".into(),
                learned_after: 3,
            }),
        }
    }

    /// A hand of the iCub's size under other names.
    fn other_hand() -> HandLayout {
        let mut other = HandLayout::icub();
        other.name = "shadow_lite".into();
        other.joints = (0..9).map(|j| format!("j{j}")).collect();
        other.patches = (0..5).map(|p| (format!("pad{p}"), 16)).collect();
        other
    }

    #[test]
    fn entries_round_trip_and_damage_is_refused() {
        let icub = HandLayout::icub();
        let decode = |b: &[u8]| super::decode(b, &icub);
        let e = entry();
        let bytes = encode(&e, &icub);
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
        let msg = decode(&encode(&mixed, &icub)).unwrap_err().to_string();
        assert!(
            msg.contains(
                "a row of 33 values, an observation of hand profile icub_right_hand has 34"
            ),
            "{msg}"
        );
    }

    #[test]
    fn a_grasp_of_another_hand_is_refused_naming_both() {
        let icub = HandLayout::icub();
        let other = other_hand();
        assert_eq!(other.obs_dim(), icub.obs_dim(), "the same number of values");
        let err = decode(&encode(&entry(), &other), &icub).unwrap_err();
        assert!(matches!(err, JournalError::Hand { .. }), "{err}");
        assert_eq!(
            err.to_string(),
            "grasp journalled with hand profile shadow_lite (9 joints, 34 values; patches pad0 \
             16, pad1 16, pad2 16, pad3 16, pad4 16), the configuration's hand profile is \
             icub_right_hand (9 joints, 34 values; patches thumb 12, index 12, middle 12, ring \
             12, little 12)"
        );
        assert_eq!(decode(&encode(&entry(), &other), &other).unwrap(), entry());
    }

    #[test]
    fn a_file_of_the_layout_without_a_hand_is_refused() {
        let icub = HandLayout::icub();
        let mut v1 = encode(&entry(), &icub);
        v1[8..12].copy_from_slice(&1u32.to_le_bytes());
        let err = decode(&v1, &icub).unwrap_err().to_string();
        assert!(
            err.starts_with(
                "grasp file layout version 1 records no hand profile, so its grasp may be of \
                 another hand than icub_right_hand (9 joints"
            ),
            "{err}"
        );
        assert!(
            err.ends_with("this build reads version 2, which records it)"),
            "{err}"
        );
    }

    #[test]
    fn file_names_sort_in_finishing_order() {
        assert_eq!(file_name(3), "grasp-00000000000000000003.grasp");
        assert!(file_name(9) < file_name(10));
    }
}
