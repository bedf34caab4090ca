//! The on-disk format of one class's expert, so that a file cut short or bit-flipped is detected
//! before it is trusted: a magic tag and a format version, then three sections, each its length,
//! a CRC-32 and its bytes: the head (the hand profile's layout the expert learned from,
//! [`HandLayout`] in postcard, and what the expert knows of its grasps, [`Expert::head_bytes`]),
//! the prediction ([`StorkGp::prediction_bytes`], what it predicts with in single precision)
//! and the training state ([`StorkGp::to_bytes_at_rest`]). [`decode`] reads the whole expert;
//! [`decode_for_prediction`] reads the head and the prediction only, a fifth of the file or
//! less, for an expert that gives up its training state. An expert of another hand is refused.
//! Layout versions 1 and 2 (one section: the hand layout, version 2 only, and
//! [`Expert::to_bytes`]) still load. Writing files (atomically) is the caller's job; this module
//! only encodes, checks and decodes bytes, and names files.

use crate::classifier::{Expert, RegistryError};
use crate::gp::{Precision, StorkGp};
use crate::tactile::HandLayout;
use std::io::Read;
use thiserror::Error;

/// First bytes of every expert file.
pub const MAGIC: &[u8; 8] = b"STORKEXP";
/// Version of the file layout. Version 1 files hold no hand layout: their experts are of the
/// iCub right hand, and load as such; version 2 files hold one section (no prediction section).
pub const FILE_FORMAT_VERSION: u32 = 3;
/// File name extension of expert files.
pub const EXTENSION: &str = "expert";
/// Bytes of a version 1 or 2 file's header: magic, version, payload length and CRC-32.
const HEADER_LEN: usize = 8 + 4 + 8 + 4;
/// Bytes before the first section of a version 3 file: magic and version.
const LEAD_LEN: usize = 8 + 4;
/// Bytes of a section's header: its length and CRC-32.
const SECTION_HEADER_LEN: usize = 8 + 4;

/// An expert file that cannot be trusted.
#[derive(Debug, Error)]
pub enum ModelFileError {
    /// Not an expert file.
    #[error("not a stork expert file (the first bytes are not STORKEXP)")]
    Magic,
    /// A layout version this build does not read.
    #[error("expert file layout version {found}, this build reads version {expected}")]
    Version {
        /// Version found.
        found: u32,
        /// Version read.
        expected: u32,
    },
    /// Shorter than its header says.
    #[error("expert file is cut short: {found} bytes, the header announces {expected}")]
    Truncated {
        /// Bytes expected.
        expected: u64,
        /// Bytes found.
        found: u64,
    },
    /// Longer than its header says.
    #[error("expert file has {0} bytes after its payload")]
    Trailing(u64),
    /// The payload does not match its checksum.
    #[error("expert file is corrupt: CRC-32 {computed:08x}, the header says {stored:08x}")]
    Checksum {
        /// CRC stored in the header.
        stored: u32,
        /// CRC of the payload found.
        computed: u32,
    },
    /// The file could not be read.
    #[error("expert file cannot be read: {0}")]
    Read(#[from] std::io::Error),
    /// The payload passed the checksum but does not decode.
    #[error("expert file payload does not load: {0}")]
    Payload(#[from] RegistryError),
    /// The hand layout record does not decode.
    #[error("expert file's hand profile record does not load: {0}")]
    HandRecord(String),
    /// The expert learned from another hand than the configured one.
    #[error(
        "expert learned with hand profile {saved}, the configuration's hand profile is \
         {configured}"
    )]
    Hand {
        /// The saved expert's hand.
        saved: Box<HandLayout>,
        /// The configured hand.
        configured: Box<HandLayout>,
    },
}

/// CRC-32 (IEEE 802.3, reflected, polynomial 0xEDB88320), by `crc32fast` (vectorised where the
/// CPU allows: a file of 500 basis vectors, about 4 MB, is checked in well under a millisecond).
pub fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

