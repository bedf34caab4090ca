//! STORK-GP: a window of past inputs feeding a sparse online GP with the recursive kernel.

use super::params::{HyperParamError, StorkConfig, StorkParams};
use super::sogp::{GpState, Health, Precision, PredictionParts, SparseOnlineGp, TrainOutcome};
use super::window::Window;
use serde::{Deserialize, Serialize};

/// Version of the snapshot format written by [`StorkGp::to_bytes`].
pub const SNAPSHOT_FORMAT_VERSION: u32 = 1;

/// A snapshot that cannot be restored; the message says what is wrong with it.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// The bytes are not a snapshot (truncated, corrupted or another format).
    #[error("model snapshot cannot be decoded: {0}")]
    Decode(#[from] postcard::Error),
    /// A snapshot of a format version this build does not read.
    #[error("model snapshot has format version {found}, this build reads version {expected}")]
    Version {
        /// Version found in the snapshot.
        found: u32,
        /// Version this build reads.
        expected: u32,
    },
    /// The stored hyper-parameters break a rule.
    #[error("model snapshot has invalid parameters: {0}")]
    Params(#[from] HyperParamError),
    /// The stored state is inconsistent with its parameters or holds non-finite values.
    #[error("model snapshot is inconsistent: {0}")]
    State(String),
}

/// Version of [`StorkGp::prediction_bytes`]'s format.
pub const PREDICTION_FORMAT_VERSION: u32 = 1;

/// What a model predicts with in single precision ([`StorkGp::prediction_bytes`]).
#[derive(Serialize, Deserialize)]
struct PredictionSnapshot {
    format_version: u32,
    params: StorkParams,
    gp: PredictionParts,
}

/// Refuses bytes whose leading format version is not `expected` (the version leads a snapshot,
/// so it is read before the rest is decoded).
fn check_version(bytes: &[u8], expected: u32) -> Result<(), SnapshotError> {
    let (found, _) = postcard::take_from_bytes::<u32>(bytes)?;
    if found != expected {
        return Err(SnapshotError::Version { found, expected });
    }
    Ok(())
}

#[derive(Serialize, Deserialize)]
struct Snapshot {
    format_version: u32,
    params: StorkParams,
    window: Vec<f64>,
    gp: GpState,
}

/// One STORK-GP model: push an input, predict the next target, train on it.
///
/// Per step of the reference protocol: [`push`](Self::push) `u_t`, [`predict`](Self::predict),
/// then [`train`](Self::train) on the target; the kernel vector computed by `predict` is reused
/// by `train`. Once built, none of these allocates.
#[derive(Debug, Clone)]
pub struct StorkGp {
    cfg: StorkConfig,
    window: Window,
    gp: SparseOnlineGp,
    /// What the GP's scratch holds of the current window state.
    prepared: Prepared,
}

/// The kernel vector of the current window state in the GP's scratch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Prepared {
    /// None (the window or the model changed since).
    Stale,
    /// From the learned basis: what training and double-precision predictions use.
    Exact,
    /// With the vectorised exponentials of single-precision predictions: for those only.
    Rounded,
}

