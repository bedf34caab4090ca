//! Pairing tactile messages with joint states by time: the recent joint states, the tactile
//! messages of a grasp held until their joint state arrives, and the paired messages seen
//! outside a grasp kept in case their grasp's START comes after them.

use super::input::{stamp_of, Encoders, Taxels};
use crate::interface::msg::Header;
use std::collections::VecDeque;

/// Joint states kept for pairing: a tactile message is paired with the one closest to it in
/// time, so one that arrives after newer joint states still finds its own. More than the node's
/// topic queue ([`TOPIC_QUEUE`](crate::interface::TOPIC_QUEUE)): the node drains queued joint states
/// before tactile ones, so when it falls a full queue behind, each tactile message's own joint
/// state is still here.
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

/// A paired tactile message seen outside a grasp.
pub(super) struct Early {
    pub(super) header: Header,
    pub(super) encoders: Encoders,
    pub(super) taxels: Taxels,
}

/// A tactile message of the active grasp waiting for a joint state within the tolerance.
pub(super) struct Held {
    pub(super) header: Header,
    pub(super) taxels: Taxels,
}

/// What a held message comes to once it can be settled.
pub(super) enum Released {
    /// Its joint state arrived.
    Paired(Held, Encoders),
    /// None can arrive any more (or the grasp ended): refused as unpaired.
    Unpaired(Held),
}

/// The pairing state.
pub(super) struct Pairing {
    pub(super) tolerance: f64,
    /// Whether the hand has joints: without any, every tactile message is its own step and
    /// no joint state is waited for.
    needs_joints: bool,
    /// The most recent joint states (stamp, values), oldest first.
    joints: VecDeque<(f64, Encoders)>,
    early: VecDeque<Early>,
    held: VecDeque<Held>,
}

impl Pairing {
    pub(super) fn new(tolerance: f64, needs_joints: bool) -> Self {
        Self {
            tolerance,
            needs_joints,
            joints: VecDeque::with_capacity(JOINT_HISTORY),
            early: VecDeque::with_capacity(EARLY_KEPT),
            held: VecDeque::with_capacity(HELD_KEPT),
        }
    }

    /// Keeps a joint state (forgetting the oldest beyond [`JOINT_HISTORY`]).
    pub(super) fn push_joints(&mut self, t: f64, values: Encoders) {
        if self.joints.len() == JOINT_HISTORY {
            self.joints.pop_front();
        }
        self.joints.push_back((t, values));
    }

    /// Forgets the joint states stamped after `t` (of a time base that was left).
    pub(super) fn forget_joints_after(&mut self, t: f64) {
        self.joints.retain(|&(tj, _)| tj <= t);
    }

    /// Takes the held tactile messages stamped after `t` (of a time base that was left), oldest
    /// first.
    pub(super) fn take_held_after(&mut self, t: f64) -> Vec<Held> {
        let (old, kept): (VecDeque<Held>, VecDeque<Held>) = std::mem::take(&mut self.held)
            .into_iter()
            .partition(|h| stamp_of(&h.header) > t);
        self.held = kept;
        old.into()
    }

    /// The stamp of the most recent joint state.
    pub(super) fn last_joint_stamp(&self) -> Option<f64> {
        self.joints.back().map(|&(t, _)| t)
    }

    /// The most recent joint state's encoders.
    pub(super) fn latest_joints(&self) -> Option<&[f64]> {
        self.joints.back().map(|(_, e)| e.as_slice())
    }

    /// The encoders of the joint state closest in time to `t`, if within the tolerance.
    pub(super) fn pair(&self, t: f64) -> Option<Encoders> {
        if !self.needs_joints {
            return Some(Vec::new());
        }
        self.joints
            .iter()
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .filter(|(tj, _)| (t - tj).abs() <= self.tolerance)
            .map(|(_, e)| e.clone())
    }

    /// Whether a joint state within the tolerance of `t` may still come (joint states come in
    /// stamp order).
    pub(super) fn may_pair_later(&self, t: f64) -> bool {
        self.last_joint_stamp()
            .is_none_or(|last| last < t + self.tolerance)
    }

    /// Whether a tactile message stamped `t` that found no joint state must wait: messages
    /// are held already (later ones queue behind them), or its joint state may still come.
    pub(super) fn must_hold(&self, t: f64, paired: bool) -> bool {
        !self.held.is_empty() || (!paired && self.may_pair_later(t))
    }

    /// Holds a tactile message; returns the oldest held one when the queue was full (it is
    /// then refused as unpaired).
    pub(super) fn hold(&mut self, header: &Header, taxels: Taxels) -> Option<Held> {
        let dropped = if self.held.len() == HELD_KEPT {
            self.held.pop_front()
        } else {
            None
        };
        self.held.push_back(Held {
            header: header.clone(),
            taxels,
        });
        dropped
    }

    /// The oldest held message, if it can be settled now (all of them, when `settle`): it
    /// found its joint state, or none can come any more.
    pub(super) fn release(&mut self, settle: bool) -> Option<Released> {
        let h = self.held.front()?;
        let t = stamp_of(&h.header);
        let paired = self.pair(t);
        if paired.is_none() && !settle && self.may_pair_later(t) {
            return None;
        }
        let h = self.held.pop_front().expect("a message is held");
        Some(match paired {
            Some(encoders) => Released::Paired(h, encoders),
            None => Released::Unpaired(h),
        })
    }

    /// Keeps a paired message seen outside a grasp (reusing the oldest slot when full).
    pub(super) fn keep_early(&mut self, header: &Header, encoders: Encoders, taxels: Taxels) {
        let mut header_slot = match self.early.len() {
            EARLY_KEPT => self.early.pop_front().expect("the buffer is full").header,
            _ => Header::default(),
        };
        header_slot.stamp = header.stamp.clone();
        header_slot.frame_id.clone_from(&header.frame_id);
        self.early.push_back(Early {
            header: header_slot,
            encoders,
            taxels,
        });
    }

    /// Forgets the messages kept outside a grasp.
    pub(super) fn clear_early(&mut self) {
        self.early.clear();
    }

    /// Takes the messages kept outside a grasp (give the buffer back with
    /// [`restore_early`](Self::restore_early) to keep its allocation).
    pub(super) fn take_early(&mut self) -> VecDeque<Early> {
        std::mem::take(&mut self.early)
    }

    /// Gives back an emptied buffer taken by [`take_early`](Self::take_early).
    pub(super) fn restore_early(&mut self, mut early: VecDeque<Early>) {
        early.clear();
        self.early = early;
    }
}
