//! The paper's training augmentations (pixel noise, random rotation) plus optional scale
//! jitter, crop and horizontal flip, on a [`DepthSample`]. All draws come from the caller's
//! seeded [`Rng`], so a fixed seed reproduces the output byte for byte.
//!
//! Geometry is one nearest-neighbour resampling about the principal point, chosen so that the
//! result is still a pinhole image with the same focal lengths:
//! - rotation by θ is a camera roll about the optical axis (exact when fx = fy);
//! - scale s zooms the image by s about the principal point, which is exactly the view of a
//!   lens with focal lengths s·fx, s·fy: the output intrinsics say so, depth and camera-frame
//!   coordinates are unchanged;
//! - flip mirrors about the principal point (x → −x in the camera frame) and swaps left/right
//!   keypoints (`label::mirrored`) and left/right part ids (`part::mirrored_id`); keypoint
//!   `world` coordinates are left as they were;
//! - crop cuts a window and shifts the principal point.
//!
//! The part map (when the sample has one) is resampled with the mask. Pixel noise then zeroes
//! the depth of a fraction of the silhouette's pixels and clears their part ids (mask
//! untouched: it remains the label).

use serde::{Deserialize, Serialize};

use dihgen_types::camera::Intrinsics;
use dihgen_types::rng::Rng;

use crate::composite::{first_nonzero, last_nonzero, DepthSample, MaskSpans};
use crate::simd::round_i32;

/// The inverse map of one output row of a general warp (see [`Augmenter::warp`]).
struct RowMap {
    /// c·py and sn·py of the row.
    cpy: f32,
    spy: f32,
    inv_s: f32,
    /// −1 when flipped, else 1.
    f: f32,
    /// Intrinsics of the source.
    k: Intrinsics,
    /// Index given to output pixels whose source is outside the image: a zero pixel appended
    /// after the source's last one, so the copy needs no branch.
    outside: u32,
}

crate::simd::simd_dispatch!(
    /// The source pixel of each output pixel of one row of a general warp (its inverse map,
    /// nearest pixel), `map.outside` where it falls outside the source.
    fn warp_row => warp_row_body(map: &RowMap, col: &[(f32, f32)], src: &mut [u32])
);

#[inline(always)]
fn warp_row_body(map: &RowMap, col: &[(f32, f32)], src: &mut [u32]) {
    let k = map.k;
    let (iw, ih) = (k.width as i32, k.height as i32);
    for (j, &(cpx, spx)) in src.iter_mut().zip(col) {
        // Output pixel → offset in the full warped frame → source offset (inverse map).
        let (rx, ry) = (map.inv_s * (cpx + map.spy), map.inv_s * (-spx + map.cpy));
        let sx = round_i32(map.f * rx + k.cx);
        let sy = round_i32(ry + k.cy);
        let inside = sx >= 0 && sy >= 0 && sx < iw && sy < ih;
        *j = if inside {
            (sy * iw + sx) as u32
        } else {
            map.outside
        };
    }
}

/// Augmentation settings, also the `augment` table of `[pipeline]` (defaults: the paper's
/// pixel noise and rotation only).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AugmentConfig {
    /// Pixel noise: the fraction of the silhouette's pixels whose depth is set to "no data"
    /// (paper: 0.2).
    pub pixel_dropout: f32,
    /// Probability of rotating a sample (paper: 0.1).
    pub rotation_probability: f32,
    /// Rotation angle is uniform in [−max, max], degrees (paper: 30).
    pub rotation_max_deg: f32,
    /// Scale factor uniform in `[min, max]`; `[1, 1]` disables.
    pub scale: [f32; 2],
    /// Probability of a horizontal flip (left/right keypoints swapped).
    pub flip_probability: f32,
    /// Output size `[w, h]` of a random crop; absent keeps the full image.
    pub crop: Option<[u32; 2]>,
}

impl AugmentConfig {
    /// No augmentation at all.
    pub fn none() -> Self {
        Self {
            pixel_dropout: 0.0,
            rotation_probability: 0.0,
            rotation_max_deg: 0.0,
            scale: [1.0, 1.0],
            flip_probability: 0.0,
            crop: None,
        }
    }

    /// Whether any step draws or changes anything.
    pub fn is_none(&self) -> bool {
        self.pixel_dropout <= 0.0
            && self.rotation_probability <= 0.0
            && self.scale == [1.0, 1.0]
            && self.flip_probability <= 0.0
            && self.crop.is_none()
    }
}

