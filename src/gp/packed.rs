//! Symmetric matrices stored as one packed triangle.
//!
//! Column `j` of the upper triangle (rows `0..=j`) is stored at `j (j + 1) / 2`, so the active
//! `n x n` block of a matrix is the first `n (n + 1) / 2` values and growing it by one index
//! appends one column. Half the bytes of a full matrix: at 500 basis vectors `S` and `Q` take
//! 1 MB each instead of 2, and every pass over them streams memory sequentially.
//!
//! The loops over a column work in chunks of [`CHUNK`] with that many independent accumulators,
//! so they vectorise on any x86-64 and the order of every sum is fixed by the code alone.

use super::simd::{dispatch, prefetch};
use nalgebra::DMatrix;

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

    /// Column `j` of the upper triangle: `M_ij` for `i` in `0..=j`.
    #[inline(always)]
    pub fn col(&self, j: usize) -> &[T] {
        &self.data[start(j)..start(j + 1)]
    }

    /// Prefetches (see [`prefetch`]) the lines [`PREFETCH_AHEAD_BYTES`] past column `j`, one
    /// per line of the column: called before reading each column of a pass in order, it keeps
    /// the stream that far ahead of the reads.
    #[inline(always)]
    fn prefetch_ahead(&self, j: usize) {
        let size = std::mem::size_of::<T>();
        let (ahead, per_line) = (PREFETCH_AHEAD_BYTES / size, LINE_BYTES / size);
        let lines = self.data.get(start(j) + ahead..start(j + 1) + ahead);
        for v in lines.unwrap_or_default().iter().step_by(per_line) {
            prefetch(v);
        }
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

/// `v` rounded to single precision, into `v32`.
#[cfg(target_arch = "x86_64")]
fn round_single(v: &[f64], v32: &mut [f32]) {
    for (s, d) in v32.iter_mut().zip(v) {
        *s = *d as f32;
    }
}

#[cfg(target_arch = "x86_64")]
mod fma {
    use super::avx2::hsum;
    use super::SymPacked;
    use std::arch::x86_64::*;

    /// Columns read together, sharing each load of `v`.
    const COLS: usize = 4;
    /// Rows of a column summed in single precision before the sums go to double: four
    /// products per lane.
    const GROUP: usize = 32;

    /// Dot products of `C` vectors of single-precision values with `v32` over rows `0..len`:
    /// whole groups of [`GROUP`] rows, then of 8, each group's products formed and summed
    /// per lane in single precision by fused multiply-adds and the sum widened to double into
    /// that vector's accumulator (lane `l` of a group adds to lane `l % 4`). Returns the
    /// accumulators and the first row they leave out (`len` rounded down to 8), which the
    /// caller adds in double precision.
    ///
    /// # Safety
    /// Every vector and `v32` must hold at least `len` values, and the CPU must support AVX2
    /// and FMA.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn grouped_dots<const C: usize>(
        rows: [*const f32; C],
        v32: *const f32,
        len: usize,
    ) -> ([__m256d; C], usize) {
        let mut acc = [_mm256_setzero_pd(); C];
        let mut i = 0;
        while i + GROUP <= len {
            // SAFETY: rows `i..i + GROUP` lie below `len`, inside every vector and `v32`.
            unsafe {
                let pv = v32.add(i);
                let kv: [__m256; GROUP / 8] =
                    std::array::from_fn(|g| _mm256_loadu_ps(pv.add(8 * g)));
                for (a, row) in acc.iter_mut().zip(&rows) {
                    let pc = row.add(i);
                    let mut s = _mm256_mul_ps(_mm256_loadu_ps(pc), kv[0]);
                    for (g, kg) in kv.iter().enumerate().skip(1) {
                        s = _mm256_fmadd_ps(_mm256_loadu_ps(pc.add(8 * g)), *kg, s);
                    }
                    *a = _mm256_add_pd(*a, widen_sum(s));
                }
            }
            i += GROUP;
        }
        while i + 8 <= len {
            // SAFETY: rows `i..i + 8` lie below `len`, inside every vector and `v32`.
            unsafe {
                let kv = _mm256_loadu_ps(v32.add(i));
                for (a, row) in acc.iter_mut().zip(&rows) {
                    let s = _mm256_mul_ps(_mm256_loadu_ps(row.add(i)), kv);
                    *a = _mm256_add_pd(*a, widen_sum(s));
                }
            }
            i += 8;
        }
        (acc, i)
    }

    /// `sum_i a_i v_i`, each entry widened to double, in double precision.
    #[inline]
    fn widened_dot(a: &[f32], v: &[f64]) -> f64 {
        a.iter().zip(v).map(|(x, y)| f64::from(*x) * y).sum()
    }

    /// See [`super::quad_form_single`]. Columns `j0..j0 + 4` are read together over the rows
    /// `0..j0` above all of them ([`grouped_dots`]); the triangle below (at most six entries
    /// and four diagonal ones) and the last `n % 4` columns in double precision.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn quad_form(m: &SymPacked<f32>, n: usize, v: &[f64], v32: &[f32]) -> f64 {
        // The grouped loops read `v32` by pointer: `n` values, checked here.
        let (v, v32) = (&v[..n], &v32[..n]);
        // sum_j v_j (M_0j v_0 + ... + M_(j0-1)j v_(j0-1)), four-wide.
        let mut blocked = _mm256_setzero_pd();
        let (mut diag, mut off) = (0.0, 0.0);
        let mut j0 = 0;
        while j0 + COLS <= n {
            let cols = [m.col(j0), m.col(j0 + 1), m.col(j0 + 2), m.col(j0 + 3)];
            // SAFETY: column `j0 + c` holds `j0 + c + 1 > j0` values, `v32` at least `n > j0`.
            let (acc, i) = unsafe { grouped_dots(cols.map(<[f32]>::as_ptr), v32.as_ptr(), j0) };
            for (c, (a, col)) in acc.iter().zip(&cols).enumerate() {
                let j = j0 + c;
                off += v[j] * widened_dot(&col[i..j], &v[i..j]);
                diag += f64::from(col[j]) * v[j] * v[j];
                blocked = _mm256_fmadd_pd(*a, _mm256_set1_pd(v[j]), blocked);
            }
            j0 += COLS;
        }
        for (j, vj) in v.iter().enumerate().take(n).skip(j0) {
            let col = m.col(j);
            off += vj * super::dot(&col[..j], &v[..j]);
            diag += f64::from(col[j]) * vj * vj;
        }
        diag + 2.0 * (hsum(blocked) + off)
    }

    /// See [`super::latent_mean_single`]: four rows of `alpha` at a time share each load of
    /// `v32` ([`grouped_dots`]), the rest of each row in double precision.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn means(alpha: &[f32], stride: usize, v: &[f64], v32: &[f32], mean: &mut [f64]) {
        let n = v.len();
        // The grouped loops read `v32` by pointer: `n` values, checked here.
        let v32 = &v32[..n];
        let row = |p: usize| &alpha[p * stride..p * stride + n];
        let finish = |a: &__m256d, r: &[f32], i: usize| hsum(*a) + widened_dot(&r[i..], &v[i..]);
        let mut p = 0;
        while p + COLS <= mean.len() {
            let rows = [row(p), row(p + 1), row(p + 2), row(p + 3)];
            // SAFETY: every row holds `n` values, as `v32` does.
            let (acc, i) = unsafe { grouped_dots(rows.map(<[f32]>::as_ptr), v32.as_ptr(), n) };
            for (c, (a, r)) in acc.iter().zip(&rows).enumerate() {
                mean[p + c] = finish(a, r, i);
            }
            p += COLS;
        }
        for (p, m) in mean.iter_mut().enumerate().skip(p) {
            let r = row(p);
            // SAFETY: the row holds `n` values, as `v32` does.
            let ([a], i) = unsafe { grouped_dots([r.as_ptr()], v32.as_ptr(), n) };
            *m = finish(&a, r, i);
        }
    }

    /// The eight lanes of `s` widened to double and added in pairs: lanes `l` and `l + 4`.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn widen_sum(s: __m256) -> __m256d {
        _mm256_add_pd(
            _mm256_cvtps_pd(_mm256_castps256_ps128(s)),
            _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(s)),
        )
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

