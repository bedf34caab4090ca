//! The node's logic without ROS or I/O: messages in, messages out. It pairs each tactile message
//! with the joint state closest to it in time, turns them into an observation, drives STORK-TC
//! through grasps (grasp events), and serves labels, class lists and forgetting. `stork node`
//! and `stork replay` are thin shells around it.
//!
//! Every bad input is refused with an [`InputError`] naming what was wrong and counted in
//! [`Counters`]; nothing is half-applied. Labels are transactional: [`Pipeline::prepare_label`]
//! trains the expert aside, the caller saves it durably, then [`Pipeline::commit_label`] puts it
//! in place.

use crate::classifier::{ClassifyError, Decision, Expert, GraspRecord, LearnOutcome, StorkTc};
use crate::config::{AutoGrasp, Config};
use crate::interfaces::{
    ClassPosterior, GraspDecision, GraspEvent, Header, JointState, ListClassesResponse,
    TactileState,
};
use crate::tactile::{FeatureExtractor, RawSlice, N_ENCODERS, N_FINGERS, TAXELS_PER_FINGER};
use std::collections::{BTreeMap, VecDeque};
use thiserror::Error;

/// A message the pipeline refuses.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum InputError {
    /// A configured joint is missing from a joint state.
    #[error("joint state has no joint {0:?} (configured in node.joint_names)")]
    MissingJoint(String),
    /// Names and positions of a joint state differ in length.
    #[error("joint state has {names} names but {positions} positions")]
    JointLengths {
        /// Names.
        names: usize,
        /// Positions.
        positions: usize,
    },
    /// A joint name appears twice.
    #[error("joint state lists joint {0:?} twice")]
    DuplicateJoint(String),
    /// A value is NaN or infinite.
    #[error("{what} is {value}: values must be finite")]
    NonFinite {
        /// Which value.
        what: String,
        /// The value.
        value: f64,
    },
    /// A stamp earlier than the previous one on the same topic.
    #[error("{topic} stamp {stamp:.6} s is earlier than the previous one, {previous:.6} s")]
    Backwards {
        /// Topic.
        topic: &'static str,
        /// The stamp.
        stamp: f64,
        /// The previous stamp.
        previous: f64,
    },
    /// A tactile message stamped exactly as the previous one: a repeat, which would count one
    /// step twice (joint states with equal stamps are harmless and kept).
    #[error(
        "{topic} stamp {stamp:.6} s repeats the previous one: a repeated message is not a new step"
    )]
    DuplicateStamp {
        /// Topic.
        topic: &'static str,
        /// The stamp.
        stamp: f64,
    },
    /// A fingertip name that is not configured.
    #[error("tactile state has an unknown fingertip {0:?} (configured: node.finger_names)")]
    UnknownFinger(String),
    /// A configured fingertip is missing.
    #[error("tactile state has no fingertip {0:?}")]
    MissingFinger(String),
    /// A fingertip appears twice.
    #[error("tactile state lists fingertip {0:?} twice")]
    DuplicateFinger(String),
    /// A fingertip with the wrong number of taxels.
    #[error("fingertip {finger:?} has {found} taxels, expected 12")]
    TaxelCount {
        /// Finger.
        finger: String,
        /// Taxels found.
        found: usize,
    },
    /// No joint state close enough in time.
    #[error("no joint state within {tolerance} s of the tactile stamp {stamp:.6} s")]
    Unpaired {
        /// Tactile stamp.
        stamp: f64,
        /// Tolerance.
        tolerance: f64,
    },
    /// A grasp event with an unknown code.
    #[error("grasp event {0} is neither START (0) nor END (1)")]
    UnknownEvent(u8),
    /// START while a grasp is in progress.
    #[error("grasp {new} starts while grasp {current} is in progress: end it first")]
    NestedStart {
        /// Grasp in progress.
        current: u64,
        /// Grasp announced.
        new: u64,
    },
    /// END without a grasp in progress.
    #[error("grasp {0} ends but no grasp is in progress")]
    EndWithoutStart(u64),
    /// END for another grasp than the one in progress.
    #[error("grasp {ended} ends but grasp {current} is in progress")]
    WrongEnd {
        /// Grasp in progress.
        current: u64,
        /// Grasp ended.
        ended: u64,
    },
    /// A grasp id of a finished grasp still kept for a label.
    #[error(
        "grasp id {0} belongs to a finished grasp: ids must be new (or 0 for the next free one)"
    )]
    ReusedId(u64),
    /// The classifier refused (e.g. a non-finite observation).
    #[error("{0}")]
    Classifier(String),
}

