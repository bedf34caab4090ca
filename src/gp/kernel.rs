//! The recursive ARD kernel of STORK-GP (paper eq. 14) and its derivatives (eq. 15-16).
//!
//! A window state holds `tau` slots of a `D`-dimensional input, newest first: slot `j` occupies
//! `x[j * D .. (j + 1) * D]`. The recursion runs from the oldest slot to the newest.

use super::basis::{BasisSet, LANES};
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
    /// than this one's: within a few units in the last place of double precision of
    /// [`vector_into`](Self::vector_into), but not bit-identical to it.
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

/// Partial sums of a slot's distance in [`vector_single_body`]: coordinate `c` adds to sum
/// `c % PARTIALS`, so consecutive additions do not wait on each other.
const PARTIALS: usize = 4;

/// Blocks whose exponentials [`vector_single_body`] computes in one call of [`exp_lanes`]:
/// their chains of dependent operations are independent, so the CPU overlaps them.
const EXP_BLOCKS: usize = 4;

/// The distances of [`RecursiveArdKernel::vector_into_single`]: `dist[(b tau + j) LANES + l]`
/// is the half distance of slot `j` between `x` and basis vector `(first + b) LANES + l`, for
/// as many blocks `b` as `dist` has room for. `SHARED`: every dimension has the weight `w`,
/// applied to each slot's sum instead of to each coordinate.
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
    let add = |acc: &mut [f64; LANES], col: &[f64; LANES], xv: f64, wv: f64| {
        for (al, bv) in acc.iter_mut().zip(col) {
            let t = xv - bv;
            *al = mul_add::<FMA>(if SHARED { t } else { wv * t }, t, *al);
        }
    };
    for (b, block_dist) in dist.chunks_exact_mut(tau * LANES).enumerate() {
        let block = basis.block(first + b);
        for (j, slot_dist) in block_dist.chunks_exact_mut(LANES).enumerate() {
            let (coords, _) = block[j * d * LANES..(j + 1) * d * LANES].as_chunks::<LANES>();
            let (cq, cr) = coords.as_chunks::<PARTIALS>();
            let (xq, xr) = x[j * d..(j + 1) * d].as_chunks::<PARTIALS>();
            let (wq, wr) = kernel.half_inv_l2.as_chunks::<PARTIALS>();
            let mut acc = [[0.0; LANES]; PARTIALS];
            for ((cols, xs), ws) in cq.iter().zip(xq).zip(wq) {
                for p in 0..PARTIALS {
                    add(&mut acc[p], &cols[p], xs[p], ws[p]);
                }
            }
            for (p, ((col, xv), wv)) in cr.iter().zip(xr).zip(wr).enumerate() {
                add(&mut acc[p], col, *xv, *wv);
            }
            for (l, o) in slot_dist.iter_mut().enumerate() {
                let s = (acc[0][l] + acc[1][l]) + (acc[2][l] + acc[3][l]);
                *o = if SHARED { w * s } else { s };
            }
        }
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
    for (g, group_out) in out[..n].chunks_mut(EXP_BLOCKS * LANES).enumerate() {
        let dist = &mut scratch[..group_out.len().div_ceil(LANES) * tau * LANES];
        match shared {
            Some(w) => slot_distances::<FMA, true>(kernel, x, basis, g * EXP_BLOCKS, dist, w),
            None => slot_distances::<FMA, false>(kernel, x, basis, g * EXP_BLOCKS, dist, 1.0),
        }
        // Lanes past the group's blocks see a distance of 0 and stay at 1, unused.
        let mut k = [1.0; EXP_BLOCKS * LANES];
        for j in (0..tau).rev() {
            let mut arg = [0.0; EXP_BLOCKS * LANES];
            let lanes = arg.chunks_exact_mut(LANES).zip(k.chunks_exact(LANES));
            for ((a, kb), block_dist) in lanes.zip(dist.chunks_exact(tau * LANES)) {
                let slot_dist = &block_dist[j * LANES..(j + 1) * LANES];
                for ((a, kl), dl) in a.iter_mut().zip(kb).zip(slot_dist) {
                    *a = mul_add::<FMA>(kl - 1.0, kernel.inv_rho2, -dl);
                }
            }
            exp_lanes::<{ EXP_BLOCKS * LANES }, FMA>(&mut arg);
            k = arg;
        }
        for (o, kl) in group_out.iter_mut().zip(k) {
            *o = kl * kernel.signal_variance;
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
                    assert!((e - s).abs() <= 1e-14 * e, "n {n}: {s} vs {e}");
                }
                assert!(single[n..].iter().all(|v| v.is_nan()));
            }
        }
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
