//! Symmetric matrices stored as one packed triangle.
//!
//! Column `j` of the upper triangle (rows `0..=j`) is stored at `j (j + 1) / 2`, so the active
//! `n x n` block of a matrix is the first `n (n + 1) / 2` values and growing it by one index
//! appends one column. Half the bytes of a full matrix: at 500 basis vectors `S` and `Q` take
//! 1 MB each instead of 2, and every pass over them streams memory sequentially.
//!
//! The loops over a column work in chunks of [`CHUNK`] with that many independent accumulators,
//! so they vectorise on any x86-64 and the order of every sum is fixed by the code alone.
//!
//! This module holds the storage, the portable bodies of the passes over it and the choice of
//! build at run time; [`x86`] holds the hand-written AVX2 and FMA kernels the prediction runs
//! where the CPU has them.

use super::simd::{dispatch, prefetch};
use nalgebra::DMatrix;
#[cfg(target_arch = "x86_64")]
use x86::{avx2, fma, round_single};

#[cfg(test)]
mod tests;
#[cfg(target_arch = "x86_64")]
mod x86;

/// Width of the unrolled inner loops (independent accumulators of a sum); one cache line.
const CHUNK: usize = 8;

/// How far (in bytes) [`quad_form`] prefetches ahead of its reads. A model out of L2 (a
/// classifier's experts are: 10 of them read 18 MB per observation at 500 basis vectors) is
/// streamed from L3 or memory, where the hardware prefetchers alone fall short; the training
/// passes (which also write) measure slower with the hint, so they go without. Figures:
/// docs/benchmarks.md, "Design choices measured".
const PREFETCH_AHEAD_BYTES: usize = 4096;

/// Bytes of a cache line.
const LINE_BYTES: usize = 64;

/// A symmetric matrix of up to `dim x dim`, upper triangle packed by columns; entries in double
/// precision, or in single precision for the prediction's copy (`SymPacked<f32>`).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SymPacked<T = f64> {
    dim: usize,
    data: Vec<T>,
}

/// Offset of column `j`.
#[inline(always)]
fn start(j: usize) -> usize {
    j * (j + 1) / 2
}

impl<T: Copy + Default> SymPacked<T> {
    /// A zero matrix of up to `dim x dim`; the only allocation.
    pub fn new(dim: usize) -> Self {
        Self {
            dim,
            data: vec![T::default(); start(dim)],
        }
    }

    /// Whether it holds no entries (a `0 x 0` matrix, what a released training state leaves).
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The entries of the active `n x n` block.
    pub fn active(&self, n: usize) -> &[T] {
        &self.data[..start(n)]
    }

    /// The entries of the active `n x n` block, writable.
    pub fn active_mut(&mut self, n: usize) -> &mut [T] {
        &mut self.data[..start(n)]
    }

    /// Bytes its entries take.
    pub fn bytes(&self) -> usize {
        self.data.len() * std::mem::size_of::<T>()
    }

    /// Column `j` of the upper triangle: `M_ij` for `i` in `0..=j`.
    #[inline(always)]
    pub fn col(&self, j: usize) -> &[T] {
        &self.data[start(j)..start(j + 1)]
    }

    /// Prefetches (see [`prefetch`]) the lines [`PREFETCH_AHEAD_BYTES`] past column `j`, one
    /// per line of the column: called before reading each column of a pass in order, it keeps
    /// the stream that far ahead of the reads.
    #[inline(always)]
    pub(super) fn prefetch_ahead(&self, j: usize) {
        let size = std::mem::size_of::<T>();
        let (ahead, per_line) = (PREFETCH_AHEAD_BYTES / size, LINE_BYTES / size);
        let lines = self.data.get(start(j) + ahead..start(j + 1) + ahead);
        for v in lines.unwrap_or_default().iter().step_by(per_line) {
            prefetch(v);
        }
    }

