//! The recursive ARD kernel of STORK-GP (paper eq. 14) and its derivatives (eq. 15-16).
//!
//! A window state holds `tau` slots of a `D`-dimensional input, newest first: slot `j` occupies
//! `x[j * D .. (j + 1) * D]`. The recursion runs from the oldest slot to the newest.

use super::basis::{BasisSet, LANES};
use super::distinct::{DistinctInputs, NO_RUN};
use super::params::StorkConfig;
use super::simd::{dispatch, exp_lanes, mul_add, prefetch};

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
    /// exponentials are [`exp_lanes`]'), far below the rounding to single precision that the
    /// prediction then applies.
    ///
    /// Groups of [`EXP_BLOCKS`] blocks in two passes each. The first reads the group's basis
    /// vectors once, in order, and writes every slot's distance into `scratch` (coordinates
    /// summed on four interleaved partial sums, with fused multiply-adds where the CPU has them;
    /// a shared length scale applied once per sum). The second runs the recursion slot by slot
    /// over the group's blocks at once, so that their exponentials ([`exp_lanes`]) are
    /// independent and overlap instead of waiting on each other. `scratch` needs
    /// [`single_scratch_len`](Self::single_scratch_len) values; `out` at least `n`. Allocates
    /// nothing.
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
    pub(crate) fn vector_into_distinct(
        &self,
        x: &[f64],
        basis: &BasisSet,
        n: usize,
        inputs: &mut DistinctInputs,
        (out, scratch): (&mut [f64], &mut [f64]),
    ) {
        if !self.assign_window(x, n, inputs) {
            return self.vector_into_single(x, basis, n, out, scratch);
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

dispatch! {
    fn vector_into_single(
        kernel: &RecursiveArdKernel,
        x: &[f64],
        basis: &BasisSet,
        n: usize,
        work: (&mut [f64], &mut [f64]),
    ) = vector_single_body::<false>;
    fma = vector_single_body::<true>;
}

/// Partial sums of a slot's distance in [`block_distance`]: coordinate `c` adds to sum
/// `c % PARTIALS`, so consecutive additions do not wait on each other.
const PARTIALS: usize = 4;

/// Blocks whose exponentials [`group_recursion`] computes in one call of [`exp_lanes`]: their
/// chains of dependent operations are independent, so the CPU overlaps them.
const EXP_BLOCKS: usize = 4;

/// The half distances of one slot between an input `x` and the [`LANES`] vectors of a block
/// (`coords[c][lane]`: coordinate `c`), coordinate `c` weighted by `weights[c]`: in
/// [`PARTIALS`] interleaved sums, with fused multiply-adds if `FMA`. `SHARED`: every dimension
/// has the weight `w`, applied to each slot's sum instead of to each coordinate.
#[inline(always)]
fn block_distance<const FMA: bool, const SHARED: bool>(
    coords: &[[f64; LANES]],
    x: &[f64],
    weights: &[f64],
    w: f64,
) -> [f64; LANES] {
    let add = |acc: &mut [f64; LANES], col: &[f64; LANES], xv: f64, wv: f64| {
        for (al, bv) in acc.iter_mut().zip(col) {
            let t = xv - bv;
            *al = mul_add::<FMA>(if SHARED { t } else { wv * t }, t, *al);
        }
    };
    let (cq, cr) = coords.as_chunks::<PARTIALS>();
    let (xq, xr) = x.as_chunks::<PARTIALS>();
    let (wq, wr) = weights.as_chunks::<PARTIALS>();
    let mut acc = [[0.0; LANES]; PARTIALS];
    for ((cols, xs), ws) in cq.iter().zip(xq).zip(wq) {
        for p in 0..PARTIALS {
            add(&mut acc[p], &cols[p], xs[p], ws[p]);
        }
    }
    for (p, ((col, xv), wv)) in cr.iter().zip(xr).zip(wr).enumerate() {
        add(&mut acc[p], col, *xv, *wv);
    }
    let mut out = [0.0; LANES];
    for (l, o) in out.iter_mut().enumerate() {
        let s = (acc[0][l] + acc[1][l]) + (acc[2][l] + acc[3][l]);
        *o = if SHARED { w * s } else { s };
    }
    out
}

/// The distances of [`RecursiveArdKernel::vector_into_single`]: `dist[(b tau + j) LANES + l]`
/// is the half distance of slot `j` between `x` and basis vector `(first + b) LANES + l`, for
/// as many blocks `b` as `dist` has room for ([`block_distance`]).
#[inline(always)]
fn slot_distances<const FMA: bool, const SHARED: bool>(
    kernel: &RecursiveArdKernel,
    x: &[f64],
    basis: &BasisSet,
    first: usize,
    dist: &mut [f64],
    w: f64,
) {
    let (d, tau) = (kernel.dim, kernel.tau);
    for (b, block_dist) in dist.chunks_exact_mut(tau * LANES).enumerate() {
        let block = basis.block(first + b);
        for (j, slot_dist) in block_dist.chunks_exact_mut(LANES).enumerate() {
            let (coords, _) = block[j * d * LANES..(j + 1) * d * LANES].as_chunks::<LANES>();
            let xj = &x[j * d..(j + 1) * d];
            slot_dist.copy_from_slice(&block_distance::<FMA, SHARED>(
                coords,
                xj,
                &kernel.half_inv_l2,
                w,
            ));
        }
    }
}

/// Basis vectors whose recursion [`group_recursion`] runs at once.
const GROUP: usize = EXP_BLOCKS * LANES;

/// The recursion (eq. 14) for up to [`GROUP`] basis vectors at once, from the oldest slot to
/// the newest, into `out` (`sf2 K` per basis vector): `slot(j, d)` writes slot `j`'s half
/// distance of each basis vector into `d`, whole blocks of [`LANES`] (lanes past `out`'s length
/// may be left at 0). The exponentials of a slot are independent and overlap instead of waiting
/// on each other. A last group of fewer blocks runs on as many lanes as it has blocks (each
/// lane's arithmetic is its own, so the results are the same).
#[inline(always)]
fn group_recursion<const FMA: bool>(
    kernel: &RecursiveArdKernel,
    out: &mut [f64],
    slot: impl FnMut(usize, &mut [f64]),
) {
    match out.len().div_ceil(LANES) {
        1 => lanes_recursion::<FMA, LANES>(kernel, out, slot),
        2 => lanes_recursion::<FMA, { 2 * LANES }>(kernel, out, slot),
        3 => lanes_recursion::<FMA, { 3 * LANES }>(kernel, out, slot),
        _ => lanes_recursion::<FMA, GROUP>(kernel, out, slot),
    }
}

/// [`group_recursion`] on `G` lanes, at least `out`'s length.
#[inline(always)]
fn lanes_recursion<const FMA: bool, const G: usize>(
    kernel: &RecursiveArdKernel,
    out: &mut [f64],
    mut slot: impl FnMut(usize, &mut [f64]),
) {
    debug_assert!(out.len() <= G);
    let mut k = [1.0; G];
    for j in (0..kernel.tau).rev() {
        let mut d = [0.0; G];
        slot(j, &mut d);
        for (kl, dl) in k.iter_mut().zip(&d) {
            *kl = mul_add::<FMA>(*kl - 1.0, kernel.inv_rho2, -dl);
        }
        exp_lanes::<G, FMA>(&mut k);
    }
    for (o, kl) in out.iter_mut().zip(k) {
        *o = kl * kernel.signal_variance;
    }
}

/// The body of [`RecursiveArdKernel::vector_into_single`]; `FMA`: fused multiply-adds.
#[inline(always)]
fn vector_single_body<const FMA: bool>(
    kernel: &RecursiveArdKernel,
    x: &[f64],
    basis: &BasisSet,
    n: usize,
    (out, scratch): (&mut [f64], &mut [f64]),
) {
    debug_assert_eq!(x.len(), kernel.state_len());
    debug_assert_eq!(basis.len(), kernel.state_len());
    debug_assert!(n <= basis.slots());
    let tau = kernel.tau;
    let shared = kernel.shared_weight();
    for (g, group_out) in out[..n].chunks_mut(GROUP).enumerate() {
        let dist = &mut scratch[..group_out.len().div_ceil(LANES) * tau * LANES];
        match shared {
            Some(w) => slot_distances::<FMA, true>(kernel, x, basis, g * EXP_BLOCKS, dist, w),
            None => slot_distances::<FMA, false>(kernel, x, basis, g * EXP_BLOCKS, dist, 1.0),
        }
        let dist = &*dist;
        group_recursion::<FMA>(kernel, group_out, |j, d| {
            for (lanes, block_dist) in d
                .chunks_exact_mut(LANES)
                .zip(dist.chunks_exact(tau * LANES))
            {
                lanes.copy_from_slice(&block_dist[j * LANES..(j + 1) * LANES]);
            }
        });
    }
}

dispatch! {
    fn vector_into_distinct(
        kernel: &RecursiveArdKernel,
        inputs: &mut DistinctInputs,
        n: usize,
        out: &mut [f64],
    ) = vector_distinct_body::<false>;
    fma = vector_distinct_body::<true>;
}

/// The body of [`RecursiveArdKernel::vector_into_distinct`] once the window's inputs are
/// assigned; `FMA`: fused multiply-adds.
#[inline(always)]
fn vector_distinct_body<const FMA: bool>(
    kernel: &RecursiveArdKernel,
    inputs: &mut DistinctInputs,
    n: usize,
    out: &mut [f64],
) {
    let shared = kernel.shared_weight();
    while let Some((table, rows, x, dist)) = inputs.next_pending() {
        let blocks = dist[..rows.div_ceil(LANES) * LANES].chunks_exact_mut(LANES);
        for (b, o) in blocks.enumerate() {
            let (coords, _) = table.block(b).as_chunks::<LANES>();
            let w = &kernel.half_inv_l2;
            o.copy_from_slice(&match shared {
                Some(s) => block_distance::<FMA, true>(coords, x, w, s),
                None => block_distance::<FMA, false>(coords, x, w, 1.0),
            });
        }
    }
    let inputs = &*inputs;
    for (g, group_out) in out[..n].chunks_mut(GROUP).enumerate() {
        group_recursion::<FMA>(kernel, group_out, |j, d| {
            let (dist, index, runs) = inputs.slot(j);
            let group = g * EXP_BLOCKS..n.div_ceil(LANES).min((g + 1) * EXP_BLOCKS);
            for (lanes, c) in d.chunks_exact_mut(LANES).zip(group) {
                if runs[c] != NO_RUN {
                    let r = runs[c] as usize;
                    lanes.copy_from_slice(&dist[r..r + LANES]);
                } else {
                    let rows = &index[c * LANES..n.min((c + 1) * LANES)];
                    for (dl, row) in lanes.iter_mut().zip(rows) {
                        *dl = dist[*row as usize];
                    }
                }
            }
        });
    }
}

dispatch! {
    fn vector_into_exact_distinct(
        kernel: &RecursiveArdKernel,
        inputs: &mut DistinctInputs,
        n: usize,
        out: &mut [f64],
    ) = vector_exact_distinct_body;
}

dispatch! {
    fn exact_pending_distances(kernel: &RecursiveArdKernel, inputs: &mut DistinctInputs) =
        exact_pending_body;
}

/// The body of [`RecursiveArdKernel::vector_into_exact_distinct`] once the window's inputs are
/// assigned: the distances of the new inputs to every row ([`exact_pending_body`]), then,
/// block by block, the recursion over the slots' kept distances, each lane as
/// [`vector_into_body`] computes it.
#[inline(always)]
fn vector_exact_distinct_body(
    kernel: &RecursiveArdKernel,
    inputs: &mut DistinctInputs,
    n: usize,
    out: &mut [f64],
) {
    exact_pending_body(kernel, inputs);
    let inputs = &*inputs;
    for (c, dst) in out[..n].chunks_mut(LANES).enumerate() {
        let mut k = [1.0; LANES];
        for j in (0..kernel.tau).rev() {
            let (dist, index, runs) = inputs.slot(j);
            let mut d = [0.0; LANES];
            if runs[c] != NO_RUN {
                let r = runs[c] as usize;
                d.copy_from_slice(&dist[r..r + LANES]);
            } else {
                for (dl, row) in d.iter_mut().zip(&index[c * LANES..n.min((c + 1) * LANES)]) {
                    *dl = dist[*row as usize];
                }
            }
            for (kl, dl) in k.iter_mut().zip(d) {
                *kl = kernel.recursion_step(dl, *kl);
            }
        }
        for (o, kl) in dst.iter_mut().zip(k) {
            *o = kl * kernel.signal_variance;
        }
    }
}

/// The distances of the inputs left pending ([`DistinctInputs::assign`],
/// [`DistinctInputs::keep_newest`]) to every row of the table, each summed as
/// [`vector_into_body`] sums a slot's.
#[inline(always)]
fn exact_pending_body(kernel: &RecursiveArdKernel, inputs: &mut DistinctInputs) {
    while let Some((table, rows, x, dist)) = inputs.next_pending() {
        let blocks = dist[..rows.div_ceil(LANES) * LANES].chunks_exact_mut(LANES);
        for (b, o) in blocks.enumerate() {
            let (coords, _) = table.block(b).as_chunks::<LANES>();
            let mut acc = [0.0; LANES];
            for ((col, xv), w) in coords.iter().zip(x).zip(&kernel.half_inv_l2) {
                for (a, bv) in acc.iter_mut().zip(col) {
                    let t = xv - bv;
                    *a += w * t * t;
                }
            }
            o.copy_from_slice(&acc);
        }
    }
}

dispatch! {
    fn vector_into(
        kernel: &RecursiveArdKernel,
        x: &[f64],
        basis: &BasisSet,
        n: usize,
        out: &mut [f64],
    ) = vector_into_body;
}

/// The body of [`RecursiveArdKernel::vector_into`].
#[inline(always)]
fn vector_into_body(
    kernel: &RecursiveArdKernel,
    x: &[f64],
    basis: &BasisSet,
    n: usize,
    out: &mut [f64],
) {
    let this = kernel;
    debug_assert_eq!(x.len(), this.state_len());
    debug_assert_eq!(basis.len(), this.state_len());
    debug_assert!(n <= basis.slots());
    let out = &mut out[..n];
    let d = this.dim;
    let blocks = n.div_ceil(LANES);
    for (b, dst) in out.chunks_mut(LANES).enumerate() {
        let block = basis.block(b);
        // The slots of a block are read from the oldest (at the end of the block) to the newest,
        // so the reads jump backwards within a block, which the hardware prefetchers follow
        // poorly: with the basis out of L2 (as after the passes over `S` and `Q` at a few
        // hundred basis vectors), the kernel vector waited on memory for about half its time.
        // Each coordinate of a block is one cache line (LANES values): fetching the same line of
        // the next block as each one is read keeps one block ahead.
        let next = (b + 1 < blocks).then(|| basis.block(b + 1));
        let mut k = [1.0; LANES];
        for j in (0..this.tau).rev() {
            let mut dist = [0.0; LANES];
            let slot = j * d * LANES..(j + 1) * d * LANES;
            let (coords, _) = block[slot.clone()].as_chunks::<LANES>();
            let ahead = next.map(|nb| &nb[slot]);
            for (c, ((col, xv), w)) in coords
                .iter()
                .zip(&x[j * d..(j + 1) * d])
                .zip(&this.half_inv_l2)
                .enumerate()
            {
                if let Some(nb) = ahead {
                    prefetch(&nb[c * LANES]);
                }
                for (acc, bv) in dist.iter_mut().zip(col) {
                    let t = xv - bv;
                    *acc += w * t * t;
                }
            }
            for (kl, dl) in k.iter_mut().zip(dist) {
                *kl = this.recursion_step(dl, *kl);
            }
        }
        for (o, kl) in dst.iter_mut().zip(k) {
            *o = kl * this.signal_variance;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gp::params::StorkParams;

    fn kernel(dim: usize, tau: usize, l: Vec<f64>, rho: f64, sf2: f64) -> RecursiveArdKernel {
        let p = StorkParams {
            input_dim: dim,
            output_dim: 1,
            tau,
            capacity: 4,
            length_scales: l,
            rho,
            signal_variance: sf2,
            noise_variance: 0.1,
            novelty_eps: 1e-4,
        };
        RecursiveArdKernel::new(&p.validate().unwrap())
    }

    /// Paper eq. 14 written out literally: two exponentials per slot, oldest slot first.
    fn direct(x: &[f64], z: &[f64], dim: usize, tau: usize, l: &[f64], rho: f64, sf2: f64) -> f64 {
        let mut k = 1.0;
        for j in (0..tau).rev() {
            let mut quad = 0.0;
            for i in 0..dim {
                quad += (x[j * dim + i] - z[j * dim + i]).powi(2) / l[i].powi(2);
            }
            k = (-0.5 * quad).exp() * ((k - 1.0) / rho.powi(2)).exp();
        }
        sf2 * k
    }

    fn states(dim: usize, tau: usize) -> (Vec<f64>, Vec<f64>) {
        let x = (0..dim * tau).map(|i| (i as f64 * 0.37).sin()).collect();
        let z = (0..dim * tau)
            .map(|i| (i as f64 * 0.91 + 0.3).cos())
            .collect();
        (x, z)
    }

    #[test]
    fn matches_direct_formula() {
        let l = vec![0.7, 1.3, 2.1];
        let k = kernel(3, 4, l.clone(), 0.9, 1.7);
        let (x, z) = states(3, 4);
        let want = direct(&x, &z, 3, 4, &l, 0.9, 1.7);
        assert!((k.eval(&x, &z) - want).abs() <= 1e-14 * want);
        assert_eq!(k.eval(&x, &x), 1.7);
        assert_eq!(k.self_value(), 1.7);
    }

    #[test]
    fn tau_one_is_the_squared_exponential() {
        let k = kernel(2, 1, vec![0.5], 0.3, 2.0);
        let (x, z) = ([0.1, -0.4], [0.6, 0.2]);
        let want = 2.0 * (-0.5 * ((0.5f64 / 0.5).powi(2) + (0.6f64 / 0.5).powi(2))).exp();
        assert!((k.eval(&x, &z) - want).abs() < 1e-15);
    }

    #[test]
    fn vector_matches_pairwise() {
        let k = kernel(2, 3, vec![0.8, 1.5], 0.95, 1.2);
        let mut basis = BasisSet::new(20, 6);
        let rows: Vec<Vec<f64>> = (0..19)
            .map(|r| (0..6).map(|c| ((r * 6 + c) as f64 * 0.77).sin()).collect())
            .collect();
        for (r, b) in rows.iter().enumerate() {
            basis.set(r, b);
        }
        let (x, _) = states(2, 3);
        for n in [0, 5, 8, 19] {
            let mut out = vec![f64::NAN; 20];
            k.vector_into(&x, &basis, n, &mut out);
            for (r, b) in rows.iter().enumerate().take(n) {
                assert_eq!(out[r].to_bits(), k.eval(&x, b).to_bits());
            }
            assert!(out[n..].iter().all(|v| v.is_nan()));
        }
    }

    #[test]
    fn single_precision_vector_is_close_to_the_exact_one() {
        let (d, tau, rows) = (3, 4, 70);
        let mut basis = BasisSet::new(rows + 1, d * tau);
        let vectors: Vec<Vec<f64>> = (0..rows)
            .map(|r| {
                (0..d * tau)
                    .map(|c| ((r * 12 + c) as f64 * 0.77).sin())
                    .collect()
            })
            .collect();
        for (r, b) in vectors.iter().enumerate() {
            basis.set(r, b);
        }
        for l in [vec![0.8, 1.5, 0.3], vec![0.6]] {
            let k = kernel(d, tau, l, 0.95, 1.2);
            let (x, _) = states(d, tau);
            let mut work = vec![f64::NAN; k.single_scratch_len()];
            for n in [0, 1, 8, 9, 31, 32, 33, 70] {
                let (mut exact, mut single) = (vec![f64::NAN; rows + 1], vec![f64::NAN; rows + 1]);
                k.vector_into(&x, &basis, n, &mut exact);
                k.vector_into_single(&x, &basis, n, &mut single, &mut work);
                for (e, s) in exact[..n].iter().zip(&single) {
                    assert!((e - s).abs() <= 1e-9 * e, "n {n}: {s} vs {e}");
                }
                assert!(single[n..].iter().all(|v| v.is_nan()));
            }
        }
    }

    /// Window states of `tau` inputs of `d` values over a stream (newest first, zeros before
    /// the stream's start), one per step.
    fn stream_windows(d: usize, tau: usize, steps: usize, seed: f64) -> Vec<Vec<f64>> {
        let input = |t: usize| -> Vec<f64> {
            (0..d)
                .map(|c| ((t * d + c) as f64 * 0.61 + seed).sin())
                .collect()
        };
        (0..steps)
            .map(|s| {
                (0..tau)
                    .flat_map(|j| match s.checked_sub(j) {
                        Some(t) => input(t),
                        None => vec![0.0; d],
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn distinct_vector_is_bit_identical_to_the_single_one() {
        let (d, tau, rows) = (3, 4, 70);
        // Consecutive windows of two streams (inputs shared), then unrelated states.
        let mut vectors = stream_windows(d, tau, 30, 0.0);
        vectors.extend(stream_windows(d, tau, 25, 2.0));
        vectors.extend((0..rows - 55).map(|r| {
            (0..d * tau)
                .map(|c| ((r * 12 + c) as f64 * 0.77).cos())
                .collect()
        }));
        let mut basis = BasisSet::new(rows + 1, d * tau);
        for (r, b) in vectors.iter().enumerate() {
            basis.set(r, b);
        }
        // Only unrelated states: the distinct inputs are all of them.
        let mut unrelated = BasisSet::new(rows + 1, d * tau);
        for r in 0..rows {
            let v: Vec<f64> = (0..d * tau)
                .map(|c| ((r * 12 + c) as f64 * 0.43).cos())
                .collect();
            unrelated.set(r, &v);
        }
        // The windows the prediction sees: a stream over basis inputs, a new stream, a jump
        // back, the same state twice.
        let mut queries = stream_windows(d, tau, 12, 0.0);
        queries.extend(stream_windows(d, tau, 9, 5.0));
        queries.push(vectors[40].clone());
        queries.push(vectors[40].clone());
        queries.push(vectors[60].clone());
        for l in [vec![0.8, 1.5, 0.3], vec![0.6]] {
            let k = kernel(d, tau, l, 0.95, 1.2);
            let mut work = vec![f64::NAN; k.single_scratch_len()];
            for (n, basis) in [0, 1, 8, 31, 33, 55, 70]
                .into_iter()
                .map(|n| (n, &basis))
                .chain([(9, &unrelated), (70, &unrelated)])
            {
                let mut inputs = DistinctInputs::new(rows + 1, d, tau);
                inputs.rebuild(basis, n);
                // Each stream's inputs once, the zero input once, the unrelated states' all.
                let distinct = match n {
                    _ if std::ptr::eq(basis, &unrelated) => n * tau,
                    0 => 0,
                    1..=55 => n + 1,
                    _ => 56 + (n - 55) * tau,
                };
                assert_eq!(inputs.rows(), distinct, "n {n}");
                for x in &queries {
                    let (mut single, mut distinct) =
                        (vec![f64::NAN; rows + 1], vec![f64::NAN; rows + 1]);
                    k.vector_into_single(x, basis, n, &mut single, &mut work);
                    // A last group of fewer blocks gives each basis vector the bits of a whole
                    // group.
                    let mut whole = vec![f64::NAN; rows + 1];
                    k.vector_into_single(x, basis, rows, &mut whole, &mut work);
                    for (s, w) in single[..n].iter().zip(&whole) {
                        assert_eq!(s.to_bits(), w.to_bits(), "n {n}");
                    }
                    k.vector_into_distinct(x, basis, n, &mut inputs, (&mut distinct, &mut work));
                    for (s, t) in single[..n].iter().zip(&distinct) {
                        assert_eq!(s.to_bits(), t.to_bits(), "n {n}");
                    }
                    assert!(distinct[n..].iter().all(|v| v.is_nan()));
                }
            }
        }
    }

    #[test]
    fn exact_distinct_vector_is_bit_identical_through_basis_changes() {
        use crate::gp::distinct::BasisChanges;
        let (d, tau, capacity) = (3, 4, 21);
        let k = kernel(d, tau, vec![0.8, 1.5, 0.3], 0.95, 1.2);
        let distance =
            |key: &[f64], table: &BasisSet, row: usize| k.half_distance_to_row(key, table, row);
        let (mut basis, decoy) = (
            BasisSet::new(capacity + 1, d * tau),
            BasisSet::new(capacity + 1, d * tau),
        );
        let mut inputs = DistinctInputs::new(capacity + 1, d, tau);
        let mut changes = BasisChanges::all();
        let (mut n, mut lcg) = (0, 7u64);
        let mut next = |m: usize| {
            lcg = lcg
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (lcg >> 33) as usize % m
        };
        // A stream of 600 steps, jumping to unrelated states now and then, as the one-step
        // protocol sees it: predict, then train (a new basis vector while below capacity, past
        // it one more and a deletion that moves it into the deleted slot, or no change). Where
        // the table holds more than twice as many rows as there are basis vectors, a window
        // whose inputs are all new has its kernel vector computed from the basis.
        let stream = stream_windows(d, tau, 600, 0.3);
        let (mut jumps, mut cleared, mut used_table) = (0, 0, 0);
        let (mut run, mut longest, mut overflowed) = (0, 0, 0);
        for (s, window) in stream.iter().enumerate() {
            let jump = s % 97 == 50;
            let x: Vec<f64> = if jump {
                jumps += 1;
                (0..d * tau).map(|c| ((s * 31 + c) as f64).cos()).collect()
            } else {
                window.clone()
            };
            inputs.update(&basis, n, &mut changes, distance);
            let (mut want, mut got) = (vec![f64::NAN; capacity + 1], vec![f64::NAN; capacity + 1]);
            k.vector_into(&x, &basis, n, &mut want);
            // With at most twice as many rows as basis vectors, the kernel vector must come
            // from the table: the decoy basis (zeros) is only read by the fallback.
            let must = n > 0 && inputs.rows() <= 2 * n;
            let fallback = if must { &decoy } else { &basis };
            let from_table = k.vector_into_exact_distinct(&x, fallback, n, &mut inputs, &mut got);
            assert!(from_table || !must, "step {s}");
            used_table += usize::from(from_table);
            // A stream at capacity reads the table again within `tau` steps of falling back
            // (twice that if the table is rebuilt meanwhile).
            run = if from_table || jump || n < capacity {
                0
            } else {
                run + 1
            };
            longest = longest.max(run);
            for (w, g) in want[..n].iter().zip(&got) {
                assert_eq!(w.to_bits(), g.to_bits(), "step {s}, {n} basis vectors");
            }
            assert!(got[n..].iter().all(|v| v.is_nan()));
            match next(5) {
                _ if s % 211 == 100 => {
                    n = 0;
                    changes.mark_all();
                    cleared += 1;
                }
                // More writes than the changes list counts: the table is rebuilt.
                _ if s % 89 == 60 && n > 6 => {
                    for b in 0..6 {
                        basis.set(b, &stream[(s + 7 * b) % stream.len()]);
                        changes.mark(b);
                    }
                    overflowed += 1;
                }
                0 => {}
                _ if n < capacity => {
                    basis.set(n, &x);
                    changes.mark(n);
                    n += 1;
                }
                _ => {
                    basis.set(n, &x);
                    changes.mark(n);
                    // Random deletions scatter the basis over the stream; deleting the oldest
                    // keeps it consecutive windows (few rows, each block a run).
                    let i = if s < 300 { next(n + 1) } else { (s - 300) % n };
                    if i != n {
                        basis.copy_slot(n, i);
                        changes.mark(i);
                    }
                }
            }
        }
        // Both the table and the fallback ran.
        assert!(
            jumps >= 5 && cleared >= 2 && overflowed >= 4,
            "{jumps} jumps, {cleared} clears, {overflowed} overflows"
        );
        assert!(
            (300..590).contains(&used_table),
            "{used_table} from the table"
        );
    }

    #[test]
    fn derivatives_match_central_differences() {
        let l = vec![0.7, 1.3];
        let (rho, sf2) = (0.9, 1.4);
        let (x, z) = states(2, 4);
        let k = kernel(2, 4, l.clone(), rho, sf2);
        let mut dl = vec![0.0; 2];
        let (val, drho, dsf2) = k.eval_with_gradients(&x, &z, &mut dl);
        assert!((val - k.eval(&x, &z)).abs() < 1e-15);
        let h = 1e-6;
        for i in 0..2 {
            let (mut up, mut down) = (l.clone(), l.clone());
            up[i] += h;
            down[i] -= h;
            let fd = (kernel(2, 4, up, rho, sf2).eval(&x, &z)
                - kernel(2, 4, down, rho, sf2).eval(&x, &z))
                / (2.0 * h);
            assert!(
                (dl[i] - fd).abs() < 1e-7 * fd.abs().max(1e-3),
                "dl{i} {} vs {fd}",
                dl[i]
            );
        }
        let fd = (kernel(2, 4, l.clone(), rho + h, sf2).eval(&x, &z)
            - kernel(2, 4, l.clone(), rho - h, sf2).eval(&x, &z))
            / (2.0 * h);
        assert!(
            (drho - fd).abs() < 1e-7 * fd.abs().max(1e-3),
            "drho {drho} vs {fd}"
        );
        let fd = (kernel(2, 4, l.clone(), rho, sf2 + h).eval(&x, &z)
            - kernel(2, 4, l, rho, sf2 - h).eval(&x, &z))
            / (2.0 * h);
        assert!((dsf2 - fd).abs() < 1e-7);
    }
}
