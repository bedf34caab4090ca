//! The sparse online Gaussian process of Csato and Opper, as STORK-GP uses it
//! (docs/algorithm.md §2; the numerics: docs/numerics.md).
//!
//! State: up to `capacity` basis vectors (in `basis`, laid out for the kernel vector), `alpha` (n x P), and the
//! symmetric matrices `C` and `Q` (n x n), all stored in buffers sized once for `capacity + 1`
//! basis vectors, so that once built, a prediction or update allocates nothing.
//!
//! Numerics: OTL stores `C` and `Q`. Both grow like the inverse kernel matrix while their sum
//! `S = C + Q` (positive semi-definite) stays small, so `s = C k + Q k`, the latent variance
//! `k* + k^T C k = gamma + k^T S k` and the deletion scores, computed from `C` and `Q`, cancel
//! catastrophically when the noise is small against the signal variance; that is how the
//! reference diverges. This implementation stores `S` and `Q` instead and applies the same
//! updates rewritten for `S` (each function's docs give the algebra), so none of these
//! quantities is a difference of large numbers. Same mathematics, same results where the
//! reference is stable (to rounding); finite, positive variances where it is not.
//!
//! Prediction reads a third matrix, `C = S - Q`, recomputed from `S` and `Q` (never updated
//! itself, so no rounding accumulates in it) at the first prediction after training, or by
//! [`SparseOnlineGp::refresh_predictor`]; or, for a caller that predicts after every training
//! step, by that step itself ([`SparseOnlineGp::train_keeping_predictor`]), column by column as
//! its pass over `S` and `Q` leaves them, to the same values. One matrix is read instead of two (1 MB instead of 2 at
//! 500 basis vectors), and `k* + k^T C k` is about as accurate as `gamma + k^T S k`: to first
//! order it errs by at most `(n + 1) u |k|^T (|S| + |Q|) |k|` (the `+ 1` for forming `C`), and
//! `gamma = k* - k^T Q k` alone by `n u |k|^T |Q| |k|`, which dominates since `S` is small
//! against `Q`. Predictions are a function of `S` and `Q` only, whatever came before them.
//!
//! Every rank-one term is written as `coef * (a_i * a_j)`, which keeps `S` and `Q` exactly
//! symmetric. Basis-vector deletion moves the last basis vector into the freed slot.
//!
//! This module holds the model, its predictions and the kernel vector they share with
//! training; the training step is in `update.rs`, the precision of the prediction's copy in
//! `precision.rs`, the outcomes and health counters in `health.rs`, the snapshot state in
//! `state.rs`.

use super::basis::BasisSet;
use super::distinct::{BasisChanges, DistinctInputs};
use super::kernel::RecursiveArdKernel;
use super::packed::{
    dot, latent_mean, latent_mean_single, mul_vec_pair, quad_form, quad_form_single, SymPacked,
};
use super::params::StorkConfig;
use health::report;
use nalgebra::DMatrix;
use precision::Predictor;

mod health;
mod precision;
mod released;
mod state;
#[cfg(test)]
mod tests;
mod update;

pub use health::{Health, Refusal, TrainOutcome};
pub use precision::Precision;
pub(crate) use released::PredictionParts;
pub(crate) use state::GpState;

/// Scratch buffers sized once for `capacity + 1` basis vectors.
#[derive(Debug, Clone)]
struct Scratch {
    /// Kernel vector k.
    k: Vec<f64>,
    /// `S k`.
    v: Vec<f64>,
    /// `Q k`.
    e: Vec<f64>,
    /// The deleted column of `S` (after the full update), its own entry zeroed.
    col: Vec<f64>,
    /// The deleted column of `Q` (after the full update), its own entry zeroed.
    qcol: Vec<f64>,
    /// Predicted mean (P).
    mean: Vec<f64>,
    /// `q` of the update, then the deleted row of alpha (P).
    qv: Vec<f64>,
    /// The single-precision kernel vector's slot distances, one group of blocks at a time.
    kernel: Vec<f64>,
    /// The kernel vector rounded to single precision, for the single-precision variance.
    k32: Vec<f32>,
}

