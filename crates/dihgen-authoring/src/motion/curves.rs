//! Time curves: easing, bumps, Hermite interpolation, keyframed tracks, smooth noise and
//! Gaussian smoothing of sampled signals.

use std::f64::consts::{PI, TAU};

use glam::DVec3;

use dihgen_types::rng::Rng;

pub(crate) fn clamp01(t: f64) -> f64 {
    t.clamp(0.0, 1.0)
}

/// Cubic ease 0 → 1 with zero slope at both ends (C1).
pub(crate) fn ease(t: f64) -> f64 {
    let t = clamp01(t);
    t * t * (3.0 - 2.0 * t)
}

/// Quintic ease 0 → 1 with zero slope and curvature at both ends (C2): the minimum-jerk
/// profile of point-to-point human movements (Flash & Hogan, J. Neurosci. 5, 1985).
pub(crate) fn ease5(t: f64) -> f64 {
    let t = clamp01(t);
    t * t * t * (t * (6.0 * t - 15.0) + 10.0)
}

/// `ease5` of where `t` lies between `a` and `b`.
pub(crate) fn ramp(t: f64, a: f64, b: f64) -> f64 {
    if b <= a {
        if t >= b {
            1.0
        } else {
            0.0
        }
    } else {
        ease5((t - a) / (b - a))
    }
}

/// Smooth bump: 0 outside [0, 1], sin²(πt) inside (C1).
pub(crate) fn bump(t: f64) -> f64 {
    if (0.0..=1.0).contains(&t) {
        (PI * t).sin().powi(2)
    } else {
        0.0
    }
}

/// Plateau: rises with `ease5` over [a, b], holds, falls over [c, d].
pub(crate) fn plateau(t: f64, a: f64, b: f64, c: f64, d: f64) -> f64 {
    ramp(t, a, b) * (1.0 - ramp(t, c, d))
}

/// C1 approximation of max(0, x) with a quadratic blend of half-width `w`.
pub(crate) fn soft_relu(x: f64, w: f64) -> f64 {
    if x >= w {
        x
    } else if x <= -w {
        0.0
    } else {
        (x + w).powi(2) / (4.0 * w)
    }
}

/// Smooth minimum (log-sum-exp), never above the true minimum.
pub(crate) fn soft_min(vals: &[f64], k: f64) -> f64 {
    let m = vals.iter().copied().fold(f64::INFINITY, f64::min);
    let s: f64 = vals.iter().map(|&x| (-(x - m) / k).exp()).sum();
    m - k * s.ln()
}

/// Cubic Hermite interpolation on u ∈ [0, 1] from p0 (slope m0) to p1 (slope m1).
pub(crate) fn hermite<T>(p0: T, m0: T, p1: T, m1: T, u: f64) -> T
where
    T: std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    let u2 = u * u;
    let u3 = u2 * u;
    p0 * (2.0 * u3 - 3.0 * u2 + 1.0)
        + m0 * (u3 - 2.0 * u2 + u)
        + p1 * (3.0 * u2 - 2.0 * u3)
        + m1 * (u3 - u2)
}

/// A keyframed scalar plus pulses: between consecutive keys the value moves along the
/// minimum-jerk profile (before the first and after the last key it holds), and each pulse adds
/// a plateau (rise over [w0, w1], hold, fall over [w2, w3]). Pulses may overlap; they add up.
#[derive(Debug, Clone, Default)]
pub(crate) struct Curve {
    keys: Vec<(f64, f64)>,
    pulses: Vec<([f64; 4], f64)>,
}

impl Curve {
    pub fn constant(x: f64) -> Curve {
        Curve {
            keys: vec![(0.0, x)],
            pulses: Vec::new(),
        }
    }

    /// Keys as (time, value), in increasing time.
    pub fn new(keys: &[(f64, f64)]) -> Curve {
        let mut c = Curve::default();
        for &(t, x) in keys {
            c.key(t, x);
        }
        c
    }

    /// Adds a key (after any key at the same time).
    pub fn key(&mut self, t: f64, x: f64) -> &mut Curve {
        let at = self.keys.partition_point(|k| k.0 <= t);
        self.keys.insert(at, (t, x));
        self
    }

    /// Adds a pulse of height `delta` over the window `w`.
    pub fn pulse(&mut self, w: [f64; 4], delta: f64) -> &mut Curve {
        self.pulses.push((w, delta));
        self
    }

