//! The recursive ARD kernel of STORK-GP (paper eq. 14) and its derivatives (eq. 15-16).
//!
//! A window state holds `tau` slots of a `D`-dimensional input, newest first: slot `j` occupies
//! `x[j * D .. (j + 1) * D]`. The recursion runs from the oldest slot to the newest.
//!
//! This module holds the kernel's type, its scalar formulas and the API of its kernel vectors;
//! `lanes.rs` holds the bodies that carry blocks of basis vectors through the recursion at once.

use super::basis::{BasisSet, LANES};
use super::distinct::DistinctInputs;
use super::params::StorkConfig;
use lanes::{
    exact_pending_distances, vector_into, vector_into_distinct, vector_into_exact_distinct,
    vector_into_single, EXP_BLOCKS,
};

mod lanes;
#[cfg(test)]
mod tests;

/// The recursive automatic-relevance-determination kernel over window states.
#[derive(Debug, Clone, PartialEq)]
pub struct RecursiveArdKernel {
    dim: usize,
    tau: usize,
    /// `1 / (2 l_i^2)` per input dimension.
    half_inv_l2: Vec<f64>,
    length_scales: Vec<f64>,
    rho: f64,
    inv_rho2: f64,
    signal_variance: f64,
}

impl RecursiveArdKernel {
    /// Builds the kernel from a checked configuration.
    pub fn new(cfg: &StorkConfig) -> Self {
        let length_scales = cfg.length_scales().to_vec();
        Self {
            dim: cfg.input_dim(),
            tau: cfg.tau(),
            half_inv_l2: length_scales.iter().map(|l| 0.5 / (l * l)).collect(),
            length_scales,
            rho: cfg.rho(),
            inv_rho2: 1.0 / (cfg.rho() * cfg.rho()),
            signal_variance: cfg.signal_variance(),
        }
    }

    /// Length of a window state, `tau * D`.
    pub fn state_len(&self) -> usize {
        self.tau * self.dim
    }

    /// Dimension `D` of one input.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Slots `tau` of a window state.
    pub fn tau(&self) -> usize {
        self.tau
    }

    /// `k(x, x)`: every slot factor is 1, so it equals the signal variance.
    pub fn self_value(&self) -> f64 {
        self.signal_variance
    }

    /// Half the ARD-weighted squared distance of one slot, `(x - z)^T M (x - z) / 2`.
    fn slot_half_distance(&self, x: &[f64], z: &[f64]) -> f64 {
        x.iter()
            .zip(z)
            .zip(&self.half_inv_l2)
            .map(|((a, b), w)| {
                let t = a - b;
                w * t * t
            })
            .sum()
    }

    /// One step of the recursion (eq. 14): `K <- exp(-d/2) * exp((K - 1) / rho^2)`.
    #[inline(always)]
    fn recursion_step(&self, half_distance: f64, k_prev: f64) -> f64 {
        (-half_distance + (k_prev - 1.0) * self.inv_rho2).exp()
    }

    /// The kernel value `k(x, z) = sf2 * K` between two window states (paper eq. 14).
    pub fn eval(&self, x: &[f64], z: &[f64]) -> f64 {
        debug_assert_eq!(x.len(), self.state_len());
        debug_assert_eq!(z.len(), self.state_len());
        let mut k = 1.0;
        for j in (0..self.tau).rev() {
            let s = j * self.dim..(j + 1) * self.dim;
            k = self.recursion_step(self.slot_half_distance(&x[s.clone()], &z[s]), k);
        }
        self.signal_variance * k
    }

    /// The kernel value with its derivatives (paper eq. 15-16).
    ///
    /// Writes `dk/dl_i` for each input dimension into `d_length` (length D) and returns
    /// `(k, dk/drho, dk/dsf2)`. For a shared length scale, `dk/dl` is the sum of `d_length`.
    pub fn eval_with_gradients(
        &self,
        x: &[f64],
        z: &[f64],
        d_length: &mut [f64],
    ) -> (f64, f64, f64) {
        debug_assert_eq!(d_length.len(), self.dim);
        d_length.fill(0.0);
        let mut k = 1.0;
        let mut d_rho = 0.0;
        for j in (0..self.tau).rev() {
            let s = j * self.dim..(j + 1) * self.dim;
            let (xs, zs) = (&x[s.clone()], &z[s]);
            let k_prev = k;
            k = self.recursion_step(self.slot_half_distance(xs, zs), k_prev);
            // eq. 15: dK/dl_i = K (beta_i / l_i^3 + dK_prev/dl_i / rho^2)
            for (i, g) in d_length.iter_mut().enumerate() {
                let beta = (xs[i] - zs[i]).powi(2);
                let l = self.length_scales[i];
                *g = k * (beta / (l * l * l) + *g * self.inv_rho2);
            }
            // eq. 16: dK/drho = K (-2 (K_prev - 1) / rho^3 + dK_prev/drho / rho^2)
            d_rho = k * (-2.0 * (k_prev - 1.0) / self.rho.powi(3) + d_rho * self.inv_rho2);
        }
        for g in d_length.iter_mut() {
            *g *= self.signal_variance;
        }
        (self.signal_variance * k, self.signal_variance * d_rho, k)
    }

    /// The kernel vector `out[j] = k(x, b_j)` for the first `n` basis vectors.
    ///
    /// Works through `basis` block by block: the [`LANES`] basis vectors of a block are carried
    /// together through the recursion (their distances and kernel values stay in registers), so
    /// the basis is read once, sequentially, and the arithmetic vectorises over basis vectors.
    /// Each value is computed exactly as [`eval`](Self::eval) does (coordinates summed in order).
    /// `out` needs at least `n` entries. Allocates nothing.
    pub fn vector_into(&self, x: &[f64], basis: &BasisSet, n: usize, out: &mut [f64]) {
        vector_into(self, x, basis, n, out);
    }