/// The AVX2 build of [`quad_form`], with the column dot products written on four-wide
/// registers: lanes `0..4` of [`reduce`]'s accumulators in one register, `4..8` in another,
/// each lane multiplied and added exactly as there, then summed as [`sum_lanes`] does.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{SymPacked, Widen, CHUNK};
    use std::arch::x86_64::*;

    /// Columns of [`quad_form`] read together, sharing each load of `v`.
    const COLS: usize = 4;

    /// [`super::quad_form`], bit-identical to its scalar build: columns `j0..j0 + 4` run their
    /// dot products together over the whole chunks below `j0` (each column on its own
    /// accumulators, in the order [`dot_from`] adds), then each finishes alone.
    #[target_feature(enable = "avx2")]
    pub(super) fn quad_form<T: Widen>(m: &SymPacked<T>, n: usize, v: &[f64]) -> f64 {
        let (mut diag, mut off) = (0.0, 0.0);
        let zero = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let mut j0 = 0;
        while j0 + COLS <= n {
            let cols: [&[T]; COLS] = std::array::from_fn(|c| {
                m.prefetch_ahead(j0 + c);
                m.col(j0 + c)
            });
            let common = j0 / CHUNK * CHUNK;
            let mut acc = [zero; COLS];
            let mut i = 0;
            while i < common {
                // SAFETY: rows `i..i + CHUNK` lie below `j0`, inside every column and `v`.
                unsafe {
                    let pb = v.as_ptr().add(i);
                    let (b0, b1) = (_mm256_loadu_pd(pb), _mm256_loadu_pd(pb.add(4)));
                    for ((lo, hi), col) in acc.iter_mut().zip(&cols) {
                        let pa = col.as_ptr().add(i);
                        *lo = _mm256_add_pd(*lo, _mm256_mul_pd(T::load4(pa), b0));
                        *hi = _mm256_add_pd(*hi, _mm256_mul_pd(T::load4(pa.add(4)), b1));
                    }
                }
                i += CHUNK;
            }
            for (c, (col, a)) in cols.iter().zip(acc).enumerate() {
                let j = j0 + c;
                // SAFETY: this function is compiled for AVX2, reached only when the CPU has it.
                off += v[j] * unsafe { dot_from(&col[..j], &v[..j], common, a) };
                diag += col[j].into() * v[j] * v[j];
            }
            j0 += COLS;
        }
        for j in j0..n {
            m.prefetch_ahead(j);
            let c = m.col(j);
            // SAFETY: as above.
            off += v[j] * unsafe { dot_from(&c[..j], &v[..j], 0, zero) };
            diag += c[j].into() * v[j] * v[j];
        }
        diag + 2.0 * off
    }

    /// `a . b` as [`super::dot`] computes it, its accumulators `(lo, hi)` (lanes `0..4` and
    /// `4..8` of [`super::reduce`]'s) holding the whole chunks below `from` already.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn dot_from<T: Widen>(a: &[T], b: &[f64], from: usize, acc: (__m256d, __m256d)) -> f64 {
        let len = a.len().min(b.len());
        let whole = len / CHUNK * CHUNK;
        let (mut lo, mut hi) = acc;
        let mut i = from;
        while i < whole {
            // SAFETY: `i + CHUNK <= len` values remain in both slices.
            unsafe {
                let (pa, pb) = (a.as_ptr().add(i), b.as_ptr().add(i));
                let (a0, a1) = (T::load4(pa), T::load4(pa.add(4)));
                let (b0, b1) = (_mm256_loadu_pd(pb), _mm256_loadu_pd(pb.add(4)));
                lo = _mm256_add_pd(lo, _mm256_mul_pd(a0, b0));
                hi = _mm256_add_pd(hi, _mm256_mul_pd(a1, b1));
            }
            i += CHUNK;
        }
        let tail: f64 = a[whole..len]
            .iter()
            .zip(&b[whole..len])
            .map(|(x, y)| (*x).into() * y)
            .sum();
        // (acc_l + acc_l+4) for l in 0..4, then (t0 + t2) + (t1 + t3): sum_lanes' order.
        hsum(_mm256_add_pd(lo, hi)) + tail
    }

    /// The sum of the four lanes of `t`: `(t0 + t2) + (t1 + t3)`.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn hsum(t: __m256d) -> f64 {
        let u = _mm_add_pd(_mm256_castpd256_pd128(t), _mm256_extractf128_pd::<1>(t));
        _mm_cvtsd_f64(_mm_add_sd(u, _mm_unpackhi_pd(u, u)))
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

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(n: usize) -> (SymPacked, DMatrix<f64>, Vec<f64>) {
        let mut m = SymPacked::new(n + 2);
        for j in 0..n {
            for i in 0..=j {
                m.set(i, j, ((i * 31 + j * 17) as f64 * 0.37).sin());
            }
        }
        let v = (0..n).map(|i| (i as f64 * 0.71).cos()).collect();
        let dense = m.to_dense(n);
        (m, dense, v)
    }

    #[test]
    fn products_match_dense() {
        for n in [0, 1, 7, 8, 9, 30] {
            let (m, dense, v) = sample(n);
            let dv = nalgebra::DVector::from_vec(v.clone());
            let want = &dense * &dv;
            let (mut o1, mut o2) = (vec![0.0; n], vec![0.0; n]);
            mul_vec_pair((&m, &mut o1), (&m, &mut o2), n, &v);
            for i in 0..n {
                assert!((o1[i] - want[i]).abs() < 1e-12 && o1[i] == o2[i]);
            }
            let q = dv.dot(&want);
            let f = quad_form(&m, n, &v);
            assert!((f - q).abs() < 1e-11);
            let mut m2 = m.clone();
            m2.rank_one_with(n, 3.0, &v, None);
            let mut d = SymPacked::new(n + 2);
            d.set_difference(&m2, &m, n);
            let r1 = (&dv * dv.transpose()) / 3.0;
            assert!((d.to_dense(n) - r1).abs().max() < 1e-15);
            let aq = dense.abs() * dv.abs();
            assert!((m.abs_quad_form(n, &v) - dv.abs().dot(&aq)).abs() < 1e-11);
        }
    }

    #[test]
    fn rank_one_and_move() {
        let n = 10;
        let (mut m, dense, v) = sample(n);
        m.rank_one_with(n, 2.0, &v, None);
        let dv = nalgebra::DVector::from_vec(v);
        let want = dense + &dv * dv.transpose() * 0.5;
        assert!((m.to_dense(n) - &want).abs().max() < 1e-15);
        m.move_index(n, 9, 3);
        for a in 0..9 {
            let w = if a == 3 { want[(9, 9)] } else { want[(a, 9)] };
            assert_eq!(m.get(a, 3), w);
            assert_eq!(m.get(3, a), w);
        }
    }

    #[test]
    fn single_precision_quadratic_form_within_its_bound() {
        let u = f64::from(f32::EPSILON) / 2.0;
        for n in [0, 1, 4, 5, 8, 9, 31, 33, 36, 40, 41, 64, 67, 100, 203] {
            let mut m = SymPacked::<f32>::new(n + 1);
            for j in 0..n {
                for (i, c) in m.col_mut(j).iter_mut().enumerate() {
                    let t = (i * 31 + j * 17) as f64;
                    *c = ((t * 0.37).sin() * 10f64.powf(3.0 * (t * 0.11).cos())) as f32;
                }
            }
            // Kernel-vector-like: in (0, 1], some far below single precision's range.
            let v: Vec<f64> = (0..=n)
                .map(|i| (-(i as f64 * 0.9).cos().abs() * 90.0).exp())
                .collect();
            let mut v32 = vec![0.0; n + 1];
            let got = quad_form_single(&m, n, &v, &mut v32);
            let want = quad_form(&m, n, &v);
            let scale: f64 = (0..n)
                .map(|j| {
                    (0..n)
                        .map(|i| (f64::from(m.col(i.max(j))[i.min(j)]) * v[i] * v[j]).abs())
                        .sum::<f64>()
                })
                .sum();
            assert!(
                (got - want).abs() <= 6.0 * u * scale,
                "n {n}: {got} vs {want}, scale {scale}"
            );
        }
    }

    #[test]
    fn single_precision_means_within_their_bound() {
        let u = f64::from(f32::EPSILON) / 2.0;
        for (n, outputs) in [
            (0, 3),
            (1, 5),
            (7, 4),
            (8, 1),
            (33, 6),
            (40, 9),
            (100, 34),
            (203, 2),
        ] {
            let stride = n + 3;
            let alpha: Vec<f32> = (0..outputs * stride)
                .map(|i| {
                    ((i as f64 * 0.53).sin() * 10f64.powf(2.0 * (i as f64 * 0.07).cos())) as f32
                })
                .collect();
            // Kernel-vector-like: in (0, 1], some far below single precision's range.
            let v: Vec<f64> = (0..n)
                .map(|i| (-(i as f64 * 0.9).cos().abs() * 90.0).exp())
                .collect();
            let (mut v32, mut mean) = (vec![0.0; n], vec![f64::NAN; outputs]);
            latent_mean_single(&alpha, stride, &v, &mut v32, &mut mean);
            for (p, got) in mean.iter().enumerate() {
                let row = &alpha[p * stride..p * stride + n];
                let want = dot(row, &v);
                let scale: f64 = row
                    .iter()
                    .zip(&v)
                    .map(|(a, b)| (f64::from(*a) * b).abs())
                    .sum();
                assert!(
                    (got - want).abs() <= 6.0 * u * scale,
                    "n {n}, output {p}: {got} vs {want}, scale {scale}"
                );
            }
        }
    }

    #[test]
    fn quadratic_form_is_bit_identical_to_its_scalar_order() {
        for n in [0, 1, 3, 4, 5, 8, 9, 15, 16, 17, 31, 40, 67, 130] {
            let (m, _, v) = sample(n);
            let mut m32 = SymPacked::<f32>::new(n + 2);
            for j in 0..n {
                for (to, from) in m32.col_mut(j).iter_mut().zip(m.col(j)) {
                    *to = (*from * 1e3) as f32;
                }
            }
            let (a, b) = (quad_form(&m, n, &v), quad_form_body(&m, n, &v, dot));
            assert_eq!(a.to_bits(), b.to_bits(), "n {n}");
            let (a, b) = (quad_form(&m32, n, &v), quad_form_body(&m32, n, &v, dot));
            assert_eq!(a.to_bits(), b.to_bits(), "n {n}, single");
        }
    }
}
