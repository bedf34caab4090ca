//! The on-disk format of one class's expert, so that a file cut short or bit-flipped is detected
//! before it is trusted: a magic tag, a format version, the payload length and a CRC-32 of the
//! payload, then the payload: the hand profile's layout the expert learned from
//! ([`HandLayout`], postcard), then the expert ([`Expert::to_bytes`]). An expert of another
//! hand is refused. Writing files (atomically) is the caller's job; this module only encodes,
//! checks and decodes bytes, and names files.

use crate::classifier::{Expert, RegistryError};
use crate::tactile::HandLayout;
use thiserror::Error;

/// First bytes of every expert file.
pub const MAGIC: &[u8; 8] = b"STORKEXP";
/// Version of the file layout. Version 1 files hold no hand layout: their experts are of the
/// iCub right hand, and load as such.
pub const FILE_FORMAT_VERSION: u32 = 2;
/// File name extension of expert files.
pub const EXTENSION: &str = "expert";
const HEADER_LEN: usize = 8 + 4 + 8 + 4;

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

/// The bytes of an expert file of an expert learned from `hand`.
pub fn encode(expert: &Expert, hand: &HandLayout) -> Vec<u8> {
    let mut payload = hand_record(hand);
    payload.extend_from_slice(&expert.to_bytes());
    frame(&payload)
}

/// The hand layout as the payload of an expert file starts with it.
pub fn hand_record(hand: &HandLayout) -> Vec<u8> {
    postcard::to_stdvec(hand).expect("serialising to memory cannot fail")
}

/// The bytes of an expert file around an already serialised payload (a [`HandLayout`], then
/// [`Expert::to_bytes`]): the header with the payload's length and CRC-32, then the payload.
/// [`decode`] checks the frame, then decodes the payload, so any bytes framed here reach the
/// payload decoder.
pub fn frame(payload: &[u8]) -> Vec<u8> {
    frame_version(FILE_FORMAT_VERSION, payload)
}

/// [`frame`] with a given layout version.
fn frame_version(version: u32, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// Checks and decodes an expert file, refusing an expert learned from another hand than
/// `hand`.
pub fn decode(bytes: &[u8], hand: &HandLayout) -> Result<Expert, ModelFileError> {
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(ModelFileError::Magic);
    }
    if bytes.len() < HEADER_LEN {
        return Err(ModelFileError::Truncated {
            expected: HEADER_LEN as u64,
            found: bytes.len() as u64,
        });
    }
    let word = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes"));
    let version = word(8);
    if !(1..=FILE_FORMAT_VERSION).contains(&version) {
        return Err(ModelFileError::Version {
            found: version,
            expected: FILE_FORMAT_VERSION,
        });
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let stored = word(20);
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
    let computed = crc32(body);
    if computed != stored {
        return Err(ModelFileError::Checksum { stored, computed });
    }
    let (saved, expert) = match version {
        1 => (HandLayout::icub(), body),
        _ => postcard::take_from_bytes::<HandLayout>(body)
            .map_err(|e| ModelFileError::HandRecord(e.to_string()))?,
    };
    if saved != *hand {
        return Err(ModelFileError::Hand {
            saved: Box::new(saved),
            configured: Box::new(hand.clone()),
        });
    }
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
        let mut v3 = bytes.clone();
        v3[8] = 3;
        let e = decode(&v3, &icub).unwrap_err().to_string();
        assert!(e.contains("layout version 3"), "{e}");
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

    #[test]
    fn a_header_announcing_any_length_is_an_error() {
        // A model_snapshot fuzz seed: the announced length must not overflow the sum.
        let mut bytes = encode(&expert(), &HandLayout::icub());
        bytes[12..20].copy_from_slice(&u64::MAX.to_le_bytes());
        let e = decode(&bytes, &HandLayout::icub()).unwrap_err().to_string();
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
