//! One body, compiled twice: for the baseline x86-64 (SSE2) and for AVX2, chosen at run time.
//!
//! The hot loops are written as chunks of independent lanes, which the compiler vectorises for
//! whatever the function is compiled for. Rust never fuses a multiply and an add on its own
//! (no contraction without FMA written out), so both versions do the same IEEE operations in the
//! same order: results are bit-identical whichever runs, and the binary stays portable.

/// Defines `fn $name(args) -> ret` that runs `$body(args)` (an `#[inline(always)]` function)
/// compiled with AVX2 when the CPU has it, and the baseline build of it otherwise.
macro_rules! dispatch {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? = $body:path;) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: `avx2` only requires the CPU to support AVX2, checked just above
                    // (the check is cached by std).
                    return unsafe { avx2($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
}

pub(crate) use dispatch;

/// Asks the CPU to bring the cache line holding `v` into L1 ahead of its use: a hint only, it
/// changes no result (nothing on other architectures).
#[inline(always)]
pub(crate) fn prefetch(v: &f64) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch never faults and writes nothing; the pointer comes from a reference.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>((v as *const f64).cast::<i8>());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = v;
}
