//! The hand-written x86-64 kernels of the prediction's passes, each compiled for the
//! instructions it uses and called only where [`cpu`](crate::gp::cpu) finds them: [`fma`], the
//! single-precision quadratic form and means summed in single precision by fused
//! multiply-adds, and [`avx2`], the double-precision quadratic form on four-wide registers,
//! bit-identical to its portable body.

use super::{dot, SymPacked, Widen, CHUNK};

/// `v` rounded to single precision, into `v32`.
pub(super) fn round_single(v: &[f64], v32: &mut [f32]) {
    for (s, d) in v32.iter_mut().zip(v) {
        *s = *d as f32;
    }
}

pub(super) mod fma {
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

    /// See [`quad_form_single`](crate::gp::packed::quad_form_single). Columns `j0..j0 + 4` are
    /// read together over the rows `0..j0` above all of them ([`grouped_dots`]); the triangle
    /// below (at most six entries and four diagonal ones) and the last `n % 4` columns in double
    /// precision. The pass prefetches ahead of its reads (`prefetch_ahead`): a block's columns
    /// are short streams, too short for the hardware's prefetcher to pick up on its own.
    #[target_feature(enable = "avx2,fma")]
    pub(in crate::gp::packed) fn quad_form(
        m: &SymPacked<f32>,
        n: usize,
        v: &[f64],
        v32: &[f32],
    ) -> f64 {
        // The grouped loops read `v32` by pointer: `n` values, checked here.
        let (v, v32) = (&v[..n], &v32[..n]);
        // sum_j v_j (M_0j v_0 + ... + M_(j0-1)j v_(j0-1)), four-wide.
        let mut blocked = _mm256_setzero_pd();
        let (mut diag, mut off) = (0.0, 0.0);
        let mut j0 = 0;
        while j0 + COLS <= n {
            let cols: [&[f32]; COLS] = std::array::from_fn(|c| {
                m.prefetch_ahead(j0 + c);
                m.col(j0 + c)
            });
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

    /// See [`latent_mean_single`](crate::gp::packed::latent_mean_single): four rows of `alpha`
    /// at a time share each load of `v32` ([`grouped_dots`]), the rest of each row in double
    /// precision.
    #[target_feature(enable = "avx2,fma")]
    pub(in crate::gp::packed) fn means(
        alpha: &[f32],
        stride: usize,
        v: &[f64],
        v32: &[f32],
        mean: &mut [f64],
    ) {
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

/// The AVX2 build of [`quad_form`](crate::gp::packed::quad_form), with the column dot products
/// written on four-wide registers: lanes `0..4` of [`reduce`](crate::gp::packed::reduce)'s
/// accumulators in one register, `4..8` in another, each lane multiplied and added exactly as
/// there, then summed as [`sum_lanes`](crate::gp::packed::sum_lanes) does.
pub(super) mod avx2 {
    use super::{SymPacked, Widen, CHUNK};
    use std::arch::x86_64::*;

    /// Columns of [`quad_form`] read together, sharing each load of `v`.
    const COLS: usize = 4;

    /// [`quad_form`](crate::gp::packed::quad_form), bit-identical to its scalar build: columns
    /// `j0..j0 + 4` run their dot products together over the whole chunks below `j0` (each
    /// column on its own accumulators, in the order [`dot_from`] adds), then each finishes alone.
    #[target_feature(enable = "avx2")]
    pub(in crate::gp::packed) fn quad_form<T: Widen>(m: &SymPacked<T>, n: usize, v: &[f64]) -> f64 {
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
    /// `4..8` of [`reduce`](crate::gp::packed::reduce)'s) holding the whole chunks below `from`
    /// already.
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
