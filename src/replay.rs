//! Replaying a bag of grasps through the node's pipeline, without DDS: the same message
//! handling, decisions and learning as `stork node`, grasp by grasp, with the recorded true label
//! taught after each grasp.
//!
//! Grasps can be replayed as recorded or shuffled; either way their messages are re-timed onto
//! one increasing clock and their grasp ids left to the pipeline (0 = the next free id). A replay
//! can be recorded: the re-timed inputs, every posterior, decision and label request, each at the
//! time of the input that produced it.

use crate::bag::{BagError, BagMessage, Stamped};
use crate::interface::msg::{GraspDecision, GraspEvent, Header, Time};
use crate::pipeline::{Input, InputError};
use crate::rng::SplitMix64;
use thiserror::Error;
#[cfg(feature = "node")]
use {
    crate::bag::BagWriter,
    crate::classifier::StorkTc,
    crate::config::Config,
    crate::interface::msg::StringMsg,
    crate::node::{store::Discard, NodeCore},
    crate::pipeline::Output,
};

/// A bag that cannot be replayed.
#[derive(Debug, Error)]
pub enum ReplayError {
    /// The bag's grasp structure is broken.
    #[error("bag message {index}: {what}")]
    Structure {
        /// Message index.
        index: usize,
        /// What is wrong.
        what: String,
    },
    /// The pipeline refused a recorded message.
    #[error("grasp {grasp} ({class}): {source}")]
    Input {
        /// Grasp number in replay order, 1-based.
        grasp: usize,
        /// Its class.
        class: String,
        /// The refusal.
        source: InputError,
    },
    /// A recorded grasp ended without a decision.
    #[error("grasp {grasp} ({class}): the grasp gave no decision")]
    NoDecision {
        /// Grasp number in replay order, 1-based.
        grasp: usize,
        /// Its class.
        class: String,
    },
    /// No sensor message of a grasp was taken: the bag does not fit the configuration (its
    /// hand profile, its pairing tolerance).
    #[error("grasp {grasp} ({class}): every sensor message was refused, the first: {first}")]
    AllRefused {
        /// Grasp number in replay order, 1-based.
        grasp: usize,
        /// Its class.
        class: String,
        /// The first refusal.
        first: String,
    },
    /// A recorded label could not be learned.
    #[cfg(feature = "node")]
    #[error("grasp {grasp} ({class}): label not learned: {source}")]
    Label {
        /// Grasp number in replay order, 1-based.
        grasp: usize,
        /// Its class.
        class: String,
        /// The refusal.
        source: crate::node::LabelRefused,
    },
    /// The recording could not be written.
    #[error("recording: {0}")]
    Record(#[from] BagError),
}

/// One recorded grasp: its messages from START to END and its true label.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedGrasp {
    /// START, joint and tactile states, END.
    pub messages: Vec<Stamped>,
    /// The label recorded after END.
    pub label: String,
}

/// Splits a bag into grasps (START ... END, then the label).
pub fn split_grasps(messages: &[Stamped]) -> Result<Vec<RecordedGrasp>, ReplayError> {
    let mut grasps = Vec::new();
    let mut current: Option<Vec<Stamped>> = None;
    let mut ended: Option<Vec<Stamped>> = None;
    let err = |index: usize, what: &str| ReplayError::Structure {
        index,
        what: what.to_string(),
    };
    for (i, m) in messages.iter().enumerate() {
        match &m.message {
            BagMessage::Event(e) if e.event == GraspEvent::START => {
                if current.is_some() || ended.is_some() {
                    return Err(err(
                        i,
                        "START before the previous grasp ended and was labelled",
                    ));
                }
                current = Some(vec![m.clone()]);
            }
            BagMessage::Event(e) if e.event == GraspEvent::END => {
                let mut g = current.take().ok_or_else(|| err(i, "END without START"))?;
                g.push(m.clone());
                ended = Some(g);
            }
            BagMessage::Event(e) => {
                return Err(err(i, &format!("unknown grasp event {}", e.event)))
            }
            BagMessage::Label(l) => {
                let g = ended
                    .take()
                    .ok_or_else(|| err(i, "a label outside a finished grasp"))?;
                grasps.push(RecordedGrasp {
                    messages: g,
                    label: l.data.clone(),
                });
            }
            BagMessage::Joint(_) | BagMessage::Tactile(_) => {
                if let Some(g) = current.as_mut() {
                    g.push(m.clone());
                }
            }
        }
    }
    if current.is_some() || ended.is_some() {
        return Err(err(
            messages.len(),
            "the bag ends inside a grasp or before its label",
        ));
    }
    Ok(grasps)
}