impl InputError {
    /// A short key for counting, e.g. `missing_joint`.
    pub fn key(&self) -> &'static str {
        match self {
            Self::MissingJoint(_) => "missing_joint",
            Self::JointLengths { .. } => "joint_lengths",
            Self::DuplicateJoint(_) => "duplicate_joint",
            Self::NonFinite { .. } => "non_finite",
            Self::Backwards { .. } => "backwards_stamp",
            Self::DuplicateStamp { .. } => "duplicate_stamp",
            Self::UnknownFinger(_) => "unknown_finger",
            Self::MissingFinger(_) => "missing_finger",
            Self::DuplicateFinger(_) => "duplicate_finger",
            Self::TaxelCount { .. } => "taxel_count",
            Self::Unpaired { .. } => "unpaired",
            Self::UnknownEvent(_) => "unknown_event",
            Self::NestedStart { .. } => "nested_start",
            Self::EndWithoutStart(_) => "end_without_start",
            Self::WrongEnd { .. } => "wrong_end",
            Self::ReusedId(_) => "reused_grasp_id",
            Self::Classifier(_) => "classifier",
        }
    }
}

/// A label that cannot be learned.
#[derive(Debug, Error)]
pub enum LabelError {
    /// No finished grasp has this id (never seen, or no longer kept).
    #[error("no finished grasp {0} is kept (unknown or expired)")]
    UnknownGrasp(u64),
    /// No grasp has finished yet.
    #[error("no grasp has finished yet")]
    NoFinishedGrasp,
    /// The grasp is still in progress.
    #[error("grasp {0} is in progress: label it after it ends")]
    InProgress(u64),
    /// The grasp was labelled already.
    #[error("grasp {grasp} is already labelled {label:?}")]
    AlreadyLabelled {
        /// Grasp id.
        grasp: u64,
        /// Its label.
        label: String,
    },
    /// The classifier refused (label rules, grasp in progress, grasp too short).
    #[error(transparent)]
    Classify(#[from] ClassifyError),
}

/// What the pipeline has seen and refused.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Counters {
    /// Joint states accepted.
    pub joint_states: u64,
    /// Tactile messages accepted.
    pub tactile: u64,
    /// Observations classified (tactile messages inside a grasp).
    pub observations: u64,
    /// Tactile messages outside any grasp (ignored).
    pub outside_grasp: u64,
    /// Tactile messages that arrived before their grasp's START but are stamped at or after
    /// it, classified in that grasp when the START came (counted in `observations`, not in
    /// `outside_grasp`).
    pub adopted: u64,
    /// Grasps finished.
    pub grasps: u64,
    /// Labels learned.
    pub labels: u64,
    /// Refused inputs, by [`InputError::key`].
    pub rejected: BTreeMap<&'static str, u64>,
}

impl Counters {
    /// All refused inputs.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }
}

/// A message to publish.
#[derive(Clone, Debug, PartialEq)]
pub enum Output {
    /// `/stork/posterior`.
    Posterior(ClassPosterior),
    /// `/stork/decision`.
    Decision(GraspDecision),
    /// A tactile message held for its joint state and then refused (counted like any refusal;
    /// the caller reports it as it reports the errors it is returned).
    Refused(InputError),
}

