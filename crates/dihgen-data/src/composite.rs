//! Compositing a rendered body sample over a depth background through its silhouette mask.
//!
//! The body must lie in front of the background at every body pixel. When it does not, the
//! body is either moved toward the camera by scaling its depth (which, for a pinhole camera, is
//! scaling the body about the camera centre: every pixel and the mask stay put) or the pair is
//! rejected, as configured. Keypoint visibility is then recomputed against the composite.

use anyhow::{ensure, Result};

use dihgen_types::camera::Intrinsics;
use dihgen_types::sample::Keypoint;

/// A depth image with person mask and per-person keypoints (person `i` has mask id `i + 1`).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthSample {
    pub intrinsics: Intrinsics,
    /// Depth in meters, row-major, 0 = no data.
    pub depth: Vec<f32>,
    /// 0 background, k = person k.
    pub mask: Vec<u8>,
    /// Body-part map (`dihgen_types::part` ids, 0 = none), or empty for samples without one
    /// (schema 1), whose visibility falls back to the schema-1 depth test.
    pub parts: Vec<u8>,
    pub people: Vec<Vec<Keypoint>>,
}

impl DepthSample {
    /// Recomputes every person's keypoint visibility on this sample's buffers (person `i` has
    /// mask id `i + 1`), by [`dihgen_types::label::apply_visibility`].
    pub fn relabel(&mut self, tolerance: f32) {
        let surfaces = dihgen_types::label::Surfaces {
            width: self.intrinsics.width,
            depth: &self.depth,
            mask: &self.mask,
            parts: &self.parts,
        };
        for (i, person) in self.people.iter_mut().enumerate() {
            dihgen_types::label::apply_visibility(person, i as u8 + 1, &surfaces, tolerance);
        }
    }
}

impl DepthSample {
    /// One person of `depth` and `mask` whose only keypoint, the neck, is visible at `pixel`
    /// (camera point `camera`): the body of the compositing and pipeline tests.
    #[cfg(test)]
    pub(crate) fn neck_only(
        intrinsics: Intrinsics,
        depth: Vec<f32>,
        mask: Vec<u8>,
        camera: [f32; 3],
        pixel: [f32; 2],
    ) -> Self {
        let neck = Keypoint {
            name: "Neck".into(),
            world: [0.0; 3],
            camera,
            pixel,
            visibility: 2,
        };
        Self {
            intrinsics,
            depth,
            mask,
            parts: Vec::new(),
            people: vec![vec![neck]],
        }
    }
}

/// What to do when the background is in front of the body somewhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Conflict {
    /// Scale the body's depth down (toward the camera) so that it clears the background by
    /// `CompositeConfig::margin`; reject when the needed factor is below `min_scale`.
    MoveCloser { min_scale: f32 },
    /// Reject the pair.
    Reject,
}

/// Compositing settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompositeConfig {
    /// Required gap between the body and the background behind it, meters.
    pub margin: f32,
    pub conflict: Conflict,
    /// Depth-test tolerance for keypoint visibility, meters (as `LabelConfig`).
    pub visibility_tolerance: f32,
}

impl Default for CompositeConfig {
    fn default() -> Self {
        Self {
            margin: 0.05,
            conflict: Conflict::MoveCloser { min_scale: 0.5 },
            visibility_tolerance: dihgen_types::label::VISIBILITY_TOLERANCE_M,
        }
    }
}

/// Result of one composite.
#[derive(Debug, Clone, PartialEq)]
pub enum Composited {
    /// The composite and the depth scale applied to the body (1 when untouched).
    Done { sample: DepthSample, scale: f32 },
    /// The background is in front of the body and the policy rejects; `scale` is the factor
    /// that would have been needed.
    Rejected { scale: f32 },
}

/// Composites `body` over `background` (meters, 0 = no data, same size as the body).
pub fn composite(
    body: &DepthSample,
    background: &[f32],
    config: &CompositeConfig,
) -> Result<Composited> {
    let mut out = DepthSample {
        intrinsics: body.intrinsics,
        depth: Vec::new(),
        mask: Vec::new(),
        parts: Vec::new(),
        people: Vec::new(),
    };
    let bounds = mask_bounds(&body.mask, body.intrinsics.width as usize);
    match composite_into(body, bounds, background, config, &mut out)? {
        Some(scale) => Ok(Composited::Done { sample: out, scale }),
        None => Ok(Composited::Rejected {
            scale: needed_scale(body, background, config.margin, bounds, 0.0),
        }),
    }
}

