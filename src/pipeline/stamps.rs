//! Stamp rules, per sensor topic: a stamp must be well formed and not further ahead of the
//! node's clock than `node.future_stamp_tolerance`; stamps go forward, and a stream whose
//! stamps jump backwards (a clock stepped back, a driver that restarted its time base, or one
//! accepted stamp far ahead) is re-anchored on the new time base once
//! `node.stamp_reanchor_after` messages in a row agree on it. So because of the stamps that came
//! before it, a topic refuses at most `stamp_reanchor_after - 1` correctly stamped messages in a
//! row (repeats among them refused as repeats); a stamp beyond the tolerance is refused for what
//! it is, however many come.

use super::input::InputError;
use crate::interface::msg::Header;
use crate::rule::{AtKey, Invalid, Rule};

/// The stamp rules' settings, checked by [`StampRules::new`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StampRules {
    /// Seconds a stamp may be ahead of the node's clock.
    future_tolerance: f64,
    /// Consecutive messages behind the last accepted stamp, each later than the one before,
    /// that re-anchor a stream (1: at the first).
    reanchor_after: u32,
}

impl StampRules {
    /// The rules from `node.future_stamp_tolerance` (seconds, positive) and
    /// `node.stamp_reanchor_after` (messages, 1 to 10 000); keys under `node.`.
    pub fn new(future_tolerance: f64, reanchor_after: u32) -> Result<Self, Invalid> {
        Rule::positive(future_tolerance).at("future_stamp_tolerance")?;
        Rule::within(reanchor_after as f64, 1.0, false, 10_000.0, " messages")
            .at("stamp_reanchor_after")?;
        Ok(Self {
            future_tolerance,
            reanchor_after,
        })
    }

    /// Seconds a stamp may be ahead of the node's clock.
    pub fn future_tolerance(&self) -> f64 {
        self.future_tolerance
    }

    /// Messages behind the last accepted stamp, in order, that re-anchor a stream.
    pub fn reanchor_after(&self) -> u32 {
        self.reanchor_after
    }
}

/// Seconds of a well-formed stamp, or why it is not one.
pub(super) fn stamp_seconds(topic: &'static str, h: &Header) -> Result<f64, InputError> {
    let (sec, nanosec) = (h.stamp.sec, h.stamp.nanosec);
    if sec < 0 || nanosec >= 1_000_000_000 {
        return Err(InputError::MalformedStamp {
            topic,
            sec,
            nanosec,
        });
    }
    Ok(sec as f64 + nanosec as f64 * 1e-9)
}

/// Refuses a stamp further ahead of `now` (the node's clock, when it has one) than allowed.
pub(super) fn check_future(
    topic: &'static str,
    t: f64,
    now: Option<f64>,
    rules: &StampRules,
) -> Result<(), InputError> {
    match now {
        Some(now) if t > now + rules.future_tolerance => Err(InputError::FutureStamp {
            topic,
            stamp: t,
            now,
            tolerance: rules.future_tolerance,
        }),
        _ => Ok(()),
    }
}

/// What the order of a stamp means for its stream.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Order {
    /// Later than the last accepted stamp (or the first).
    Forward,
    /// Behind it, and the last of `reanchor_after` in a row that agree: the stream now follows
    /// this time base; `from` was the last accepted stamp.
    Reanchor {
        /// The last stamp of the old time base.
        from: f64,
    },
}

/// One topic's stamps: the last accepted, and a run of messages behind it that may become the
/// new time base.
#[derive(Clone, Debug, Default)]
pub(super) struct StampTrack {
    last: Option<f64>,
    /// The latest stamp of the run behind `last`, and its length.
    run: Option<(f64, u32)>,
}