    /// Prefetches the first [`PREFETCH_AHEAD_BYTES`] of the matrix, the part that
    /// [`prefetch_ahead`](Self::prefetch_ahead) does not reach in a pass from column 0.
    #[inline(always)]
    pub fn prefetch_start(&self) {
        let ahead = PREFETCH_AHEAD_BYTES / std::mem::size_of::<T>();
        crate::gp::simd::prefetch_all(&self.data[..ahead.min(self.data.len())]);
    }

    /// Column `j` of the upper triangle, writable.
    #[inline(always)]
    pub fn col_mut(&mut self, j: usize) -> &mut [T] {
        &mut self.data[start(j)..start(j + 1)]
    }
}

impl SymPacked<f32> {
    /// `self = a - b` over the active `n x n` block, each entry computed in double precision
    /// (as [`SymPacked::set_difference`] does) and then rounded to single.
    pub fn set_rounded_difference(&mut self, a: &SymPacked, b: &SymPacked, n: usize) {
        let len = start(n);
        for (c, (x, y)) in self.data[..len]
            .iter_mut()
            .zip(a.data[..len].iter().zip(&b.data[..len]))
        {
            *c = (x - y) as f32;
        }
    }
}

impl SymPacked {
    /// `M_ij` (either order).
    #[inline(always)]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (a, b) = if i <= j { (i, j) } else { (j, i) };
        debug_assert!(b < self.dim);
        self.data[start(b) + a]
    }

    /// Sets `M_ij = M_ji = v`.
    #[inline(always)]
    pub fn set(&mut self, i: usize, j: usize, v: f64) {
        let (a, b) = if i <= j { (i, j) } else { (j, i) };
        debug_assert!(b < self.dim);
        self.data[start(b) + a] = v;
    }

    /// `|v|^T |M| |v|` over the active `n x n` block (for rounding-error bounds).
    pub fn abs_quad_form(&self, n: usize, v: &[f64]) -> f64 {
        let (mut diag, mut off) = (0.0, 0.0);
        for (j, vj) in v[..n].iter().enumerate() {
            let col = self.col(j);
            diag += (col[j] * vj * vj).abs();
            off += vj.abs() * reduce(&col[..j], &v[..j], f64::abs);
        }
        diag + 2.0 * off
    }

    /// `M_ij += (u_i * u_j) / div` over the active `n x n` block (as a product by `1 / div`),
    /// and with `diff = (b, d)` also `d = self - b` over the block, each column as soon as it
    /// is updated (while it is in cache).
    pub fn rank_one_with(
        &mut self,
        n: usize,
        div: f64,
        u: &[f64],
        mut diff: Option<(&SymPacked, &mut SymPacked)>,
    ) {
        let coef = 1.0 / div;
        for (j, uj) in u[..n].iter().enumerate() {
            for (mij, ui) in self.col_mut(j).iter_mut().zip(u) {
                *mij += coef * (ui * uj);
            }
            if let Some((b, d)) = diff.as_mut() {
                difference_col(d, self, b, j);
            }
        }
    }

    /// Moves index `from` into index `to` (its row and column) within the active `n x n` block;
    /// index `from` is left stale.
    pub fn move_index(&mut self, n: usize, from: usize, to: usize) {
        let diag = self.get(from, from);
        for a in 0..n {
            if a != to && a != from {
                let v = self.get(a, from);
                self.set(a, to, v);
            }
        }
        self.set(to, to, diag);
    }

    /// `self = a - b` over the active `n x n` block (entry by entry: the same values as
    /// [`difference_col`] gives column by column).
    pub fn set_difference(&mut self, a: &SymPacked, b: &SymPacked, n: usize) {
        let len = start(n);
        for (c, (x, y)) in self.data[..len]
            .iter_mut()
            .zip(a.data[..len].iter().zip(&b.data[..len]))
        {
            *c = x - y;
        }
    }

    /// The active `n x n` block as a dense matrix.
    pub fn to_dense(&self, n: usize) -> DMatrix<f64> {
        DMatrix::from_fn(n, n, |i, j| self.get(i, j))
    }
}

