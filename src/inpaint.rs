//! Fast-marching inpainting of depth images (the method of Telea 2004, as OpenCV's
//! `INPAINT_TELEA`), used to fill missing and invalid depth before the network, as in the paper.
//!
//! Holes are filled in the order of their distance to the known region (the fast marching
//! method solves the eikonal equation |∇T| = 1 from the hole boundary inwards). Each hole pixel
//! gets a weighted mean of the known or already-filled pixels within `radius`, with Telea's
//! three weights: direction (alignment of the offset with the marching normal ∇T), distance
//! (1/|r|²) and level-set proximity (1 / (1 + |T(p) − T(q)|)).
//!
//! Each neighbour q contributes Telea's first-order estimate `I(q) + ∇I(q)·(p − q)`, so that
//! slanted surfaces (floors, walls) are continued rather than flattened. Two deliberate
//! differences from Telea/OpenCV keep depth edges sharp: ∇I is slope-limited (minmod of the
//! one-sided differences, so a depth jump beside q is not extrapolated), and the result is
//! clamped to the range of the known values in the window, so a fill never leaves the range of
//! its neighbours.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::path::Path;

use anyhow::{ensure, Context, Result};

/// Settings of the inpainting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InpaintOptions {
    /// Neighbourhood radius in pixels used for each filled pixel (OpenCV's `inpaintRadius`).
    pub radius: u32,
}

impl Default for InpaintOptions {
    fn default() -> Self {
        Self { radius: 3 }
    }
}

const KNOWN: u8 = 0;
const BAND: u8 = 1;
const INSIDE: u8 = 2;

/// One offset of the fill window with its precomputed distance weights.
#[derive(Debug, Clone, Copy)]
struct Offset {
    dx: i32,
    dy: i32,
    inv_d2: f32,
    inv_d: f32,
}

/// Heap entry: pixel index ordered by arrival time (smallest first), ties by index.
#[derive(Clone, Copy, PartialEq)]
struct Entry {
    t: f32,
    idx: u32,
}

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .t
            .total_cmp(&self.t)
            .then_with(|| other.idx.cmp(&self.idx))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Reusable inpainting state: keeps its buffers between frames so that repeated calls (one per
/// training sample) do not allocate.
#[derive(Debug, Default)]
pub struct Inpainter {
    flags: Vec<u8>,
    t: Vec<f32>,
    heap: Vec<Entry>,
    /// Slope-limited value gradient per pixel, computed at first use (NaN: not yet).
    vgrad: Vec<[f32; 2]>,
    window: Vec<Offset>,
    window_radius: u32,
}

impl std::fmt::Debug for Entry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "({}, {})", self.idx, self.t)
    }
}

/// Arrival time at a pixel from the arrival times of one horizontal and one vertical neighbour
/// (first-order upwind solution of |∇T| = 1 on the unit grid).
fn solve_eikonal(a: f32, b: f32) -> f32 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    if hi - lo >= 1.0 {
        return lo + 1.0;
    }
    let d = hi - lo;
    (lo + hi + (2.0 - d * d).sqrt()) * 0.5
}

impl Inpainter {
    /// A fresh inpainter.
    pub fn new() -> Self {
        Self::default()
    }