/// The bytes of an expert file of an expert learned from `hand` (one that holds its training
/// state): the current layout, three sections.
///
/// # Panics
/// If the expert holds no training state.
pub fn encode(expert: &Expert, hand: &HandLayout) -> Vec<u8> {
    let mut head = hand_record(hand);
    head.extend_from_slice(&expert.head_bytes());
    let model = expert.model();
    let sections = [head, model.prediction_bytes(), model.to_bytes_at_rest()];
    let total: usize = sections.iter().map(|s| SECTION_HEADER_LEN + s.len()).sum();
    let mut out = Vec::with_capacity(LEAD_LEN + total);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FILE_FORMAT_VERSION.to_le_bytes());
    for section in &sections {
        out.extend_from_slice(&(section.len() as u64).to_le_bytes());
        out.extend_from_slice(&crc32(section).to_le_bytes());
        out.extend_from_slice(section);
    }
    out
}

/// The hand layout as the head of an expert file starts with it.
pub fn hand_record(hand: &HandLayout) -> Vec<u8> {
    postcard::to_stdvec(hand).expect("serialising to memory cannot fail")
}

/// The bytes of a layout version 2 expert file around an already serialised payload (a
/// [`HandLayout`], then [`Expert::to_bytes`]): the header with the payload's length and CRC-32,
/// then the payload. [`decode`] checks the frame, then decodes the payload, so any bytes framed
/// here reach the payload decoder.
pub fn frame(payload: &[u8]) -> Vec<u8> {
    frame_version(2, payload)
}

/// [`frame`] with a given layout version (1 or 2).
fn frame_version(version: u32, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// The layout version of an expert file's first bytes (at least [`LEAD_LEN`]).
fn version_of(lead: &[u8]) -> Result<u32, ModelFileError> {
    if lead.len() < MAGIC.len() || &lead[..MAGIC.len()] != MAGIC {
        return Err(ModelFileError::Magic);
    }
    if lead.len() < LEAD_LEN {
        return Err(ModelFileError::Truncated {
            expected: LEAD_LEN as u64,
            found: lead.len() as u64,
        });
    }
    let version = u32::from_le_bytes(lead[8..12].try_into().expect("4 bytes"));
    if !(1..=FILE_FORMAT_VERSION).contains(&version) {
        return Err(ModelFileError::Version {
            found: version,
            expected: FILE_FORMAT_VERSION,
        });
    }
    Ok(version)
}

/// A section's length and CRC-32 from its header.
fn section_header(header: &[u8; SECTION_HEADER_LEN]) -> (u64, u32) {
    let len = u64::from_le_bytes(header[..8].try_into().expect("8 bytes"));
    (
        len,
        u32::from_le_bytes(header[8..].try_into().expect("4 bytes")),
    )
}

/// Checks a section's bytes against the CRC-32 of its header.
fn check(section: &[u8], stored: u32) -> Result<(), ModelFileError> {
    let computed = crc32(section);
    if computed != stored {
        return Err(ModelFileError::Checksum { stored, computed });
    }
    Ok(())
}

/// Reads the next section of a file of `file_len` bytes from `reader`, at `*at`, checked.
fn read_section(
    reader: &mut impl Read,
    at: &mut u64,
    file_len: u64,
) -> Result<Vec<u8>, ModelFileError> {
    let (len, stored) = read_section_header(reader, at, file_len)?;
    if file_len - *at < len {
        return Err(ModelFileError::Truncated {
            expected: at.saturating_add(len),
            found: file_len,
        });
    }
    let mut section = vec![0; len as usize];
    reader.read_exact(&mut section)?;
    *at += len;
    check(&section, stored)?;
    Ok(section)
}

/// Reads a section's header at `*at` of a file of `file_len` bytes: `(length, CRC-32)`.
fn read_section_header(
    reader: &mut impl Read,
    at: &mut u64,
    file_len: u64,
) -> Result<(u64, u32), ModelFileError> {
    let end = *at + SECTION_HEADER_LEN as u64;
    if file_len < end {
        return Err(ModelFileError::Truncated {
            expected: end,
            found: file_len,
        });
    }
    let mut header = [0; SECTION_HEADER_LEN];
    reader.read_exact(&mut header)?;
    *at = end;
    Ok(section_header(&header))
}

/// Splits a head section into the hand layout and the expert's head, refusing another hand.
fn split_head<'a>(head: &'a [u8], hand: &HandLayout) -> Result<&'a [u8], ModelFileError> {
    let (saved, rest) = postcard::take_from_bytes::<HandLayout>(head)
        .map_err(|e| ModelFileError::HandRecord(e.to_string()))?;
    if saved != *hand {
        return Err(ModelFileError::Hand {
            saved: Box::new(saved),
            configured: Box::new(hand.clone()),
        });
    }
    Ok(rest)
}

