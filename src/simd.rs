//! Runs hot pixel loops with the CPU's wider vector instructions when it has them.
//!
//! The binary is built for baseline x86-64 (SSE2) so that it runs on any machine; loops that
//! LLVM vectorises well run 2–3× faster with AVX2's 8 lanes and blends. Only AVX2 is enabled
//! (no fused multiply-add), so both paths do the same IEEE operations and give bit-identical
//! results: the output does not depend on the machine.

/// `avx2_dispatch!(fn name => body(a: A, b: B) -> R);` defines `fn name(a: A, b: B) -> R` that
/// calls `body` (an `#[inline(always)]` function) compiled for AVX2 when the CPU supports it,
/// and as built otherwise.
macro_rules! avx2_dispatch {
    ($(#[$m:meta])* $vis:vis fn $name:ident => $body:ident ($($a:ident : $t:ty),* $(,)?) $(-> $r:ty)?) => {
        $(#[$m])*
        $vis fn $name($($a: $t),*) $(-> $r)? {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                #[target_feature(enable = "avx2")]
                unsafe fn wide($($a: $t),*) $(-> $r)? {
                    $body($($a),*)
                }
                // SAFETY: the CPU supports AVX2 (checked just above).
                return unsafe { wide($($a),*) };
            }
            $body($($a),*)
        }
    };
}

pub(crate) use avx2_dispatch;
