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

use super::basis::BasisSet;
use super::distinct::{BasisChanges, DistinctInputs};
use super::kernel::RecursiveArdKernel;
use super::packed::{
    difference_col, dot, full_update_pass, latent_mean, latent_mean_single, mul_vec_pair,
    quad_form, quad_form_single, SymPacked, UpdateCoefs,
};
use super::params::StorkConfig;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

mod state;
pub(crate) use state::GpState;

/// The precision of the copy of the model a prediction reads (see
/// [`SparseOnlineGp::set_prediction_precision`]); training always works in double precision.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// `C` and `alpha` as training leaves them: the reference's arithmetic.
    #[default]
    F64,
    /// `C` and `alpha` rounded to single precision: the means' products and sums in double,
    /// the variance's products summed four at a time in single precision (with FMA) before the
    /// longer sums in double, the kernel vector in double in an order of its own:
    /// docs/numerics.md gives the error bound.
    F32,
}

impl Precision {
    /// The setting's value as written: `f64` or `f32`.
    pub fn name(self) -> &'static str {
        match self {
            Self::F64 => "f64",
            Self::F32 => "f32",
        }
    }
}

impl std::str::FromStr for Precision {
    type Err = String;

    /// `f64` or `f32`.
    fn from_str(s: &str) -> Result<Self, String> {
        [Self::F64, Self::F32]
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("must be f64 or f32, got {s:?}"))
    }
}

/// The copy of the model that predictions read, rebuilt from the learned state after training.
#[derive(Debug, Clone)]
enum Predictor {
    /// `C = S - Q` (`alpha` is read where training keeps it), and the distinct inputs of the
    /// basis, kept up to date with it from one training step to the next, whose distances the
    /// kernel vector keeps from step to step: where windows have no more slots than an input
    /// has values (`tau <= D`), so that the kept distances (`tau` per row, up to `tau` rows per
    /// basis vector) take no more room than the basis. Inputs of fewer values have their slot
    /// distances computed about as fast as they would be read from the table.
    F64 {
        c: SymPacked,
        inputs: Option<Box<DistinctInputs>>,
    },
    /// `C` and `alpha` (same layout as the learned one) in single precision, and the distinct
    /// inputs of the basis, whose distances the kernel vector keeps from step to step.
    F32 {
        c: SymPacked<f32>,
        alpha: Vec<f32>,
        inputs: Box<DistinctInputs>,
    },
}

impl Predictor {
    /// The double-precision copy for up to `m` basis vectors of `kernel`'s states.
    fn exact(m: usize, kernel: &RecursiveArdKernel) -> Self {
        let (dim, tau) = (kernel.dim(), kernel.tau());
        Self::F64 {
            c: SymPacked::new(m),
            inputs: (tau <= dim).then(|| Box::new(DistinctInputs::new(m, dim, tau))),
        }
    }

