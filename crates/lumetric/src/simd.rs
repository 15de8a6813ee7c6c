//! Runtime CPU dispatch for the hot loops.
//!
//! The decoders' band kernels are plain Rust written so that the compiler
//! vectorises them. [`avx2_dispatch!`] makes a copy of such a kernel compiled
//! with AVX2 and FMA and runs it when the CPU has them (checked at run time, so
//! the binary stays portable), which doubles the lanes of every loop. Its
//! expansion holds the crate's only `unsafe`, the standard idiom for calling a
//! `target_feature` function.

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

/// Whether the AVX2 path should run: the CPU has it and no test forced the portable path.
#[inline]
pub(crate) fn use_avx2() -> bool {
    has_avx2() && !portable_forced()
}

/// Defines `$wide`, a copy of the `#[inline(always)]` function `$body` compiled
/// with AVX2 and FMA, and `$dispatch`, which calls it when [`use_avx2`] says so
/// and `$body` otherwise. A macro rather than a closure-taking function: the
/// inliner may decline to inline a large closure into a `target_feature`
/// function, which would silently lose the wide code.
macro_rules! avx2_dispatch {
    ($(#[$m:meta])* fn $dispatch:ident / $wide:ident <$($g:ident : $b:path),*> ($($a:ident : $t:ty),* $(,)?) => $body:ident) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        fn $wide<$($g: $b),*>($($a: $t),*) {
            $body($($a),*)
        }

        $(#[$m])*
        #[inline(always)]
        fn $dispatch<$($g: $b),*>($($a: $t),*) {
            #[cfg(target_arch = "x86_64")]
            if $crate::simd::use_avx2() {
                // SAFETY: `use_avx2()` has just confirmed that the CPU supports AVX2 and FMA,
                // the only requirement of a `target_feature(enable = "avx2,fma")` function.
                #[allow(unsafe_code)]
                unsafe {
                    $wide($($a),*)
                };
                return;
            }
            $body($($a),*)
        }
    };
}
pub(crate) use avx2_dispatch;
