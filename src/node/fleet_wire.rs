//! The wire form of a fleet record (`stork_msgs/FleetRecord`, mirrored in
//! [`crate::interface::fleet`]), the checks a record read from the fleet topic passes before it
//! is taken in, and the records' random ids.

use crate::classifier::{ClassScore, GraspRecord};
use crate::fleet::{self, Change, FleetRecord, RecordId, Stamp};
use crate::interface::fleet as wire;
use crate::tactile::HandLayout;
use thiserror::Error;

/// A random version-4 UUID, from the standard library's randomly keyed hasher (seeded by the
/// operating system once per process), the wall clock and a per-process count.
pub fn random_id() -> RecordId {
    use std::hash::{BuildHasher, Hasher};
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNT: AtomicU64 = AtomicU64::new(0);
    let n = COUNT.fetch_add(1, Ordering::Relaxed);
    let now = crate::clock::system_now_ns();
    let half = |salt: u64| {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u64(salt);
        h.write_u64(n);
        h.write_u64(now);
        h.write_u32(std::process::id());
        h.finish()
    };
    let mut id = [0u8; 16];
    id[..8].copy_from_slice(&half(0x5eed).to_le_bytes());
    id[8..].copy_from_slice(&half(0xfee1).to_le_bytes());
    id[6] = (id[6] & 0x0f) | 0x40;
    id[8] = (id[8] & 0x3f) | 0x80;
    id
}

/// A fleet message that is not taken in.
#[derive(Debug, Error)]
pub enum RecordRefused {
    /// Made with another hand profile.
    #[error(
        "record {id} from {origin} was made with hand profile {theirs}, this node's is {ours}"
    )]
    OtherHand {
        /// The record's id.
        id: String,
        /// Its origin.
        origin: String,
        /// Its hand profile (name and layout).
        theirs: String,
        /// This node's.
        ours: String,
    },
    /// Fields that do not make a record.
    #[error("record {id:?} from {origin:?} is malformed: {why}")]
    Malformed {
        /// The record's id as sent.
        id: String,
        /// Its origin as sent.
        origin: String,
        /// What is wrong.
        why: String,
    },
}

/// The wire form of a record made with `hand`.
pub fn to_wire(r: &FleetRecord, hand: &HandLayout) -> wire::FleetRecord {
    let dim = hand.obs_dim();
    let mut m = wire::FleetRecord {
        id: fleet::id_text(&r.id),
        origin: r.origin.clone(),
        origin_grasp: r.origin_grasp,
        stamp_ns: r.stamp.physical_ns,
        stamp_counter: r.stamp.counter,
        hand_profile: hand.name.clone(),
        hand_layout: crate::model_file::hand_record(hand),
        observation_size: dim as u32,
        ..Default::default()
    };
    match &r.change {
        Change::Teach { label, grasp } => {
            m.kind = wire::FleetRecord::TEACH;
            m.label = label.clone();
            m.observations = grasp.observations.concat();
            m.scored_steps = grasp.scored_steps;
            for s in &grasp.scores {
                m.score_classes.push(s.class.clone());
                m.score_mean_log_likelihoods.push(s.mean_log_likelihood);
                match s.is_exact() {
                    true => m.score_squared_errors.extend_from_slice(&s.squared_errors),
                    false => m
                        .score_squared_errors
                        .resize(m.score_squared_errors.len() + dim, 0.0),
                }
                m.score_bounded.push(!s.is_exact());
                m.score_checkpoint_counts.push(s.checkpoints.len() as u32);
                m.score_checkpoints.extend_from_slice(&s.checkpoints);
            }
        }
        Change::Forget { label } => {
            m.kind = wire::FleetRecord::FORGET;
            m.label = label.clone();
        }
    }
    m
}