    /// The double-precision `C` when training is asked to keep it current (`keep`); the single
    /// copy is only ever rebuilt by a refresh.
    fn kept(&mut self, keep: bool) -> Option<&mut SymPacked> {
        match self {
            Self::F64 { c, .. } if keep => Some(c),
            _ => None,
        }
    }
}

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
fn report(counter: &mut u64, what: &str) {
    *counter += 1;
    if counter.is_power_of_two() {
        log::warn!("STORK-GP numerical repair: {what} (occurrence {counter})");
    }
}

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

    /// Whether every value of the learned state is finite (what a snapshot must hold to load).
    pub fn is_finite(&self) -> bool {
        let n = self.n;
        let finite = |v: &f64| v.is_finite();
        let len = self.basis.len();
        (0..n).all(|i| (0..len).all(|c| self.basis.get(i, c).is_finite()))
            && self.alpha.rows(0, n).iter().all(finite)
            && (0..n).all(|j| self.s.col(j).iter().all(finite) && self.q.col(j).iter().all(finite))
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
    pub fn refresh_predictor(&mut self) {
        if self.c_fresh {
            return;
        }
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
    pub fn set_prediction_precision(&mut self, precision: Precision) {
        if precision == self.prediction_precision() {
            return;
        }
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
    pub fn prediction_scales(&mut self, x: &[f64]) -> (f64, f64) {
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
            Predictor::F32 { inputs, .. } => {
                let sc = &mut self.scratch;
                let work = (&mut sc.k[..], &mut sc.kernel[..]);
                self.kernel
                    .vector_into_distinct(x, &self.basis, self.n, inputs, work);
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
        let (n, stride) = (self.n, self.alpha.nrows());
        let form = match &self.predictor {
            Predictor::F64 { c, .. } => {
                latent_mean_into(self.alpha.as_slice(), stride, n, &mut self.scratch);
                quad_form(c, n, &self.scratch.k)
            }
            Predictor::F32 { c, alpha, .. } => {
                let sc = &mut self.scratch;
                latent_mean_single(alpha, stride, &sc.k[..n], &mut sc.k32, &mut sc.mean);
                quad_form_single(c, n, &sc.k, &mut sc.k32)
            }
        };
        let s2 = self.kernel.self_value() + form;
        if s2 < -0.25 * self.noise {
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
        let slack = -0.25 * self.noise;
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

    /// Training from the prepared kernel vector of `x` (see [`SparseOnlineGp::train`]); `keep`:
    /// keeping `C` current (see [`SparseOnlineGp::train_keeping_predictor`]).
    pub(crate) fn train_prepared_with(&mut self, x: &[f64], y: &[f64], keep: bool) -> TrainOutcome {
        assert_eq!(y.len(), self.outputs, "target has the wrong dimension");
        if x.iter().chain(y).any(|v| !v.is_finite()) {
            report(
                &mut self.health.updates_refused,
                "non-finite input or target refused",
            );
            return TrainOutcome::Refused(Refusal::NonFiniteInput);
        }
        let kstar = self.kernel.self_value();
        let keep = keep && self.predictor.kept(true).is_some();
        self.c_fresh = false; // S and Q change below, unless the update is refused
        if self.n == 0 {
            self.first_point(x, y, kstar, keep);
            return TrainOutcome::First;
        }
        let n = self.n;
        let lat = self.latent();
        let denom = lat.s2 + self.noise;
        for (qv, (yv, m)) in self
            .scratch
            .qv
            .iter_mut()
            .zip(y.iter().zip(&self.scratch.mean))
        {
            *qv = (yv - m) / denom;
        }
        let sc = &self.scratch;
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !(lat.s2.is_finite() && finite(&sc.v[..n]) && finite(&sc.e[..n]) && finite(&sc.qv)) {
            report(
                &mut self.health.updates_refused,
                "non-finite update quantity refused",
            );
            return TrainOutcome::Refused(Refusal::NonFiniteUpdate);
        }
        if lat.gamma >= self.eps * kstar && lat.gamma > 0.0 {
            return match self.full_update(x, lat, denom, keep) {
                Some(deleted) => TrainOutcome::FullWithDeletion { deleted },
                None => TrainOutcome::Full,
            };
        }
        if lat.indefinite || !self.downdate_is_consistent(lat) {
            // The downdate of S would multiply the rounding in S: repeated, that feedback is how
            // the reference diverges.
            report(
                &mut self.health.updates_refused,
                "sparse update along an indefinite S refused",
            );
            return TrainOutcome::Refused(Refusal::Indefinite);
        }
        self.sparse_update(lat, denom, keep);
        TrainOutcome::Sparse
    }

    /// The first point: `alpha = y / (k* + s^2)`, `C = -1 / (k* + s^2)`, `Q = 1 / k*`.
    fn first_point(&mut self, x: &[f64], y: &[f64], kstar: f64, keep: bool) {
        let denom = kstar + self.noise;
        for (p, yv) in y.iter().enumerate() {
            self.alpha[(0, p)] = yv / denom;
        }
        // S = C + Q = 1/k* - 1/(k* + s^2), written without the cancellation.
        self.s.set(0, 0, self.noise / (kstar * denom));
        self.q.set(0, 0, 1.0 / kstar);
        self.set_basis_row(0, x);
        self.n = 1;
        if let Some(c) = self.predictor.kept(keep) {
            difference_col(c, &self.s, &self.q, 0);
            self.c_fresh = true;
        }
    }

    fn set_basis_row(&mut self, i: usize, x: &[f64]) {
        self.basis.set(i, x);
        self.changes.mark(i);
    }

    /// Full update (docs/algorithm.md §2): `x` becomes basis vector `n`; past capacity, the basis
    /// vector of lowest score is then deleted (returned).
    ///
    /// With `e = Q k`, `v = S k`, `C k = v - e`, `r = -1 / (s2 + noise)`:
    /// `Q <- [Q 0; 0 0] + e+ e+^T / gamma` with `e+ = [e; -1]`;
    /// `alpha <- [alpha; 0] + [C k; 1] q^T`; and `C <- [C 0; 0 0] + r [C k; 1][C k; 1]^T`,
    /// which for `S` reads `S <- [S 0; 0 0] + r w w^T - r (w e+^T + e+ w^T) + c e+ e+^T` with
    /// `w = [v; 0]` and `c = 1/gamma + r = (k^T S k + noise) / (gamma (s2 + noise))`.
    ///
    /// The deletion (see [`SparseOnlineGp::delete_terms`]) needs only the diagonal and one column
    /// of the updated `S` and `Q`, which are computed first (entry by entry as the update computes
    /// them), so the update and the deletion's rank-one terms go through `S` and `Q` in one
    /// pass, each entry written once.
    fn full_update(&mut self, x: &[f64], lat: Latent, denom: f64, keep: bool) -> Option<usize> {
        let n = self.n;
        let r = -1.0 / denom;
        let c = (lat.ks + self.noise) / (lat.gamma * denom);
        let gamma = lat.gamma;
        let g = 1.0 / gamma;
        let (v, e) = (&self.scratch.v[..n], &self.scratch.e[..n]);
        // alpha <- [alpha; 0] + [C k; 1] q^T
        let stride = self.alpha.nrows();
        let a = self.alpha.as_mut_slice();
        for (p, qp) in self.scratch.qv.iter().enumerate() {
            let col = &mut a[p * stride..p * stride + n + 1];
            for ((ai, vi), ei) in col.iter_mut().zip(v).zip(e) {
                *ai += (vi - ei) * qp;
            }
            col[n] = *qp;
        }
        // The updated entries (a, j) of S and Q; index n is the new basis vector.
        let s_new = |old: f64, a: usize, j: usize| match (a == n, j == n) {
            (false, false) => {
                old + (r * (v[a] * v[j]) - r * (v[a] * e[j] + e[a] * v[j]) + c * (e[a] * e[j]))
            }
            (true, true) => c,
            (true, false) => r * v[j] - c * e[j],
            (false, true) => r * v[a] - c * e[a],
        };
        let q_new = |old: f64, a: usize, j: usize| match (a == n, j == n) {
            (false, false) => old + g * (e[a] * e[j]),
            (true, true) => 1.0 / gamma,
            (true, false) => -e[j] / gamma,
            (false, true) => -e[a] / gamma,
        };
        let get =
            |m: &SymPacked, a: usize, j: usize| if a < n && j < n { m.get(a, j) } else { 0.0 };
        let deleted = (n + 1 > self.capacity).then(|| {
            // Scores |alpha_i|^2 / S_ii; a non-positive S_ii is a numerically broken basis
            // vector: delete it first.
            let mut best = (0, f64::INFINITY);
            for i in 0..=n {
                let a2: f64 = (0..self.outputs).map(|p| a[p * stride + i].powi(2)).sum();
                let d = s_new(get(&self.s, i, i), i, i);
                let score = if d > 0.0 { a2 / d } else { f64::NEG_INFINITY };
                if score < best.1 {
                    best = (i, score);
                }
            }
            best.0
        });
        // The deletion's columns (entry `i` zeroed so row and column `i` are left alone) and
        // the coefficients of its rank-one terms (0 for a term that cannot be applied).
        let (mut cs, mut cq) = (0.0, 0.0);
        let (col, qcol) = (&mut self.scratch.col, &mut self.scratch.qcol);
        if let Some(i) = deleted {
            for a in 0..=n {
                col[a] = s_new(get(&self.s, a, i), a, i);
                qcol[a] = q_new(get(&self.q, a, i), a, i);
            }
            let (sstar, qstar) = (col[i], qcol[i]);
            col[i] = 0.0;
            qcol[i] = 0.0;
            if sstar > 0.0 && sstar.is_finite() {
                cs = 1.0 / -sstar;
                // alpha <- alpha - S* alpha*^T / s*
                for p in 0..self.outputs {
                    let f = a[p * stride + i] / sstar;
                    for (aj, sj) in a[p * stride..p * stride + n + 1].iter_mut().zip(&col[..]) {
                        *aj -= sj * f;
                    }
                }
            } else {
                report(
                    &mut self.health.deletions_repaired,
                    "deletion with Q_ii + C_ii <= 0",
                );
                col[..=n].fill(0.0);
            }
            if qstar > 0.0 && qstar.is_finite() {
                cq = 1.0 / -qstar;
            } else {
                report(
                    &mut self.health.deletions_repaired,
                    "deletion with Q_ii <= 0",
                );
                qcol[..=n].fill(0.0);
            }
        }
        let (col, qcol) = (&self.scratch.col[..], &self.scratch.qcol[..]);
        let coefs = UpdateCoefs { r, c, g, cs, cq };
        let kept = self.predictor.kept(keep);
        full_update_pass(
            (&mut self.s, &mut self.q),
            kept,
            n,
            (v, e),
            (col, qcol),
            coefs,
        );
        for a in 0..=n {
            let sv = s_new(0.0, a, n) + cs * (col[a] * col[n]);
            let qv = q_new(0.0, a, n) + cq * (qcol[a] * qcol[n]);
            self.s.set(a, n, sv);
            self.q.set(a, n, qv);
        }
        if let Some(c) = self.predictor.kept(keep) {
            difference_col(c, &self.s, &self.q, n);
        }
        self.set_basis_row(n, x);
        match deleted {
            Some(i) => {
                self.n = n;
                if i != n {
                    self.basis.copy_slot(n, i);
                    self.changes.mark(i);
                    for p in 0..self.outputs {
                        self.alpha[(i, p)] = self.alpha[(n, p)];
                    }
                    self.s.move_index(n + 1, n, i);
                    self.q.move_index(n + 1, n, i);
                    if let Some(c) = self.predictor.kept(keep) {
                        c.move_index(n + 1, n, i);
                    }
                }
            }
            None => self.n = n + 1,
        }
        self.c_fresh = keep;
        deleted
    }

    /// Sparse (projected) update (docs/algorithm.md §2) with `s = C k + Q k = S k = v` and
    /// `eta = 1 / (1 + gamma r) = (s2 + noise) / (k^T S k + noise)`:
    /// `alpha <- alpha + eta v q^T`, `S <- S + eta r v v^T = S - v v^T / (k^T S k + noise)`.
    fn sparse_update(&mut self, lat: Latent, denom: f64, keep: bool) {
        let n = self.n;
        let d = lat.ks + self.noise;
        let eta = denom / d;
        let sc = &self.scratch;
        let v = &sc.v[..n];
        let stride = self.alpha.nrows();
        let a = self.alpha.as_mut_slice();
        for (p, qp) in sc.qv.iter().enumerate() {
            let f = eta * qp;
            for (ai, vi) in a[p * stride..p * stride + n].iter_mut().zip(v) {
                *ai += f * vi;
            }
        }
        // Q is unchanged: C = S - Q follows S column by column.
        let kept = self.predictor.kept(keep).map(|c| (&self.q, c));
        self.s.rank_one_with(n, -d, v, kept);
        self.c_fresh = keep;
    }

    /// Cauchy-Schwarz check of the sparse downdate `S - v v^T / (k^T S k + noise)`: for a
    /// positive semi-definite `S`, `v_i^2 = (e_i^T S k)^2 <= S_ii k^T S k`, so no diagonal
    /// entry can go negative. One that would (beyond rounding) shows `S` has drifted from
    /// definiteness along `k`.
    fn downdate_is_consistent(&self, lat: Latent) -> bool {
        let n = self.n;
        let tol = self.ks_rounding_bound();
        let d = lat.ks + self.noise;
        self.scratch.v[..n].iter().enumerate().all(|(i, vi)| {
            let sii = self.s.get(i, i);
            vi * vi / d <= sii * (1.0 + 1e-6) + tol
        })
    }
}

/// `sc.mean[p] = sum_i alpha_ip k_i` over the first `n` basis vectors, `alpha` stored by columns
/// of `stride` values.
fn latent_mean_into(alpha: &[f64], stride: usize, n: usize, sc: &mut Scratch) {
    latent_mean(alpha, stride, &sc.k[..n], &mut sc.mean);
}