    /// The keyed value alone, without pulses.
    pub fn keyed(&self, t: f64) -> f64 {
        let Some(first) = self.keys.first() else {
            return 0.0;
        };
        if t <= first.0 {
            return first.1;
        }
        for w in self.keys.windows(2) {
            let ((t0, a), (t1, b)) = (w[0], w[1]);
            if t < t1 {
                return a + (b - a) * ramp(t, t0, t1);
            }
        }
        self.keys.last().map_or(0.0, |k| k.1)
    }

    pub fn at(&self, t: f64) -> f64 {
        self.keyed(t)
            + self
                .pulses
                .iter()
                .map(|(w, d)| d * plateau(t, w[0], w[1], w[2], w[3]))
                .sum::<f64>()
    }
}

/// Smooth band-limited noise: a sum of sinusoids with random frequencies and phases, for the
/// small irregular movements of a person holding a posture.
#[derive(Debug, Clone, Default)]
pub(crate) struct Noise {
    terms: Vec<(f64, f64, f64)>,
}

impl Noise {
    /// `n` sinusoids with frequencies in [`f_lo`, `f_hi`] Hz, of total RMS `amp`.
    pub fn new(rng: &mut Rng, amp: f64, f_lo: f64, f_hi: f64, n: usize) -> Noise {
        let a = amp * (2.0 / n.max(1) as f64).sqrt();
        let terms = (0..n)
            .map(|_| (a, rng.uniform(f_lo, f_hi), rng.uniform(0.0, TAU)))
            .collect();
        Noise { terms }
    }

    pub fn at(&self, t: f64) -> f64 {
        self.terms
            .iter()
            .map(|&(a, f, ph)| a * (TAU * f * t + ph).sin())
            .sum()
    }
}

/// Gaussian smoothing (standard deviation `sigma` samples) of a sampled signal, the ends held.
pub(crate) fn smooth(x: &[DVec3], sigma: f64) -> Vec<DVec3> {
    if sigma <= 0.0 || x.is_empty() {
        return x.to_vec();
    }
    let r = (3.0 * sigma).ceil() as isize;
    let w: Vec<f64> = (-r..=r)
        .map(|i| (-(i as f64).powi(2) / (2.0 * sigma * sigma)).exp())
        .collect();
    let total: f64 = w.iter().sum();
    let n = x.len() as isize;
    (0..n)
        .map(|i| {
            let mut acc = DVec3::ZERO;
            for (k, wk) in w.iter().enumerate() {
                let j = (i + k as isize - r).clamp(0, n - 1);
                acc += x[j as usize] * *wk;
            }
            acc / total
        })
        .collect()
}

/// A signal sampled at a fixed step from `t0`, read back with linear interpolation.
#[derive(Debug, Clone)]
pub(crate) struct Sampled {
    pub t0: f64,
    pub dt: f64,
    pub x: Vec<DVec3>,
}

impl Sampled {
    pub fn at(&self, t: f64) -> DVec3 {
        let u = ((t - self.t0) / self.dt).max(0.0);
        let i = (u.floor() as usize).min(self.x.len() - 1);
        let j = (i + 1).min(self.x.len() - 1);
        let f = (u - i as f64).clamp(0.0, 1.0);
        self.x[i].lerp(self.x[j], f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soft_min_is_below_min_and_smooth() {
        assert!(soft_min(&[1.0, 2.0], 0.01) <= 1.0);
        assert!((soft_min(&[1.0, 5.0], 0.01) - 1.0).abs() < 1e-12);
        assert!((soft_relu(1.0, 0.5) - 1.0).abs() < 1e-12 && soft_relu(-1.0, 0.5) == 0.0);
        assert!((soft_relu(0.5 - 1e-9, 0.5) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn curves_hold_outside_and_ease_between_keys() {
        let mut c = Curve::new(&[(1.0, 2.0), (2.0, 4.0), (2.0, 4.0), (3.0, 0.0)]);
        assert_eq!(c.at(0.0), 2.0);
        assert_eq!(c.at(1.5), 3.0);
        assert_eq!(c.at(2.0), 4.0);
        assert_eq!(c.at(5.0), 0.0);
        c.pulse([4.0, 5.0, 6.0, 7.0], 1.0)
            .pulse([5.0, 6.0, 6.0, 7.0], 1.0);
        assert_eq!(c.at(5.5), 1.5);
        assert_eq!(c.at(6.0), 2.0);
        assert_eq!(c.at(8.0), 0.0);
        let s = smooth(&[DVec3::ZERO, DVec3::X, DVec3::ZERO], 0.0);
        assert_eq!(s[1], DVec3::X);
        let s = smooth(&vec![DVec3::ONE; 10], 2.0);
        assert!(s.iter().all(|p| (*p - DVec3::ONE).length() < 1e-12));
    }
}