/// `v^T M v` over the active `n x n` block: the diagonal plus twice the strict triangle, in
/// one pass over the triangle; for a single-precision matrix, each entry widened to double and
/// every product and sum in double precision, in the same order.
///
/// With AVX2, the column dot products run on four-wide registers, four columns at a time (see
/// [`avx2`]); the compiler keeps them two-wide otherwise. Each lane does the same operations in
/// the same order, so the result is bit-identical either way.
pub(crate) fn quad_form<T: Widen>(m: &SymPacked<T>, n: usize, v: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if super::cpu::avx2() {
        // SAFETY: `avx2::quad_form` only requires the CPU to support AVX2, checked just above.
        return unsafe { avx2::quad_form(m, n, v) };
    }
    quad_form_body(m, n, v, dot)
}

#[inline(always)]
fn quad_form_body<T: Widen>(
    m: &SymPacked<T>,
    n: usize,
    v: &[f64],
    dot: impl Fn(&[T], &[f64]) -> f64,
) -> f64 {
    let (mut diag, mut off) = (0.0, 0.0);
    for (j, vj) in v[..n].iter().enumerate() {
        m.prefetch_ahead(j);
        let c = m.col(j);
        diag += c[j].into() * vj * vj;
        off += vj * dot(&c[..j], &v[..j]);
    }
    diag + 2.0 * off
}

/// `v^T M v` for the single-precision prediction's copy: with AVX2 and FMA, the products of a
/// column's entries and `v` rounded to single precision (`v32`, written here) are formed and
/// summed up to four at a time in single precision, with fused multiply-adds, and those sums are
/// accumulated in double precision; [`quad_form`] (every product and sum in double) otherwise.
/// The error bound of both is in docs/numerics.md. `v32` needs `n` entries.
///
/// Widening every entry to double (as [`quad_form`] does) costs more than the rest of the
/// quadratic form on CPUs whose conversion is slow; this widens one value in four.
pub(crate) fn quad_form_single(m: &SymPacked<f32>, n: usize, v: &[f64], v32: &mut [f32]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if super::cpu::avx2_fma() {
        round_single(&v[..n], &mut v32[..n]);
        // SAFETY: `fma::quad_form` only requires AVX2 and FMA, checked just above.
        return unsafe { fma::quad_form(m, n, v, &v32[..n]) };
    }
    let _ = v32;
    quad_form(m, n, v)
}

/// `mean_p = sum_i alpha_pi v_i` for the single-precision prediction's copy of `alpha` (row `p`
/// at `p * stride`, `n` values each; one mean per row): on CPUs with AVX2 and FMA grouped as
/// [`quad_form_single`] groups a column (the products of `alpha` and `v` rounded to single
/// precision, `v32`, written here, summed up to four per lane in single precision, those sums in
/// double), each entry widened to double and every product and sum in double otherwise.
pub(crate) fn latent_mean_single(
    alpha: &[f32],
    stride: usize,
    v: &[f64],
    v32: &mut [f32],
    mean: &mut [f64],
) {
    let n = v.len();
    #[cfg(target_arch = "x86_64")]
    if super::cpu::avx2_fma() {
        round_single(v, &mut v32[..n]);
        // SAFETY: `fma::means` only requires AVX2 and FMA, checked just above.
        return unsafe { fma::means(alpha, stride, v, &v32[..n], mean) };
    }
    let _ = (v32, n);
    latent_mean_body(alpha, stride, v, mean);
}

dispatch! {
    /// `mean_p = sum_i alpha_pi v_i` in double precision (row `p` of `alpha` at `p * stride`, `n`
    /// values each; one mean per row), each a [`dot`]: the same bits whichever build runs.
    pub(crate) fn latent_mean(alpha: &[f64], stride: usize, v: &[f64], mean: &mut [f64]) =
        latent_mean_body;
}

