//! One body, compiled twice: for the baseline x86-64 (SSE2) and for AVX2, chosen at run time.
//!
//! The hot loops are written as chunks of independent lanes, which the compiler vectorises for
//! whatever the function is compiled for. Rust never fuses a multiply and an add on its own
//! (no contraction without FMA written out), so both versions do the same IEEE operations in the
//! same order: results are bit-identical whichever runs, and the binary stays portable.

/// Defines `fn $name(args) -> ret` that runs `$body(args)` (an `#[inline(always)]` function)
/// compiled with AVX2 when the CPU has it, and the baseline build of it otherwise. With
/// `fma = $fused`, CPUs with AVX2 and FMA run `$fused(args)` compiled for both instead (a body
/// that uses fused multiply-adds, so its results differ in the last bits).
macro_rules! dispatch {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? = $body:path;) => {
        dispatch! { $(#[$m])* $vis fn $name($($arg: $ty),*) $(-> $ret)? = $body; fma = $body; plain }
    };
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? = $body:path; fma = $fused:path;) => {
        dispatch! { $(#[$m])* $vis fn $name($($arg: $ty),*) $(-> $ret)? = $body; fma = $fused; fused }
    };
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),*) $(-> $ret:ty)? = $body:path; fma = $fused:path; $tier:ident) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                fn fused($($arg: $ty),*) $(-> $ret)? {
                    $fused($($arg),*)
                }
                if $crate::gp::cpu::avx2() {
                    if dispatch!(@$tier) && $crate::gp::cpu::avx2_fma() {
                        // SAFETY: `fused` only requires AVX2 and FMA, checked just above.
                        return unsafe { fused($($arg),*) };
                    }
                    // SAFETY: `avx2` only requires the CPU to support AVX2, checked just above
                    // (the check is cached by std).
                    return unsafe { avx2($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
    (@plain) => { false };
    (@fused) => { true };
}

pub(crate) use dispatch;

/// Asks the CPU to bring the cache line holding `v` into L1 ahead of its use: a hint only, it
/// changes no result (nothing on other architectures).
#[inline(always)]
pub(crate) fn prefetch<T>(v: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch never faults and writes nothing; the pointer comes from a reference.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>((v as *const T).cast::<i8>());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = v;
}

/// Asks the CPU to bring every cache line of `s` into L2 ahead of its use (the data a
/// computation reads next, issued while an earlier one runs): a hint only, it changes no
/// result (nothing on other architectures).
#[inline(always)]
pub(crate) fn prefetch_all<T>(s: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T1};
        let step = (64 / std::mem::size_of::<T>().max(1)).max(1);
        for v in s.iter().step_by(step) {
            // SAFETY: a prefetch never faults and writes nothing; the pointer comes from a
            // reference.
            unsafe { _mm_prefetch::<_MM_HINT_T1>((v as *const T).cast::<i8>()) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = s;
}

/// `a * b + c`: fused (one rounding) with `FMA`, else a product and a sum. Call it with `FMA`
/// only from code compiled for FMA, where it is one instruction.
#[inline(always)]
pub(crate) fn mul_add<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// 1.5 * 2^52: adding it rounds a value below 2^51 to an integer, held in the low bits.
const ROUND: f64 = 6_755_399_441_055_744.0;
/// `ln 2` in two parts for the reduction of [`exp_lanes`] (the first with zeros in its low bits).
const LN2_HI: f64 = 6.931_471_803_691_238e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
/// [`exp_lanes`] gives 0 below: it keeps `k = round(x / ln 2) >= -1020`, two steps inside the
/// normal range of the exponent field (results under `1e-307`, which single precision rounds
/// to 0 anyway).
const EXP_LOW: f64 = -707.0;
/// [`exp_lanes`] gives infinity above (`exp(709)` is the last power of `e` below the largest
/// double).
const EXP_HIGH: f64 = 709.0;
/// `exp(r)` on `|r| <= ln 2 / 2` with the least largest relative error for its degree, 4.7e-11
/// (scripts/fit_exp_polynomial.py); the constant term 1, so that `exp(0) = 1`.
const EXP_POLY: [f64; 8] = [
    1.0,
    1.000_000_000_209_076_5,
    0.500_000_007_727_957_2,
    0.166_666_651_611_938_7,
    0.041_666_272_096_679_64,
    0.008_333_569_169_813_499,
    0.001_394_593_070_850_689,
    0.000_197_676_300_172_458_87,
];

/// `x.exp()` for each of `LANES` values at once, written so that it vectorises (no call into
/// libm): `2^k exp(r)` with `k = round(x / ln 2)`, `r = x - k ln 2` in two parts (Cody-Waite),
/// `exp(r)` by a polynomial of degree 7 fitted on `|r| <= ln 2 / 2` (relative error 4.7e-11)
/// and `2^k` added to the exponent field. Relative error below `1e-10` against `f64::exp` (a
/// test checks it) from -707 to 709; below -707 (results under `1e-307`) it gives 0, above 709
/// infinity; NaN stays NaN. For the single-precision prediction only, whose copies of `C` and
/// `alpha` (and, with AVX2 and FMA, its kernel vector) are rounded to single precision (`6e-8`):
/// the double-precision paths use `f64::exp`.
///
/// `FMA`: the polynomial by fused multiply-adds, and on x86-64 four lanes at a time with AVX2
/// and FMA instructions: call it so only from code compiled for AVX2 and FMA, on a CPU that has
/// them (the instructions fault otherwise).
#[inline(always)]
pub(crate) fn exp_lanes<const LANES: usize, const FMA: bool>(x: &mut [f64; LANES]) {
    #[cfg(target_arch = "x86_64")]
    let x = if FMA {
        debug_assert!(crate::gp::cpu::avx2_fma());
        let (fours, rest) = x.as_chunks_mut::<4>();
        for c in fours {
            // SAFETY: `FMA` is only set in code compiled for AVX2 and FMA, on a CPU that has
            // them (the contract above); `c` is four values.
            unsafe {
                let v = std::arch::x86_64::_mm256_loadu_pd(c.as_ptr());
                std::arch::x86_64::_mm256_storeu_pd(c.as_mut_ptr(), fused::exp4(v));
            }
        }
        rest
    } else {
        &mut x[..]
    };
    let fma = mul_add::<FMA>;
    for v in x.iter_mut() {
        let xv = v.clamp(EXP_LOW, EXP_HIGH);
        let t = fma(xv, std::f64::consts::LOG2_E, ROUND);
        let kf = t - ROUND;
        let r = fma(-kf, LN2_LO, fma(-kf, LN2_HI, xv));
        // Estrin's scheme: pairs of terms, then pairs of pairs by r^2 and r^4, so the longest
        // chain of dependent operations is three multiply-adds instead of seven.
        let (r2, pair) = (r * r, |i: usize| fma(EXP_POLY[i + 1], r, EXP_POLY[i]));
        let e = fma(
            fma(pair(6), r2, pair(4)),
            r2 * r2,
            fma(pair(2), r2, pair(0)),
        );
        // 2^k e by adding k to the exponent of e (in [1 / sqrt 2, sqrt 2]): exact, and a
        // normal number for k from -1021 to 1023, which `EXP_LOW` and `EXP_HIGH` keep it in.
        let k = t.to_bits().wrapping_sub(ROUND.to_bits());
        let out = f64::from_bits(e.to_bits().wrapping_add(k << 52));
        *v = if *v < EXP_LOW {
            0.0
        } else if *v > EXP_HIGH {
            f64::INFINITY
        } else if v.is_nan() {
            f64::NAN
        } else {
            out
        };
    }
}

/// [`exp_lanes`] with fused multiply-adds on four-wide registers, the same operations in the
/// same order.
#[cfg(target_arch = "x86_64")]
mod fused {
    use std::arch::x86_64::*;

    /// `exp` of the four lanes of `x`, as [`super::exp_lanes`] computes each.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub(super) fn exp4(x: __m256d) -> __m256d {
        use super::{EXP_HIGH as HIGH, EXP_LOW as LOW, LN2_HI, LN2_LO, ROUND};
        let s = _mm256_set1_pd;
        let xv = _mm256_min_pd(_mm256_max_pd(x, s(LOW)), s(HIGH));
        let t = _mm256_fmadd_pd(xv, s(std::f64::consts::LOG2_E), s(ROUND));
        let kf = _mm256_sub_pd(t, s(ROUND));
        let r = _mm256_fnmadd_pd(kf, s(LN2_LO), _mm256_fnmadd_pd(kf, s(LN2_HI), xv));
        let r2 = _mm256_mul_pd(r, r);
        let c = super::EXP_POLY;
        let pair = |i: usize| _mm256_fmadd_pd(s(c[i + 1]), r, s(c[i]));
        let e = _mm256_fmadd_pd(
            _mm256_fmadd_pd(pair(6), r2, pair(4)),
            _mm256_mul_pd(r2, r2),
            _mm256_fmadd_pd(pair(2), r2, pair(0)),
        );
        let k = _mm256_sub_epi64(
            _mm256_castpd_si256(t),
            _mm256_set1_epi64x(ROUND.to_bits() as i64),
        );
        let out = _mm256_castsi256_pd(_mm256_add_epi64(
            _mm256_castpd_si256(e),
            _mm256_slli_epi64::<52>(k),
        ));
        let out = _mm256_andnot_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(x, s(LOW)), out);
        let out = _mm256_blendv_pd(
            out,
            s(f64::INFINITY),
            _mm256_cmp_pd::<_CMP_GT_OQ>(x, s(HIGH)),
        );
        _mm256_blendv_pd(out, s(f64::NAN), _mm256_cmp_pd::<_CMP_UNORD_Q>(x, x))
    }
}

#[cfg(test)]
mod tests {
    use super::exp_lanes;

    /// Whether the CPU runs [`exp_lanes`] with `FMA` set (its four-wide form needs AVX2 too).
    /// A CPU without them fails the tests that need them, naming what is missing, unless
    /// `STORK_TEST_WITHOUT_FMA=1` says the machine is known to lack them (then they report the
    /// skip on stderr).
    fn has_fma(test: &str) -> bool {
        if crate::gp::cpu::avx2_fma() {
            return true;
        }
        assert!(
            std::env::var("STORK_TEST_WITHOUT_FMA").is_ok_and(|v| v == "1"),
            "{test} needs a CPU with AVX2 and FMA; set STORK_TEST_WITHOUT_FMA=1 to skip it"
        );
        eprintln!("{test}: skipped, the CPU lacks AVX2 or FMA (STORK_TEST_WITHOUT_FMA=1)");
        false
    }

    #[test]
    fn exp_lanes_matches_libm_from_minus_707_to_709() {
        check_exp_lanes(exp_lanes::<8, false>);
        if has_fma("exp_lanes_matches_libm_from_minus_707_to_709") {
            check_exp_lanes(exp_lanes::<8, true>);
        }
    }

    #[test]
    fn four_wide_lanes_get_the_bits_of_single_lanes() {
        if !has_fma("four_wide_lanes_get_the_bits_of_single_lanes") {
            return;
        }
        let mut x = -30.0;
        let mut values = vec![
            -1e300,
            -746.0,
            -707.5,
            -707.0,
            709.0,
            710.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -0.0,
        ];
        while x < 3.0 {
            values.extend([x, x + 0.1, x * 0.7, x * 1e-3, -x, x * 0.01]);
            x += 0.37;
        }
        for chunk in values.chunks_exact(8) {
            let mut eight: [f64; 8] = chunk.try_into().unwrap();
            exp_lanes::<8, true>(&mut eight);
            for (v, four_wide) in chunk.iter().zip(eight) {
                // One lane: no whole register, the scalar form.
                let mut one = [*v];
                exp_lanes::<1, true>(&mut one);
                assert_eq!(one[0].to_bits(), four_wide.to_bits(), "{v}");
            }
        }
    }

    fn check_exp_lanes(exp_lanes: fn(&mut [f64; 8])) {
        let mut worst = 0.0f64;
        let mut x = -706.9;
        while x < 708.0 {
            let mut lanes = [
                x,
                x * 0.5,
                x * 1e-3,
                -x * 1e-7,
                0.0,
                1e-300,
                -0.3465,
                0.3466,
            ];
            let want = lanes.map(f64::exp);
            exp_lanes(&mut lanes);
            for (g, w) in lanes.iter().zip(want) {
                worst = worst.max(((g - w) / w).abs());
            }
            x += 0.0137;
        }
        assert!(worst < 1e-10, "relative error {worst}");
        let mut edge = [
            -746.0,
            -1e300,
            710.0,
            f64::NAN,
            f64::NEG_INFINITY,
            0.0,
            -0.0,
            1.0,
        ];
        exp_lanes(&mut edge);
        assert_eq!(&edge[..3], &[0.0, 0.0, f64::INFINITY]);
        assert!(edge[3].is_nan());
        assert_eq!(&edge[4..7], &[0.0, 1.0, 1.0]);
        assert!((edge[7] - std::f64::consts::E).abs() <= 1e-10 * edge[7]);
        // Below -707 (results under 1e-307): 0.
        let mut low = [
            -707.01, -708.5, -709.0, -720.0, -730.3, -740.0, -745.0, -745.1,
        ];
        exp_lanes(&mut low);
        assert_eq!(low, [0.0; 8]);
    }
}