/// The outcome of one replayed grasp.
#[derive(Clone, Debug, PartialEq)]
pub struct GraspResult {
    /// True label.
    pub truth: String,
    /// The end-of-grasp decision.
    pub decision: GraspDecision,
    /// The early decision, if one was made.
    pub early: Option<GraspDecision>,
    /// Whether the label created a class.
    pub created: bool,
    /// Sensor messages of the grasp the pipeline refused (skipped, as the node does).
    pub refused: usize,
}

impl GraspResult {
    /// Whether the end decision was right.
    pub fn correct(&self) -> bool {
        self.decision.label == self.truth
    }
}

/// Seconds from a grasp's END to its recorded true label.
const LABEL_DELAY: f64 = 0.05;

fn shift(h: &mut Header, delta: f64) {
    h.stamp = Time::from_secs_f64(h.stamp.as_secs_f64() + delta);
}

/// The input a bag message is to the node's core (a recorded label is none: the replay
/// teaches it as a request).
pub fn input_of(message: &BagMessage) -> Option<Input<'_>> {
    match message {
        BagMessage::Joint(j) => Some(Input::JointState(j)),
        BagMessage::Tactile(t) => Some(Input::Tactile(t)),
        BagMessage::Event(e) => Some(Input::GraspEvent(e)),
        BagMessage::Label(_) => None,
    }
}