/// A sparse online GP with the recursive ARD kernel; see the module docs.
#[derive(Debug, Clone)]
pub struct SparseOnlineGp {
    kernel: RecursiveArdKernel,
    capacity: usize,
    outputs: usize,
    noise: f64,
    eps: f64,
    n: usize,
    basis: BasisSet,
    alpha: DMatrix<f64>,
    /// `S = C + Q`, positive semi-definite; see the module docs.
    s: SymPacked,
    q: SymPacked,
    /// `C = S - Q` (and in single precision a copy of `alpha`) for predictions, valid while
    /// `c_fresh`; see the module docs.
    predictor: Predictor,
    c_fresh: bool,
    /// Basis vectors written since the double-precision predictor's distinct inputs were
    /// last brought up to date.
    changes: BasisChanges,
    scratch: Scratch,
    health: Health,
}

/// A negative latent variance down to this fraction of the noise variance is rounding, kept as
/// computed; beyond it the latent variance is floored at 0.
const KEPT_NEGATIVE_LATENT: f64 = 0.25;

/// The quantities of one input that prediction and training share.
#[derive(Debug, Clone, Copy)]
struct Latent {
    /// `gamma = k* - k^T Q k`, the novelty of the input.
    gamma: f64,
    /// `k^T S k >= 0`.
    ks: f64,
    /// Latent variance `k* + k^T C k = gamma + k^T S k`, floored at 0.
    s2: f64,
    /// `k^T S k` came out negative: `S` has lost its definiteness along `k`.
    indefinite: bool,
}

impl SparseOnlineGp {
    /// An empty model; all buffers are allocated here, once.
    pub fn new(cfg: &StorkConfig) -> Self {
        let m = cfg.capacity() + 1;
        let kernel = RecursiveArdKernel::new(cfg);
        let p = cfg.output_dim();
        Self {
            basis: BasisSet::new(m, kernel.state_len()),
            capacity: cfg.capacity(),
            outputs: p,
            noise: cfg.noise_variance(),
            eps: cfg.novelty_eps(),
            n: 0,
            alpha: DMatrix::zeros(m, p),
            s: SymPacked::new(m),
            q: SymPacked::new(m),
            predictor: Predictor::exact(m, &kernel),
            c_fresh: false,
            changes: BasisChanges::all(),
            scratch: Scratch {
                k: vec![0.0; m],
                v: vec![0.0; m],
                e: vec![0.0; m],
                col: vec![0.0; m],
                qcol: vec![0.0; m],
                mean: vec![0.0; p],
                qv: vec![0.0; p],
                kernel: vec![0.0; kernel.single_scratch_len()],
                k32: vec![0.0; m],
            },
            health: Health::default(),
            kernel,
        }
    }

    /// Number of basis vectors.
    pub fn n_basis(&self) -> usize {
        self.n
    }

    /// Whether every value of the learned state is finite (what a snapshot must hold to load);
    /// without the training state, of what predictions read.
    pub fn is_finite(&self) -> bool {
        if !self.has_training_state() {
            return self.predictor.is_finite(self.n);
        }
        let n = self.n;
        let finite = |v: &f64| v.is_finite();
        let len = self.basis.len();
        let sq = |j: usize| self.s.col(j).iter().all(finite) && self.q.col(j).iter().all(finite);
        (0..n).all(|i| (0..len).all(|c| self.basis.get(i, c).is_finite()))
            && self.alpha.rows(0, n).iter().all(finite)
            && (0..n).all(sq)
    }

    /// Basis-vector capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The kernel.
    pub fn kernel(&self) -> &RecursiveArdKernel {
        &self.kernel
    }

    /// Repair and refusal counters.
    pub fn health(&self) -> &Health {
        &self.health
    }

    /// Forgets every basis vector (the counters are kept).
    pub fn clear(&mut self) {
        self.n = 0;
        self.c_fresh = false;
        self.changes.mark_all();
    }

    /// Recomputes the predict-only `C = S - Q` if training has changed `S` or `Q` since; the
    /// first prediction after training does it otherwise. Call it after a series of training
    /// steps to keep that pass (about a third of a training step) off the next prediction.
    ///
    /// # Panics
    /// If training has changed `S` or `Q` since and they are released (they cannot be: a
    /// released model does not train).
    pub fn refresh_predictor(&mut self) {
        if self.c_fresh {
            return;
        }
        self.need_training_state("refreshing the prediction's copy");
        let n = self.n;
        match &mut self.predictor {
            Predictor::F64 { c, .. } => c.set_difference(&self.s, &self.q, n),
            Predictor::F32 { c, alpha, inputs } => {
                c.set_rounded_difference(&self.s, &self.q, n);
                inputs.rebuild(&self.basis, n);
                self.changes.clear();
                let stride = self.alpha.nrows();
                for (to, from) in alpha
                    .chunks_mut(stride)
                    .zip(self.alpha.as_slice().chunks(stride))
                {
                    for (t, f) in to[..n].iter_mut().zip(&from[..n]) {
                        *t = *f as f32;
                    }
                }
            }
        }
        self.c_fresh = true;
    }