/// Checks and decodes an expert file, refusing an expert learned from another hand than
/// `hand`; the expert is whole (with its training state). Every section is checked.
pub fn decode(bytes: &[u8], hand: &HandLayout) -> Result<Expert, ModelFileError> {
    if version_of(bytes)? < 3 {
        return decode_single(bytes, hand);
    }
    let file_len = bytes.len() as u64;
    let (mut reader, mut at) = (&bytes[LEAD_LEN..], LEAD_LEN as u64);
    let head = read_section(&mut reader, &mut at, file_len)?;
    read_section(&mut reader, &mut at, file_len)?;
    let training = read_section(&mut reader, &mut at, file_len)?;
    if at < file_len {
        return Err(ModelFileError::Trailing(file_len - at));
    }
    let head = split_head(&head, hand)?;
    let model = StorkGp::from_bytes(&training).map_err(RegistryError::from)?;
    Ok(Expert::from_head(head, model)?)
}

/// Reads an expert file of `file_len` bytes from `reader` for an expert without its training
/// state, predicting in single precision: of the current layout, the head and the prediction
/// sections only (each checked; the training state's section is checked when [`decode`] reads
/// it, its length against the file's here); of an older layout, the whole file, whose expert
/// then gives up its training state. Refuses an expert learned from another hand than `hand`.
pub fn decode_for_prediction(
    reader: &mut impl Read,
    file_len: u64,
    hand: &HandLayout,
) -> Result<Expert, ModelFileError> {
    let mut lead = [0; LEAD_LEN];
    let n = LEAD_LEN.min(usize::try_from(file_len).unwrap_or(LEAD_LEN));
    reader.read_exact(&mut lead[..n])?;
    if version_of(&lead[..n])? < 3 {
        let mut bytes = lead.to_vec();
        reader.read_to_end(&mut bytes)?;
        let mut expert = decode_single(&bytes, hand)?;
        expert.model_mut().set_prediction_precision(Precision::F32);
        expert.release_training_state();
        return Ok(expert);
    }
    let mut at = LEAD_LEN as u64;
    let head = read_section(reader, &mut at, file_len)?;
    let prediction = read_section(reader, &mut at, file_len)?;
    let (len, _) = read_section_header(reader, &mut at, file_len)?;
    match file_len - at {
        rest if rest < len => {
            return Err(ModelFileError::Truncated {
                expected: at.saturating_add(len),
                found: file_len,
            })
        }
        rest if rest > len => return Err(ModelFileError::Trailing(rest - len)),
        _ => {}
    }
    let head = split_head(&head, hand)?;
    let model = StorkGp::from_prediction_bytes(&prediction).map_err(RegistryError::from)?;
    Ok(Expert::from_head(head, model)?)
}

/// [`decode`] of layout version 1 or 2: one payload.
fn decode_single(bytes: &[u8], hand: &HandLayout) -> Result<Expert, ModelFileError> {
    if bytes.len() < HEADER_LEN {
        return Err(ModelFileError::Truncated {
            expected: HEADER_LEN as u64,
            found: bytes.len() as u64,
        });
    }
    let version = version_of(bytes)?;
    let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let stored = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
    let body = &bytes[HEADER_LEN..];
    let found = body.len() as u64;
    if found < len {
        return Err(ModelFileError::Truncated {
            expected: (HEADER_LEN as u64).saturating_add(len),
            found: bytes.len() as u64,
        });
    }
    if found > len {
        return Err(ModelFileError::Trailing(found - len));
    }
    check(body, stored)?;
    let expert = match version {
        1 if HandLayout::icub() == *hand => body,
        1 => {
            return Err(ModelFileError::Hand {
                saved: Box::new(HandLayout::icub()),
                configured: Box::new(hand.clone()),
            })
        }
        _ => split_head(body, hand)?,
    };
    Ok(Expert::from_bytes(expert)?)
}

/// The file name of a class's expert: the label with every byte outside `[A-Za-z0-9_.-]`
/// written as `%XX`, plus `.expert` (a leading `.` is escaped too, so no file is hidden).
pub fn file_name(label: &str) -> String {
    let mut name = String::with_capacity(label.len() + 8);
    for (i, b) in label.bytes().enumerate() {
        if b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || (b == b'.' && i > 0) {
            name.push(b as char);
        } else {
            name.push_str(&format!("%{b:02X}"));
        }
    }
    name + "." + EXTENSION
}