    /// Fills the pixels of `values` where `hole` is true, in place; returns how many were
    /// filled. Errors when there are holes but no known pixel at all.
    pub fn inpaint_masked(
        &mut self,
        values: &mut [f32],
        hole: impl Fn(usize) -> bool,
        width: u32,
        height: u32,
        options: InpaintOptions,
    ) -> Result<usize> {
        let (w, h) = (width as usize, height as usize);
        ensure!(
            values.len() == w * h,
            "inpaint: image has {} pixels, expected {width}×{height} = {}",
            values.len(),
            w * h
        );
        self.prepare_window(options.radius);
        self.flags.clear();
        self.flags
            .extend((0..w * h).map(|i| if hole(i) { INSIDE } else { KNOWN }));
        let holes = self.flags.iter().filter(|f| **f == INSIDE).count();
        if holes == 0 {
            return Ok(0);
        }
        ensure!(
            holes < w * h,
            "inpaint: the {width}×{height} image has no valid pixel to fill from"
        );
        self.t.clear();
        self.t.extend(
            self.flags
                .iter()
                .map(|f| if *f == INSIDE { 1e6 } else { 0.0 }),
        );
        self.vgrad.clear();
        self.vgrad.resize(w * h, [f32::NAN; 2]);
        self.heap.clear();
        let mut heap = BinaryHeap::from(std::mem::take(&mut self.heap));
        // Known pixels that touch a hole start the front.
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if self.flags[i] != KNOWN {
                    continue;
                }
                let touches = (x > 0 && self.flags[i - 1] == INSIDE)
                    || (x + 1 < w && self.flags[i + 1] == INSIDE)
                    || (y > 0 && self.flags[i - w] == INSIDE)
                    || (y + 1 < h && self.flags[i + w] == INSIDE);
                if touches {
                    self.flags[i] = BAND;
                    heap.push(Entry {
                        t: 0.0,
                        idx: i as u32,
                    });
                }
            }
        }
        let mut filled = 0;
        while let Some(Entry { idx, .. }) = heap.pop() {
            let i = idx as usize;
            if self.flags[i] == KNOWN {
                continue;
            }
            self.flags[i] = KNOWN;
            let (x, y) = (i % w, i / w);
            let neighbours = [
                (x > 0).then(|| i - 1),
                (x + 1 < w).then(|| i + 1),
                (y > 0).then(|| i - w),
                (y + 1 < h).then(|| i + w),
            ];
            for n in neighbours.into_iter().flatten() {
                if self.flags[n] != INSIDE {
                    continue;
                }
                let t = self.arrival(n, w, h);
                self.t[n] = t;
                values[n] = self.fill_value(values, n, w, h);
                self.flags[n] = BAND;
                filled += 1;
                heap.push(Entry { t, idx: n as u32 });
            }
        }
        self.heap = heap.into_vec();
        Ok(filled)
    }

    fn prepare_window(&mut self, radius: u32) {
        if self.window_radius == radius && !self.window.is_empty() {
            return;
        }
        let r = radius.max(1) as i32;
        self.window.clear();
        for dy in -r..=r {
            for dx in -r..=r {
                let d2 = (dx * dx + dy * dy) as f32;
                if (dx, dy) != (0, 0) && d2 <= (r * r) as f32 {
                    self.window.push(Offset {
                        dx,
                        dy,
                        inv_d2: 1.0 / d2,
                        inv_d: 1.0 / d2.sqrt(),
                    });
                }
            }
        }
        self.window_radius = radius;
    }

    /// Smallest eikonal solution over the four quadrants of non-hole neighbours.
    fn arrival(&self, i: usize, w: usize, h: usize) -> f32 {
        let (x, y) = (i % w, i / w);
        let t_at = |j: usize| {
            if self.flags[j] == INSIDE {
                1e6
            } else {
                self.t[j]
            }
        };
        let left = if x > 0 { t_at(i - 1) } else { 1e6 };
        let right = if x + 1 < w { t_at(i + 1) } else { 1e6 };
        let up = if y > 0 { t_at(i - w) } else { 1e6 };
        let down = if y + 1 < h { t_at(i + w) } else { 1e6 };
        let horizontal = left.min(right);
        let vertical = up.min(down);
        solve_eikonal(horizontal, vertical)
    }

    /// Telea-weighted mean of the known pixels around hole pixel `i` (whose T is set).
    fn fill_value(&mut self, values: &[f32], i: usize, w: usize, h: usize) -> f32 {
        let (x, y) = ((i % w) as i32, (i / w) as i32);
        let ti = self.t[i];
        // ∇T by central (or one-sided) differences over non-hole neighbours.
        let grad = |a: Option<usize>, b: Option<usize>| -> f32 {
            let ok = |j: Option<usize>| j.filter(|&j| self.flags[j] != INSIDE);
            match (ok(a), ok(b)) {
                (Some(a), Some(b)) => (self.t[b] - self.t[a]) * 0.5,
                (Some(a), None) => ti - self.t[a],
                (None, Some(b)) => self.t[b] - ti,
                (None, None) => 0.0,
            }
        };
        let (xu, yu) = (x as usize, y as usize);
        let gx = grad((xu > 0).then(|| i - 1), (xu + 1 < w).then(|| i + 1));
        let gy = grad((yu > 0).then(|| i - w), (yu + 1 < h).then(|| i + w));
        let (mut sum, mut wsum) = (0.0f32, 0.0f32);
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        let r = self.window_radius.max(1) as i32;
        let interior = x >= r && y >= r && x + r < w as i32 && y + r < h as i32;
        for k in 0..self.window.len() {
            let o = self.window[k];
            let (qx, qy) = (x + o.dx, y + o.dy);
            if !interior && (qx < 0 || qy < 0 || qx >= w as i32 || qy >= h as i32) {
                continue;
            }
            let q = qy as usize * w + qx as usize;
            if self.flags[q] == INSIDE {
                continue;
            }
            // r = p − q; direction weight |r·∇T| / |r| (floored so that flat fronts still fill).
            let (rx, ry) = (-o.dx as f32, -o.dy as f32);
            let dir = ((rx * gx + ry * gy).abs() * o.inv_d).max(1e-3);
            let lev = 1.0 / (1.0 + (self.t[q] - ti).abs());
            let wq = dir * o.inv_d2 * lev;
            let vq = values[q];
            let mut g = self.vgrad[q];
            if g[0].is_nan() {
                g = self.value_gradient(values, q, w, h);
                self.vgrad[q] = g;
            }
            sum += wq * (vq + g[0] * rx + g[1] * ry);
            wsum += wq;
            lo = lo.min(vq);
            hi = hi.max(vq);
        }
        if wsum > 0.0 {
            (sum / wsum).clamp(lo, hi)
        } else {
            0.0
        }
    }

    /// Slope-limited gradient of the known values at pixel `q`: per axis the smaller of the two
    /// one-sided differences when they agree in sign (minmod), else zero; a single known side
    /// is used as is. The limiter keeps depth edges from being extrapolated across.
    fn value_gradient(&self, values: &[f32], q: usize, w: usize, h: usize) -> [f32; 2] {
        let (x, y) = (q % w, q / w);
        let known = |j: usize| self.flags[j] != INSIDE;
        let vq = values[q];
        let axis = |a: Option<usize>, b: Option<usize>| -> f32 {
            let back = a.filter(|&j| known(j)).map(|j| vq - values[j]);
            let fwd = b.filter(|&j| known(j)).map(|j| values[j] - vq);
            match (back, fwd) {
                (Some(a), Some(b)) if a * b > 0.0 => {
                    if a.abs() < b.abs() {
                        a
                    } else {
                        b
                    }
                }
                (Some(_), Some(_)) | (None, None) => 0.0,
                (Some(a), None) => a,
                (None, Some(b)) => b,
            }
        };
        [
            axis((x > 0).then(|| q - 1), (x + 1 < w).then(|| q + 1)),
            axis((y > 0).then(|| q - w), (y + 1 < h).then(|| q + w)),
        ]
    }
}