struct Finished {
    id: u64,
    record: GraspRecord,
    label: Option<String>,
}

/// A paired tactile message seen outside a grasp, kept in case its grasp's START arrives
/// after it.
struct Early {
    header: Header,
    encoders: [f64; N_ENCODERS],
    taxels: [[f64; TAXELS_PER_FINGER]; N_FINGERS],
}

/// A tactile message of the active grasp waiting for a joint state within the tolerance.
struct Held {
    header: Header,
    taxels: [[f64; TAXELS_PER_FINGER]; N_FINGERS],
}

struct Active {
    id: u64,
    decided: bool,
    novelty: f64,
    /// Started by contact (automatic boundaries), so it also ends by them.
    automatic: bool,
    /// Encoders and stamp when they last moved more than the tolerance.
    last_motion: Option<(f64, [f64; N_ENCODERS])>,
}

/// A label trained aside, waiting to be saved and committed.
#[derive(Debug)]
pub struct PendingLabel {
    grasp: u64,
    expert: Expert,
    outcome: LearnOutcome,
}

impl PendingLabel {
    /// The trained expert, to save.
    pub fn expert(&self) -> &Expert {
        &self.expert
    }

    /// What learning did.
    pub fn outcome(&self) -> &LearnOutcome {
        &self.outcome
    }

    /// The grasp labelled.
    pub fn grasp(&self) -> u64 {
        self.grasp
    }
}

/// The node's state.
pub struct Pipeline {
    tc: StorkTc,
    features: FeatureExtractor,
    joint_names: [String; N_ENCODERS],
    finger_names: [String; N_FINGERS],
    tolerance: f64,
    keep: usize,
    auto: AutoGrasp,
    /// An automatic start needs a release first after an automatic end (no restart on the
    /// same contact).
    armed: bool,
    /// The most recent joint states (stamp, values), oldest first, at most [`JOINT_HISTORY`].
    joints: VecDeque<(f64, [f64; N_ENCODERS])>,
    /// The most recent paired tactile messages outside a grasp, oldest first, at most
    /// [`EARLY_KEPT`].
    early: VecDeque<Early>,
    /// Tactile messages of the active grasp waiting for their joint state, oldest first, at
    /// most [`HELD_KEPT`].
    held: VecDeque<Held>,
    last_joint_stamp: Option<f64>,
    last_tactile_stamp: Option<f64>,
    active: Option<Active>,
    finished: VecDeque<Finished>,
    used_ids: u64,
    counters: Counters,
}

/// Joint states kept for pairing: a tactile message is paired with the one closest to it in
/// time, so one that arrives after newer joint states still finds its own. More than the node's
/// topic queue (100): the node drains queued joint states before tactile ones, so when it falls
/// a full queue behind, each tactile message's own joint state is still here.
pub const JOINT_HISTORY: usize = 128;

/// Paired tactile messages kept while no grasp is active. Topics are not ordered with each
/// other: a grasp's first sensor messages can reach the node before its START (on a loaded
/// machine, or when another process publishes the events). A START adopts the kept messages
/// stamped at or after its own stamp (not when its stamp is zero, i.e. unset), so the grasp
/// keeps every one of its steps.
pub const EARLY_KEPT: usize = 8;

/// Tactile messages of a grasp held for their joint state. A joint state can reach the node
/// after the tactile message it pairs with (they come on different topics): a tactile message
/// with no joint state within the tolerance waits while one may still come (no joint state
/// stamped beyond its stamp plus the tolerance yet), and later messages of the grasp wait
/// behind it so the steps stay in order. The oldest is refused as unpaired when more wait (64
/// is more than the default 0.05 s tolerance holds at 500 Hz); all are settled at the grasp's
/// END.
pub const HELD_KEPT: usize = 64;

/// Seconds of a header stamp.
fn stamp_of(h: &Header) -> f64 {
    h.stamp.as_secs_f64()
}

