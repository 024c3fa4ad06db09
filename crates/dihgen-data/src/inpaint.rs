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
//!
//! Each 4-connected hole region is marched on its own, in the raster order of its first pixel
//! (OpenCV marches all regions at once); a region within `radius` of one filled before it reads
//! that region's fill as known. Only the holes' bounding box, grown past the window's reach, is
//! processed, which gives the same fill as the whole image.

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

/// `flags` value of a pixel without a value yet (a hole not filled); 0 for the others.
const HOLE: u8 = 1;
/// `flags` bit of the pixels of the hole region being collected, and of its front.
const REGION: u8 = 2;

/// Width of one bucket of the arrival-time queue, pixels. Pixels are processed bucket by
/// bucket, first in first out within a bucket, so the marching order deviates from the exact
/// arrival order by less than this (an "untidy" priority queue, as in Yatziv et al. 2006,
/// "O(N) implementation of the fast marching algorithm").
const BUCKET: f32 = 0.125;
/// Arrival time of a hole not reached yet.
const FAR: f32 = 1e6;
/// Buckets in the ring: a new arrival time is at most 1 above the one being processed.
const RING: usize = 16;

/// One offset of the fill window with its precomputed weights.
#[derive(Debug, Clone, Copy)]
struct Offset {
    dx: i32,
    dy: i32,
    /// Linear index offset `dy · width + dx` for the current width.
    di: isize,
    /// r = p − q as floats.
    rx: f32,
    ry: f32,
    /// r / |r|, for the direction weight.
    rx_unit: f32,
    ry_unit: f32,
    inv_d2: f32,
}

/// Reusable inpainting state: keeps its buffers between frames so that repeated calls (one per
/// training sample) do not allocate.
#[derive(Debug, Default)]
pub struct Inpainter {
    /// [`HOLE`] for holes not filled yet, else 0 ([`REGION`] marks a region being collected).
    flags: Vec<u8>,
    /// Arrival time per pixel: 0 for original pixels, the marching time for filled ones,
    /// [`FAR`] for holes not filled yet (so `FAR − t` tells the vectorised sums which pixels
    /// have a value, see [`has_value`]).
    t: Vec<f32>,
    /// Slope-limited value gradient per pixel (x and y): of the original values for original
    /// pixels within reach of a hole, and for a filled pixel as of when it was filled. Pixels
    /// beyond the reach of every hole keep whatever they held (finite; never weighted).
    gx: Vec<f32>,
    gy: Vec<f32>,
    holes: Vec<u32>,
    /// Flood-fill stack of [`Self::region_front`].
    stack: Vec<u32>,
    /// The holes' bounding box (grown) when that is filled instead of the whole image.
    crop: Vec<f32>,
    /// Per row, the columns from its first to past its last hole (empty: `[0, 0]`).
    hole_cols: Vec<[usize; 2]>,
    /// Ring of FIFO buckets of the arrival-time queue.
    buckets: Vec<Vec<u32>>,
    window: Vec<Offset>,
    /// The window as rows of 8 lanes (dx = −3 ..= 4) for the vectorised interior sum, when
    /// the radius is at most 3.
    lanes: Vec<LaneRow>,
    window_radius: u32,
    window_width: usize,
}