/// The body of [`latent_mean`], and [`latent_mean_single`] where the CPU lacks AVX2 or FMA:
/// each entry widened to double if it is single.
#[inline(always)]
fn latent_mean_body<T: Copy + Into<f64>>(alpha: &[T], stride: usize, v: &[f64], mean: &mut [f64]) {
    let n = v.len();
    for (p, m) in mean.iter_mut().enumerate() {
        *m = dot(&alpha[p * stride..p * stride + n], v);
    }
}

/// A matrix entry type the prediction reads: double, or single widened to double.
pub(crate) trait Widen: Copy + Default + Into<f64> {
    /// Four consecutive values from `p`, as doubles.
    ///
    /// # Safety
    /// `p` must be valid for reading four values, and the CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    unsafe fn load4(p: *const Self) -> std::arch::x86_64::__m256d;
}

impl Widen for f64 {
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn load4(p: *const f64) -> std::arch::x86_64::__m256d {
        // SAFETY: the caller's contract.
        unsafe { std::arch::x86_64::_mm256_loadu_pd(p) }
    }
}

impl Widen for f32 {
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn load4(p: *const f32) -> std::arch::x86_64::__m256d {
        use std::arch::x86_64::{_mm256_cvtps_pd, _mm_loadu_ps};
        // SAFETY: the caller's contract.
        unsafe { _mm256_cvtps_pd(_mm_loadu_ps(p)) }
    }
}

dispatch! {
    /// `out_a = sum_b M_ab v_b` for two symmetric matrices at once, over the active `n x n`
    /// block, in one pass over each: column `j` adds `M_jj v_j` and its dot product with `v` to
    /// `out_j`, and `M_aj v_j` to every `out_a` above it.
    pub(crate) fn mul_vec_pair(
        first: (&SymPacked, &mut [f64]),
        second: (&SymPacked, &mut [f64]),
        n: usize,
        v: &[f64],
    ) = mul_vec_pair_body;
}

#[inline(always)]
fn mul_vec_pair_body(
    (m1, out1): (&SymPacked, &mut [f64]),
    (m2, out2): (&SymPacked, &mut [f64]),
    n: usize,
    v: &[f64],
) {
    let (out1, out2, v) = (&mut out1[..n], &mut out2[..n], &v[..n]);
    out1.fill(0.0);
    out2.fill(0.0);
    for (j, &vj) in v.iter().enumerate() {
        let (c1, c2) = (m1.col(j), m2.col(j));
        let d1 = axpy_dot(&mut out1[..j], &c1[..j], vj, &v[..j]);
        out1[j] += d1 + c1[j] * vj;
        let d2 = axpy_dot(&mut out2[..j], &c2[..j], vj, &v[..j]);
        out2[j] += d2 + c2[j] * vj;
    }
}

/// The coefficients of a full update followed by a deletion (see `SparseOnlineGp::full_update`):
/// `S_aj <- (S_aj + r v_a v_j - r (v_a e_j + e_a v_j) + c e_a e_j) + cs col_a col_j` and
/// `Q_aj <- (Q_aj + g e_a e_j) + cq qcol_a qcol_j`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct UpdateCoefs {
    pub r: f64,
    pub c: f64,
    pub g: f64,
    pub cs: f64,
    pub cq: f64,
}

/// Column `j` of `d = a - b`.
#[inline(always)]
pub(crate) fn difference_col(d: &mut SymPacked, a: &SymPacked, b: &SymPacked, j: usize) {
    for (dv, (av, bv)) in d.col_mut(j).iter_mut().zip(a.col(j).iter().zip(b.col(j))) {
        *dv = av - bv;
    }
}