/// The pixel index ranges, row by row, of `bounds` ([`MaskSpans::bounds`]) in a row-major
/// image `width` pixels wide; none for `None`.
fn bounded_rows(
    bounds: Option<[usize; 4]>,
    width: u32,
) -> impl Iterator<Item = std::ops::Range<usize>> {
    let w = width as usize;
    let [x0, x1, y0, y1] = bounds.unwrap_or([0; 4]);
    (y0..y1).map(move |y| y * w + x0..y * w + x1)
}

/// The smallest depth scale of the body's masked pixels within `bounds` (its mask bounds),
/// or some value below `stop_below` as soon as a row needs one (0 never stops).
fn needed_scale(
    body: &DepthSample,
    background: &[f32],
    margin: f32,
    bounds: Option<[usize; 4]>,
    stop_below: f32,
) -> f32 {
    let mut scale = 1.0f32;
    for r in bounded_rows(bounds, body.intrinsics.width) {
        if scale < stop_below {
            break;
        }
        scale = scale.min(row_scale(
            &body.mask[r.clone()],
            &body.depth[r.clone()],
            &background[r],
            margin,
        ));
    }
    scale
}

/// The smallest depth scale `config`'s conflict policy accepts (1 for `Reject`).
fn lowest_scale(config: &CompositeConfig) -> f32 {
    match config.conflict {
        Conflict::MoveCloser { min_scale } => min_scale.min(1.0),
        Conflict::Reject => 1.0,
    }
}

crate::simd::simd_dispatch!(
    /// The smallest depth scale that puts the masked pixels of one row `margin` in front of the
    /// background (1 when they already are).
    fn row_scale => row_scale_body(mask: &[u8], depth: &[f32], background: &[f32], margin: f32) -> f32
);

#[inline(always)]
fn row_scale_body(mask: &[u8], depth: &[f32], background: &[f32], margin: f32) -> f32 {
    // Eight independent running minima (branch-free, so it vectorises), then reduced.
    let mut lanes = [1.0f32; 8];
    let n = mask.len().min(depth.len()).min(background.len());
    let one = |m: u8, z: f32, b: f32| {
        let c = b - margin;
        if m != 0 && z > 0.0 && b > 0.0 && z > c {
            c / z
        } else {
            1.0
        }
    };
    let (m8, z8, b8) = (
        mask[..n].chunks_exact(8),
        depth[..n].chunks_exact(8),
        background[..n].chunks_exact(8),
    );
    let tail = n - n % 8;
    for ((m, z), b) in m8.zip(z8).zip(b8) {
        for (lane, ((&mj, &zj), &bj)) in lanes.iter_mut().zip(m.iter().zip(z).zip(b)) {
            let s = one(mj, zj, bj);
            *lane = if s < *lane { s } else { *lane };
        }
    }
    let mut scale = lanes.iter().copied().fold(1.0f32, f32::min);
    for i in tail..n {
        scale = scale.min(one(mask[i], depth[i], background[i]));
    }
    scale
}

crate::simd::simd_dispatch!(
    /// `out[i] = depth[i] · scale` where `mask[i]` is set (one row of the paste).
    fn paste_row => paste_row_body(mask: &[u8], depth: &[f32], scale: f32, out: &mut [f32])
);

#[inline(always)]
fn paste_row_body(mask: &[u8], depth: &[f32], scale: f32, out: &mut [f32]) {
    for ((d, &z), &m) in out.iter_mut().zip(depth).zip(mask) {
        *d = if m != 0 { z * scale } else { *d };
    }
}

/// Where a mask is set: the column span of each row and the bounding box. Computed once per
/// body and shared by compositing, sensor noise and pixel dropout, which all work only there.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MaskSpans {
    /// Per row, the columns `[first, last + 1)` of its nonzero pixels (`(w, 0)` when empty).
    pub rows: Vec<(u32, u32)>,
    /// `[x0, x1, y0, y1]` (half-open) around all of them, `None` when the mask is empty.
    pub bounds: Option<[usize; 4]>,
}

