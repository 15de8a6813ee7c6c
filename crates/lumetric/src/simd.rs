//! Runtime CPU dispatch for the hot loops.
//!
//! The decoders' band kernels are plain Rust written so that the compiler
//! vectorises them. [`with_avx2`] runs such a kernel compiled with AVX2 and FMA
//! when the CPU has them (checked at run time, so the binary stays portable),
//! which doubles the lanes of every loop. This module holds the crate's only
//! `unsafe`, the standard idiom for calling a `target_feature` function.

/// Tests set this to run the portable path on an AVX2 machine too.
#[cfg(test)]
pub(crate) static FORCE_PORTABLE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

fn portable_forced() -> bool {
    #[cfg(test)]
    {
        FORCE_PORTABLE.load(std::sync::atomic::Ordering::Relaxed)
    }
    #[cfg(not(test))]
    {
        false
    }
}

/// True when the CPU runs AVX2 and FMA (the standard library caches the check).
#[inline]
pub(crate) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs `f`, compiled with AVX2 and FMA enabled when the CPU has them.
///
/// `f` and everything it calls in its hot loop must be `#[inline(always)]` (or
/// a closure, which is inlined) for the wider code to be generated.
#[inline(always)]
pub(crate) fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2,fma")]
        fn wide<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        if has_avx2() && !portable_forced() {
            // SAFETY: `has_avx2()` has just confirmed that the CPU supports AVX2 and
            // FMA, the only requirement of a `target_feature(enable = "avx2,fma")` function.
            #[allow(unsafe_code)]
            return unsafe { wide(f) };
        }
    }
    f()
}