impl Default for AugmentConfig {
    fn default() -> Self {
        Self {
            pixel_dropout: 0.2,
            rotation_probability: 0.1,
            rotation_max_deg: 30.0,
            scale: [1.0, 1.0],
            flip_probability: 0.0,
            crop: None,
        }
    }
}

/// What was applied to one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Applied {
    pub rotation_deg: f32,
    pub scale: f32,
    pub flipped: bool,
    /// Top-left corner of the crop in the (rotated/scaled) image.
    pub crop_origin: [u32; 2],
    /// Number of silhouette pixels zeroed.
    pub zeroed: usize,
}

/// Reusable augmentation buffers.
#[derive(Debug, Default)]
pub struct Augmenter {
    depth: Vec<f32>,
    mask: Vec<u8>,
    parts: Vec<u8>,
    idx: Vec<u32>,
    /// Per output column: (cos θ · px, sin θ · px).
    col: Vec<(f32, f32)>,
    /// Per output column of an unrotated, unscaled warp: the source column (`u32::MAX`: none).
    src_col: Vec<u32>,
}

impl Augmenter {
    pub fn new() -> Self {
        Self::default()
    }

    /// Augments `s` in place with draws from `rng`.
    pub fn apply(&mut self, s: &mut DepthSample, config: &AugmentConfig, rng: &mut Rng) -> Applied {
        self.augment(s, None, config, rng)
    }

    /// [`Self::apply`] for a sample whose mask has the spans `spans`.
    pub fn apply_within(
        &mut self,
        s: &mut DepthSample,
        spans: &MaskSpans,
        config: &AugmentConfig,
        rng: &mut Rng,
    ) -> Applied {
        self.augment(s, Some(spans), config, rng)
    }

    fn augment(
        &mut self,
        s: &mut DepthSample,
        spans: Option<&MaskSpans>,
        config: &AugmentConfig,
        rng: &mut Rng,
    ) -> Applied {
        let k = s.intrinsics;
        let rotation_deg = if rng.f64() < config.rotation_probability as f64 {
            rng.uniform(
                -config.rotation_max_deg as f64,
                config.rotation_max_deg as f64,
            ) as f32
        } else {
            0.0
        };
        let scale = if config.scale[0] != config.scale[1] {
            rng.uniform(config.scale[0] as f64, config.scale[1] as f64) as f32
        } else {
            config.scale[0]
        };
        let flipped = rng.f64() < config.flip_probability as f64;
        let (ow, oh) = match config.crop {
            Some([w, h]) => (w.min(k.width), h.min(k.height)),
            None => (k.width, k.height),
        };
        let crop_origin = [
            rng.below((k.width - ow) as u64 + 1) as u32,
            rng.below((k.height - oh) as u64 + 1) as u32,
        ];
        let geometric = rotation_deg != 0.0 || scale != 1.0 || flipped || config.crop.is_some();
        if geometric {
            self.warp(s, rotation_deg, scale, flipped, crop_origin, [ow, oh]);
        }
        // A warp moves the mask, and with it its spans.
        let spans = if geometric { None } else { spans };
        let zeroed = self.pixel_noise(s, spans, config.pixel_dropout, rng);
        Applied {
            rotation_deg,
            scale,
            flipped,
            crop_origin,
            zeroed,
        }
    }