    /// With single-precision predictions, the number of distinct inputs among the slots of the
    /// basis vectors (`tau` per basis vector) at the last refresh: each has its distances
    /// computed once per new input of the window. `None` in double precision (whose table
    /// also holds inputs no basis vector holds any more, until it is next compacted).
    pub fn distinct_inputs(&self) -> Option<usize> {
        match &self.predictor {
            Predictor::F64 { .. } => None,
            Predictor::F32 { inputs, .. } => Some(inputs.rows()),
        }
    }

    /// The precision of the copy predictions read.
    pub fn prediction_precision(&self) -> Precision {
        match self.predictor {
            Predictor::F64 { .. } => Precision::F64,
            Predictor::F32 { .. } => Precision::F32,
        }
    }

    /// Sets the precision of the copy predictions read, allocating and building the copy now
    /// (once per change, so the next prediction pays nothing for it):
    /// [`Precision::F32`] halves the bytes a prediction reads, at a rounding error bounded in
    /// docs/numerics.md. Training, the learned state and snapshots stay in double precision;
    /// with `F32`, [`train_keeping_predictor`](Self::train_keeping_predictor) trains as
    /// [`train`](Self::train) does and the next prediction rebuilds the copy.
    ///
    /// # Panics
    /// On a change of precision once the training state is released.
    pub fn set_prediction_precision(&mut self, precision: Precision) {
        if precision == self.prediction_precision() {
            return;
        }
        self.need_training_state("changing the prediction's precision");
        let m = self.capacity + 1;
        self.predictor = match precision {
            Precision::F64 => Predictor::exact(m, &self.kernel),
            Precision::F32 => Predictor::F32 {
                c: SymPacked::new(m),
                alpha: vec![0.0; m * self.outputs],
                inputs: Box::new(DistinctInputs::new(m, self.kernel.dim(), self.kernel.tau())),
            },
        };
        self.c_fresh = false;
        self.changes.mark_all();
        self.refresh_predictor();
    }

    /// The scales that the rounding of a prediction at state `x` is relative to (for error
    /// bounds, docs/numerics.md): `max_p sum_i |alpha_ip| max(k_i, 2^-126)` for the mean (below
    /// `2^-126`, the least normal single-precision value, rounding to single precision errs by
    /// an absolute amount) and `k* + |k|^T (|S| + |Q|) |k|` (which bounds `k* + |k|^T |C| |k|`)
    /// for the variance, with the kernel vector `k` in double precision.
    ///
    /// # Panics
    /// Once the training state is released.
    pub fn prediction_scales(&mut self, x: &[f64]) -> (f64, f64) {
        self.need_training_state("the prediction's rounding scales");
        self.prepare(x);
        let (n, stride) = (self.n, self.alpha.nrows());
        let (k, a) = (&self.scratch.k[..n], self.alpha.as_slice());
        let mean = (0..self.outputs)
            .map(|p| {
                let col = &a[p * stride..p * stride + n];
                col.iter()
                    .zip(k)
                    .map(|(ai, ki)| (ai * ki.abs().max(f64::from(f32::MIN_POSITIVE))).abs())
                    .sum::<f64>()
            })
            .fold(0.0, f64::max);
        let var = self.kernel.self_value()
            + self.s.abs_quad_form(n, &self.scratch.k)
            + self.q.abs_quad_form(n, &self.scratch.k);
        (mean, var)
    }

    /// Predictive mean (into `mean`, P values) and variance (returned, includes the noise).
    pub fn predict(&mut self, x: &[f64], mean: &mut [f64]) -> f64 {
        self.prepare_prediction(x);
        self.predict_prepared(mean)
    }