impl StorkGp {
    /// An empty model with an all-zero window.
    pub fn new(cfg: StorkConfig) -> Self {
        Self {
            window: Window::new(cfg.tau(), cfg.input_dim()),
            gp: SparseOnlineGp::new(&cfg),
            cfg,
            prepared: Prepared::Stale,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &StorkConfig {
        &self.cfg
    }

    /// Pushes input `u_t` (D values) into the window.
    ///
    /// # Panics
    /// If `u` does not have D values.
    pub fn push(&mut self, u: &[f64]) {
        self.window.push(u);
        self.prepared = Prepared::Stale;
    }

    /// Resets the window to zeros (start of a new sequence); the learned model is kept.
    pub fn reset_window(&mut self) {
        self.window.reset();
        self.prepared = Prepared::Stale;
    }

    /// Forgets everything learned and resets the window.
    pub fn reset(&mut self) {
        self.gp.clear();
        self.reset_window();
    }

    /// The current window state.
    pub fn state(&self) -> &[f64] {
        self.window.state()
    }

    fn ensure_prepared(&mut self) {
        if self.prepared != Prepared::Exact {
            self.gp.prepare(self.window.state());
            self.prepared = Prepared::Exact;
        }
    }

    /// The precision of the copy of the model predictions read.
    pub fn prediction_precision(&self) -> Precision {
        self.gp.prediction_precision()
    }

    /// Sets the precision of the copy of the model predictions read; see
    /// [`SparseOnlineGp::set_prediction_precision`].
    pub fn set_prediction_precision(&mut self, precision: Precision) {
        self.gp.set_prediction_precision(precision);
        self.prepared = Prepared::Stale;
    }

    /// Predicts the target from the current window: mean into `mean` (P values), returns the
    /// variance (shared by all outputs, noise included).
    ///
    /// # Panics
    /// If `mean` does not have P values.
    pub fn predict(&mut self, mean: &mut [f64]) -> f64 {
        self.prepare(mean.len());
        self.gp.predict_prepared(mean)
    }

    /// The mean [`predict`](Self::predict) gives from the current window, bit for bit, into
    /// `mean`, without the variance: the kernel vector and `alpha` are read, `C` is not. Where
    /// `predict`'s variance is not finite it gives the prior (mean 0, variance
    /// [`prior_variance`](Self::prior_variance)) instead, which this cannot tell.
    ///
    /// # Panics
    /// If `mean` does not have P values.
    pub fn predict_mean(&mut self, mean: &mut [f64]) {
        self.prepare(mean.len());
        self.gp.predict_mean_prepared(mean);
    }

    /// The variance of a prediction that falls back to the prior: `k* + sigma^2`.
    pub fn prior_variance(&self) -> f64 {
        self.gp.prior_variance()
    }

    /// The kernel vector of the current window in the GP's scratch, as the precision asks.
    fn prepare(&mut self, outputs: usize) {
        assert_eq!(
            outputs,
            self.cfg.output_dim(),
            "mean buffer has the wrong length"
        );
        let wanted = match self.gp.prediction_precision() {
            Precision::F64 => Prepared::Exact,
            Precision::F32 => Prepared::Rounded,
        };
        if self.prepared != wanted {
            self.gp.prepare_prediction(self.window.state());
            self.prepared = wanted;
        }
    }

    /// The scales the rounding of a prediction from the current window is relative to; see
    /// [`SparseOnlineGp::prediction_scales`].
    pub fn prediction_scales(&mut self) -> (f64, f64) {
        self.prepared = Prepared::Exact;
        self.gp.prediction_scales(self.window.state())
    }

    /// Trains on target `y` (P values) for the current window.
    ///
    /// # Panics
    /// If `y` does not have P values.
    pub fn train(&mut self, y: &[f64]) -> TrainOutcome {
        self.train_with(y, false)
    }

    /// [`train`](Self::train), keeping the prediction's copy of the model current, for a
    /// caller that predicts after every training step (the one-step protocol); see
    /// [`SparseOnlineGp::train_keeping_predictor`]. Predictions are bit-identical either way.
    ///
    /// # Panics
    /// If `y` does not have P values.
    pub fn train_keeping_predictor(&mut self, y: &[f64]) -> TrainOutcome {
        self.train_with(y, true)
    }

    /// Training; `keep`: keeping the prediction's copy current.
    fn train_with(&mut self, y: &[f64], keep: bool) -> TrainOutcome {
        self.ensure_prepared();
        let outcome = self.gp.train_prepared_with(self.window.state(), y, keep);
        self.prepared = Prepared::Stale;
        outcome
    }

    /// A lower bound of every variance [`predict`](Self::predict) returns; see
    /// [`SparseOnlineGp::min_predictive_variance`].
    pub fn min_predictive_variance(&self) -> f64 {
        self.gp.min_predictive_variance()
    }

    /// Number of basis vectors.
    pub fn n_basis(&self) -> usize {
        self.gp.n_basis()
    }

    /// The distinct inputs of the basis vectors that single-precision predictions read, at the
    /// last refresh; see [`SparseOnlineGp::distinct_inputs`].
    pub fn distinct_inputs(&self) -> Option<usize> {
        self.gp.distinct_inputs()
    }

    /// Readies the model for predictions after training; see
    /// [`SparseOnlineGp::refresh_predictor`].
    pub fn refresh_predictor(&mut self) {
        self.gp.refresh_predictor();
    }

    /// Whether it holds its training state; see [`SparseOnlineGp::release_training_state`].
    pub fn has_training_state(&self) -> bool {
        self.gp.has_training_state()
    }

    /// Frees the training state, keeping what predictions read; see
    /// [`SparseOnlineGp::release_training_state`]. It can no longer train or be written with
    /// [`to_bytes`](Self::to_bytes): [`from_bytes`](Self::from_bytes) of its snapshot restores it.
    pub fn release_training_state(&mut self) {
        self.gp.release_training_state();
    }

    /// Takes its training state back from `saved`, this model as restored from its snapshot
    /// ([`from_bytes`](Self::from_bytes)), keeping its own window. Refused, nothing changed
    /// and `saved` handed back, unless `saved` has the same configuration and predicts as this
    /// model does, bit for bit.
    pub fn restore_training_state(&mut self, mut saved: StorkGp) -> Result<(), Box<StorkGp>> {
        if saved.cfg != self.cfg || !saved.gp.predicts_as(&self.gp) {
            return Err(Box::new(saved));
        }
        saved.window.set_state(self.window.state());
        saved.prepared = Prepared::Stale;
        *self = saved;
        Ok(())
    }

    /// Bytes of its buffers, `(prediction, training)`; see [`SparseOnlineGp::memory_bytes`]
    /// (the window is counted with the prediction).
    pub fn memory_bytes(&self) -> (usize, usize) {
        let (prediction, training) = self.gp.memory_bytes();
        let window = std::mem::size_of_val(self.window.state());
        (prediction + window, training)
    }

    /// Whether the learned state and the window hold only finite values (a model that is not
    /// cannot be restored from its snapshot).
    pub fn is_finite(&self) -> bool {
        self.gp.is_finite() && self.window.state().iter().all(|v| v.is_finite())
    }

    /// Repair and refusal counters.
    pub fn health(&self) -> &Health {
        self.gp.health()
    }

    /// The underlying sparse online GP.
    pub fn gp(&self) -> &SparseOnlineGp {
        &self.gp
    }

    /// Serialises the whole model (parameters, learned state, window) with a format version.
    ///
    /// # Panics
    /// Once the training state is released.
    pub fn to_bytes(&self) -> Vec<u8> {
        let snap = Snapshot {
            format_version: SNAPSHOT_FORMAT_VERSION,
            params: self.cfg.params().clone(),
            window: self.window.state().to_vec(),
            gp: self.gp.export(),
        };
        postcard::to_stdvec(&snap).expect("serialising plain numbers cannot fail")
    }

    /// [`to_bytes`](Self::to_bytes) with the window at rest (zeros, as [`reset_window`]
    /// leaves it): the learned model alone, which is all a sequence started afresh reads, so
    /// two models that learned the same are the same bytes whatever they predicted since.
    ///
    /// [`reset_window`]: Self::reset_window
    ///
    /// # Panics
    /// Once the training state is released.
    pub fn to_bytes_at_rest(&self) -> Vec<u8> {
        let snap = Snapshot {
            format_version: SNAPSHOT_FORMAT_VERSION,
            params: self.cfg.params().clone(),
            window: vec![0.0; self.window.state().len()],
            gp: self.gp.export(),
        };
        postcard::to_stdvec(&snap).expect("serialising plain numbers cannot fail")
    }

    /// What it predicts with in single precision, with its parameters and a format version:
    /// [`from_prediction_bytes`](Self::from_prediction_bytes) makes of them a model without its
    /// training state that predicts bit for bit as this one does at single precision, from a
    /// third of [`to_bytes`](Self::to_bytes)'s bytes or less. The same learned state gives the
    /// same bytes.
    ///
    /// # Panics
    /// If it predicts in double precision without its training state.
    pub fn prediction_bytes(&self) -> Vec<u8> {
        let snap = PredictionSnapshot {
            format_version: PREDICTION_FORMAT_VERSION,
            params: self.cfg.params().clone(),
            gp: self.gp.prediction_parts(),
        };
        postcard::to_stdvec(&snap).expect("serialising plain numbers cannot fail")
    }

    /// A model without its training state, predicting in single precision, from
    /// [`prediction_bytes`](Self::prediction_bytes); its window at rest.
    pub fn from_prediction_bytes(bytes: &[u8]) -> Result<Self, SnapshotError> {
        check_version(bytes, PREDICTION_FORMAT_VERSION)?;
        let snap: PredictionSnapshot = postcard::from_bytes(bytes)?;
        let cfg = snap.params.validate()?;
        let gp =
            SparseOnlineGp::from_prediction_parts(&cfg, &snap.gp).map_err(SnapshotError::State)?;
        Ok(Self {
            window: Window::new(cfg.tau(), cfg.input_dim()),
            gp,
            cfg,
            prepared: Prepared::Stale,
        })
    }

    /// Restores a model written by [`StorkGp::to_bytes`]; it predicts bit-identically.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, SnapshotError> {
        check_version(bytes, SNAPSHOT_FORMAT_VERSION)?;
        let snap: Snapshot = postcard::from_bytes(bytes)?;
        let cfg = snap.params.validate()?;
        let mut model = Self::new(cfg);
        if snap.window.len() != model.window.state().len() {
            return Err(SnapshotError::State(format!(
                "window has {} values, expected {}",
                snap.window.len(),
                model.window.state().len()
            )));
        }
        if snap.window.iter().any(|v| !v.is_finite()) {
            return Err(SnapshotError::State(
                "window holds a non-finite value".into(),
            ));
        }
        model.window.set_state(&snap.window);
        model.gp.import(&snap.gp).map_err(SnapshotError::State)?;
        Ok(model)
    }
}
