//! Automatic grasp boundaries (`node.auto_grasp`): a grasp starts on contact and ends on
//! release, or when the encoders have stayed still for a while with contact held.

use super::input::Encoders;
use crate::rule::{AtKey, Invalid, Rule};
use serde::{Deserialize, Serialize};

/// `node.auto_grasp:` grasp boundaries from the sensors instead of `/stork/grasp_event`, as
/// written and, once [`AutoGrasp::validate`] passes, as the segmenter trusts it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutoGrasp {
    /// Detect grasps automatically.
    pub enabled: bool,
    /// A grasp starts when the highest taxel pressure reaches this.
    pub contact_threshold: f64,
    /// It ends when the highest pressure falls below this (contact lost)...
    pub release_threshold: f64,
    /// ...or when no encoder has moved more than `still_tolerance` degrees for this long, s.
    pub still_time: f64,
    /// Encoder movement below this counts as still, degrees.
    pub still_tolerance: f64,
}

impl Default for AutoGrasp {
    fn default() -> Self {
        Self {
            enabled: false,
            contact_threshold: 20.0,
            release_threshold: 15.0,
            still_time: 0.5,
            still_tolerance: 0.5,
        }
    }
}

impl AutoGrasp {
    /// Checks the thresholds and times (keys under `node.`).
    pub fn validate(self) -> Result<Self, Invalid> {
        for (key, v) in [
            ("auto_grasp.contact_threshold", self.contact_threshold),
            ("auto_grasp.release_threshold", self.release_threshold),
            ("auto_grasp.still_time", self.still_time),
            ("auto_grasp.still_tolerance", self.still_tolerance),
        ] {
            Rule::non_negative(v).at(key)?;
        }
        if self.release_threshold > self.contact_threshold {
            return Err(Invalid::new(
                "auto_grasp.release_threshold",
                Rule::NotAbove {
                    other: "contact_threshold",
                    limit: self.contact_threshold,
                    got: self.release_threshold,
                },
            ));
        }
        Ok(self)
    }
}

/// What one tactile message does to the grasp boundaries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Boundary {
    /// Nothing.
    None,
    /// Contact: a grasp starts at this message.
    Start,
    /// Release or stillness: the automatic grasp `id` ends at this message.
    End(u64),
}

/// The state of automatic boundaries.
pub(super) struct Segmenter {
    pub(super) auto: AutoGrasp,
    /// An automatic start needs a release first after a grasp ended (no restart on the same
    /// contact).
    armed: bool,
    /// Encoders and stamp when they last moved more than the tolerance, in this grasp.
    last_motion: Option<(f64, Encoders)>,
}

impl Segmenter {
    pub(super) fn new(auto: AutoGrasp) -> Self {
        Self {
            auto,
            armed: true,
            last_motion: None,
        }
    }

    /// Whether boundaries come from the sensors.
    pub(super) fn enabled(&self) -> bool {
        self.auto.enabled
    }

    /// The boundary a tactile message stamped `t` with highest pressure `peak` makes, given the
    /// latest encoders and the grasp in progress (its id, and whether it started by contact).
    pub(super) fn boundary(
        &mut self,
        t: f64,
        peak: f64,
        encoders: Option<&[f64]>,
        active: Option<(u64, bool)>,
    ) -> Boundary {
        if peak < self.auto.release_threshold {
            self.armed = true;
        }
        match active {
            None if self.armed && peak >= self.auto.contact_threshold => Boundary::Start,
            Some((id, true)) => {
                let still = match (encoders, &self.last_motion) {
                    (Some(now), Some((since, then))) => {
                        let moved = now
                            .iter()
                            .zip(then)
                            .any(|(x, y)| (x - y).abs() > self.auto.still_tolerance);
                        if moved {
                            self.last_motion = Some((t, now.to_vec()));
                            false
                        } else {
                            t - since >= self.auto.still_time
                        }
                    }
                    (Some(now), None) => {
                        self.last_motion = Some((t, now.to_vec()));
                        false
                    }
                    _ => false,
                };
                if peak < self.auto.release_threshold || still {
                    Boundary::End(id)
                } else {
                    Boundary::None
                }
            }
            _ => Boundary::None,
        }
    }

    /// A grasp started (by an event or by contact): its stillness is measured afresh.
    pub(super) fn started(&mut self) {
        self.last_motion = None;
    }

    /// A grasp ended: no automatic start on the contact it ended with, until a release.
    pub(super) fn ended(&mut self) {
        self.armed = false;
    }

    /// An automatic grasp ended at a message of highest pressure `peak`: ended by stillness
    /// with contact held, the next start waits for a release.
    pub(super) fn ended_automatically(&mut self, peak: f64) {
        self.armed = peak < self.auto.release_threshold;
    }
}
