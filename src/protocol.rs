//! The one-step-ahead protocol of the reference trajectories (`reference/otl/README.md`), for
//! every online model ([`OnlineModel`]): STORK-GP here, the baselines of the regression
//! benchmarks (`regression`).
//!
//! For t = 0..steps: push the first D columns of row t, predict (mean and variance), train on
//! the first P columns of row t + 1, record the number of basis vectors.

use crate::gp::{StorkGp, TrainOutcome};
use crate::table::Table;

/// What one training step left: the model's basis size and the basis vector it deleted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Trained {
    /// Basis vectors after training (0 for a model without a basis).
    pub n_basis: usize,
    /// The basis vector deleted (its index before the move of the last one into its place).
    pub deleted: Option<usize>,
}

impl Trained {
    /// What a sparse GP's training step left: its basis size now and `outcome`'s deletion.
    pub fn after(outcome: TrainOutcome, n_basis: usize) -> Self {
        Self {
            n_basis,
            deleted: match outcome {
                TrainOutcome::FullWithDeletion { deleted } => Some(deleted),
                _ => None,
            },
        }
    }
}

/// An online regressor run by the protocol: push `u_t` and predict, then train on `y_t+1`.
pub trait OnlineModel {
    /// Input dimension D and output dimension P.
    fn dims(&self) -> (usize, usize);
    /// Pushes input `u` (D values) and predicts the next target into `mean` (P values);
    /// returns the predictive variance (noise included), NaN for a model without one.
    fn push_predict(&mut self, u: &[f64], mean: &mut [f64]) -> f64;
    /// Trains on target `y` (P values) for the last pushed input.
    fn train(&mut self, y: &[f64]) -> Trained;
}

impl OnlineModel for StorkGp {
    fn dims(&self) -> (usize, usize) {
        (self.config().input_dim(), self.config().output_dim())
    }
    fn push_predict(&mut self, u: &[f64], mean: &mut [f64]) -> f64 {
        self.push(u);
        self.predict(mean)
    }
    fn train(&mut self, y: &[f64]) -> Trained {
        // The next step predicts first: keep its copy of the model current.
        let outcome = StorkGp::train_keeping_predictor(self, y);
        Trained::after(outcome, self.n_basis())
    }
}

/// A protocol that does not fit the table or the model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    /// The model's input dimension exceeds the table's columns.
    #[error("the model reads {needed} input columns but the table has {have}")]
    InputColumns {
        /// Columns the model reads (D).
        needed: usize,
        /// Columns in the table.
        have: usize,
    },
    /// The model's output dimension exceeds the table's columns.
    #[error("the model predicts {needed} output columns but the table has {have}")]
    OutputColumns {
        /// Columns the model predicts (P).
        needed: usize,
        /// Columns in the table.
        have: usize,
    },
    /// More steps than the table has rows with a next row.
    #[error("{steps} steps need {needed} rows, the table has {have}")]
    Steps {
        /// Steps asked for.
        steps: usize,
        /// Rows needed (steps + 1).
        needed: usize,
        /// Rows in the table.
        have: usize,
    },
}

/// Everything recorded by a protocol run: per step the mean (P values), variance, basis size.
#[derive(Debug, Clone, PartialEq)]
pub struct ProtocolRun {
    /// Number of outputs P.
    pub outputs: usize,
    /// Means, `steps x P`, row-major.
    pub means: Vec<f64>,
    /// Predictive variance per step (noise included).
    pub variances: Vec<f64>,
    /// Basis vectors after training, per step.
    pub n_basis: Vec<usize>,
    /// The basis vector each step's training deleted (its index before the move of the last
    /// one into its place), if any.
    pub deleted: Vec<Option<usize>>,
}

impl ProtocolRun {
    /// Number of steps recorded.
    pub fn steps(&self) -> usize {
        self.variances.len()
    }

    /// Mean of step `t`.
    pub fn mean(&self, t: usize) -> &[f64] {
        &self.means[t * self.outputs..(t + 1) * self.outputs]
    }

    /// As a table with columns `t, mean0..mean{P-1}, var, n_basis`.
    pub fn to_table(&self) -> (Vec<String>, Table) {
        let mut header = vec!["t".to_string()];
        header.extend((0..self.outputs).map(|p| format!("mean{p}")));
        header.push("var".into());
        header.push("n_basis".into());
        let rows: Vec<Vec<f64>> = (0..self.steps())
            .map(|t| {
                let mut r = vec![t as f64];
                r.extend_from_slice(self.mean(t));
                r.push(self.variances[t]);
                r.push(self.n_basis[t] as f64);
                r
            })
            .collect();
        (header, Table::from_rows(&rows))
    }
}

/// Checks that a table has the `d` input and `p` output columns and the `steps + 1` rows that
/// `steps` protocol steps read.
pub fn check_table(table: &Table, d: usize, p: usize, steps: usize) -> Result<(), ProtocolError> {
    if d > table.cols() {
        return Err(ProtocolError::InputColumns {
            needed: d,
            have: table.cols(),
        });
    }
    if p > table.cols() {
        return Err(ProtocolError::OutputColumns {
            needed: p,
            have: table.cols(),
        });
    }
    if steps + 1 > table.rows() {
        return Err(ProtocolError::Steps {
            steps,
            needed: steps + 1,
            have: table.rows(),
        });
    }
    Ok(())
}

/// Runs the protocol for `steps` steps (`None`: every row that has a next row).
pub fn run_one_step_ahead<M: OnlineModel + ?Sized>(
    model: &mut M,
    table: &Table,
    steps: Option<usize>,
) -> Result<ProtocolRun, ProtocolError> {
    run_with_progress(model, table, steps, |_| ())
}

/// [`run_one_step_ahead`], calling `on_step(t)` after each step.
pub fn run_with_progress<M: OnlineModel + ?Sized>(
    model: &mut M,
    table: &Table,
    steps: Option<usize>,
    mut on_step: impl FnMut(usize),
) -> Result<ProtocolRun, ProtocolError> {
    let (d, p) = model.dims();
    let steps = steps.unwrap_or(table.rows().saturating_sub(1));
    check_table(table, d, p, steps)?;
    let mut run = ProtocolRun {
        outputs: p,
        means: vec![0.0; steps * p],
        variances: Vec::with_capacity(steps),
        n_basis: Vec::with_capacity(steps),
        deleted: Vec::with_capacity(steps),
    };
    for t in 0..steps {
        let var = model.push_predict(&table.row(t)[..d], &mut run.means[t * p..(t + 1) * p]);
        let trained = model.train(&table.row(t + 1)[..p]);
        run.variances.push(var);
        run.n_basis.push(trained.n_basis);
        run.deleted.push(trained.deleted);
        on_step(t);
    }
    Ok(run)
}

/// The targets of a protocol run: the first `p` columns of rows `1..=steps`, row-major.
pub fn targets(table: &Table, p: usize, steps: usize) -> Vec<f64> {
    (1..=steps)
        .flat_map(|t| table.row(t)[..p].to_vec())
        .collect()
}