impl StampTrack {
    /// Where stamp `t` stands: forward, a repeat (`Err` when `repeats_refused`), behind (`Err`,
    /// and counted towards a new time base), or the message that re-anchors the stream.
    pub(super) fn order(
        &mut self,
        topic: &'static str,
        t: f64,
        repeats_refused: bool,
        rules: &StampRules,
    ) -> Result<Order, InputError> {
        let Some(last) = self.last else {
            return Ok(Order::Forward);
        };
        if t > last || (t == last && !repeats_refused) {
            return Ok(Order::Forward);
        }
        if t == last || (repeats_refused && self.run.is_some_and(|(latest, _)| t == latest)) {
            // A repeat, of the last accepted stamp or of the run behind it: the run goes on.
            return Err(InputError::DuplicateStamp { topic, stamp: t });
        }
        let in_run = match self.run {
            Some((latest, _)) if repeats_refused => t > latest,
            Some((latest, _)) => t >= latest,
            None => false,
        };
        let n = if in_run {
            self.run.map_or(1, |(_, n)| n + 1)
        } else {
            1
        };
        if n >= rules.reanchor_after {
            return Ok(Order::Reanchor { from: last });
        }
        self.run = Some((t, n));
        Err(InputError::Backwards {
            topic,
            stamp: t,
            previous: last,
            more: rules.reanchor_after - n,
        })
    }

    /// Accepts stamp `t` (after [`order`](Self::order) allowed it).
    pub(super) fn accept(&mut self, t: f64) {
        self.last = Some(t);
        self.run = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RULES: StampRules = StampRules {
        future_tolerance: 1.0,
        reanchor_after: 3,
    };

    fn feed(track: &mut StampTrack, t: f64) -> Result<Order, InputError> {
        let r = track.order("tactile_states", t, true, &RULES);
        if r.is_ok() {
            track.accept(t);
        }
        r
    }

    #[test]
    fn a_backward_jump_is_followed_after_three_messages_that_agree() {
        let mut s = StampTrack::default();
        for t in [10.0, 10.1, 10.2] {
            assert_eq!(feed(&mut s, t).unwrap(), Order::Forward);
        }
        assert!(matches!(
            feed(&mut s, 3.0),
            Err(InputError::Backwards { more: 2, .. })
        ));
        assert!(matches!(
            feed(&mut s, 3.1),
            Err(InputError::Backwards { more: 1, .. })
        ));
        assert_eq!(feed(&mut s, 3.2).unwrap(), Order::Reanchor { from: 10.2 });
        assert_eq!(feed(&mut s, 3.3).unwrap(), Order::Forward);
        assert_eq!(s.last, Some(3.3));
    }

    #[test]
    fn a_stray_old_message_does_not_move_the_stream() {
        let mut s = StampTrack::default();
        feed(&mut s, 10.0).unwrap();
        assert!(feed(&mut s, 2.0).is_err());
        assert_eq!(feed(&mut s, 10.1).unwrap(), Order::Forward);
        assert!(feed(&mut s, 2.1).is_err(), "the run starts again");
        assert!(feed(&mut s, 2.05).is_err(), "out of order: a new run");
        assert!(matches!(
            feed(&mut s, 10.1),
            Err(InputError::DuplicateStamp { .. })
        ));
        assert_eq!(s.last, Some(10.1));
    }

    #[test]
    fn repeats_do_not_hold_back_a_new_time_base() {
        let mut s = StampTrack::default();
        feed(&mut s, 10.0).unwrap();
        // Every message of the new time base arrives twice (two publishers, or a relay).
        for t in [3.0, 3.0, 3.1, 3.1] {
            assert!(feed(&mut s, t).is_err());
        }
        assert_eq!(feed(&mut s, 3.2).unwrap(), Order::Reanchor { from: 10.0 });
    }

    #[test]
    fn malformed_and_future_stamps_are_refused() {
        let h = |sec, nanosec| Header {
            stamp: crate::interface::msg::Time { sec, nanosec },
            frame_id: String::new(),
        };
        assert!(matches!(
            stamp_seconds("joint_states", &h(5, 1_000_000_000)),
            Err(InputError::MalformedStamp { .. })
        ));
        assert!(stamp_seconds("joint_states", &h(-1, 0)).is_err());
        assert_eq!(
            stamp_seconds("joint_states", &h(5, 500_000_000)).unwrap(),
            5.5
        );
        assert!(check_future("joint_states", 11.5, Some(10.0), &RULES).is_err());
        assert!(check_future("joint_states", 11.0, Some(10.0), &RULES).is_ok());
        assert!(check_future("joint_states", 1e9, None, &RULES).is_ok());
    }
}