dispatch! {
    /// The full update and deletion terms of [`UpdateCoefs`] over columns `0..n` of `S` and `Q`,
    /// each entry read and written once; with `c`, also `C = S - Q` over those columns, each
    /// column as soon as it is updated.
    pub(crate) fn full_update_pass(
        sq: (&mut SymPacked, &mut SymPacked),
        c: Option<&mut SymPacked>,
        n: usize,
        ve: (&[f64], &[f64]),
        cols: (&[f64], &[f64]),
        k: UpdateCoefs,
    ) = full_update_pass_body;
}

#[inline(always)]
fn full_update_pass_body(
    (s, q): (&mut SymPacked, &mut SymPacked),
    mut cm: Option<&mut SymPacked>,
    n: usize,
    (v, e): (&[f64], &[f64]),
    (col, qcol): (&[f64], &[f64]),
    k: UpdateCoefs,
) {
    let UpdateCoefs { r, c, g, cs, cq } = k;
    for j in 0..n {
        let (vj, ej, cj, qj) = (v[j], e[j], col[j], qcol[j]);
        let lanes = v.iter().zip(e).zip(col);
        for (sa, ((va, ea), ca)) in s.col_mut(j).iter_mut().zip(lanes) {
            *sa =
                (*sa + (r * (va * vj) - r * (va * ej + ea * vj) + c * (ea * ej))) + cs * (ca * cj);
        }
        for (qa, (ea, qca)) in q.col_mut(j).iter_mut().zip(e.iter().zip(qcol)) {
            *qa = (*qa + g * (ea * ej)) + cq * (qca * qj);
        }
        if let Some(cm) = cm.as_deref_mut() {
            difference_col(cm, s, q, j);
        }
    }
}

/// `out += col * s` and returns `col . v`, in one pass.
#[inline(always)]
fn axpy_dot(out: &mut [f64], col: &[f64], s: f64, v: &[f64]) -> f64 {
    let mut acc = [0.0; CHUNK];
    let (oc, ot) = out.as_chunks_mut::<CHUNK>();
    let ((cc, ct), (vc, vt)) = (col.as_chunks::<CHUNK>(), v.as_chunks::<CHUNK>());
    for ((o, c), x) in oc.iter_mut().zip(cc).zip(vc) {
        for l in 0..CHUNK {
            o[l] += c[l] * s;
            acc[l] += c[l] * x[l];
        }
    }
    let mut tail = 0.0;
    for ((o, c), x) in ot.iter_mut().zip(ct).zip(vt) {
        *o += c * s;
        tail += c * x;
    }
    sum_lanes(&acc) + tail
}

/// The lanes of an accumulator, summed as a vector reduction does it (halves added, then halves
/// of the result), so the loops need no shuffles for SSE2, AVX2 or AVX-512 alike.
#[inline(always)]
fn sum_lanes(acc: &[f64; CHUNK]) -> f64 {
    ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]))
}

/// `sum_i f(a_i * b_i)` with [`CHUNK`] independent accumulators (so it vectorises), in double
/// precision (`a` is widened first if it is single).
#[inline(always)]
pub(crate) fn reduce<T: Copy + Into<f64>>(a: &[T], b: &[f64], f: impl Fn(f64) -> f64) -> f64 {
    let mut acc = [0.0; CHUNK];
    let ((ca, ta), (cb, tb)) = (a.as_chunks::<CHUNK>(), b.as_chunks::<CHUNK>());
    let tail: f64 = ta.iter().zip(tb).map(|(x, y)| f((*x).into() * y)).sum();
    for (x, y) in ca.iter().zip(cb) {
        for l in 0..CHUNK {
            acc[l] += f(x[l].into() * y[l]);
        }
    }
    sum_lanes(&acc) + tail
}

/// Dot product in double precision (`a` is widened first if it is single).
#[inline(always)]
pub(crate) fn dot<T: Copy + Into<f64>>(a: &[T], b: &[f64]) -> f64 {
    reduce(a, b, |p| p)
}