/// True for depth values that count as missing: zero, negative or not finite.
pub fn is_missing(d: f32) -> bool {
    !(d.is_finite() && d > 0.0)
}

/// Fills missing depth (see [`is_missing`]) in a meter depth image, in place; returns how many
/// pixels were filled.
pub fn inpaint_depth(
    depth: &mut [f32],
    width: u32,
    height: u32,
    options: InpaintOptions,
) -> Result<usize> {
    let holes: Vec<bool> = depth.iter().map(|d| is_missing(*d)).collect();
    Inpainter::new().inpaint_masked(depth, |i| holes[i], width, height, options)
}

/// Fills a millimeter depth image in place: pixels equal to any of `invalid` (for example 0 and
/// 65535) are missing. Returns how many pixels were filled.
pub fn inpaint_depth_mm(
    depth: &mut [u16],
    width: u32,
    height: u32,
    invalid: &[u16],
    options: InpaintOptions,
) -> Result<usize> {
    let mut values: Vec<f32> = depth.iter().map(|d| *d as f32).collect();
    let filled = Inpainter::new().inpaint_masked(
        &mut values,
        |i| invalid.contains(&depth[i]),
        width,
        height,
        options,
    )?;
    for (d, v) in depth.iter_mut().zip(&values) {
        *d = v.round().clamp(1.0, 65534.0) as u16;
    }
    Ok(filled)
}

/// Counts of one file inpainting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InpaintReport {
    pub width: u32,
    pub height: u32,
    pub filled: usize,
}