impl Pipeline {
    /// A pipeline with the configuration and the experts of `tc`.
    pub fn new(config: &Config, tc: StorkTc) -> Self {
        Self {
            tc,
            features: config.features.extractor(),
            joint_names: config.node.joint_names.clone(),
            finger_names: config.node.finger_names.clone(),
            tolerance: config.node.sync_tolerance,
            keep: config.node.finished_grasps_kept,
            auto: config.node.auto_grasp,
            armed: true,
            joints: VecDeque::with_capacity(JOINT_HISTORY),
            early: VecDeque::with_capacity(EARLY_KEPT),
            held: VecDeque::with_capacity(HELD_KEPT),
            last_joint_stamp: None,
            last_tactile_stamp: None,
            active: None,
            finished: VecDeque::new(),
            used_ids: 0,
            counters: Counters::default(),
        }
    }

    /// Applies the settings that may change while running: decision settings, the
    /// configuration of experts created from now on, the pairing tolerance, automatic grasp
    /// boundaries. Features, names and the experts already learned are left as they are.
    pub fn reconfigure(&mut self, config: &Config) {
        self.tc.set_params(config.decision);
        self.tc.set_expert_template(config.expert.clone());
        self.tolerance = config.node.sync_tolerance;
        self.auto = config.node.auto_grasp;
    }