/// Replays grasps in order through a fresh node's core with `config` (no experts at start, a
/// store that keeps nothing), as `stork node` takes them: each message through
/// [`NodeCore::take`], each recorded label through [`NodeCore::serve`]. `on_grasp` sees each
/// result as it comes, and `record`, if given, gets every re-timed input and every posterior,
/// decision and label request (a writer with [`BagTopic::ALL`](crate::bag::BagTopic)).
/// Returns every result and the final classifier.
#[cfg(feature = "node")]
pub fn replay(
    config: &Config,
    grasps: &[&RecordedGrasp],
    mut record: Option<&mut BagWriter>,
    mut on_grasp: impl FnMut(usize, &GraspResult),
) -> Result<(Vec<GraspResult>, StorkTc), ReplayError> {
    let (mut core, _) = NodeCore::new(config, Discard, Vec::new(), Vec::new());
    let mut out = Vec::new();
    let mut results = Vec::with_capacity(grasps.len());
    let mut clock = crate::bag::START_TIME;
    for (k, g) in grasps.iter().enumerate() {
        let input = |source| ReplayError::Input {
            grasp: k + 1,
            class: g.label.clone(),
            source,
        };
        let retimed = retime(g, clock);
        out.clear();
        // Tactile messages taken: the grasp's steps.
        let (mut refused, mut taken, mut first_refusal) = (0, 0, None);
        for (t, message) in &retimed.messages {
            let before = out.len();
            if let Some(i) = input_of(message) {
                match (core.take(i, &mut out), i) {
                    // A refused event stops the replay; refused sensor messages are skipped and
                    // counted, as the node does.
                    (Err(e), Input::GraspEvent(_)) => return Err(input(e)),
                    (Err(e), _) => {
                        refused += 1;
                        first_refusal.get_or_insert_with(|| e.to_string());
                    }
                    (Ok(()), Input::Tactile(_)) => taken += 1,
                    (Ok(()), _) => {}
                }
            }
            if let Some(w) = record.as_deref_mut() {
                w.put_message(*t, message)?;
                for o in &out[before..] {
                    match o {
                        Output::Posterior(post) => w.put_posterior(*t, post)?,
                        Output::Decision(d) => w.put_decision(*t, d)?,
                        Output::LabelRequest(r) => w.put_label_request(*t, r)?,
                        Output::Refused(_) | Output::Reanchored { .. } => {}
                    }
                }
            }
        }
        if let Some(w) = record.as_deref_mut() {
            // The true label, shortly after END, as a bag of grasps carries it.
            let label = StringMsg {
                data: g.label.clone(),
            };
            w.put_message(retimed.label_time, &BagMessage::Label(label))?;
        }
        clock = retimed.next_clock;
        if let (0, Some(first)) = (taken, first_refusal) {
            return Err(ReplayError::AllRefused {
                grasp: k + 1,
                class: g.label.clone(),
                first,
            });
        }
        refused += out
            .iter()
            .filter(|o| matches!(o, Output::Refused(_)))
            .count();
        let decisions: Vec<&GraspDecision> = out
            .iter()
            .filter_map(|o| match o {
                Output::Decision(d) => Some(d),
                Output::Posterior(_)
                | Output::LabelRequest(_)
                | Output::Refused(_)
                | Output::Reanchored { .. } => None,
            })
            .collect();
        let decision = decisions
            .iter()
            .rev()
            .find(|d| !d.early)
            .map(|d| (*d).clone())
            .ok_or_else(|| ReplayError::NoDecision {
                grasp: k + 1,
                class: g.label.clone(),
            })?;
        let early = decisions.iter().find(|d| d.early).map(|d| (*d).clone());
        let learned = core.label(0, &g.label).map_err(|e| ReplayError::Label {
            grasp: k + 1,
            class: g.label.clone(),
            source: e,
        })?;
        let r = GraspResult {
            truth: g.label.clone(),
            decision,
            early,
            created: learned.created,
            refused,
        };
        on_grasp(k, &r);
        results.push(r);
    }
    Ok((results, core.pipeline().classifier().clone()))
}

/// A grasp's messages moved onto the replay's clock.
#[derive(Clone, Debug)]
pub struct Retimed {
    /// Log time (ns) and message, headers shifted and grasp ids left to the pipeline (0).
    pub messages: Vec<(u64, BagMessage)>,
    /// Log time (ns) of the true label, shortly after END.
    pub label_time: u64,
    /// The clock (s) at which the next grasp starts.
    pub next_clock: f64,
}

/// Moves a grasp's messages so that it starts at `clock` (seconds).
pub fn retime(g: &RecordedGrasp, clock: f64) -> Retimed {
    let first = g.messages.first().map_or(0.0, |m| m.log_time as f64 * 1e-9);
    let last = g
        .messages
        .last()
        .map_or(first, |m| m.log_time as f64 * 1e-9);
    let delta = clock - first;
    let delta_ns = (delta * 1e9).round() as i64;
    let messages = g
        .messages
        .iter()
        .map(|m| {
            let mut message = m.message.clone();
            match &mut message {
                BagMessage::Joint(j) => shift(&mut j.header, delta),
                BagMessage::Tactile(t) => shift(&mut t.header, delta),
                BagMessage::Event(e) => {
                    shift(&mut e.header, delta);
                    e.grasp_id = 0;
                }
                BagMessage::Label(_) => {}
            }
            ((m.log_time as i64 + delta_ns).max(0) as u64, message)
        })
        .collect();
    Retimed {
        messages,
        label_time: ((last + delta + LABEL_DELAY) * 1e9).round().max(0.0) as u64,
        next_clock: clock + last - first + crate::bag::GRASP_GAP,
    }
}

/// The order of replay: as recorded, or shuffled with a seed.
pub fn order(n: usize, shuffled: Option<u64>) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..n).collect();
    if let Some(seed) = shuffled {
        SplitMix64::new(seed).shuffle(&mut idx);
    }
    idx
}
