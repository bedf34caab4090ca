//! The one reading of the system clock. Everything else is given the time it needs: the
//! pipeline and the node's core their node clock, the model directory the time a damaged file
//! is moved aside, the diagnostics the time a message arrived, the labelling station the time a
//! class was taught. So tests and replays run on clocks of their own.

use std::time::{SystemTime, UNIX_EPOCH};

/// Seconds since the Unix epoch by the system clock (0 for a clock set before 1970).
pub fn system_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The system clock now, in whole nanoseconds since the Unix epoch (0 before it).
pub fn system_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_system_clock_is_after_2020() {
        // 2020-01-01T00:00:00Z.
        assert!(super::system_now() > 1_577_836_800.0);
    }
}