    /// Length of the scratch [`vector_into_single`](Self::vector_into_single) needs: one
    /// distance per slot of the window for each basis vector of a group of blocks.
    pub(crate) fn single_scratch_len(&self) -> usize {
        EXP_BLOCKS * LANES * self.tau
    }

    /// The kernel vector for the single-precision prediction, whose own rounding is far larger
    /// than this one's: within `1e-9` relative of [`vector_into`](Self::vector_into) (its
    /// exponentials are [`exp_lanes`](super::simd::exp_lanes)'), far below the rounding to
    /// single precision that the prediction then applies.
    ///
    /// Groups of [`EXP_BLOCKS`] blocks in two passes each. The first reads the group's basis
    /// vectors once, in order, and writes every slot's distance into `scratch` (coordinates
    /// summed on four interleaved partial sums, with fused multiply-adds where the CPU has them;
    /// a shared length scale applied once per sum). The second runs the recursion slot by slot
    /// over the group's blocks at once, so that their exponentials
    /// ([`exp_lanes`](super::simd::exp_lanes)) are independent and overlap instead of waiting on
    /// each other. `scratch` needs [`single_scratch_len`](Self::single_scratch_len) values; `out`
    /// at least `n`. Allocates nothing.
    pub(crate) fn vector_into_single(
        &self,
        x: &[f64],
        basis: &BasisSet,
        n: usize,
        out: &mut [f64],
        scratch: &mut [f64],
    ) {
        vector_into_single(self, x, basis, n, (out, scratch));
    }

    /// [`vector_into_single`](Self::vector_into_single)'s kernel vector, bit for bit, from the
    /// distinct inputs of the basis ([`DistinctInputs`], built from the first `n` vectors of
    /// `basis`) and the half distances kept there from earlier calls: only the inputs of `x`
    /// that are new to it have their distances computed, one per distinct input of the basis.
    /// Where that would read more than twice the basis itself (most inputs of `x` new, few
    /// shared by basis vectors), it computes the kernel vector from `basis` instead, keeping
    /// nothing. (Over a basis of consecutive windows, a window of new inputs reads about as
    /// much as the direct form, and each step of a stream after it a `tau`-th of that.)
    /// `scratch` and `out` as there. Allocates nothing.
    ///
    /// Without `basis` (a model that gave up its basis, see
    /// [`DistinctInputs::shrink_to_rows`]) it always reads the table.
    pub(crate) fn vector_into_distinct(
        &self,
        x: &[f64],
        basis: Option<&BasisSet>,
        n: usize,
        inputs: &mut DistinctInputs,
        (out, scratch): (&mut [f64], &mut [f64]),
    ) {
        match basis {
            Some(basis) if !self.assign_window(x, n, inputs) => {
                return self.vector_into_single(x, basis, n, out, scratch);
            }
            Some(_) => {}
            None => {
                inputs.assign(x, |_| true);
            }
        }
        vector_into_distinct(self, inputs, n, out);
    }

    /// [`vector_into`](Self::vector_into)'s kernel vector, bit for bit, from the distinct inputs
    /// of the basis ([`DistinctInputs`], up to date with the first `n` vectors of `basis`) and
    /// the half distances kept there from earlier calls, as
    /// [`vector_into_distinct`](Self::vector_into_distinct) does for the single-precision one:
    /// each distance summed as [`eval`](Self::eval) sums it, the recursion's exponentials libm's.
    /// Where that would read more than twice the basis itself, it computes the kernel vector
    /// from `basis` instead and keeps the distances of the window's newest input only (one per
    /// row), so that a stream reads the table again within `tau` steps; returns whether it read
    /// the table. `out` needs at least `n` entries. Allocates nothing.
    pub(crate) fn vector_into_exact_distinct(
        &self,
        x: &[f64],
        basis: &BasisSet,
        n: usize,
        inputs: &mut DistinctInputs,
        out: &mut [f64],
    ) -> bool {
        if !self.assign_window(x, n, inputs) {
            self.vector_into(x, basis, n, out);
            inputs.keep_newest(x);
            exact_pending_distances(self, inputs);
            return false;
        }
        vector_into_exact_distinct(self, inputs, n, out);
        true
    }

    /// The half distance of one slot between the input `x` (`D` values) and row `row` of
    /// `table` (an input per row), summed as [`eval`](Self::eval) sums it: for
    /// [`DistinctInputs::update`]'s new rows.
    pub(crate) fn half_distance_to_row(&self, x: &[f64], table: &BasisSet, row: usize) -> f64 {
        let mut acc = 0.0;
        for (c, (xv, w)) in x.iter().zip(&self.half_inv_l2).enumerate() {
            let t = xv - table.get(row, c);
            acc += w * t * t;
        }
        acc
    }

    /// Assigns the inputs of window state `x` to the entries of `inputs` (built from `n` basis
    /// vectors) unless the distances left to compute would read more than twice the basis
    /// (`2 tau n` slot distances): then it changes nothing and returns `false`.
    fn assign_window(&self, x: &[f64], n: usize, inputs: &mut DistinctInputs) -> bool {
        debug_assert_eq!(x.len(), self.state_len());
        debug_assert_eq!(
            inputs.basis_vectors(),
            n,
            "distinct inputs of another basis"
        );
        let (rows, limit) = (inputs.rows(), 2 * self.tau * n);
        inputs.assign(x, |new| new * rows <= limit).is_some()
    }

    /// The one ARD weight `1 / (2 l^2)` when every input dimension shares it.
    fn shared_weight(&self) -> Option<f64> {
        let w = *self.half_inv_l2.first()?;
        self.half_inv_l2.iter().all(|v| *v == w).then_some(w)
    }
}