impl MaskSpans {
    /// The spans of `mask` (width `w`).
    pub fn of(mask: &[u8], w: usize) -> Self {
        let mut s = Self::default();
        s.fill(mask, w);
        s
    }

    /// Recomputes the spans for `mask` (width `w`), reusing the buffer.
    pub fn fill(&mut self, mask: &[u8], w: usize) {
        let w = w.max(1);
        self.rows.clear();
        let (mut x0, mut x1, mut y0, mut y1) = (w, 0, usize::MAX, 0);
        for (y, row) in mask.chunks_exact(w).enumerate() {
            let Some(first) = first_nonzero(row) else {
                self.rows.push((w as u32, 0));
                continue;
            };
            let last = last_nonzero(row).unwrap_or(first);
            self.rows.push((first as u32, last as u32 + 1));
            x0 = x0.min(first);
            x1 = x1.max(last + 1);
            y0 = y0.min(y);
            y1 = y + 1;
        }
        self.bounds = (x0 < x1).then_some([x0, x1, y0, y1]);
    }
}

crate::simd::simd_dispatch!(
    /// One row of [`composite_nearest_into`]: where the mask is set, the body's depth where it
    /// is nearer than the background (or the background has none), else the pixel leaves the
    /// mask.
    fn nearest_row => nearest_row_body(depth: &[f32], background: &[f32], out: &mut [f32], mask: &mut [u8])
);

#[inline(always)]
fn nearest_row_body(depth: &[f32], background: &[f32], out: &mut [f32], mask: &mut [u8]) {
    for (((o, m), &z), &b) in out
        .iter_mut()
        .zip(mask.iter_mut())
        .zip(depth)
        .zip(background)
    {
        let body = *m != 0;
        let nearer = b <= 0.0 || (z > 0.0 && z <= b);
        *o = if body && nearer { z } else { *o };
        *m = if body && !nearer { 0 } else { *m };
    }
}

/// Bounds `[x0, x1, y0, y1]` (half-open) of the nonzero pixels of a mask of width `w`, `None`
/// when it is empty.
pub(crate) fn mask_bounds(mask: &[u8], w: usize) -> Option<[usize; 4]> {
    MaskSpans::of(mask, w).bounds
}

/// Index of the first nonzero byte, skipping zero words eight bytes at a time.
pub(crate) fn first_nonzero(row: &[u8]) -> Option<usize> {
    let mut chunks = row.chunks_exact(8);
    let mut base = 0;
    for c in chunks.by_ref() {
        if u64::from_ne_bytes(c.try_into().unwrap_or([0; 8])) != 0 {
            return c.iter().position(|m| *m != 0).map(|p| base + p);
        }
        base += 8;
    }
    chunks
        .remainder()
        .iter()
        .position(|m| *m != 0)
        .map(|p| base + p)
}

/// Index of the last nonzero byte.
pub(crate) fn last_nonzero(row: &[u8]) -> Option<usize> {
    let tail = row.len() % 8;
    if let Some(p) = row[row.len() - tail..].iter().rposition(|m| *m != 0) {
        return Some(row.len() - tail + p);
    }
    let body = &row[..row.len() - tail];
    for (k, c) in body.chunks_exact(8).enumerate().rev() {
        if u64::from_ne_bytes(c.try_into().unwrap_or([0; 8])) != 0 {
            return c.iter().rposition(|m| *m != 0).map(|p| k * 8 + p);
        }
    }
    None
}

