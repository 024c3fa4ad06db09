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

/// 1.5·2²³: a float of magnitude below 2²² plus this is rounded to an integer (ties to even),
/// which then sits in the low mantissa bits.
const ROUNDER: f32 = 12_582_912.0;

/// `x` rounded to the nearest integer, ties to even, for |x| < 2²². Plain IEEE additions, so
/// the loops that use it vectorise (`f32::round` is a libm call on baseline x86-64).
#[inline(always)]
pub fn round(x: f32) -> f32 {
    (x + ROUNDER) - ROUNDER
}

/// `x` rounded to the nearest integer, ties to even, after clamping to ±2²¹ (NaN gives −2²¹).
/// Unlike `as i32`, whose saturation is done lane by lane, it vectorises.
#[inline(always)]
#[allow(clippy::manual_clamp)] // `clamp` keeps a NaN, which would become garbage here.
pub fn round_i32(x: f32) -> i32 {
    let x = x.max(-2_097_152.0).min(2_097_152.0);
    (x + ROUNDER).to_bits() as i32 - ROUNDER.to_bits() as i32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_is_to_nearest_with_ties_to_even_and_clamped() {
        for (x, r) in [
            (0.0, 0),
            (0.49, 0),
            (0.5, 0),
            (0.51, 1),
            (1.5, 2),
            (2.5, 2),
            (-0.5, 0),
            (-0.51, -1),
            (-1.5, -2),
            (511.2, 511),
            (-3.7, -4),
            (1e9, 2_097_152),
            (-1e9, -2_097_152),
            (f32::NAN, -2_097_152),
        ] {
            assert_eq!(round_i32(x), r, "{x}");
        }
        for i in -5000..5000 {
            let x = i as f32 * 0.37;
            assert_eq!(round(x), x.round_ties_even(), "{x}");
            assert_eq!(round_i32(x), x.round_ties_even() as i32, "{x}");
        }
    }
}
