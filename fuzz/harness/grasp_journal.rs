//! Fuzz body: the loader of a journalled finished grasp (`stork::grasp_journal`: header, length,
//! CRC-32, payload with its hand layout), under the iCub hand. Each input is tried as a whole
//! file and, so that mutations reach the payload decoder, with its payload re-framed under a
//! valid checksum. Whatever loads must encode back to the same entry, and its grasp must be one
//! the node can restore and learn.

use stork::classifier::ExpertRegistry;
use stork::config::Config;
use stork::grasp_journal::{decode, encode, JournalEntry, FORMAT_VERSION, MAGIC};
use stork::model_file::crc32;
use stork::tactile::HandLayout;

/// Header bytes of a grasp file: magic, version, length, CRC-32.
const HEADER_LEN: usize = 24;

/// Runs one input; panics only if the library breaks a rule it promises.
pub fn run(data: &[u8]) {
    let icub = HandLayout::icub();
    if let Ok(entry) = decode(data, &icub) {
        use_entry(entry);
    }
    let payload = if data.starts_with(MAGIC) && data.len() >= HEADER_LEN {
        &data[HEADER_LEN..]
    } else {
        data
    };
    let mut framed = Vec::with_capacity(HEADER_LEN + payload.len());
    framed.extend_from_slice(MAGIC);
    framed.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    framed.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    framed.extend_from_slice(&crc32(payload).to_le_bytes());
    framed.extend_from_slice(payload);
    match decode(&framed, &icub) {
        Ok(entry) => use_entry(entry),
        Err(e) => {
            let e = e.to_string();
            assert!(
                e.contains("payload") || e.contains("hand profile"),
                "framed: {e}"
            )
        }
    }
}

fn use_entry(entry: JournalEntry) {
    let icub = HandLayout::icub();
    let again = decode(&encode(&entry, &icub), &icub).expect("an encoded entry loads");
    assert_eq!(again.seq, entry.seq);
    assert_eq!(again.id, entry.id);
    assert_eq!(again.labelling, entry.labelling);
    assert_eq!(
        again.record.observations.len(),
        entry.record.observations.len()
    );
    // A small expert learns the grasp, or refuses it with a typed error; it never panics.
    let cfg = Config::from_yaml("expert: {capacity: 4, tau: 2}").unwrap();
    let mut reg = ExpertRegistry::new(cfg.expert().clone());
    reg.get_or_create("x").unwrap();
    let _ = reg.experts_mut()[0]
        .learn_grasp(&entry.record.observations[..entry.record.observations.len().min(64)]);
}