    /// Refreshes the prediction's copy and computes the kernel vector of state `x` as the
    /// precision asks, into the scratch buffers, from the distinct inputs of the basis and the
    /// distances kept with them: with `F64` the one training computes, bit for bit
    /// ([`RecursiveArdKernel::vector_into_exact_distinct`], the distinct inputs first brought
    /// up to date with the basis), with `F32` [`RecursiveArdKernel::vector_into_single`]'s.
    pub(crate) fn prepare_prediction(&mut self, x: &[f64]) {
        self.refresh_predictor();
        match &mut self.predictor {
            Predictor::F64 { inputs: None, .. } => self.prepare(x),
            Predictor::F64 {
                inputs: Some(inputs),
                ..
            } => {
                let kernel = &self.kernel;
                let distance = |key: &[f64], table: &BasisSet, row: usize| {
                    kernel.half_distance_to_row(key, table, row)
                };
                inputs.update(&self.basis, self.n, &mut self.changes, distance);
                let k = &mut self.scratch.k;
                kernel.vector_into_exact_distinct(x, &self.basis, self.n, inputs, k);
            }
            Predictor::F32 { inputs, alpha, .. } => {
                // The means read `alpha` next: brought in while the kernel vector is computed.
                crate::gp::simd::prefetch_all(alpha);
                let sc = &mut self.scratch;
                let work = (&mut sc.k[..], &mut sc.kernel[..]);
                // A released model keeps no basis (see `release_training_state`).
                let basis = (self.basis.slots() > 0).then_some(&self.basis);
                self.kernel
                    .vector_into_distinct(x, basis, self.n, inputs, work);
            }
        }
    }

    /// Trains on input state `x` with target `y` (P values).
    pub fn train(&mut self, x: &[f64], y: &[f64]) -> TrainOutcome {
        self.prepare(x);
        self.train_prepared_with(x, y, false)
    }

    /// [`train`](Self::train), keeping the predict-only `C` current: the step writes it as it
    /// goes (a little more work than a plain step), so the next prediction does not recompute
    /// it. Predictions are bit-identical either way.
    pub fn train_keeping_predictor(&mut self, x: &[f64], y: &[f64]) -> TrainOutcome {
        self.prepare(x);
        self.train_prepared_with(x, y, true)
    }

    /// Computes the kernel vector `k` of state `x` into the scratch buffers.
    pub(crate) fn prepare(&mut self, x: &[f64]) {
        self.kernel
            .vector_into(x, &self.basis, self.n, &mut self.scratch.k);
    }

    /// Latent mean of the prepared input from the learned `alpha`, into `scratch.mean`.
    fn latent_mean(&mut self) {
        let stride = self.alpha.nrows();
        latent_mean_into(self.alpha.as_slice(), stride, self.n, &mut self.scratch);
    }

    /// Latent mean (into `scratch.mean`) and variance `k* + k^T C k` of the prepared input, from
    /// the refreshed `C` (one quadratic form over one triangle).
    ///
    /// In exact arithmetic the variance is `>= 0`. Rounding within a quarter of the noise
    /// variance is kept as computed (as the reference does); beyond that it is floored at 0 and
    /// counted, so the predictive variance is always at least three quarters of the noise.
    /// Unlike training, this does not floor `k^T S k` on its own: where rounding has made `S`
    /// indefinite (counted by training as [`Refusal::Indefinite`]), the variance can come out
    /// below the novelty `gamma`.
    fn predictive_latent(&mut self) -> f64 {
        self.refresh_predictor();
        // `alpha`'s rows, kept by its single-precision copy when `alpha` itself is released.
        let (n, stride) = (self.n, self.capacity + 1);
        let form = match &self.predictor {
            Predictor::F64 { c, .. } => {
                latent_mean_into(self.alpha.as_slice(), stride, n, &mut self.scratch);
                quad_form(c, n, &self.scratch.k)
            }
            Predictor::F32 { c, alpha, .. } => {
                // The quadratic form reads `C` next; its own reads keep ahead from there.
                c.prefetch_start();
                let sc = &mut self.scratch;
                latent_mean_single(alpha, stride, &sc.k[..n], &mut sc.k32, &mut sc.mean);
                quad_form_single(c, n, &sc.k, &mut sc.k32)
            }
        };
        let s2 = self.kernel.self_value() + form;
        if s2 < -KEPT_NEGATIVE_LATENT * self.noise {
            report(
                &mut self.health.variance_clamped,
                "negative latent variance k* + k^T C k floored",
            );
            return 0.0;
        }
        s2
    }

