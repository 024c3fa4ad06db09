//! Runs hot pixel loops with the CPU's wider vector instructions when it has them.
//!
//! The binary is built for baseline x86-64 (SSE2) so that it runs on any machine; loops that
//! LLVM vectorises well run 2–3× faster with AVX2's 8 lanes and blends, and the noise passes
//! about 20 % faster again with AVX-512's 16 lanes and masks. The bodies use no fused
//! multiply-add (Rust never contracts `a * b + c` on its own) and no approximate reciprocals,
//! so every level does the same IEEE operations and gives bit-identical results: the output
//! does not depend on the machine.

use std::sync::atomic::{AtomicU8, Ordering};

/// The vector instruction sets a dispatched loop can be compiled for, narrowest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Baseline x86-64 (SSE2), or any other architecture.
    Baseline,
    /// AVX2.
    Avx2,
    /// AVX-512 F, BW, VL and DQ (with AVX2).
    Avx512,
}

impl Level {
    const ALL: [Level; 3] = [Level::Baseline, Level::Avx2, Level::Avx512];

    /// The name `DIHGEN_SIMD` takes.
    pub fn name(self) -> &'static str {
        match self {
            Level::Baseline => "baseline",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }
}

/// The environment variable that caps the level (`baseline`, `avx2` or `avx512`): for checking
/// that results do not depend on the machine, or timing the narrower paths.
pub(crate) const ENV: &str = "DIHGEN_SIMD";

/// The cap `DIHGEN_SIMD` sets, if any; an error naming the variable for an unknown value.
pub fn env_cap() -> Result<Option<Level>, String> {
    match std::env::var(ENV) {
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(std::env::VarError::NotUnicode(v)) => Err(format!(
            "{ENV}={v:?} is not a vector level: use baseline, avx2 or avx512"
        )),
        Ok(v) => Level::ALL
            .into_iter()
            .find(|l| l.name() == v.trim().to_ascii_lowercase())
            .map(Some)
            .ok_or_else(|| {
                format!("{ENV}={v:?} is not a vector level: use baseline, avx2 or avx512")
            }),
    }
}

/// The widest level this CPU supports, capped by `DIHGEN_SIMD` (an unknown value caps
/// nothing; the CLI rejects it at start with [`env_cap`]'s error).
pub fn detected() -> Level {
    static CACHE: AtomicU8 = AtomicU8::new(u8::MAX);
    match CACHE.load(Ordering::Relaxed) {
        u8::MAX => {
            let hardware = detect();
            let level = match env_cap() {
                Ok(Some(cap)) => hardware.min(cap),
                _ => hardware,
            };
            CACHE.store(level as u8, Ordering::Relaxed);
            level
        }
        l => Level::ALL[l as usize],
    }
}

fn detect() -> Level {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        if has!("avx2")
            && has!("avx512f")
            && has!("avx512bw")
            && has!("avx512vl")
            && has!("avx512dq")
        {
            return Level::Avx512;
        }
        if has!("avx2") {
            return Level::Avx2;
        }
    }
    Level::Baseline
}

#[cfg(test)]
thread_local! {
    static CAP: std::cell::Cell<Level> = const { std::cell::Cell::new(Level::Avx512) };
}

/// The level dispatched loops run at on this thread: [`detected`], capped in tests by
/// [`capped`].
#[inline]
pub fn level() -> Level {
    #[cfg(test)]
    return detected().min(CAP.with(|c| c.get()));
    #[cfg(not(test))]
    detected()
}

/// Runs `f` with the dispatched loops of this thread limited to `cap`, so that tests can
/// compare every level the machine has with the baseline.
#[cfg(test)]
pub fn capped<R>(cap: Level, f: impl FnOnce() -> R) -> R {
    let old = CAP.with(|c| c.replace(cap));
    let r = f();
    CAP.with(|c| c.set(old));
    r
}

/// The levels above the baseline that this machine runs, for tests.
#[cfg(test)]
pub fn wide_levels() -> Vec<Level> {
    [Level::Avx2, Level::Avx512]
        .into_iter()
        .filter(|l| *l <= detected())
        .collect()
}

/// Runs `f` once at each of [`wide_levels`], for tests that compare a level with the baseline.
#[cfg(test)]
pub fn at_every_wide_level(f: impl Fn()) {
    for level in wide_levels() {
        capped(level, &f);
    }
}

/// `simd_dispatch!(fn name => body(a: A, b: B) -> R);` defines `fn name(a: A, b: B) -> R` that
/// calls `body` (an `#[inline(always)]` function) compiled for the widest [`Level`] the CPU
/// supports, and as built otherwise.
macro_rules! simd_dispatch {
    ($(#[$m:meta])* $vis:vis fn $name:ident => $body:ident ($($a:ident : $t:ty),* $(,)?) $(-> $r:ty)?) => {
        $(#[$m])*
        $vis fn $name($($a: $t),*) $(-> $r)? {
            #[cfg(target_arch = "x86_64")]
            match $crate::simd::level() {
                $crate::simd::Level::Avx512 => {
                    #[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl,avx512dq")]
                    unsafe fn avx512($($a: $t),*) $(-> $r)? {
                        $body($($a),*)
                    }
                    // SAFETY: the CPU supports these features (`simd::detected`).
                    return unsafe { avx512($($a),*) };
                }
                $crate::simd::Level::Avx2 => {
                    #[target_feature(enable = "avx2")]
                    unsafe fn avx2($($a: $t),*) $(-> $r)? {
                        $body($($a),*)
                    }
                    // SAFETY: the CPU supports AVX2 (`simd::detected`).
                    return unsafe { avx2($($a),*) };
                }
                $crate::simd::Level::Baseline => {}
            }
            $body($($a),*)
        }
    };
}

pub(crate) use simd_dispatch;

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
