//! The kernel vectors' bodies: the [`LANES`] basis vectors of a block (and, for the
//! single-precision vector, [`EXP_BLOCKS`] blocks at once) carried together through the
//! recursion, their distances summed lane by lane, each body compiled for the CPU it runs on
//! ([`dispatch`]).

use super::RecursiveArdKernel;
use crate::gp::basis::{BasisSet, LANES};
use crate::gp::distinct::{DistinctInputs, NO_RUN};
use crate::gp::simd::{dispatch, exp_lanes, mul_add, prefetch};

dispatch! {
    /// [`RecursiveArdKernel::vector_into_single`]: [`vector_single_body`], with fused
    /// multiply-adds where the CPU has them.
    pub(super) fn vector_into_single(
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
pub(super) const EXP_BLOCKS: usize = 4;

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
    /// [`RecursiveArdKernel::vector_into_distinct`] once the window's inputs are assigned:
    /// [`vector_distinct_body`], with fused multiply-adds where the CPU has them.
    pub(super) fn vector_into_distinct(
        kernel: &RecursiveArdKernel,
        inputs: &mut DistinctInputs,
        n: usize,
        out: &mut [f64],
    ) = vector_distinct_body::<false>;
    fma = vector_distinct_body::<true>;
}

/// Blocks of the table read ahead of the one whose distances are computed.
const TABLE_AHEAD: usize = 4;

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
        let count = rows.div_ceil(LANES);
        for (b, o) in blocks.enumerate() {
            if b + TABLE_AHEAD < count {
                crate::gp::simd::prefetch_all(table.block(b + TABLE_AHEAD));
            }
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
    /// [`RecursiveArdKernel::vector_into_exact_distinct`] once the window's inputs are assigned:
    /// [`vector_exact_distinct_body`].
    pub(super) fn vector_into_exact_distinct(
        kernel: &RecursiveArdKernel,
        inputs: &mut DistinctInputs,
        n: usize,
        out: &mut [f64],
    ) = vector_exact_distinct_body;
}

dispatch! {
    /// The distances of the pending inputs to every row: [`exact_pending_body`].
    pub(super) fn exact_pending_distances(
        kernel: &RecursiveArdKernel,
        inputs: &mut DistinctInputs,
    ) = exact_pending_body;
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
        let count = rows.div_ceil(LANES);
        for (b, o) in blocks.enumerate() {
            if b + TABLE_AHEAD < count {
                crate::gp::simd::prefetch_all(table.block(b + TABLE_AHEAD));
            }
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
    /// [`RecursiveArdKernel::vector_into`]: [`vector_into_body`].
    pub(super) fn vector_into(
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