/// The label a file name stands for (`None` for other files or a malformed escape).
pub fn label_of(file_name: &str) -> Option<String> {
    let stem = file_name.strip_suffix(&format!(".{EXTENSION}"))?;
    let mut bytes = Vec::with_capacity(stem.len());
    let mut it = stem.bytes();
    while let Some(b) = it.next() {
        if b == b'%' {
            let hex = [it.next()?, it.next()?];
            bytes.push(u8::from_str_radix(std::str::from_utf8(&hex).ok()?, 16).ok()?);
        } else {
            bytes.push(b);
        }
    }
    String::from_utf8(bytes).ok().filter(|l| !l.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classifier::ExpertRegistry;
    use crate::config::Config;

    fn expert() -> Expert {
        let cfg = Config::from_yaml("expert: {capacity: 10}").unwrap();
        let mut reg = ExpertRegistry::new(cfg.expert().clone());
        reg.get_or_create("blue bear").unwrap();
        let grasp: Vec<Vec<f64>> = (0..6).map(|t| vec![t as f64; 34]).collect();
        reg.experts_mut()[0].learn_grasp(&grasp).unwrap();
        reg.forget("blue bear").unwrap()
    }

    #[test]
    fn crc_of_the_check_string() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        // The same as the bytewise definition, at every length and alignment.
        let bytewise = |bytes: &[u8]| {
            let mut c = !0u32;
            for &b in bytes {
                c ^= u32::from(b);
                for _ in 0..8 {
                    c = if c & 1 != 0 {
                        0xEDB8_8320 ^ (c >> 1)
                    } else {
                        c >> 1
                    };
                }
            }
            !c
        };
        let data: Vec<u8> = (0..3000u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        for (start, len) in [(0, 0), (0, 1), (3, 17), (1, 64), (5, 1000), (0, 3000)] {
            let part = &data[start..start + len];
            assert_eq!(crc32(part), bytewise(part), "{start} {len}");
        }
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn round_trip_and_every_damage_is_detected() {
        let e = expert();
        let icub = HandLayout::icub();
        let bytes = encode(&e, &icub);
        let back = decode(&bytes, &icub).unwrap();
        assert_eq!(back.to_bytes(), e.to_bytes());
        for cut in [0, 5, HEADER_LEN - 1, HEADER_LEN, bytes.len() - 1] {
            assert!(decode(&bytes[..cut], &icub).is_err(), "cut at {cut}");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(matches!(
            decode(&longer, &icub),
            Err(ModelFileError::Trailing(1))
        ));
        for i in (0..bytes.len()).step_by(7) {
            let mut flipped = bytes.clone();
            flipped[i] ^= 0x10;
            assert!(
                decode(&flipped, &icub).is_err(),
                "bit flip at byte {i} went unnoticed"
            );
        }
        let mut v4 = bytes.clone();
        v4[8] = 4;
        let e = decode(&v4, &icub).unwrap_err().to_string();
        assert!(e.contains("layout version 4"), "{e}");
    }

    #[test]
    fn an_expert_of_another_hand_is_refused_naming_both() {
        let e = expert();
        let icub = HandLayout::icub();
        let mut three = icub.clone();
        three.name = "three_finger".into();
        three.joints.truncate(6);
        three.patches.truncate(3);
        let err = decode(&encode(&e, &icub), &three).unwrap_err().to_string();
        assert_eq!(
            err,
            "expert learned with hand profile icub_right_hand (9 joints, 34 values; patches \
             thumb 12, index 12, middle 12, ring 12, little 12), the configuration's hand \
             profile is three_finger (6 joints, 21 values; patches thumb 12, index 12, middle 12)"
        );
        // A file of layout version 1 holds an iCub expert.
        let v1 = frame_version(1, &e.to_bytes());
        assert_eq!(decode(&v1, &icub).unwrap().to_bytes(), e.to_bytes());
        assert!(matches!(
            decode(&v1, &three),
            Err(ModelFileError::Hand { .. })
        ));
    }

    /// Predictions of `e` over a few windows: every mean and variance, as bits.
    fn predictions(e: &mut Expert) -> Vec<u64> {
        let model = e.model_mut();
        model.reset_window();
        let mut mean = vec![0.0; 34];
        let mut out = Vec::new();
        for t in 0..5 {
            model.push(&vec![t as f64 * 0.7 - 1.0; 34]);
            let var = model.predict(&mut mean);
            out.extend(mean.iter().chain([&var]).map(|v| v.to_bits()));
        }
        model.reset_window();
        out
    }

    #[test]
    fn the_prediction_sections_give_an_expert_that_predicts_the_same() {
        let mut e = expert();
        e.record_own_score(-2.5);
        let icub = HandLayout::icub();
        let bytes = encode(&e, &icub);
        assert_eq!(encode(&decode(&bytes, &icub).unwrap(), &icub), bytes);
        let read = |b: &[u8]| decode_for_prediction(&mut &b[..], b.len() as u64, &icub);
        let mut released = read(&bytes).unwrap();
        assert!(!released.has_training_state());
        assert_eq!(released.head_bytes(), e.head_bytes());
        e.model_mut().set_prediction_precision(Precision::F32);
        assert_eq!(predictions(&mut released), predictions(&mut e));
        // A file of layout version 2 gives the same.
        let mut payload = hand_record(&icub);
        payload.extend_from_slice(&e.to_bytes());
        let mut from_v2 = read(&frame(&payload)).unwrap();
        assert!(!from_v2.has_training_state());
        assert_eq!(predictions(&mut from_v2), predictions(&mut e));

        // Damage to the head or the prediction is found reading them; to the training state,
        // reading it; a file cut short or grown, either way.
        let lens: Vec<usize> = {
            let (mut at, mut lens) = (LEAD_LEN, Vec::new());
            for _ in 0..3 {
                let len = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
                lens.push(len);
                at += SECTION_HEADER_LEN + len;
            }
            lens
        };
        let training_at = LEAD_LEN + 3 * SECTION_HEADER_LEN + lens[0] + lens[1];
        for i in (0..bytes.len()).step_by(5) {
            let mut flipped = bytes.clone();
            flipped[i] ^= 0x08;
            assert!(decode(&flipped, &icub).is_err(), "flip at {i}");
            // The training section's CRC-32 and bytes are read only by `decode`.
            assert_eq!(read(&flipped).is_err(), i < training_at - 4, "flip at {i}");
        }
        for cut in [0, 7, LEAD_LEN, training_at - 1, bytes.len() - 1] {
            assert!(read(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(matches!(read(&longer), Err(ModelFileError::Trailing(1))));
        let e = read(&bytes[..bytes.len() - 3]).unwrap_err().to_string();
        assert!(e.contains("cut short"), "{e}");
    }

    #[test]
    fn a_header_announcing_any_length_is_an_error() {
        // A model_snapshot fuzz seed: the announced length must not overflow the sum.
        let mut bytes = encode(&expert(), &HandLayout::icub());
        bytes[12..20].copy_from_slice(&u64::MAX.to_le_bytes());
        let e = decode(&bytes, &HandLayout::icub()).unwrap_err().to_string();
        assert!(e.contains(&format!("announces {}", u64::MAX)), "{e}");
        let n = bytes.len() as u64;
        let e = decode_for_prediction(&mut &bytes[..], n, &HandLayout::icub()).unwrap_err();
        assert!(e.to_string().contains("cut short"), "{e}");
        let mut v2 = frame(&[]);
        v2[12..20].copy_from_slice(&u64::MAX.to_le_bytes());
        let e = decode(&v2, &HandLayout::icub()).unwrap_err().to_string();
        assert!(e.contains(&format!("announces {}", u64::MAX)), "{e}");
    }

    #[test]
    fn file_names_escape_and_invert() {
        for label in [
            "book",
            "blue bear",
            "a/b",
            ".hidden",
            "книга",
            "x%y",
            "v1.2",
        ] {
            let name = file_name(label);
            assert!(name.ends_with(".expert") && !name.starts_with('.') && !name.contains('/'));
            assert_eq!(label_of(&name).as_deref(), Some(label), "{name}");
        }
        assert_eq!(file_name("blue bear"), "blue%20bear.expert");
        assert_eq!(label_of("book.txt"), None);
        assert_eq!(label_of("bad%G1.expert"), None);
        assert_eq!(label_of(".expert"), None);
    }
}