/// Inpaints a depth image file: a 16-bit millimeter PNG (0 and 65535 missing) or a float EXR in
/// meters (0 / non-finite missing). The output format follows the output's extension
/// (`.png` → 16-bit mm, `.exr` → meters).
pub fn inpaint_file(input: &Path, output: &Path, options: InpaintOptions) -> Result<InpaintReport> {
    let bytes = std::fs::read(input).with_context(|| format!("reading {}", input.display()))?;
    let ext = |p: &Path| {
        p.extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .unwrap_or_default()
    };
    let (width, height, mut meters) = match ext(input).as_str() {
        "png" => {
            let plane = crate::shard::decode_depth_png(&bytes)
                .with_context(|| format!("decoding {}", input.display()))?;
            let m = plane
                .data
                .iter()
                .map(|&d| {
                    if d == 0 || d == 65535 {
                        0.0
                    } else {
                        d as f32 * 1e-3
                    }
                })
                .collect::<Vec<f32>>();
            (plane.width, plane.height, m)
        }
        "exr" => {
            let plane = crate::shard::decode_depth_exr(&bytes)
                .with_context(|| format!("decoding {}", input.display()))?;
            (plane.width, plane.height, plane.data)
        }
        other => anyhow::bail!(
            "{}: unsupported depth image extension {other:?} (expected .png or .exr)",
            input.display()
        ),
    };
    let filled = inpaint_depth(&mut meters, width, height, options)
        .with_context(|| format!("inpainting {}", input.display()))?;
    let encoded = match ext(output).as_str() {
        "png" => crate::shard::encode_depth_png(&meters, width, height)?,
        "exr" => crate::shard::encode_depth_exr(&meters, width, height)?,
        other => anyhow::bail!(
            "{}: unsupported output extension {other:?} (expected .png or .exr)",
            output.display()
        ),
    };
    crate::shard::write_atomic(output, &encoded)
        .with_context(|| format!("writing {}", output.display()))?;
    Ok(InpaintReport {
        width,
        height,
        filled,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eikonal_solution_matches_the_grid_distances() {
        assert_eq!(solve_eikonal(0.0, 1e6), 1.0);
        let t = solve_eikonal(0.0, 0.0);
        assert!((t - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6);
        assert!(solve_eikonal(1.0, 1.5) > 1.5);
    }

    #[test]
    fn fills_a_ramp_within_its_range_and_leaves_known_pixels() {
        let (w, h) = (40u32, 30u32);
        let truth: Vec<f32> = (0..w * h)
            .map(|i| 1.0 + 0.01 * (i % w) as f32 + 0.02 * (i / w) as f32)
            .collect();
        let mut d = truth.clone();
        for y in 10..20 {
            for x in 12..25 {
                d[y * w as usize + x] = 0.0;
            }
        }
        let n = inpaint_depth(&mut d, w, h, InpaintOptions::default()).unwrap();
        assert_eq!(n, 130);
        let mut max_err = 0.0f32;
        for (i, (a, b)) in d.iter().zip(&truth).enumerate() {
            let (x, y) = (i % w as usize, i / w as usize);
            if (10..20).contains(&y) && (12..25).contains(&x) {
                max_err = max_err.max((a - b).abs());
                // Bounded by the known pixels within the radius (x in 9..=27, y in 7..=22).
                let (lo, hi) = (1.0 + 0.09 + 0.14, 1.0 + 0.27 + 0.44);
                assert!((lo - 1e-5..=hi + 1e-5).contains(a), "{a}");
            } else {
                assert_eq!(a, b);
            }
        }
        assert!(max_err < 0.06, "{max_err}");
    }

    #[test]
    fn bad_input_is_an_error() {
        let mut d = vec![0.0f32; 12];
        assert!(inpaint_depth(&mut d, 4, 3, InpaintOptions::default()).is_err());
        assert!(inpaint_depth(&mut d, 5, 3, InpaintOptions::default()).is_err());
    }

    #[test]
    fn a_depth_step_through_a_hole_stays_a_step() {
        // Left half at 1 m, right half at 3 m; a 12×12 hole centred on the step.
        let (w, h) = (40u32, 40u32);
        let truth: Vec<f32> = (0..w * h)
            .map(|i| if i % w < 20 { 1.0 } else { 3.0 })
            .collect();
        let mut d = truth.clone();
        for y in 14..26 {
            for x in 14..26 {
                d[y * w as usize + x] = 0.0;
            }
        }
        inpaint_depth(&mut d, w, h, InpaintOptions::default()).unwrap();
        let mut blended = 0;
        for y in 14..26 {
            for x in 14..26 {
                let v = d[y * w as usize + x];
                assert!((1.0..=3.0).contains(&v));
                if (v - 1.0).abs() > 0.1 && (v - 3.0).abs() > 0.1 {
                    blended += 1;
                }
                // Away from the step the fill takes its own side's depth.
                if x < 17 {
                    assert!((v - 1.0).abs() < 0.1, "{x},{y}: {v}");
                }
                if x > 22 {
                    assert!((v - 3.0).abs() < 0.1, "{x},{y}: {v}");
                }
            }
        }
        // Mixtures of the two sides stay in a band of at most 4 of the hole's 12 columns.
        assert!(blended <= 48, "{blended} blended pixels");
    }
}