    /// Latent mean (into `scratch.mean`), novelty and variance of the prepared input for a
    /// training step, with the vectors `e = Q k` and `v = S k` that the update needs, the
    /// forms taken from them so that the update and its checks agree.
    ///
    /// In exact arithmetic `gamma >= 0` and `k^T S k >= 0`. Rounding within a quarter of the
    /// noise variance is kept as computed (as the reference does); beyond that the value is
    /// floored at 0 and counted.
    fn latent(&mut self) -> Latent {
        let n = self.n;
        let kstar = self.kernel.self_value();
        self.latent_mean();
        let sc = &mut self.scratch;
        let k = &sc.k[..n];
        mul_vec_pair((&self.q, &mut sc.e), (&self.s, &mut sc.v), n, k);
        let (kq, mut ks) = (dot(k, &sc.e[..n]), dot(k, &sc.v[..n]));
        let mut gamma = kstar - kq;
        let indefinite = ks < 0.0;
        let slack = -KEPT_NEGATIVE_LATENT * self.noise;
        if gamma < slack {
            report(
                &mut self.health.variance_clamped,
                "negative novelty gamma floored",
            );
            gamma = 0.0;
        }
        if ks < slack {
            report(
                &mut self.health.variance_clamped,
                "negative k^T (C + Q) k floored",
            );
            ks = 0.0;
        }
        Latent {
            gamma,
            ks,
            s2: gamma + ks,
            indefinite,
        }
    }

    /// Rounding-error bound of `k^T S k` (Higham: `n u |k|^T |S| |k|`).
    fn ks_rounding_bound(&self) -> f64 {
        let n = self.n;
        n as f64 * f64::EPSILON * self.s.abs_quad_form(n, &self.scratch.k)
    }

    /// A lower bound of every predictive variance this model returns: a latent variance below
    /// `-KEPT_NEGATIVE_LATENT` times the noise variance is floored at 0, so a prediction's
    /// variance is at least `1 - KEPT_NEGATIVE_LATENT` times the noise variance (less a
    /// relative 1e-9 for the rounding of the sum).
    pub fn min_predictive_variance(&self) -> f64 {
        (1.0 - KEPT_NEGATIVE_LATENT) * self.noise * (1.0 - 1e-9)
    }

    /// The mean of [`predict_prepared`](Self::predict_prepared), bit for bit, where its
    /// variance is finite, without the variance (`C` is not read).
    pub(crate) fn predict_mean_prepared(&mut self, mean: &mut [f64]) {
        if self.n == 0 {
            mean.fill(0.0);
            return;
        }
        self.refresh_predictor();
        let (n, stride) = (self.n, self.capacity + 1);
        match &self.predictor {
            Predictor::F64 { .. } => {
                latent_mean_into(self.alpha.as_slice(), stride, n, &mut self.scratch);
            }
            Predictor::F32 { alpha, .. } => {
                let sc = &mut self.scratch;
                latent_mean_single(alpha, stride, &sc.k[..n], &mut sc.k32, &mut sc.mean);
            }
        }
        if self.scratch.mean.iter().any(|m| !m.is_finite()) {
            mean.fill(0.0);
        } else {
            mean.copy_from_slice(&self.scratch.mean);
        }
    }

    /// The variance of a prediction that falls back to the prior: `k* + sigma^2`.
    pub fn prior_variance(&self) -> f64 {
        self.kernel.self_value() + self.noise
    }

    /// Prediction from the prepared kernel vector; see [`SparseOnlineGp::predict`].
    pub(crate) fn predict_prepared(&mut self, mean: &mut [f64]) -> f64 {
        let kstar = self.kernel.self_value();
        if self.n == 0 {
            mean.fill(0.0);
            return kstar + self.noise;
        }
        let var = self.predictive_latent() + self.noise;
        if !var.is_finite() || self.scratch.mean.iter().any(|m| !m.is_finite()) {
            report(
                &mut self.health.predictions_fallback,
                "non-finite prediction, prior used",
            );
            mean.fill(0.0);
            return kstar + self.noise;
        }
        mean.copy_from_slice(&self.scratch.mean);
        var
    }
}

/// `sc.mean[p] = sum_i alpha_ip k_i` over the first `n` basis vectors, `alpha` stored by columns
/// of `stride` values.
fn latent_mean_into(alpha: &[f64], stride: usize, n: usize, sc: &mut Scratch) {
    latent_mean(alpha, stride, &sc.k[..n], &mut sc.mean);
}
