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
                if std::arch::is_x86_feature_detected!("avx2") {
                    if dispatch!(@$tier) && std::arch::is_x86_feature_detected!("fma") {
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

/// `x.exp()` for each of `LANES` values at once, written so that it vectorises (no call into
/// libm): `2^k exp(r)` with `k = round(x / ln 2)`, `r = x - k ln 2` in two parts (Cody-Waite),
/// and `exp(r)` by its Taylor polynomial of degree 13 on `|r| <= ln 2 / 2`. Relative error
/// within a few units in the last place (a test checks 5e-16 against `f64::exp`), and down to
/// -745 the subnormal results of `f64::exp` within a unit of the smallest subnormal (`2^k` is
/// applied in two halves, each a normal number); NaN stays NaN; below -745.2 it gives 0, above
/// 709 infinity. For the single-precision prediction only, whose own rounding is eight orders
/// larger: the double-precision paths use `f64::exp`.
///
/// `FMA`: the polynomial by fused multiply-adds (call it so only from code compiled for FMA).
#[inline(always)]
pub(crate) fn exp_lanes<const LANES: usize, const FMA: bool>(x: &mut [f64; LANES]) {
    // 1.5 * 2^52: adding it rounds a value below 2^51 to an integer, held in the low bits.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    // 1 / n! for n = 0 to 13.
    const C: [f64; 14] = [
        1.0,
        1.0,
        0.5,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5_040.0,
        1.0 / 40_320.0,
        1.0 / 362_880.0,
        1.0 / 3_628_800.0,
        1.0 / 39_916_800.0,
        1.0 / 479_001_600.0,
        1.0 / 6_227_020_800.0,
    ];
    let fma = mul_add::<FMA>;
    for v in x.iter_mut() {
        let xv = v.clamp(-745.2, 709.0);
        let t = fma(xv, std::f64::consts::LOG2_E, ROUND);
        let kf = t - ROUND;
        let r = fma(-kf, LN2_LO, fma(-kf, LN2_HI, xv));
        // Estrin's scheme: pairs of terms, then pairs of pairs by r^2, r^4 and r^8, so the
        // longest chain of dependent operations is four multiply-adds instead of thirteen.
        let (r2, pair) = (r * r, |i: usize| fma(C[i + 1], r, C[i]));
        let r4 = r2 * r2;
        let low = fma(fma(pair(6), r2, pair(4)), r4, fma(pair(2), r2, pair(0)));
        let high = fma(fma(C[13], r, C[12]), r4, fma(pair(10), r2, pair(8)));
        let e = fma(high, r4 * r4, low);
        let k = t.to_bits().wrapping_sub(ROUND.to_bits()) as i64;
        // 2^k as 2^(k / 2) 2^(k - k / 2): both normal for k down to -1075 (subnormal results),
        // and the product exact wherever the result is normal.
        // floor(k / 2) by a logical shift (k + 2048 >= 0), which vectorises without AVX-512.
        let half = (((k + 2048) as u64) >> 1) as i64 - 1024;
        let pow2 = |j: i64| f64::from_bits(((j + 1023) as u64) << 52);
        let out = e * pow2(half) * pow2(k - half);
        *v = if *v < -745.2 {
            0.0
        } else if *v > 709.0 {
            f64::INFINITY
        } else if v.is_nan() {
            f64::NAN
        } else {
            out
        };
    }
}

#[cfg(test)]
mod tests {
    use super::exp_lanes;

    #[test]
    fn exp_lanes_matches_libm_to_a_few_ulps() {
        check_exp_lanes(exp_lanes::<8, false>);
        check_exp_lanes(exp_lanes::<8, true>);
    }

    fn check_exp_lanes(exp_lanes: fn(&mut [f64; 8])) {
        let mut worst = 0.0f64;
        let mut x = -707.9;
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
        assert!(worst < 5e-16, "relative error {worst}");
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
        assert!((edge[7] - std::f64::consts::E).abs() <= 2.0 * f64::EPSILON * edge[7]);
        // Subnormal results, as libm's to within a unit of the smallest subnormal.
        let mut low = [
            -708.5, -709.0, -720.0, -730.3, -740.0, -744.0, -745.0, -745.1,
        ];
        let want = low.map(f64::exp);
        exp_lanes(&mut low);
        for (g, w) in low.iter().zip(want) {
            assert!((g - w).abs() <= 5e-324, "{g:e} vs {w:e}");
        }
    }
}
