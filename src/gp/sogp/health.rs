//! What a training step did ([`TrainOutcome`], [`Refusal`]) and the counters of the numerical
//! repairs and refusals of a model ([`Health`]), each counted and logged by [`report`].

use serde::{Deserialize, Serialize};

/// What a training step did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrainOutcome {
    /// The first point: it became the only basis vector.
    First,
    /// Novel point: it became a new basis vector.
    Full,
    /// Novel point added past capacity; the basis vector that was at this index was deleted.
    FullWithDeletion {
        /// Index (before the move of the last basis vector into it) of the deleted one.
        deleted: usize,
    },
    /// Not novel: projected (sparse) update, the basis set is unchanged.
    Sparse,
    /// The update was refused because it would have corrupted the model.
    Refused(Refusal),
}

/// Why an update was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// The input or target held a non-finite value.
    NonFiniteInput,
    /// An intermediate quantity (kernel vector, `S k`, `Q k`, `q`) was non-finite.
    NonFiniteUpdate,
    /// A sparse update where `k^T S k < 0` (rounding has made `S` indefinite along `k`).
    Indefinite,
}

/// Counters of numerical repairs and refusals; all zero on a well-conditioned model.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Health {
    /// `gamma` or `k^T S k` (both >= 0 in exact arithmetic) came out negative beyond rounding
    /// and was floored at 0.
    pub variance_clamped: u64,
    /// Training steps refused (non-finite input or intermediate, or an indefinite `S`).
    pub updates_refused: u64,
    /// Deletions whose denominator `Q_ii + C_ii` or `Q_ii` was not positive, done without
    /// that term.
    pub deletions_repaired: u64,
    /// Predictions that came out non-finite and were replaced by the prior.
    pub predictions_fallback: u64,
}

impl Health {
    /// Total number of repairs and refusals.
    pub fn total(&self) -> u64 {
        self.variance_clamped
            + self.updates_refused
            + self.deletions_repaired
            + self.predictions_fallback
    }
}

/// Logs a repair at the 1st, 2nd, 4th, 8th, ... occurrence, so a sick model does not flood.
pub(super) fn report(counter: &mut u64, what: &str) {
    *counter += 1;
    if counter.is_power_of_two() {
        log::warn!("STORK-GP numerical repair: {what} (occurrence {counter})");
    }
}