    /// The classifier.
    pub fn classifier(&self) -> &StorkTc {
        &self.tc
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The grasp in progress, if any.
    pub fn active_grasp(&self) -> Option<u64> {
        self.active.as_ref().map(|a| a.id)
    }

    /// Counts a refusal and returns it.
    fn count(&mut self, e: InputError) -> InputError {
        *self.counters.rejected.entry(e.key()).or_default() += 1;
        e
    }

    fn reject<T>(&mut self, e: InputError) -> Result<T, InputError> {
        Err(self.count(e))
    }

    /// A joint state: the configured joints are kept for pairing, and tactile messages held
    /// for it are classified (their posteriors, and refusals, go to `out`).
    pub fn on_joint_state(
        &mut self,
        msg: &JointState,
        out: &mut Vec<Output>,
    ) -> Result<(), InputError> {
        match self.joint_values(msg) {
            Ok(values) => {
                let t = stamp_of(&msg.header);
                self.last_joint_stamp = Some(t);
                if self.joints.len() == JOINT_HISTORY {
                    self.joints.pop_front();
                }
                self.joints.push_back((t, values));
                self.counters.joint_states += 1;
                self.release_held(false, out);
                Ok(())
            }
            Err(e) => self.reject(e),
        }
    }

    fn joint_values(&self, msg: &JointState) -> Result<[f64; N_ENCODERS], InputError> {
        if msg.name.len() != msg.position.len() {
            return Err(InputError::JointLengths {
                names: msg.name.len(),
                positions: msg.position.len(),
            });
        }
        let t = stamp_of(&msg.header);
        if let Some(previous) = self.last_joint_stamp.filter(|&p| t < p) {
            return Err(InputError::Backwards {
                topic: "joint_states",
                stamp: t,
                previous,
            });
        }
        let mut values = [0.0; N_ENCODERS];
        for (v, name) in values.iter_mut().zip(&self.joint_names) {
            let mut found = msg.name.iter().enumerate().filter(|(_, n)| *n == name);
            let (i, _) = found
                .next()
                .ok_or_else(|| InputError::MissingJoint(name.clone()))?;
            if found.next().is_some() {
                return Err(InputError::DuplicateJoint(name.clone()));
            }
            let p = msg.position[i];
            if !p.is_finite() {
                return Err(InputError::NonFinite {
                    what: format!("joint {name:?}"),
                    value: p,
                });
            }
            *v = p;
        }
        Ok(values)
    }

    fn taxels(
        &self,
        msg: &TactileState,
    ) -> Result<[[f64; TAXELS_PER_FINGER]; N_FINGERS], InputError> {
        let mut taxels = [[0.0; TAXELS_PER_FINGER]; N_FINGERS];
        let mut seen = [false; N_FINGERS];
        for s in &msg.sensors {
            let f = self
                .finger_names
                .iter()
                .position(|n| *n == s.name)
                .ok_or_else(|| InputError::UnknownFinger(s.name.clone()))?;
            if std::mem::replace(&mut seen[f], true) {
                return Err(InputError::DuplicateFinger(s.name.clone()));
            }
            if s.values.len() != TAXELS_PER_FINGER {
                return Err(InputError::TaxelCount {
                    finger: s.name.clone(),
                    found: s.values.len(),
                });
            }
            for (k, (out, &v)) in taxels[f].iter_mut().zip(&s.values).enumerate() {
                if !v.is_finite() {
                    return Err(InputError::NonFinite {
                        what: format!("taxel {k} of fingertip {:?}", s.name),
                        value: v as f64,
                    });
                }
                *out = v as f64;
            }
        }
        if let Some(f) = seen.iter().position(|s| !s) {
            return Err(InputError::MissingFinger(self.finger_names[f].clone()));
        }
        Ok(taxels)
    }

    /// A tactile message: inside a grasp, paired with the joint state closest in time and
    /// classified (a posterior, and an early decision when one is made, go to `out`); outside,
    /// counted.
    pub fn on_tactile(
        &mut self,
        msg: &TactileState,
        out: &mut Vec<Output>,
    ) -> Result<(), InputError> {
        let t = stamp_of(&msg.header);
        if let Some(previous) = self.last_tactile_stamp.filter(|&p| t < p) {
            return self.reject(InputError::Backwards {
                topic: "tactile_states",
                stamp: t,
                previous,
            });
        }
        if self.last_tactile_stamp == Some(t) {
            return self.reject(InputError::DuplicateStamp {
                topic: "tactile_states",
                stamp: t,
            });
        }
        let taxels = match self.taxels(msg) {
            Ok(t) => t,
            Err(e) => return self.reject(e),
        };
        self.last_tactile_stamp = Some(t);
        self.counters.tactile += 1;
        let paired = self.pair(t);
        if self.auto.enabled {
            let conv = self.features.convention();
            let peak = taxels
                .iter()
                .flatten()
                .map(|&r| conv.pressure(r))
                .fold(f64::NEG_INFINITY, f64::max);
            // An unpaired message cannot start a grasp (nothing is half-applied).
            if paired.is_some() && self.auto_boundary(&msg.header, peak, out) {
                return Ok(());
            }
        }
        if self.active.is_none() {
            self.counters.outside_grasp += 1;
            if let Some(encoders) = paired {
                self.keep_early(&msg.header, encoders, taxels);
            }
            return Ok(());
        }
        if !self.held.is_empty() || (paired.is_none() && self.may_pair_later(t)) {
            if self.held.len() == HELD_KEPT {
                let oldest = self.held.pop_front().expect("the queue is full");
                let e = self.unpaired(stamp_of(&oldest.header));
                out.push(Output::Refused(e));
            }
            self.held.push_back(Held {
                header: msg.header.clone(),
                taxels,
            });
            self.release_held(false, out);
            return Ok(());
        }
        let Some(encoders) = paired else {
            return Err(self.unpaired(t));
        };
        self.classify(&msg.header, encoders, taxels, out)
    }

    /// The encoders of the joint state closest in time to `t`, if within the tolerance.
    fn pair(&self, t: f64) -> Option<[f64; N_ENCODERS]> {
        self.joints
            .iter()
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .filter(|(tj, _)| (t - tj).abs() <= self.tolerance)
            .map(|&(_, e)| e)
    }

    /// Whether a joint state within the tolerance of `t` may still come (joint states come in
    /// stamp order).
    fn may_pair_later(&self, t: f64) -> bool {
        self.last_joint_stamp
            .is_none_or(|last| last < t + self.tolerance)
    }

    /// Counts and returns the refusal of a tactile message stamped `stamp` without a joint
    /// state within the tolerance.
    fn unpaired(&mut self, stamp: f64) -> InputError {
        self.count(InputError::Unpaired {
            stamp,
            tolerance: self.tolerance,
        })
    }

    /// Classifies the held messages that found their joint state, oldest first, and refuses
    /// those that cannot find one any more (all that wait, when `settle`); stops at the first
    /// that may still find one.
    fn release_held(&mut self, settle: bool, out: &mut Vec<Output>) {
        while let Some(h) = self.held.front() {
            let t = stamp_of(&h.header);
            let paired = self.pair(t);
            if paired.is_none() && !settle && self.may_pair_later(t) {
                break;
            }
            let h = self.held.pop_front().expect("a message is held");
            let result = match paired {
                Some(encoders) => self.classify(&h.header, encoders, h.taxels, out),
                None => Err(self.unpaired(t)),
            };
            if let Err(e) = result {
                out.push(Output::Refused(e));
            }
        }
    }

    /// Keeps a paired message seen outside a grasp (reusing the oldest slot when full).
    fn keep_early(
        &mut self,
        header: &Header,
        encoders: [f64; N_ENCODERS],
        taxels: [[f64; TAXELS_PER_FINGER]; N_FINGERS],
    ) {
        let mut slot = if self.early.len() == EARLY_KEPT {
            self.early.pop_front().expect("the buffer is full")
        } else {
            Early {
                header: Header::default(),
                encoders,
                taxels,
            }
        };
        slot.header.stamp = header.stamp.clone();
        slot.header.frame_id.clone_from(&header.frame_id);
        slot.encoders = encoders;
        slot.taxels = taxels;
        self.early.push_back(slot);
    }

    /// Classifies the kept messages stamped at or after `start` in the grasp just started
    /// (none when `start` is zero), and forgets all kept messages.
    fn adopt_early(&mut self, start: f64, out: &mut Vec<Output>) {
        let mut early = std::mem::take(&mut self.early);
        if start > 0.0 {
            for e in early.iter().filter(|e| stamp_of(&e.header) >= start) {
                // No longer outside a grasp: classified, or refused (and reported) as held
                // messages are.
                self.counters.outside_grasp -= 1;
                match self.classify(&e.header, e.encoders, e.taxels, out) {
                    Ok(()) => self.counters.adopted += 1,
                    Err(err) => out.push(Output::Refused(err)),
                }
            }
        }
        early.clear();
        self.early = early;
    }

    /// One observation of the active grasp: features, classifier step, posterior (and an early
    /// decision when one is made) to `out`.
    fn classify(
        &mut self,
        header: &Header,
        encoders: [f64; N_ENCODERS],
        taxels: [[f64; TAXELS_PER_FINGER]; N_FINGERS],
        out: &mut Vec<Output>,
    ) -> Result<(), InputError> {
        let o = match self.features.observe(&RawSlice { encoders, taxels }) {
            Ok(o) => o,
            Err(e) => return self.reject(InputError::Classifier(e.to_string())),
        };
        let step = match self.tc.observe(&o) {
            Ok(s) => s,
            Err(e) => return self.reject(InputError::Classifier(e.to_string())),
        };
        self.counters.observations += 1;
        let active = self.active.as_mut().expect("a grasp is active");
        let grasp_id = active.id;
        if let Some(d) = &step.early_decision {
            active.decided = true;
            active.novelty = d.novelty;
        }
        let (decided, novelty) = (active.decided, active.novelty);
        let f = self.tc.filter();
        let (best_class, confidence) = match step.best {
            Some((c, p)) => (self.tc.classes().nth(c).unwrap_or("").to_string(), p),
            None => (String::new(), 0.0),
        };
        out.push(Output::Posterior(ClassPosterior {
            header: header.clone(),
            grasp_id,
            step: step.step,
            classes: self.tc.classes().map(str::to_string).collect(),
            probabilities: f.posterior().to_vec(),
            log_likelihoods: f.cumulative_log_likelihoods().to_vec(),
            best_class,
            confidence,
            decided,
            novelty,
        }));
        if let Some(d) = step.early_decision {
            out.push(Output::Decision(decision_msg(header, grasp_id, &d)));
        }
        Ok(())
    }

    /// Automatic boundaries for one tactile message whose highest pressure is `peak`: starts a
    /// grasp on contact; ends an automatic grasp on release or when the encoders stayed still.
    /// Returns whether the message ended a grasp (and is not an observation of it).
    fn auto_boundary(&mut self, header: &Header, peak: f64, out: &mut Vec<Output>) -> bool {
        let t = stamp_of(header);
        if peak < self.auto.release_threshold {
            self.armed = true;
        }
        match &mut self.active {
            None if self.armed && peak >= self.auto.contact_threshold => {
                // Contact starts the grasp at this message: nothing earlier belongs to it.
                self.early.clear();
                let start = GraspEvent {
                    header: header.clone(),
                    event: GraspEvent::START,
                    grasp_id: 0,
                };
                if self.on_grasp_event(&start, out).is_ok() {
                    if let Some(a) = &mut self.active {
                        a.automatic = true;
                    }
                }
                false
            }
            Some(a) if a.automatic => {
                let still = match (self.joints.back().copied(), a.last_motion) {
                    (Some((_, now)), Some((since, then))) => {
                        let moved = now
                            .iter()
                            .zip(&then)
                            .any(|(x, y)| (x - y).abs() > self.auto.still_tolerance);
                        if moved {
                            a.last_motion = Some((t, now));
                            false
                        } else {
                            t - since >= self.auto.still_time
                        }
                    }
                    (Some((_, now)), None) => {
                        a.last_motion = Some((t, now));
                        false
                    }
                    _ => false,
                };
                if peak < self.auto.release_threshold || still {
                    let end = GraspEvent {
                        header: header.clone(),
                        event: GraspEvent::END,
                        grasp_id: a.id,
                    };
                    let ended = self.on_grasp_event(&end, out).is_ok();
                    // Ended by stillness with contact held: no restart on this contact.
                    self.armed = peak < self.auto.release_threshold;
                    return ended;
                }
                false
            }
            _ => false,
        }
    }

    /// A grasp event: START begins a grasp (id 0 = the next free id), END decides it (the
    /// decision goes to `out`) and keeps it for a label.
    pub fn on_grasp_event(
        &mut self,
        msg: &GraspEvent,
        out: &mut Vec<Output>,
    ) -> Result<(), InputError> {
        match msg.event {
            GraspEvent::START => {
                if let Some(a) = &self.active {
                    let current = a.id;
                    return self.reject(InputError::NestedStart {
                        current,
                        new: msg.grasp_id,
                    });
                }
                let known = |id: u64| self.finished.iter().any(|f| f.id == id);
                let id = if msg.grasp_id == 0 {
                    // The next id after the last one, skipping 0 and ids still kept.
                    let mut id = self.used_ids.wrapping_add(1);
                    while id == 0 || known(id) {
                        id = id.wrapping_add(1);
                    }
                    id
                } else {
                    msg.grasp_id
                };
                if known(id) {
                    return self.reject(InputError::ReusedId(id));
                }
                if let Err(e) = self.tc.start_grasp() {
                    return self.reject(InputError::Classifier(e.to_string()));
                }
                self.used_ids = id;
                self.features.start_grasp();
                self.active = Some(Active {
                    id,
                    decided: false,
                    novelty: 0.0,
                    automatic: false,
                    last_motion: None,
                });
                self.adopt_early(stamp_of(&msg.header), out);
                Ok(())
            }
            GraspEvent::END => {
                let Some(a) = &self.active else {
                    return self.reject(InputError::EndWithoutStart(msg.grasp_id));
                };
                if msg.grasp_id != 0 && msg.grasp_id != a.id {
                    let current = a.id;
                    return self.reject(InputError::WrongEnd {
                        current,
                        ended: msg.grasp_id,
                    });
                }
                let id = a.id;
                // The grasp's held messages are settled before it is decided.
                self.release_held(true, out);
                self.active = None;
                // No automatic start on the contact the grasp ended with: wait for a release.
                self.armed = false;
                let (decision, record) = match self.tc.end_grasp() {
                    Ok(r) => r,
                    Err(e) => return self.reject(InputError::Classifier(e.to_string())),
                };
                self.counters.grasps += 1;
                out.push(Output::Decision(decision_msg(&msg.header, id, &decision)));
                self.finished.push_back(Finished {
                    id,
                    record,
                    label: None,
                });
                while self.finished.len() > self.keep {
                    self.finished.pop_front();
                }
                Ok(())
            }
            other => self.reject(InputError::UnknownEvent(other)),
        }
    }

    /// Trains the labelled grasp's expert aside (grasp id 0 = the most recent finished grasp);
    /// nothing changes until [`commit_label`](Self::commit_label).
    pub fn prepare_label(&self, grasp_id: u64, label: &str) -> Result<PendingLabel, LabelError> {
        if let Some(a) = self.active.as_ref().filter(|a| a.id == grasp_id) {
            return Err(LabelError::InProgress(a.id));
        }
        let f = if grasp_id == 0 {
            self.finished.back().ok_or(LabelError::NoFinishedGrasp)?
        } else {
            self.finished
                .iter()
                .find(|f| f.id == grasp_id)
                .ok_or(LabelError::UnknownGrasp(grasp_id))?
        };
        if let Some(l) = &f.label {
            return Err(LabelError::AlreadyLabelled {
                grasp: f.id,
                label: l.clone(),
            });
        }
        let (expert, outcome) = self.tc.learn_aside(label, &f.record)?;
        Ok(PendingLabel {
            grasp: f.id,
            expert,
            outcome,
        })
    }

    /// Puts a prepared expert in place and marks its grasp labelled.
    pub fn commit_label(&mut self, pending: PendingLabel) -> Result<LearnOutcome, LabelError> {
        let label = pending.expert.name().to_string();
        let class = self.tc.install(pending.expert)?;
        if let Some(f) = self.finished.iter_mut().find(|f| f.id == pending.grasp) {
            f.label = Some(label);
        }
        self.counters.labels += 1;
        Ok(LearnOutcome {
            class,
            num_classes: self.tc.registry().len(),
            ..pending.outcome
        })
    }

    /// The classes, grasps learned and basis vectors.
    pub fn list_classes(&self) -> ListClassesResponse {
        let experts = self.tc.registry().experts();
        ListClassesResponse {
            success: true,
            message: format!("{} classes", experts.len()),
            classes: experts.iter().map(|e| e.name().to_string()).collect(),
            grasps_learned: experts.iter().map(|e| e.grasps_learned()).collect(),
            basis_vectors: experts.iter().map(|e| e.model().n_basis() as u32).collect(),
        }
    }

    /// Whether a class exists.
    pub fn has_class(&self, label: &str) -> bool {
        self.tc.registry().index_of(label).is_some()
    }

    /// Forgets a class (not during a grasp).
    pub fn forget(&mut self, label: &str) -> Result<Expert, ClassifyError> {
        self.tc.forget(label)
    }
}

fn decision_msg(header: &Header, grasp_id: u64, d: &Decision) -> GraspDecision {
    GraspDecision {
        header: header.clone(),
        grasp_id,
        label: d.label.clone(),
        confidence: d.confidence,
        passed: d.passed,
        early: d.early,
        novel: d.novel,
        steps: d.steps,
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

#[cfg(test)]
mod tests {
    use super::*;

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