    fn warp(
        &mut self,
        s: &mut DepthSample,
        rotation_deg: f32,
        scale: f32,
        flipped: bool,
        origin: [u32; 2],
        size: [u32; 2],
    ) {
        let k = s.intrinsics;
        let (c, sn) = {
            let t = rotation_deg.to_radians();
            (t.cos(), t.sin())
        };
        let f = if flipped { -1.0 } else { 1.0 };
        // Forward map of offsets from the principal point: q' = s R F q.
        let forward = |qx: f32, qy: f32| -> (f32, f32) {
            let x = f * qx;
            (scale * (c * x - sn * qy), scale * (sn * x + c * qy))
        };
        let (ow, oh) = (size[0] as usize, size[1] as usize);
        let (iw, ih) = (k.width as i32, k.height as i32);
        self.depth.clear();
        self.depth.resize(ow * oh, 0.0);
        self.mask.clear();
        self.mask.resize(ow * oh, 0);
        // The part map, when there is one, is resampled with the mask through a table of ids:
        // the identity, or left and right swapped on a flip.
        let parts_lut = (!s.parts.is_empty()).then(|| part_table(flipped));
        if parts_lut.is_some() {
            self.parts.clear();
            self.parts.resize(ow * oh, 0);
        }
        let inv_s = 1.0 / scale;
        // The inverse map's column and row terms, each computed once (same arithmetic as per
        // pixel: c·px, sn·px per column; c·py, sn·py per row).
        self.col.clear();
        self.col.extend((0..ow).map(|u| {
            let px = (u as u32 + origin[0]) as f32 - k.cx;
            (c * px, sn * px)
        }));
        let iwu = k.width as usize;
        if rotation_deg == 0.0 && scale == 1.0 {
            // Flip and crop only: the source column depends on u alone and the source row on v
            // alone, so both are computed once (with the same arithmetic as the general path)
            // and each row is an index copy.
            self.src_col.clear();
            self.src_col.extend(self.col.iter().map(|&(cpx, _)| {
                let rx = inv_s * cpx;
                let sx = round_i32(f * rx + k.cx);
                if sx >= 0 && sx < iw {
                    sx as u32
                } else {
                    u32::MAX
                }
            }));
            for v in 0..oh {
                let py = (v as u32 + origin[1]) as f32 - k.cy;
                let ry = inv_s * (c * py);
                let sy = round_i32(ry + k.cy);
                if sy < 0 || sy >= ih {
                    continue;
                }
                let (srow, smrow) = (
                    &s.depth[sy as usize * iwu..(sy as usize + 1) * iwu],
                    &s.mask[sy as usize * iwu..(sy as usize + 1) * iwu],
                );
                let (drow, mrow) = (
                    &mut self.depth[v * ow..(v + 1) * ow],
                    &mut self.mask[v * ow..(v + 1) * ow],
                );
                for ((d, m), &j) in drow.iter_mut().zip(mrow.iter_mut()).zip(&self.src_col) {
                    if j != u32::MAX {
                        *d = srow[j as usize];
                        *m = smrow[j as usize];
                    }
                }
                if let Some(lut) = &parts_lut {
                    warp_parts_row(
                        &mut self.parts[v * ow..(v + 1) * ow],
                        mrow,
                        &self.src_col,
                        &s.parts[sy as usize * iwu..(sy as usize + 1) * iwu],
                        lut,
                    );
                }
            }
        } else {
            let outside = s.depth.len() as u32;
            s.depth.push(0.0);
            s.mask.push(0);
            if parts_lut.is_some() {
                s.parts.push(0);
            }
            for v in 0..oh {
                let py = (v as u32 + origin[1]) as f32 - k.cy;
                let (drow, mrow) = (
                    &mut self.depth[v * ow..(v + 1) * ow],
                    &mut self.mask[v * ow..(v + 1) * ow],
                );
                let map = RowMap {
                    cpy: c * py,
                    spy: sn * py,
                    inv_s,
                    f,
                    k,
                    outside,
                };
                self.src_col.resize(ow, 0);
                warp_row(&map, &self.col, &mut self.src_col);
                for ((d, m), &j) in drow.iter_mut().zip(mrow.iter_mut()).zip(&self.src_col) {
                    *d = s.depth[j as usize];
                    *m = s.mask[j as usize];
                }
                if let Some(lut) = &parts_lut {
                    let mrow = &self.mask[v * ow..(v + 1) * ow];
                    warp_parts_row(
                        &mut self.parts[v * ow..(v + 1) * ow],
                        mrow,
                        &self.src_col,
                        &s.parts,
                        lut,
                    );
                }
            }
            s.depth.pop();
            s.mask.pop();
            if parts_lut.is_some() {
                s.parts.pop();
            }
        }
        std::mem::swap(&mut s.depth, &mut self.depth);
        std::mem::swap(&mut s.mask, &mut self.mask);
        if parts_lut.is_some() {
            std::mem::swap(&mut s.parts, &mut self.parts);
        }
        let nk = Intrinsics {
            width: size[0],
            height: size[1],
            cx: k.cx - origin[0] as f32,
            cy: k.cy - origin[1] as f32,
            fx: k.fx * scale,
            fy: k.fy * scale,
        };
        s.intrinsics = nk;
        for person in &mut s.people {
            if flipped {
                let old = person.clone();
                for (i, kp) in person.iter_mut().enumerate() {
                    let m = dihgen_types::label::mirrored(i).min(old.len() - 1);
                    let name = std::mem::take(&mut kp.name);
                    *kp = old[m].clone();
                    kp.name = name;
                }
            }
            for kp in person.iter_mut() {
                let (qx, qy) = forward(kp.pixel[0] - k.cx, kp.pixel[1] - k.cy);
                kp.pixel = [qx + nk.cx, qy + nk.cy];
                let [x, y, z] = kp.camera;
                let x = f * x;
                kp.camera = [c * x - sn * y, sn * x + c * y, z];
                if !nk.contains(kp.pixel) {
                    kp.visibility = 0;
                }
            }
        }
    }