/// As [`composite`], writing into `out` (buffers reused); returns the body's depth scale, or
/// `None` when rejected (then `out` is unspecified). `bounds` are the body's mask bounds
/// ([`MaskSpans::bounds`]).
pub fn composite_into(
    body: &DepthSample,
    bounds: Option<[usize; 4]>,
    background: &[f32],
    config: &CompositeConfig,
    out: &mut DepthSample,
) -> Result<Option<f32>> {
    let k = body.intrinsics;
    let n = (k.width * k.height) as usize;
    ensure!(
        body.depth.len() == n && body.mask.len() == n,
        "composite: body images must be {}×{} ({n} pixels), got depth {} and mask {}",
        k.width,
        k.height,
        body.depth.len(),
        body.mask.len()
    );
    ensure!(
        background.len() == n,
        "composite: background has {} pixels, the body {}×{} has {n}",
        background.len(),
        k.width,
        k.height
    );
    let lowest = lowest_scale(config);
    let mut scale = needed_scale(body, background, config.margin, bounds, lowest);
    if scale < 1.0 {
        if scale < lowest {
            return Ok(None);
        }
        // Guard against rounding leaving a pixel exactly at the margin.
        scale *= 1.0 - 1e-6;
    } else {
        scale = 1.0;
    }
    out.intrinsics = k;
    // The background, then the body's pixels over it, within the body's bounds.
    out.depth.clear();
    out.depth.extend_from_slice(background);
    for r in bounded_rows(bounds, k.width) {
        paste_row(
            &body.mask[r.clone()],
            &body.depth[r.clone()],
            scale,
            &mut out.depth[r],
        );
    }
    out.mask.clear();
    out.mask.extend_from_slice(&body.mask);
    out.parts.clear();
    out.parts.extend_from_slice(&body.parts);
    out.people.clear();
    out.people.extend(body.people.iter().cloned());
    for person in &mut out.people {
        for kp in person.iter_mut() {
            for c in &mut kp.camera {
                *c *= scale;
            }
        }
    }
    out.relabel(config.visibility_tolerance);
    Ok(Some(scale))
}