/// A record from its wire form, refused unless made with `hand` and whole.
pub fn from_wire(m: &wire::FleetRecord, hand: &HandLayout) -> Result<FleetRecord, RecordRefused> {
    let malformed = |why: String| RecordRefused::Malformed {
        id: m.id.chars().take(64).collect(),
        origin: m.origin.chars().take(128).collect(),
        why,
    };
    let theirs = postcard::from_bytes::<HandLayout>(&m.hand_layout).ok();
    if theirs.as_ref() != Some(hand) {
        return Err(RecordRefused::OtherHand {
            id: m.id.chars().take(64).collect(),
            origin: m.origin.chars().take(128).collect(),
            theirs: theirs.map_or_else(
                || format!("{:?} (its layout does not decode)", m.hand_profile),
                |h| h.to_string(),
            ),
            ours: hand.to_string(),
        });
    }
    let id = fleet::parse_id(&m.id).ok_or_else(|| malformed("the id is not a UUID".into()))?;
    if m.origin.is_empty() || m.origin.len() > 256 || m.origin.chars().any(char::is_control) {
        return Err(malformed(
            "the origin must be 1-256 characters, none a control".into(),
        ));
    }
    crate::classifier::validate_label(&m.label).map_err(|e| malformed(e.to_string()))?;
    let stamp = Stamp {
        physical_ns: m.stamp_ns,
        counter: m.stamp_counter,
    };
    let change = match m.kind {
        wire::FleetRecord::FORGET => Change::Forget {
            label: m.label.clone(),
        },
        wire::FleetRecord::TEACH => Change::Teach {
            label: m.label.clone(),
            grasp: grasp_of(m, hand.obs_dim()).map_err(malformed)?,
        },
        k => {
            return Err(malformed(format!(
                "kind {k} is neither TEACH (0) nor FORGET (1)"
            )))
        }
    };
    Ok(FleetRecord {
        id,
        origin: m.origin.clone(),
        origin_grasp: m.origin_grasp,
        stamp,
        change,
    })
}

/// Most classes a record's grasp may be scored with.
pub const MAX_SCORED_CLASSES: usize = 100_000;

/// The grasp of a teaching's wire form, its sizes checked against `dim` values per row.
fn grasp_of(m: &wire::FleetRecord, dim: usize) -> Result<GraspRecord, String> {
    if m.observation_size as usize != dim || dim == 0 {
        return Err(format!(
            "observation_size is {}, an observation of this hand has {dim} values",
            m.observation_size
        ));
    }
    let rows = m.observations.len() / dim;
    if rows > crate::classifier::MAX_GRASP_STEPS {
        return Err(format!(
            "{rows} observations, more than a grasp holds ({})",
            crate::classifier::MAX_GRASP_STEPS
        ));
    }
    if !m.observations.len().is_multiple_of(dim) {
        return Err(format!(
            "{} observation values are not rows of {dim}",
            m.observations.len()
        ));
    }
    let n = m.score_classes.len();
    if n > MAX_SCORED_CLASSES {
        return Err(format!(
            "scores of {n} classes, more than {MAX_SCORED_CLASSES}"
        ));
    }
    let checkpoints: usize = m.score_checkpoint_counts.iter().map(|&c| c as usize).sum();
    if m.score_mean_log_likelihoods.len() != n
        || m.score_squared_errors.len() != n * dim
        || m.score_checkpoint_counts.len() != n
        || m.score_checkpoints.len() != checkpoints
        || m.score_bounded.len() != n
    {
        return Err(format!(
            "the scores of {n} classes need {n} means, {} squared errors, {n} checkpoint counts, \
             as many checkpoints as they sum to ({checkpoints}) and {n} bounded flags; got {}, \
             {}, {}, {} and {}",
            n * dim,
            m.score_mean_log_likelihoods.len(),
            m.score_squared_errors.len(),
            m.score_checkpoint_counts.len(),
            m.score_checkpoints.len(),
            m.score_bounded.len()
        ));
    }
    let all = m
        .observations
        .iter()
        .chain(&m.score_mean_log_likelihoods)
        .chain(&m.score_squared_errors);
    if all.clone().any(|v| !v.is_finite()) {
        return Err("observations and scores must be finite".into());
    }
    let mut at = 0;
    let scores = (0..n)
        .map(|k| {
            let c = m.score_checkpoint_counts[k] as usize;
            let s = ClassScore {
                class: m.score_classes[k].clone(),
                mean_log_likelihood: m.score_mean_log_likelihoods[k],
                squared_errors: match m.score_bounded[k] {
                    false => m.score_squared_errors[k * dim..(k + 1) * dim].to_vec(),
                    true => Vec::new(),
                },
                checkpoints: m.score_checkpoints[at..at + c].to_vec(),
            };
            at += c;
            s
        })
        .collect();
    Ok(GraspRecord {
        observations: m.observations.chunks(dim).map(<[f64]>::to_vec).collect(),
        scored_steps: m.scored_steps,
        scores,
    })
}