    /// Zeroes exactly round(fraction · n) of the n silhouette pixels (partial Fisher–Yates),
    /// looking for them only within `spans` when given, and clears their part ids.
    fn pixel_noise(
        &mut self,
        s: &mut DepthSample,
        spans: Option<&MaskSpans>,
        fraction: f32,
        rng: &mut Rng,
    ) -> usize {
        if fraction <= 0.0 {
            return 0;
        }
        self.idx.clear();
        // Silhouette pixels in index order.
        let w = s.intrinsics.width as usize;
        match spans {
            Some(spans) => {
                for (y, &(a, b)) in spans.rows.iter().enumerate() {
                    let (a, b) = (y * w + a as usize, y * w + b as usize);
                    if a < b {
                        push_set(&mut self.idx, &s.mask[a..b], a as u32);
                    }
                }
            }
            None => {
                // Skipping empty 8-pixel words.
                let mut chunks = s.mask.chunks_exact(8);
                let mut base = 0u32;
                for c in chunks.by_ref() {
                    if u64::from_ne_bytes(c.try_into().unwrap_or([0; 8])) != 0 {
                        push_set(&mut self.idx, c, base);
                    }
                    base += 8;
                }
                push_set(&mut self.idx, chunks.remainder(), base);
            }
        }
        let n = self.idx.len();
        let k = ((fraction.min(1.0) as f64 * n as f64).round() as usize).min(n);
        for i in 0..k {
            let j = i + rng.below((n - i) as u64) as usize;
            self.idx.swap(i, j);
            s.depth[self.idx[i] as usize] = 0.0;
        }
        if !s.parts.is_empty() {
            for &i in &self.idx[..k] {
                s.parts[i as usize] = 0;
            }
        }
        k
    }
}

/// One output row of a warped part map: `out[u] = lut[parts[src[u]]]`, only over the columns
/// where the warped mask row `mask` is set (parts lie on the mask only; the rest stays 0);
/// a source index past `parts` is outside the image.
fn warp_parts_row(out: &mut [u8], mask: &[u8], src: &[u32], parts: &[u8], lut: &[u8; 256]) {
    let (Some(a), Some(b)) = (first_nonzero(mask), last_nonzero(mask)) else {
        return;
    };
    for (p, &j) in out[a..=b].iter_mut().zip(&src[a..=b]) {
        if let Some(&id) = parts.get(j as usize) {
            *p = lut[id as usize];
        }
    }
}

/// The part id each part id becomes: itself, or its mirror image (`part::mirrored_id`) when
/// `flipped`.
fn part_table(flipped: bool) -> [u8; 256] {
    let mut t = [0u8; 256];
    for (id, out) in (0u8..=255).zip(t.iter_mut()) {
        *out = if flipped {
            dihgen_types::part::mirrored_id(id)
        } else {
            id
        };
    }
    t
}

/// Appends `base + j` for every nonzero `mask[j]` (branch-free).
fn push_set(idx: &mut Vec<u32>, mask: &[u8], base: u32) {
    let mut len = idx.len();
    idx.resize(len + mask.len(), 0);
    for (j, &m) in mask.iter().enumerate() {
        idx[len] = base + j as u32;
        len += (m != 0) as usize;
    }
    idx.truncate(len);
}

#[cfg(test)]
mod tests {
    use super::*;
    use dihgen_types::part::mirrored_id;
    use dihgen_types::sample::Keypoint;