/// Composites a body rendered for this very background (its camera stands on the background's
/// floor, as `render --backgrounds` draws them) by the nearest surface at every pixel: nothing
/// is moved, so the feet stay on the floor, and where the floor is a few millimetres in front
/// of the soles the floor wins and the pixel leaves the mask. `bounds` are the body's mask
/// bounds ([`MaskSpans::bounds`]).
pub(crate) fn composite_nearest_into(
    body: &DepthSample,
    bounds: Option<[usize; 4]>,
    background: &[f32],
    visibility_tolerance: f32,
    out: &mut DepthSample,
) -> Result<()> {
    let k = body.intrinsics;
    let n = (k.width * k.height) as usize;
    ensure!(
        body.depth.len() == n && body.mask.len() == n && background.len() == n,
        "composite: body ({}×{}: depth {}, mask {}) and background ({} pixels) differ in size",
        k.width,
        k.height,
        body.depth.len(),
        body.mask.len(),
        background.len()
    );
    out.intrinsics = k;
    out.depth.clear();
    out.depth.extend_from_slice(background);
    out.mask.clear();
    out.mask.extend_from_slice(&body.mask);
    out.parts.clear();
    out.parts.extend_from_slice(&body.parts);
    let parts = !out.parts.is_empty();
    for r in bounded_rows(bounds, k.width) {
        nearest_row(
            &body.depth[r.clone()],
            &background[r.clone()],
            &mut out.depth[r.clone()],
            &mut out.mask[r.clone()],
        );
        if parts {
            // Where the floor won, the pixel left the mask and its part goes with it.
            for (p, &m) in out.parts[r.clone()].iter_mut().zip(&out.mask[r]) {
                if m == 0 {
                    *p = 0;
                }
            }
        }
    }
    out.people.clear();
    out.people.extend(body.people.iter().cloned());
    out.relabel(visibility_tolerance);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mask_spans_give_each_row_and_the_bounds() {
        #[rustfmt::skip]
        let mask = [
            0, 0, 0, 0, 0,
            0, 1, 0, 2, 0,
            0, 0, 0, 0, 0,
            1, 0, 0, 0, 0,
        ];
        let s = MaskSpans::of(&mask, 5);
        assert_eq!(s.rows, [(5, 0), (1, 4), (5, 0), (0, 1)]);
        assert_eq!(s.bounds, Some([0, 4, 1, 4]));
        assert_eq!(mask_bounds(&mask, 5), s.bounds);
        assert_eq!(MaskSpans::of(&[0; 10], 5).bounds, None);
        // Rows longer than a word: the first and last set byte are found past it.
        let mut long = vec![0u8; 40];
        long[9] = 1;
        long[30] = 1;
        assert_eq!(MaskSpans::of(&long, 20).rows, [(9, 10), (10, 11)]);
    }

    #[test]
    fn nearest_surface_keeps_the_body_in_place_and_lets_the_floor_win_where_it_is_in_front() {
        let k = Intrinsics {
            width: 4,
            height: 1,
            ..Intrinsics::kinect_v2()
        };
        let b = DepthSample {
            intrinsics: k,
            depth: vec![0.0, 2.0, 2.0, 2.0],
            mask: vec![0, 1, 1, 1],
            parts: vec![0, 3, 4, 5],
            people: Vec::new(),
        };
        let mut out = b.clone();
        let bounds = mask_bounds(&b.mask, 4);
        composite_nearest_into(&b, bounds, &[3.0, 3.0, 1.99, 0.0], 0.12, &mut out).unwrap();
        assert_eq!(out.depth, [3.0, 2.0, 1.99, 2.0]);
        assert_eq!(out.mask, [0, 1, 0, 1]);
        assert_eq!(out.parts, [0, 3, 0, 5]);
        assert!(composite_nearest_into(&b, bounds, &[3.0; 3], 0.12, &mut out).is_err());
    }

    fn body(k: Intrinsics, z: f32) -> DepthSample {
        let n = (k.width * k.height) as usize;
        let mut depth = vec![0.0; n];
        let mut mask = vec![0; n];
        for y in 10..30 {
            for x in 12..20 {
                depth[y * k.width as usize + x] = z + 0.01 * x as f32;
                mask[y * k.width as usize + x] = 1;
            }
        }
        DepthSample::neck_only(k, depth, mask, [0.0, 0.0, z + 0.2], [15.0, 12.0])
    }

    fn k() -> Intrinsics {
        Intrinsics {
            width: 32,
            height: 40,
            fx: 30.0,
            fy: 30.0,
            cx: 15.5,
            cy: 19.5,
        }
    }

    /// `b` composited over `bg` with the default configuration, which must not reject it:
    /// the sample and the body's scale.
    fn done(b: &DepthSample, bg: &[f32]) -> (DepthSample, f32) {
        match composite(b, bg, &CompositeConfig::default()).unwrap() {
            Composited::Done { sample, scale } => (sample, scale),
            Composited::Rejected { .. } => panic!("rejected"),
        }
    }

    #[test]
    fn body_in_front_is_pasted_unchanged() {
        let b = body(k(), 2.0);
        let bg = vec![4.0; 32 * 40];
        let (sample, scale) = done(&b, &bg);
        assert_eq!(scale, 1.0);
        for i in 0..bg.len() {
            let want = if b.mask[i] != 0 { b.depth[i] } else { 4.0 };
            assert_eq!(sample.depth[i], want);
        }
        assert_eq!(sample.people, b.people);
    }

    #[test]
    fn body_behind_a_wall_moves_closer_or_is_rejected() {
        let b = body(k(), 3.0);
        let bg = vec![2.5; 32 * 40];
        let (sample, scale) = done(&b, &bg);
        assert!(scale < 0.82 && scale > 0.7, "{scale}");
        for ((m, d), g) in b.mask.iter().zip(&sample.depth).zip(&bg) {
            if *m != 0 {
                assert!(*d < g - 0.05 + 1e-5);
            }
        }
        assert!((sample.people[0][0].camera[2] - 3.2 * scale).abs() < 1e-5);
        let reject = CompositeConfig {
            conflict: Conflict::Reject,
            ..Default::default()
        };
        assert!(matches!(
            composite(&b, &bg, &reject).unwrap(),
            Composited::Rejected { .. }
        ));
        assert!(composite(&b, &bg[1..], &reject).is_err());
    }

    #[test]
    fn keypoint_behind_background_clutter_becomes_occluded() {
        let mut b = body(k(), 2.0);
        // A keypoint just outside the silhouette where a near background object is.
        b.people[0][0].pixel = [25.0, 12.0];
        let mut bg = vec![4.0; 32 * 40];
        bg[12 * 32 + 25] = 1.0;
        assert_eq!(done(&b, &bg).0.people[0][0].visibility, 1);
    }
}
