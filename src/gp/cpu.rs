//! The one place that asks the CPU what it can run: every hand-written SIMD path and every
//! body compiled twice ([`dispatch`](super::simd::dispatch)) is chosen by these checks (std
//! caches the answers, so a check is a load and a test).

/// Whether the CPU runs AVX2 instructions.
#[inline(always)]
pub(crate) fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// Whether the CPU runs AVX2 and FMA instructions (the fused single-precision paths).
#[inline(always)]
pub(crate) fn avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma");
    #[cfg(not(target_arch = "x86_64"))]
    false
}