    fn sample() -> DepthSample {
        let k = Intrinsics {
            width: 64,
            height: 48,
            fx: 60.0,
            fy: 60.0,
            cx: 31.5,
            cy: 23.5,
        };
        let n = 64 * 48;
        let mut depth = vec![5.0; n];
        let mut mask = vec![0u8; n];
        for y in 10..40 {
            for x in 20..34 {
                depth[y * 64 + x] = 2.0;
                mask[y * 64 + x] = 1;
            }
        }
        let people = vec![dihgen_types::label::KEYPOINTS
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let (u, v) = (22.0 + (i % 4) as f32 * 3.0, 12.0 + (i / 4) as f32 * 5.0);
                let p = k.unproject(u, v, 2.0);
                Keypoint {
                    name: name.to_string(),
                    world: [i as f32, 0.0, 0.0],
                    camera: p.to_array(),
                    pixel: [u, v],
                    visibility: 2,
                }
            })
            .collect()];
        DepthSample {
            intrinsics: k,
            depth,
            mask,
            parts: Vec::new(),
            people,
        }
    }

    #[test]
    fn pixel_noise_removes_the_configured_fraction() {
        let mut s = sample();
        let before = s.clone();
        let mut a = Augmenter::new();
        let cfg = AugmentConfig {
            rotation_probability: 0.0,
            ..Default::default()
        };
        let applied = a.apply(&mut s, &cfg, &mut Rng::new(3));
        // Looking only within the mask's spans finds the same pixels.
        let mut within = before.clone();
        let spans = MaskSpans::of(&before.mask, before.intrinsics.width as usize);
        a.apply_within(&mut within, &spans, &cfg, &mut Rng::new(3));
        assert_eq!(within, s);
        let sil = before.mask.iter().filter(|m| **m != 0).count();
        let zeroed = s.depth.iter().filter(|d| **d == 0.0).count();
        assert_eq!(zeroed, (0.2 * sil as f64).round() as usize);
        assert_eq!(applied.zeroed, zeroed);
        assert_eq!(s.mask, before.mask);
        // Only silhouette pixels lose depth.
        for i in 0..s.depth.len() {
            if s.depth[i] == 0.0 {
                assert_ne!(before.mask[i], 0);
            }
        }
    }

    #[test]
    fn rotation_keeps_keypoints_on_the_body_and_consistent_with_the_camera() {
        let cfg = AugmentConfig {
            pixel_dropout: 0.0,
            rotation_probability: 1.0,
            ..Default::default()
        };
        let mut a = Augmenter::new();
        for seed in 0..20 {
            let mut s = sample();
            let applied = a.apply(&mut s, &cfg, &mut Rng::new(seed));
            assert!(applied.rotation_deg.abs() <= 30.0 && applied.rotation_deg != 0.0);
            let k = s.intrinsics;
            for kp in s.people[0].iter().filter(|k| k.visibility > 0) {
                let (u, v) = (kp.pixel[0].round() as usize, kp.pixel[1].round() as usize);
                assert_eq!(
                    s.mask[v * 64 + u],
                    1,
                    "seed {seed}: {} off the body",
                    kp.name
                );
                let p = k.project(glam::Vec3::from_array(kp.camera));
                assert!((p[0] - kp.pixel[0]).abs() < 1e-3 && (p[1] - kp.pixel[1]).abs() < 1e-3);
            }
        }
    }

    #[test]
    fn flip_swaps_sides_and_scale_keeps_the_projection() {
        let cfg = AugmentConfig {
            pixel_dropout: 0.0,
            rotation_probability: 0.0,
            flip_probability: 1.0,
            scale: [1.2, 1.2],
            ..Default::default()
        };
        let before = sample();
        let mut s = before.clone();
        Augmenter::new().apply(&mut s, &cfg, &mut Rng::new(1));
        let li = dihgen_types::label::keypoint_index("LeftWrist").unwrap();
        let ri = dihgen_types::label::keypoint_index("RightWrist").unwrap();
        assert_eq!(s.people[0][li].name, "LeftWrist");
        assert_eq!(s.people[0][li].world, before.people[0][ri].world);
        let k = s.intrinsics;
        for kp in s.people[0].iter().filter(|k| k.visibility > 0) {
            let p = k.project(glam::Vec3::from_array(kp.camera));
            assert!((p[0] - kp.pixel[0]).abs() < 1e-3, "{p:?} {:?}", kp.pixel);
            let (u, v) = (kp.pixel[0].round() as usize, kp.pixel[1].round() as usize);
            assert_eq!(s.depth[v * 64 + u], 2.0);
        }
        assert_eq!(s.intrinsics.fx, 60.0 * 1.2);
    }

    #[test]
    fn a_flip_alone_mirrors_every_row_about_the_principal_point() {
        let cfg = AugmentConfig {
            pixel_dropout: 0.0,
            rotation_probability: 0.0,
            flip_probability: 1.0,
            ..Default::default()
        };
        let mut before = sample();
        // Asymmetric content, so that a mirror is not the identity.
        for (i, d) in before.depth.iter_mut().enumerate() {
            *d += 0.001 * (i % 64) as f32;
        }
        let mut s = before.clone();
        let applied = Augmenter::new().apply(&mut s, &cfg, &mut Rng::new(4));
        assert!(applied.flipped);
        // cx = 31.5 on a 64-pixel row: column u comes from column 63 − u.
        for v in 0..48 {
            for u in 0..64 {
                assert_eq!(s.depth[v * 64 + u], before.depth[v * 64 + 63 - u]);
                assert_eq!(s.mask[v * 64 + u], before.mask[v * 64 + 63 - u]);
            }
        }
    }

    /// [`sample`] with a part map: distinct ids by band and side over the silhouette.
    fn sample_with_parts() -> DepthSample {
        let mut s = sample();
        s.parts = (0..s.mask.len())
            .map(|i| match s.mask[i] {
                0 => 0,
                _ => (3 + 2 * ((i / 64 - 10) / 4) + usize::from(i % 64 >= 27)) as u8,
            })
            .collect();
        s
    }

    #[test]
    fn part_maps_are_warped_with_the_mask_and_mirrored_on_a_flip() {
        let before = sample_with_parts();
        // Depth = source index + 1, so that each output pixel says where it came from.
        let mut tagged = before.clone();
        tagged.depth = (1..=tagged.depth.len()).map(|i| i as f32).collect();
        let mut a = Augmenter::new();
        for (flip, rotation, scale, crop) in [
            (1.0, 0.0, 1.0, None),
            (1.0, 0.0, 1.0, Some([40, 30])),
            (0.0, 1.0, 1.0, None),
            (1.0, 1.0, 1.15, Some([50, 40])),
        ] {
            let cfg = AugmentConfig {
                pixel_dropout: 0.0,
                rotation_probability: rotation,
                flip_probability: flip,
                scale: [scale, scale],
                crop,
                ..Default::default()
            };
            let mut s = tagged.clone();
            let applied = a.apply(&mut s, &cfg, &mut Rng::new(5));
            assert_eq!(applied.flipped, flip > 0.0);
            let mut seen = 0;
            for i in 0..s.depth.len() {
                let (m, p) = match s.depth[i] as usize {
                    0 => (0, 0),
                    j if applied.flipped => (before.mask[j - 1], mirrored_id(before.parts[j - 1])),
                    j => (before.mask[j - 1], before.parts[j - 1]),
                };
                assert_eq!((s.mask[i], s.parts[i]), (m, p), "{cfg:?}: pixel {i}");
                seen += usize::from(p != 0);
            }
            assert!(seen > 100, "{cfg:?}: {seen}");
            // Without a part map nothing else changes.
            let mut plain = DepthSample {
                parts: Vec::new(),
                ..tagged.clone()
            };
            a.apply(&mut plain, &cfg, &mut Rng::new(5));
            assert_eq!((plain.depth, plain.mask), (s.depth, s.mask));
            assert!(plain.parts.is_empty());
        }
    }

    #[test]
    fn pixel_noise_clears_the_parts_of_the_pixels_it_zeroes() {
        let before = sample_with_parts();
        let cfg = AugmentConfig {
            rotation_probability: 0.0,
            ..Default::default()
        };
        let mut s = before.clone();
        let applied = Augmenter::new().apply(&mut s, &cfg, &mut Rng::new(3));
        let mut plain = DepthSample {
            parts: Vec::new(),
            ..before.clone()
        };
        Augmenter::new().apply(&mut plain, &cfg, &mut Rng::new(3));
        assert_eq!(plain.depth, s.depth);
        let mut cleared = 0;
        for i in 0..s.depth.len() {
            let want = if s.depth[i] == 0.0 {
                0
            } else {
                before.parts[i]
            };
            assert_eq!(s.parts[i], want, "pixel {i}");
            cleared += usize::from(before.parts[i] != 0 && want == 0);
        }
        assert_eq!(cleared, applied.zeroed);
    }

    #[test]
    fn crop_and_reproducibility() {
        let cfg = AugmentConfig {
            rotation_probability: 0.5,
            flip_probability: 0.5,
            scale: [0.9, 1.1],
            crop: Some([40, 30]),
            ..Default::default()
        };
        let run = |seed| {
            let mut s = sample();
            Augmenter::new().apply(&mut s, &cfg, &mut Rng::new(seed));
            s
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
        let s = run(7);
        assert_eq!((s.intrinsics.width, s.intrinsics.height), (40, 30));
        assert_eq!(s.depth.len(), 1200);
        for kp in &s.people[0] {
            if kp.visibility > 0 {
                assert!(kp.pixel[0] < 39.5 && kp.pixel[1] < 29.5);
            }
        }
    }
}