/// 8 lanes of the fill window: one row (`dy[0] == dy[1]`) for dx = −3 ..= 4, or the two
/// outermost rows, whose only offset is dx = 0, as two halves for dx = −3 ..= 0 (lanes 0–3 in row
/// `dy[0]`, 4–7 in row `dy[1]`). Lanes outside the disk (and the centre) have zero weights.
#[derive(Debug, Clone, Copy, Default)]
struct LaneRow {
    dy: [i32; 2],
    /// r = p − q.
    rx: [f32; 8],
    ry: [f32; 8],
    /// r / |r|, for the direction weight.
    rx_unit: [f32; 8],
    ry_unit: [f32; 8],
    inv_d2: [f32; 8],
    /// 1e30 for lanes in the disk, else 0 (see [`window_sum`]).
    inside_far: [f32; 8],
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
        self.inpaint_with(values, |i, _| hole(i), [width, height], options, march)
    }

    /// Fills the missing pixels of a meter depth image (see [`is_missing`]) in place; returns
    /// how many were filled.
    pub(crate) fn inpaint_missing(
        &mut self,
        depth: &mut [f32],
        width: u32,
        height: u32,
        options: InpaintOptions,
    ) -> Result<usize> {
        self.inpaint_with(depth, |_, d| is_missing(d), [width, height], options, march)
    }

    /// [`Self::inpaint_masked`] with the given march (the dispatched one, or for tests the
    /// baseline build).
    fn inpaint_with(
        &mut self,
        values: &mut [f32],
        hole: impl Fn(usize, f32) -> bool,
        [width, height]: [u32; 2],
        options: InpaintOptions,
        march: fn(&mut Inpainter, &mut [f32], usize, usize) -> usize,
    ) -> Result<usize> {
        let (w, h) = (width as usize, height as usize);
        ensure!(
            values.len() == w * h,
            "inpaint: image has {} pixels, expected {width}×{height} = {}",
            values.len(),
            w * h
        );
        let Some([x0, x1, y0, y1]) = self.flag_holes(values, hole, w, h) else {
            return Ok(0);
        };
        // A fill reads pixels up to the window's reach (and their neighbours) from a hole, so
        // the holes' bounding box grown by more than that is filled exactly as the whole image
        // is, at the cost of the box.
        let m = options.radius.max(4) as usize + 1;
        let [cx0, cx1, cy0, cy1] = [
            x0.saturating_sub(m),
            (x1 + m).min(w),
            y0.saturating_sub(m),
            (y1 + m).min(h),
        ];
        let (cw, ch) = (cx1 - cx0, cy1 - cy0);
        if 2 * cw * ch > w * h {
            return self.inpaint_image(values, [w, h], options, march);
        }
        // The box's values, and its flags moved to the front of the flags (row by row, each
        // to an index no later than its own).
        let mut crop = std::mem::take(&mut self.crop);
        crop.clear();
        for y in cy0..cy1 {
            crop.extend_from_slice(&values[y * w + cx0..y * w + cx1]);
            let to = (y - cy0) * cw;
            self.flags.copy_within(y * w + cx0..y * w + cx1, to);
        }
        let filled = self.inpaint_image(&mut crop, [cw, ch], options, march);
        for (y, row) in (cy0..cy1).zip(crop.chunks_exact(cw)) {
            values[y * w + cx0..y * w + cx1].copy_from_slice(row);
        }
        self.crop = crop;
        filled
    }

    /// [`Self::inpaint_with`] on the whole `w × h` image, whose holes `flags` holds.
    fn inpaint_image(
        &mut self,
        values: &mut [f32],
        [w, h]: [usize; 2],
        options: InpaintOptions,
        march: fn(&mut Inpainter, &mut [f32], usize, usize) -> usize,
    ) -> Result<usize> {
        self.mark_holes(values, w, h);
        let holes = self.holes.len();
        if holes == 0 {
            return Ok(0);
        }
        ensure!(
            holes < w * h,
            "inpaint: the {w}×{h} image has no valid pixel to fill from"
        );
        self.prepare_window(options.radius, w);
        self.original_gradients(values, w, h);
        self.buckets.resize_with(RING, Vec::new);
        // One march per connected hole region, so that a march's working set is its region
        // and not every region of the image at once.
        let mut filled = 0;
        let mut front = std::mem::take(&mut self.buckets[0]);
        for k in 0..self.holes.len() {
            let seed = self.holes[k] as usize;
            if self.flags[seed] == HOLE {
                front.clear();
                self.region_front(seed, w, h, &mut front);
                self.buckets[0] = front;
                filled += march(self, values, w, h);
                front = std::mem::take(&mut self.buckets[0]);
            }
        }
        self.buckets[0] = front;
        Ok(filled)
    }

    /// Marks the holes 4-connected to hole `seed` as [`REGION`] and collects the pixels with a
    /// value beside them (the region's marching front).
    fn region_front(&mut self, seed: usize, w: usize, h: usize, front: &mut Vec<u32>) {
        let mut stack = std::mem::take(&mut self.stack);
        stack.clear();
        stack.push(seed as u32);
        self.flags[seed] |= REGION;
        while let Some(i) = stack.pop() {
            let i = i as usize;
            let (x, y) = (i % w, i / w);
            for (ok, n) in [
                (y > 0, i.wrapping_sub(w)),
                (x > 0, i.wrapping_sub(1)),
                (x + 1 < w, i + 1),
                (y + 1 < h, i + w),
            ] {
                if !ok {
                    continue;
                }
                match self.flags[n] {
                    HOLE => {
                        self.flags[n] = HOLE | REGION;
                        stack.push(n as u32);
                    }
                    0 => {
                        self.flags[n] = REGION;
                        front.push(n as u32);
                    }
                    _ => {}
                }
            }
        }
        for &n in front.iter() {
            self.flags[n as usize] = 0;
        }
        self.stack = stack;
    }

    /// The flags of a `w × h` image ([`HOLE`] where `hole` says so) and the columns and rows
    /// `[x0, x1, y0, y1)` its holes span, `None` without holes.
    fn flag_holes(
        &mut self,
        values: &[f32],
        hole: impl Fn(usize, f32) -> bool,
        w: usize,
        h: usize,
    ) -> Option<[usize; 4]> {
        self.flags.resize(w * h, 0);
        let (mut x0, mut x1, mut y0, mut y1) = (usize::MAX, 0, usize::MAX, 0);
        for (y, (flags, row)) in self
            .flags
            .chunks_exact_mut(w.max(1))
            .zip(values.chunks_exact(w.max(1)))
            .enumerate()
            .take(h)
        {
            // Flags first (vectorises for simple predicates), then a word-wise search.
            for ((x, f), &v) in flags.iter_mut().enumerate().zip(row) {
                *f = if hole(y * w + x, v) { HOLE } else { 0 };
            }
            if let Some([first, end]) = set_span(flags) {
                (x0, x1) = (x0.min(first), x1.max(end));
                (y0, y1) = (y0.min(y), y + 1);
            }
        }
        (y0 < y1).then_some([x0, x1, y0, y1])
    }

    /// One pass per row over the flagged `w × h` image: the times (0, or [`FAR`] for holes),
    /// hole values set to 0 (so that the window sums never see a non-finite value), the hole
    /// list in raster order and each row's hole columns.
    fn mark_holes(&mut self, values: &mut [f32], w: usize, h: usize) {
        self.flags.truncate(w * h);
        self.t.resize(w * h, 0.0);
        self.gx.resize(w * h, 0.0);
        self.gy.resize(w * h, 0.0);
        self.holes.clear();
        self.hole_cols.clear();
        for y in 0..h {
            let row = y * w..(y + 1) * w;
            let flags = &self.flags[row.clone()];
            for (t, f) in self.t[row.clone()].iter_mut().zip(flags) {
                *t = f32::from(*f) * FAR;
            }
            let first = self.holes.len();
            push_set(flags, y * w, &mut self.holes);
            let found = &self.holes[first..];
            for &i in found {
                values[i as usize] = 0.0;
            }
            self.hole_cols.push(match (found.first(), found.last()) {
                (Some(&a), Some(&b)) => [a as usize - y * w, b as usize - y * w + 1],
                _ => [0, 0],
            });
        }
    }

    /// The union of the hole columns of rows `y − reach ..= y + reach`, widened by `widen`
    /// and clipped to the image (empty when those rows have no hole).
    fn cols_near(&self, y: usize, reach: usize, widen: usize, w: usize) -> [usize; 2] {
        let rows =
            &self.hole_cols[y.saturating_sub(reach)..(y + reach + 1).min(self.hole_cols.len())];
        let (lo, hi) = rows
            .iter()
            .filter(|c| c[0] < c[1])
            .fold((usize::MAX, 0), |(lo, hi), c| (lo.min(c[0]), hi.max(c[1])));
        if lo >= hi {
            return [0, 0];
        }
        [lo.saturating_sub(widen), (hi + widen).min(w)]
    }

    /// The value gradients of the original pixels that a window sum can read: those within the
    /// window's rows and lanes of some hole.
    fn original_gradients(&mut self, values: &[f32], w: usize, h: usize) {
        let r = self.window_radius.max(1) as usize;
        for y in 0..h {
            let [x0, x1] = self.cols_near(y, r, r.max(4), w);
            if x0 >= x1 {
                continue;
            }
            gradient_row(
                values,
                &self.t,
                [w, h],
                y,
                [x0, x1],
                &mut self.gx,
                &mut self.gy,
            );
            for x in [0, w - 1] {
                if (x0..x1).contains(&x) {
                    let q = y * w + x;
                    [self.gx[q], self.gy[q]] = self.value_gradient(values, q, w, h);
                }
            }
        }
    }

    fn prepare_window(&mut self, radius: u32, width: usize) {
        if self.window_radius == radius && self.window_width == width && !self.window.is_empty() {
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
                        di: dy as isize * width as isize + dx as isize,
                        rx: -dx as f32,
                        ry: -dy as f32,
                        rx_unit: -dx as f32 / d2.sqrt(),
                        ry_unit: -dy as f32 / d2.sqrt(),
                        inv_d2: 1.0 / d2,
                    });
                }
            }
        }
        self.lanes.clear();
        if r <= 3 {
            let full = (1 - r..r).map(|dy| ([dy, dy], [-3, 1]));
            for (dy, dx0) in full.chain([([-r, r], [-3, -3])]) {
                let mut row = LaneRow {
                    dy,
                    ..Default::default()
                };
                for l in 0..8 {
                    let (dx, dy) = (dx0[l / 4] + (l % 4) as i32, dy[l / 4]);
                    let d2 = (dx * dx + dy * dy) as f32;
                    if (dx, dy) != (0, 0) && d2 <= (r * r) as f32 {
                        row.rx[l] = -dx as f32;
                        row.ry[l] = -dy as f32;
                        row.rx_unit[l] = -dx as f32 / d2.sqrt();
                        row.ry_unit[l] = -dy as f32 / d2.sqrt();
                        row.inv_d2[l] = 1.0 / d2;
                        row.inside_far[l] = 1e30;
                    }
                }
                self.lanes.push(row);
            }
        }
        self.window_radius = radius;
        self.window_width = width;
    }

    /// Arrival time of pixel `j`: 0 for original pixels, [`FAR`] for holes not filled yet.
    #[inline(always)]
    fn time(&self, j: usize) -> f32 {
        self.t[j]
    }

    /// Smallest eikonal solution over the four quadrants of non-hole neighbours.
    #[inline(always)]
    fn arrival(&self, i: usize, w: usize, h: usize) -> f32 {
        let (x, y) = (i % w, i / w);
        let left = if x > 0 { self.time(i - 1) } else { FAR };
        let right = if x + 1 < w { self.time(i + 1) } else { FAR };
        let up = if y > 0 { self.time(i - w) } else { FAR };
        let down = if y + 1 < h { self.time(i + w) } else { FAR };
        solve_eikonal(left.min(right), up.min(down))
    }

    /// ∇T along one axis at pixel `i` (time `ti`) from its neighbours `a` (before) and `b`
    /// (after): central difference when both have a value, one-sided otherwise.
    #[inline(always)]
    fn time_gradient(&self, ti: f32, a: Option<usize>, b: Option<usize>) -> f32 {
        let a = a.filter(|&j| self.flags[j] & HOLE == 0);
        let b = b.filter(|&j| self.flags[j] & HOLE == 0);
        match (a, b) {
            (Some(a), Some(b)) => (self.time(b) - self.time(a)) * 0.5,
            (Some(a), None) => ti - self.time(a),
            (None, Some(b)) => self.time(b) - ti,
            (None, None) => 0.0,
        }
    }

    /// Telea-weighted mean of the pixels with a value around hole pixel `i` (whose T is set).
    #[inline(always)]
    fn fill_value(&self, values: &[f32], i: usize, w: usize, h: usize) -> f32 {
        let (x, y) = ((i % w) as i32, (i / w) as i32);
        let ti = self.t[i];
        let (xu, yu) = (x as usize, y as usize);
        let gx = self.time_gradient(ti, (xu > 0).then(|| i - 1), (xu + 1 < w).then(|| i + 1));
        let gy = self.time_gradient(ti, (yu > 0).then(|| i - w), (yu + 1 < h).then(|| i + w));
        // The 8-lane sum (radius ≤ 3) reads dx = −3 ..= 4 and dy = −r ..= r; elsewhere, and for
        // larger radii, the window is clipped to the image.
        let r = self.window_radius.max(1) as i32;
        let interior = x >= 3 && y >= r && x + 4 < w as i32 && y + r < h as i32;
        if self.lanes.is_empty() || !interior {
            return self.fill_value_clipped(values, i, w, h, [gx, gy], ti);
        }
        // A branch-free weighted sum (holes get weight 0), which avoids mispredicted branches on
        // the irregular hole pattern.
        let px = Pixels {
            t: &self.t,
            values,
            gx: &self.gx,
            gy: &self.gy,
        };
        window_sum(&px, &self.lanes, i, w, [gx, gy], ti)
    }

    /// [`Self::fill_value`] with the window clipped to the image: near the border, and for
    /// radii the 8-lane window sum does not cover.
    fn fill_value_clipped(
        &self,
        values: &[f32],
        i: usize,
        w: usize,
        h: usize,
        [gx, gy]: [f32; 2],
        ti: f32,
    ) -> f32 {
        let (x, y) = ((i % w) as i32, (i / w) as i32);
        let (mut sum, mut wsum) = (0.0f32, 0.0f32);
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for k in 0..self.window.len() {
            let o = self.window[k];
            let (qx, qy) = (x + o.dx, y + o.dy);
            if qx < 0 || qy < 0 || qx >= w as i32 || qy >= h as i32 {
                continue;
            }
            let q = (i as isize + o.di) as usize;
            let f = self.flags[q];
            if f & HOLE != 0 {
                continue;
            }
            let dir = (o.rx_unit * gx + o.ry_unit * gy).abs().max(1e-3);
            let lev = 1.0 / (1.0 + (self.t[q] - ti).abs());
            let wq = dir * o.inv_d2 * lev;
            let vq = values[q];
            let g = [self.gx[q], self.gy[q]];
            sum += wq * (vq + g[0] * o.rx + g[1] * o.ry);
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
    #[inline(always)]
    fn value_gradient(&self, values: &[f32], q: usize, w: usize, h: usize) -> [f32; 2] {
        let (x, y) = (q % w, q / w);
        let known = |j: usize| self.flags[j] & HOLE == 0;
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

/// Slope-limited difference along one axis (see [`Inpainter::value_gradient`]) from the
/// one-sided differences `back`, `fwd` and whether each side has a value (1 or 0).
#[inline(always)]
fn minmod(back: f32, fwd: f32, kb: f32, kf: f32) -> f32 {
    let smaller = if back.abs() < fwd.abs() { back } else { fwd };
    let both = if back * fwd > 0.0 { smaller } else { 0.0 };
    kb * kf * both + kb * (1.0 - kf) * back + kf * (1.0 - kb) * fwd
}

crate::simd::simd_dispatch!(
    /// Fast marching from the front in bucket 0 until its region is filled; returns how many
    /// pixels were filled. The whole march is one dispatched unit, so that the window sum is
    /// inlined into it.
    fn march => march_body(inp: &mut Inpainter, values: &mut [f32], w: usize, h: usize) -> usize
);

#[inline(always)]
fn march_body(inp: &mut Inpainter, values: &mut [f32], w: usize, h: usize) -> usize {
    let mut filled = 0;
    let mut current = 0usize;
    let mut level = 0u64;
    let mut pending = inp.buckets[0].len();
    while pending > 0 {
        let mut bucket = std::mem::take(&mut inp.buckets[current]);
        let mut k = 0;
        while k < bucket.len() {
            let i = bucket[k] as usize;
            k += 1;
            pending -= 1;
            let (x, y) = (i % w, i / w);
            for (ok, n) in [
                (x > 0, i.wrapping_sub(1)),
                (x + 1 < w, i + 1),
                (y > 0, i.wrapping_sub(w)),
                (y + 1 < h, i + w),
            ] {
                if !ok || inp.flags[n] & HOLE == 0 {
                    continue;
                }
                let t = inp.arrival(n, w, h);
                inp.t[n] = t;
                values[n] = inp.fill_value(values, n, w, h);
                inp.flags[n] = 0;
                [inp.gx[n], inp.gy[n]] = inp.value_gradient(values, n, w, h);
                filled += 1;
                // Times below the current bucket's end go to the current bucket.
                let b = ((t / BUCKET) as u64).max(level);
                debug_assert!(b - level < RING as u64);
                if b == level {
                    bucket.push(n as u32);
                } else {
                    inp.buckets[(b % RING as u64) as usize].push(n as u32);
                }
                pending += 1;
            }
        }
        bucket.clear();
        inp.buckets[current] = bucket;
        current = (current + 1) % RING;
        level += 1;
    }
    filled
}

/// 1 for a pixel with a value (time below [`FAR`]), 0 for a hole not filled yet.
#[inline(always)]
fn has_value(t: f32) -> f32 {
    let k = FAR - t;
    if k < 1.0 {
        k
    } else {
        1.0
    }
}

/// From the first to past the last nonzero byte of `bytes`, `None` when all are zero; tests
/// eight bytes at a time.
fn set_span(bytes: &[u8]) -> Option<[usize; 2]> {
    let word = |c: &[u8]| u64::from_le_bytes(c.try_into().unwrap_or_default());
    let head = bytes.len() / 8 * 8;
    let (words, tail) = bytes.split_at(head);
    let first = words
        .chunks_exact(8)
        .position(|c| word(c) != 0)
        .map(|k| 8 * k + word(&words[8 * k..8 * k + 8]).trailing_zeros() as usize / 8)
        .or_else(|| tail.iter().position(|b| *b != 0).map(|k| head + k))?;
    let last = match tail.iter().rposition(|b| *b != 0) {
        Some(k) => head + k,
        None => {
            let k = words.chunks_exact(8).rposition(|c| word(c) != 0)?;
            8 * k + 7 - word(&words[8 * k..8 * k + 8]).leading_zeros() as usize / 8
        }
    };
    Some([first, last + 1])
}

/// Appends `base + k` for each nonzero `bytes[k]`, in order; skips zeros eight at a time.
fn push_set(bytes: &[u8], base: usize, out: &mut Vec<u32>) {
    let mut chunks = bytes.chunks_exact(8);
    let mut x = base;
    for c in &mut chunks {
        let mut word = u64::from_le_bytes(c.try_into().unwrap_or_default());
        while word != 0 {
            let k = word.trailing_zeros() / 8;
            out.push((x + k as usize) as u32);
            word &= !(0xFF << (8 * k));
        }
        x += 8;
    }
    for (k, b) in chunks.remainder().iter().enumerate() {
        if *b != 0 {
            out.push((x + k) as u32);
        }
    }
}

crate::simd::simd_dispatch!(
    /// The value gradients of row `y`'s columns `cols` of a `w × h` image, border columns
    /// excepted (those are left to the caller). Values of holes must be finite.
    fn gradient_row => gradient_row_body(
        values: &[f32],
        t: &[f32],
        size: [usize; 2],
        y: usize,
        cols: [usize; 2],
        gx: &mut [f32],
        gy: &mut [f32],
    )
);

#[inline(always)]
fn gradient_row_body(
    values: &[f32],
    t: &[f32],
    [w, h]: [usize; 2],
    y: usize,
    [x0, x1]: [usize; 2],
    gx: &mut [f32],
    gy: &mut [f32],
) {
    let (a, b) = (x0.max(1), x1.min(w.saturating_sub(1)));
    if a >= b {
        return;
    }
    let n = b - a;
    /// Row `r` of `img` from column `a + dx − 1`, `n` pixels.
    fn span(img: &[f32], s: usize, n: usize) -> &[f32] {
        &img[s..s + n]
    }
    let at = |img, r: usize, dx: usize| span(img, r * w + a + dx - 1, n);
    let (vl, vc, vr) = (at(values, y, 0), at(values, y, 1), at(values, y, 2));
    let (tl, tr) = (at(t, y, 0), at(t, y, 2));
    let gxr = &mut gx[y * w + a..y * w + b];
    for j in 0..n {
        gxr[j] = minmod(
            vc[j] - vl[j],
            vr[j] - vc[j],
            has_value(tl[j]),
            has_value(tr[j]),
        );
    }
    let row = |r: usize| (at(values, r, 1), at(t, r, 1));
    let up = y.checked_sub(1).map(row);
    let down = (y + 1 < h).then(|| row(y + 1));
    let gyr = &mut gy[y * w + a..y * w + b];
    match (up, down) {
        (Some((vu, tu)), Some((vd, td))) => {
            for j in 0..n {
                gyr[j] = minmod(
                    vc[j] - vu[j],
                    vd[j] - vc[j],
                    has_value(tu[j]),
                    has_value(td[j]),
                );
            }
        }
        (Some((vu, tu)), None) => {
            for j in 0..n {
                gyr[j] = has_value(tu[j]) * (vc[j] - vu[j]);
            }
        }
        (None, Some((vd, td))) => {
            for j in 0..n {
                gyr[j] = has_value(td[j]) * (vd[j] - vc[j]);
            }
        }
        (None, None) => gyr.fill(0.0),
    }
}

/// The per-pixel state the window sum reads.
struct Pixels<'a> {
    /// Arrival times ([`FAR`] for holes, see [`has_value`]).
    t: &'a [f32],
    values: &'a [f32],
    gx: &'a [f32],
    gy: &'a [f32],
}

/// Telea's weighted mean over the window of interior hole pixel `i` (time `ti`, marching
/// normal `g`), 8 lanes per window row.
#[inline(always)]
fn window_sum(
    px: &Pixels,
    lanes: &[LaneRow],
    i: usize,
    w: usize,
    [gx, gy]: [f32; 2],
    ti: f32,
) -> f32 {
    // Arithmetic only (no branches or selects), so that each window row is one vector
    // operation per step: holes and lanes outside the disk have weight 0 through `has_value` and
    // `inv_d2`, and are pushed out of the min/max by `far` (1e30, else 0).
    let (mut sum, mut wsum) = ([0.0f32; 8], [0.0f32; 8]);
    let (mut lo, mut hi) = ([f32::INFINITY; 8], [f32::NEG_INFINITY; 8]);
    let mut add = |row: &LaneRow, [t, v, qx, qy]: [[f32; 8]; 4]| {
        for l in 0..8 {
            let known = has_value(t[l]);
            // Direction weight |r·∇T| / |r| (floored so that flat fronts still fill).
            let d = (row.rx_unit[l] * gx + row.ry_unit[l] * gy).abs();
            let dir = if d > 1e-3 { d } else { 1e-3 };
            let lev = 1.0 / (1.0 + (t[l] - ti).abs());
            let wq = known * dir * row.inv_d2[l] * lev;
            let est = v[l] + qx[l] * row.rx[l] + qy[l] * row.ry[l];
            sum[l] += wq * est;
            wsum[l] += wq;
            let far = 1e30 - known * row.inside_far[l];
            let (vlo, vhi) = (v[l] + far, v[l] - far);
            lo[l] = if vlo < lo[l] { vlo } else { lo[l] };
            hi[l] = if vhi > hi[l] { vhi } else { hi[l] };
        }
    };
    let start = |dy: i32| (i as isize + dy as isize * w as isize - 3) as usize;
    let Some((edge, rows)) = lanes.split_last() else {
        return 0.0;
    };
    for row in rows {
        let s = start(row.dy[0]);
        let at = |x: &[f32]| -> [f32; 8] { x[s..s + 8].try_into().unwrap_or([0.0; 8]) };
        add(row, [at(px.t), at(px.values), at(px.gx), at(px.gy)]);
    }
    let (a, b) = (start(edge.dy[0]), start(edge.dy[1]));
    let halves = |x: &[f32]| -> [f32; 8] {
        let mut o = [0.0; 8];
        o[..4].copy_from_slice(&x[a..a + 4]);
        o[4..].copy_from_slice(&x[b..b + 4]);
        o
    };
    add(
        edge,
        [
            halves(px.t),
            halves(px.values),
            halves(px.gx),
            halves(px.gy),
        ],
    );
    let total: f32 = wsum.iter().sum();
    if total > 0.0 {
        // No NaN can occur here (every term is finite), so plain comparisons fold the lanes.
        let lo = lo
            .iter()
            .fold(f32::INFINITY, |a, &b| if b < a { b } else { a });
        let hi = hi
            .iter()
            .fold(f32::NEG_INFINITY, |a, &b| if b > a { b } else { a });
        let mean = sum.iter().sum::<f32>() / total;
        if mean < lo {
            lo
        } else if mean > hi {
            hi
        } else {
            mean
        }
    } else {
        0.0
    }
}

/// True for depth values that count as missing: zero, negative or not finite.
#[inline(always)]
pub fn is_missing(d: f32) -> bool {
    // Two comparisons without a branch (NaN fails both), so that scans with it vectorise.
    !((d > 0.0) & (d < f32::INFINITY))
}

/// Fills missing depth (see [`is_missing`]) in a meter depth image, in place; returns how many
/// pixels were filled.
pub(crate) fn inpaint_depth(
    depth: &mut [f32],
    width: u32,
    height: u32,
    options: InpaintOptions,
) -> Result<usize> {
    Inpainter::new().inpaint_missing(depth, width, height, options)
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
            let plane = dihgen_format::codec::decode_depth_png(&bytes)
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
            let plane = dihgen_format::codec::decode_depth_exr(&bytes)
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
        "png" => dihgen_format::codec::encode_depth_png(&meters, width, height)?,
        "exr" => dihgen_format::codec::encode_depth_exr(&meters, width, height)?,
        other => anyhow::bail!(
            "{}: unsupported output extension {other:?} (expected .png or .exr)",
            output.display()
        ),
    };
    dihgen_format::atomic::write_atomic(output, &encoded)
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

    /// The `w × h` image whose pixel (x, y) is `f(x, y)`, row-major.
    fn image_of<T>(w: u32, h: u32, mut f: impl FnMut(u32, u32) -> T) -> Vec<T> {
        (0..w * h).map(|i| f(i % w, i / w)).collect()
    }

    #[test]
    fn every_vector_level_and_the_baseline_march_and_gradients_agree_bit_for_bit() {
        crate::simd::at_every_wide_level(march_and_gradients_agree_with_the_baseline);
    }

    fn march_and_gradients_agree_with_the_baseline() {
        // A real-looking frame: a slanted floor and a box, 25 % missing in blobs and specks.
        let (w, h) = (64u32, 48u32);
        let mut rng = dihgen_types::rng::Rng::new(5);
        let truth = image_of(w, h, |x, y| {
            let boxed = (20..40).contains(&x) && (10..30).contains(&y);
            if boxed {
                1.2
            } else {
                2.0 + 0.02 * y as f32 + 0.004 * x as f32
            }
        });
        let holes = image_of(w, h, |x, y| {
            (x as i32 - 38).pow(2) + (y as i32 - 20).pow(2) < 30 || rng.f64() < 0.18
        });
        let run = |march: fn(&mut Inpainter, &mut [f32], usize, usize) -> usize| {
            let mut d = truth.clone();
            Inpainter::new()
                .inpaint_with(
                    &mut d,
                    |i, _| holes[i],
                    [w, h],
                    InpaintOptions::default(),
                    march,
                )
                .unwrap();
            d.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        };
        assert_eq!(run(march), run(march_body));
        let (w, h) = (40usize, 30usize);
        let mut rng = dihgen_types::rng::Rng::new(5);
        let mut r = || rng.f64() as f32;
        let t: Vec<f32> = (0..w * h)
            .map(|_| if r() < 0.7 { 4.0 * r() } else { FAR })
            .collect();
        let values: Vec<f32> = (0..w * h).map(|_| 1.0 + 3.0 * r()).collect();
        let mut inp = Inpainter::new();
        let (mut ga, mut gb) = (vec![0.0; w * h], vec![0.0; w * h]);
        let (mut ha, mut hb) = (vec![0.0; w * h], vec![0.0; w * h]);
        for y in 0..h {
            gradient_row(&values, &t, [w, h], y, [0, w], &mut ga, &mut ha);
            gradient_row_body(&values, &t, [w, h], y, [0, w], &mut gb, &mut hb);
        }
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&ga), bits(&gb));
        assert_eq!(bits(&ha), bits(&hb));
        // The vectorised pass is the scalar slope-limited gradient.
        inp.flags = t.iter().map(|t| if *t == FAR { HOLE } else { 0 }).collect();
        for y in 0..h {
            for x in 1..w - 1 {
                let q = y * w + x;
                assert_eq!(
                    inp.value_gradient(&values, q, w, h),
                    [ga[q], ha[q]],
                    "({x}, {y})"
                );
            }
        }
    }

    #[test]
    fn eikonal_solution_matches_the_grid_distances() {
        assert_eq!(solve_eikonal(0.0, 1e6), 1.0);
        let t = solve_eikonal(0.0, 0.0);
        assert!((t - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6);
        assert!(solve_eikonal(1.0, 1.5) > 1.5);
    }

    /// A `w × h` depth ramp rising 1 cm per column and 2 cm per row from 1 m.
    fn ramp(w: u32, h: u32) -> Vec<f32> {
        image_of(w, h, |x, y| 1.0 + 0.01 * x as f32 + 0.02 * y as f32)
    }

    /// Sets the pixels `xs × ys` of the `w`-wide image `d` to 0 (no data).
    fn punch(d: &mut [f32], w: u32, xs: std::ops::Range<u32>, ys: std::ops::Range<u32>) {
        for y in ys {
            for x in xs.clone() {
                d[(y * w + x) as usize] = 0.0;
            }
        }
    }

    #[test]
    fn fills_a_ramp_within_its_range_and_leaves_known_pixels() {
        let (w, h) = (40u32, 30u32);
        let truth = ramp(w, h);
        let mut d = truth.clone();
        punch(&mut d, w, 12..25, 10..20);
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
    fn radii_beyond_the_lane_window_fill_through_the_clipped_sum() {
        let (w, h) = (48u32, 36u32);
        let clean = ramp(w, h);
        let mut d = clean.clone();
        punch(&mut d, w, 15..30, 10..20);
        let filled = inpaint_depth(&mut d, w, h, InpaintOptions { radius: 5 }).unwrap();
        assert_eq!(filled, 150);
        let (lo, hi) = (1.0, clean.iter().copied().fold(0.0, f32::max));
        for (v, c) in d.iter().zip(&clean) {
            assert!(*v >= lo && *v <= hi, "{v}");
            assert!((v - c).abs() < 0.05, "{v} vs {c}");
        }
    }

    #[test]
    fn a_reused_inpainter_gives_the_same_fill_as_a_fresh_one() {
        // Two differently sized frames through one inpainter, then the first again: stale
        // buffers (times, gradients) from earlier calls must not leak into a fill.
        let frame = |w: u32, h: u32, seed: u64| {
            let mut rng = dihgen_types::rng::Rng::new(seed);
            let d: Vec<f32> = (0..w * h)
                .map(|i| {
                    let v = 1.0 + 0.003 * (i % w) as f32 + 0.5 * ((i / w) as f32 / h as f32);
                    if rng.f64() < 0.2 {
                        0.0
                    } else {
                        v
                    }
                })
                .collect();
            d
        };
        let fresh = |mut d: Vec<f32>, w, h| {
            inpaint_depth(&mut d, w, h, InpaintOptions::default()).unwrap();
            d
        };
        let mut inp = Inpainter::new();
        let mut reused = |mut d: Vec<f32>, w, h| {
            let holes: Vec<bool> = d.iter().map(|v| is_missing(*v)).collect();
            inp.inpaint_masked(&mut d, |i| holes[i], w, h, InpaintOptions::default())
                .unwrap();
            d
        };
        let (a, b) = (frame(64, 48, 1), frame(50, 70, 2));
        let ra = reused(a.clone(), 64, 48);
        let rb = reused(b.clone(), 50, 70);
        let ra2 = reused(a.clone(), 64, 48);
        // Sparse holes: only the gradients near them are recomputed, the rest is stale.
        let mut c = ramp(64, 48);
        for (x, y) in (40..45)
            .flat_map(|x| (30..35).map(move |y| (x, y)))
            .chain([(2, 3), (63, 0)])
        {
            c[y * 64 + x] = 0.0;
        }
        let rc = reused(c.clone(), 64, 48);
        assert_eq!(ra, fresh(a, 64, 48));
        assert_eq!(ra2, ra);
        assert_eq!(rb, fresh(b, 50, 70));
        assert_eq!(rc, fresh(c, 64, 48));
        assert!(ra.iter().chain(&rc).all(|v| *v > 0.0));
    }

    #[test]
    fn holes_in_a_small_box_fill_exactly_as_over_the_whole_image() {
        // A step edge and slanted surfaces, with holes in a box well inside the image, and in
        // one touching its right border.
        let (w, h) = (120u32, 90u32);
        let mut rng = dihgen_types::rng::Rng::new(11);
        let image = image_of(w, h, |x, y| {
            let v = if x + y / 3 < 60 {
                1.5 + 0.01 * y as f32
            } else {
                3.0 - 0.004 * x as f32
            };
            let boxed = (50..64).contains(&x) && (30..41).contains(&y);
            let edge = x >= 112 && (5..12).contains(&y);
            if (boxed || edge) && rng.f64() < 0.6 {
                0.0
            } else {
                v
            }
        });
        for (radius, holes_in) in [(3, 0..w * h), (5, 0..w * 60)] {
            let options = InpaintOptions { radius };
            let holes = |i: usize, v: f32| holes_in.contains(&(i as u32)) && is_missing(v);
            let (mut a, mut b) = (image.clone(), image.clone());
            let filled = Inpainter::new()
                .inpaint_with(&mut a, holes, [w, h], options, march)
                .unwrap();
            let mut whole = Inpainter::new();
            let size = [w as usize, h as usize];
            whole.flag_holes(&b, holes, size[0], size[1]).unwrap();
            whole.inpaint_image(&mut b, size, options, march).unwrap();
            assert!(filled > 50, "{filled}");
            let differ = a.iter().zip(&b).filter(|(x, y)| x.to_bits() != y.to_bits());
            assert_eq!(differ.count(), 0, "radius {radius}");
        }
    }

    #[test]
    fn the_hole_scan_finds_every_hole_in_order() {
        let bytes = [0u8, 1, 0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1];
        let mut found = Vec::new();
        push_set(&bytes, 100, &mut found);
        assert_eq!(found, [101, 107, 108, 118]);
        assert_eq!(set_span(&bytes), Some([1, 19]));
        assert_eq!(set_span(&bytes[..18]), Some([1, 9]));
        assert_eq!(set_span(&bytes[2..7]), None);
        assert_eq!(set_span(&[0, 0, 0, 0, 0, 0, 0, 0, 0, 4]), Some([9, 10]));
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
