//! Server-side drawing of a sample into an RGB PNG: colorized depth, mask tint, body-part map,
//! silhouette outline, bounding boxes, part confidence maps, the ground-truth skeleton (visible
//! keypoints filled green, occluded ones hollow red; limbs solid magenta between visible ends,
//! dashed when an end is occluded) and predicted keypoints (cyan crosses, cyan limbs).
//!
//! Depth uses the turbo colormap (`dihgen_types::draw::turbo`) from near (red) to far (blue) over a given
//! range in meters; background pixels without depth are black.
//!
//! Two layers concern body parts: `parts` blends the training ground truth's part confidence
//! maps (`dihgen_data::maps`) in yellow, and `segments` paints the sample's body-part map
//! (`<key>.parts.png`) opaquely in [`PART_COLORS`], leaving id-0 pixels as they are; it draws
//! nothing for samples without a part map.

use std::io::Cursor;

use anyhow::{Context, Result};
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};

use dihgen_data::maps::{ground_truth, person_points, MapConfig};
use dihgen_eval::predictions::PredictedPerson;
use dihgen_types::draw::turbo;
use dihgen_types::label::LIMBS;
use dihgen_types::part::{Part, MAX_PART_ID};
use dihgen_types::sample::SampleMeta;

use super::query::BadRequest;

/// Colormap positions of the far and near ends of the range (turbo without its dark ends).
const FAR_T: f32 = 0.1;
const NEAR_T: f32 = 0.93;

/// Whether pixel (x, y) of a `size[0] × size[1]` mask (`mask(x, y)` its value) lies on the
/// outline of its region: at the image border, or next to a pixel of another value.
pub(crate) fn on_outline(
    size: [usize; 2],
    x: usize,
    y: usize,
    mask: impl Fn(usize, usize) -> u8,
) -> bool {
    let m = mask(x, y);
    x == 0
        || y == 0
        || x + 1 == size[0]
        || y + 1 == size[1]
        || mask(x - 1, y) != m
        || mask(x + 1, y) != m
        || mask(x, y - 1) != m
        || mask(x, y + 1) != m
}

/// Colour of `depth_m` on the viewer's scale `[lo, hi]` (near = red, far = blue).
pub(crate) fn depth_color(depth_m: f32, lo: f32, hi: f32) -> [u8; 3] {
    let span = (hi - lo).max(1e-3);
    let u = ((depth_m - lo) / span).clamp(0.0, 1.0);
    turbo(NEAR_T - u * (NEAR_T - FAR_T))
}

/// Which layers to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layers {
    pub depth: bool,
    pub mask: bool,
    pub outline: bool,
    pub keypoints: bool,
    pub limbs: bool,
    pub bbox: bool,
    /// Part confidence maps of the training ground truth.
    pub parts: bool,
    /// The body-part map (`<key>.parts.png`).
    pub segments: bool,
    pub pred: bool,
}

/// Layer names, in the order of the query parameter `layers`.
pub(crate) const LAYER_NAMES: [&str; 9] = [
    "depth",
    "mask",
    "segments",
    "outline",
    "keypoints",
    "limbs",
    "bbox",
    "parts",
    "pred",
];

impl Layers {
    /// The default: depth, outline, keypoints, limbs and boxes.
    pub(crate) fn default_set() -> Layers {
        Layers::parse("depth,outline,keypoints,limbs,bbox").expect("valid layer names")
    }

    /// Parses a comma-separated list of [`LAYER_NAMES`] (empty: no layer).
    pub fn parse(s: &str) -> Result<Layers, BadRequest> {
        let mut l = Layers {
            depth: false,
            mask: false,
            segments: false,
            outline: false,
            keypoints: false,
            limbs: false,
            bbox: false,
            parts: false,
            pred: false,
        };
        for name in s.split(',').filter(|n| !n.is_empty()) {
            let flag = match name {
                "depth" => &mut l.depth,
                "mask" => &mut l.mask,
                "segments" => &mut l.segments,
                "outline" => &mut l.outline,
                "keypoints" => &mut l.keypoints,
                "limbs" => &mut l.limbs,
                "bbox" => &mut l.bbox,
                "parts" => &mut l.parts,
                "pred" => &mut l.pred,
                _ => {
                    return Err(BadRequest(format!(
                        "unknown layer {name:?} (layers: {})",
                        LAYER_NAMES.join(", ")
                    )))
                }
            };
            *flag = true;
        }
        Ok(l)
    }

    /// Canonical text form (a cache key).
    pub fn key(&self) -> String {
        let on = [
            self.depth,
            self.mask,
            self.segments,
            self.outline,
            self.keypoints,
            self.limbs,
            self.bbox,
            self.parts,
            self.pred,
        ];
        LAYER_NAMES
            .iter()
            .zip(on)
            .filter(|(_, o)| *o)
            .map(|(n, _)| *n)
            .collect::<Vec<_>>()
            .join(",")
    }
}

/// Decoded planes of one sample.
pub struct Planes<'a> {
    pub width: u32,
    pub height: u32,
    pub depth_mm: &'a [u16],
    pub mask: &'a [u8],
    /// The body-part map (part ids, 0 = none); `None` when the sample has none.
    pub parts: Option<&'a [u8]>,
}

/// An RGB8 image.
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

const OUTLINE: [u8; 3] = [255, 255, 255];
const LIMB: [u8; 3] = [255, 0, 255];
const VISIBLE: [u8; 3] = [0, 230, 0];
const OCCLUDED: [u8; 3] = [255, 40, 40];
const BBOX: [u8; 3] = [255, 220, 0];
const PRED: [u8; 3] = [0, 230, 255];
/// Colour of each body part, indexed by part id − 1 (`dihgen_types::part::Part::ALL` order):
/// head and neck pale, left parts warm (reds, oranges, yellows), right parts cool (blues,
/// greens, violets), props grey.
pub const PART_COLORS: [[u8; 3]; MAX_PART_ID as usize] = [
    [255, 214, 170],
    [190, 150, 110],
    [180, 20, 50],
    [30, 60, 200],
    [130, 20, 60],
    [20, 40, 120],
    [255, 120, 0],
    [0, 160, 220],
    [255, 180, 70],
    [100, 215, 255],
    [255, 240, 100],
    [150, 255, 210],
    [235, 60, 150],
    [120, 80, 235],
    [255, 150, 200],
    [150, 140, 255],
    [150, 70, 0],
    [0, 120, 100],
    [128, 128, 128],
];

/// Colour of part map id `id`; `None` for 0 (no part) and ids beyond [`MAX_PART_ID`].
pub fn part_color(id: u8) -> Option<[u8; 3]> {
    Part::from_id(id).map(|p| PART_COLORS[p.id() as usize - 1])
}

const PERSON_TINTS: [[u8; 3]; 6] = [
    [230, 25, 75],
    [60, 180, 75],
    [0, 130, 200],
    [245, 130, 48],
    [145, 30, 180],
    [70, 240, 240],
];

impl Canvas {
    fn new(width: u32, height: u32) -> Canvas {
        Canvas {
            width,
            height,
            rgb: vec![0; width as usize * height as usize * 3],
        }
    }

    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && x < self.width as i64 && y < self.height as i64 {
            let i = (y as usize * self.width as usize + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    fn line(&mut self, a: [f32; 2], b: [f32; 2], c: [u8; 3], dashed: bool, thick: bool) {
        let steps = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil().max(1.0) as i64;
        for s in 0..=steps {
            if dashed && (s / 4) % 2 == 1 {
                continue;
            }
            let t = s as f32 / steps as f32;
            let x = (a[0] + (b[0] - a[0]) * t).round() as i64;
            let y = (a[1] + (b[1] - a[1]) * t).round() as i64;
            self.put(x, y, c);
            if thick {
                self.put(x + 1, y, c);
                self.put(x, y + 1, c);
            }
        }
    }

    fn dot(&mut self, p: [f32; 2], r: i64, hollow: bool, c: [u8; 3]) {
        let (cx, cy) = (p[0].round() as i64, p[1].round() as i64);
        for dy in -r..=r {
            for dx in -r..=r {
                let d2 = dx * dx + dy * dy;
                if d2 <= r * r && (!hollow || d2 > (r - 1) * (r - 1)) {
                    self.put(cx + dx, cy + dy, c);
                }
            }
        }
    }

    fn cross(&mut self, p: [f32; 2], r: f32, c: [u8; 3]) {
        self.line([p[0] - r, p[1] - r], [p[0] + r, p[1] + r], c, false, false);
        self.line([p[0] - r, p[1] + r], [p[0] + r, p[1] - r], c, false, false);
    }

    fn rect(&mut self, b: [f32; 4], c: [u8; 3]) {
        let (x0, y0, x1, y1) = (b[0], b[1], b[0] + b[2], b[1] + b[3]);
        self.line([x0, y0], [x1, y0], c, false, false);
        self.line([x1, y0], [x1, y1], c, false, false);
        self.line([x1, y1], [x0, y1], c, false, false);
        self.line([x0, y1], [x0, y0], c, false, false);
    }

    /// PNG bytes of the canvas.
    pub fn png(&self) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        PngEncoder::new_with_quality(
            Cursor::new(&mut out),
            CompressionType::Fast,
            FilterType::Sub,
        )
        .write_image(&self.rgb, self.width, self.height, ExtendedColorType::Rgb8)
        .context("encoding PNG")?;
        Ok(out)
    }
}

/// What to draw for one sample.
pub struct Scene<'a> {
    pub planes: Planes<'a>,
    pub meta: &'a SampleMeta,
    pub predictions: Option<&'a [PredictedPerson]>,
    /// Depth range of the colormap, meters.
    pub range: [f32; 2],
}

/// Draws `scene` at `out_w × out_h` pixels with `layers`.
pub fn draw(scene: &Scene, layers: Layers, out_w: u32, out_h: u32) -> Canvas {
    let p = &scene.planes;
    let (w, h) = (p.width, p.height);
    let mut c = Canvas::new(out_w, out_h);
    let (sx, sy) = (out_w as f32 / w as f32, out_h as f32 / h as f32);
    let src = |x: u32, y: u32| {
        let u = ((x as f32 / sx) as u32).min(w - 1);
        let v = ((y as f32 / sy) as u32).min(h - 1);
        (v * w + u) as usize
    };
    let heat = if layers.parts {
        let people: Vec<_> = scene.meta.people.iter().map(person_points).collect();
        Some(ground_truth(&people, w, h, &MapConfig::default()))
    } else {
        None
    };
    let stride = MapConfig::default().stride as f32;
    for y in 0..out_h {
        for x in 0..out_w {
            let i = src(x, y);
            let (d, m) = (p.depth_mm[i], p.mask[i]);
            let mut col = if layers.depth && d != 0 {
                depth_color(d as f32 / 1000.0, scene.range[0], scene.range[1])
            } else if d != 0 || m != 0 {
                [40, 40, 40]
            } else {
                [0, 0, 0]
            };
            if layers.mask && m != 0 {
                let t = PERSON_TINTS[(m as usize - 1) % PERSON_TINTS.len()];
                col = [0, 1, 2].map(|k| ((col[k] as u16 + t[k] as u16 * 2) / 3) as u8);
            }
            if let (true, Some(parts)) = (layers.segments, p.parts) {
                if let Some(t) = parts.get(i).copied().and_then(part_color) {
                    col = t;
                }
            }
            if let Some(g) = &heat {
                let (u, v) = ((i as u32 % w) as f32, (i as u32 / w) as f32);
                let (gx, gy) = ((u / stride) as usize, (v / stride) as usize);
                if gx < g.width && gy < g.height {
                    let v = (0..dihgen_data::maps::HEATMAPS)
                        .map(|k| g.heatmap(k, gx, gy))
                        .fold(0.0f32, f32::max);
                    let a = v.clamp(0.0, 1.0);
                    col = [
                        (col[0] as f32 * (1.0 - a) + 255.0 * a) as u8,
                        (col[1] as f32 * (1.0 - a) + 255.0 * a) as u8,
                        (col[2] as f32 * (1.0 - a * 0.8)) as u8,
                    ];
                }
            }
            let o = (y as usize * out_w as usize + x as usize) * 3;
            c.rgb[o..o + 3].copy_from_slice(&col);
        }
    }
    if layers.outline {
        let mask = |x: usize, y: usize| p.mask[src(x as u32, y as u32)];
        let size = [out_w as usize, out_h as usize];
        for y in 0..size[1] {
            for x in 0..size[0] {
                if mask(x, y) != 0 && on_outline(size, x, y, mask) {
                    c.put(x as i64, y as i64, OUTLINE);
                }
            }
        }
    }
    let at = |q: [f32; 2]| [(q[0] + 0.5) * sx - 0.5, (q[1] + 0.5) * sy - 0.5];
    let big = out_w >= 320;
    let r = if big { 3 } else { 2 };
    for person in &scene.meta.people {
        if layers.bbox {
            let b = person.bbox_mask;
            c.rect([b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy], BBOX);
        }
        let kps = &person.keypoints;
        if layers.limbs {
            for &(a, b) in &LIMBS {
                let (Some(ka), Some(kb)) = (kps.get(a), kps.get(b)) else {
                    continue;
                };
                if ka.visibility > 0 && kb.visibility > 0 {
                    let dashed = ka.visibility == 1 || kb.visibility == 1;
                    c.line(at(ka.pixel), at(kb.pixel), LIMB, dashed, big);
                }
            }
        }
        if layers.keypoints {
            for k in kps {
                match k.visibility {
                    2 => c.dot(at(k.pixel), r, false, VISIBLE),
                    1 => c.dot(at(k.pixel), r + 1, true, OCCLUDED),
                    _ => {}
                }
            }
        }
    }
    if let (true, Some(preds)) = (layers.pred, scene.predictions) {
        for person in preds {
            for &(a, b) in &LIMBS {
                if let (Some(ka), Some(kb)) = (person.keypoints[a], person.keypoints[b]) {
                    c.line(at([ka.x, ka.y]), at([kb.x, kb.y]), PRED, false, false);
                }
            }
            for k in person.keypoints.iter().flatten() {
                c.cross(at([k.x, k.y]), r as f32 + 1.0, PRED);
            }
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layers_parse_and_reject() {
        let l = Layers::parse("depth,limbs").unwrap();
        assert!(l.depth && l.limbs && !l.keypoints);
        assert_eq!(l.key(), "depth,limbs");
        let l = Layers::parse("parts,segments").unwrap();
        assert!(l.parts && l.segments && !l.mask);
        assert_eq!(l.key(), "segments,parts");
        assert_eq!(Layers::parse("").unwrap().key(), "");
        assert!(Layers::parse("depth,../etc").is_err());
    }

    #[test]
    fn part_colours_are_distinct_and_apart_from_the_overlays() {
        for (i, a) in PART_COLORS.iter().enumerate() {
            for b in &PART_COLORS[i + 1..] {
                assert_ne!(a, b);
            }
            let overlays = [OUTLINE, LIMB, VISIBLE, OCCLUDED, BBOX, PRED, [0, 0, 0]];
            assert!(!overlays.contains(a), "{a:?}");
        }
        // Left and right counterparts differ clearly (left warm: more red than blue).
        for p in Part::ALL {
            let m = p.mirrored();
            if m != p {
                let (a, b) = (
                    PART_COLORS[p.id() as usize - 1],
                    PART_COLORS[m.id() as usize - 1],
                );
                let dist: i32 = (0..3).map(|k| (a[k] as i32 - b[k] as i32).abs()).sum();
                assert!(dist > 150, "{} {a:?} vs {} {b:?}", p.name(), m.name());
                let warm = |c: [u8; 3]| c[0] > c[2];
                assert_eq!(warm(a), p.id() % 2 == 1, "{}", p.name());
            }
        }
        assert_eq!(part_color(0), None);
        assert_eq!(part_color(MAX_PART_ID + 1), None);
        assert_eq!(part_color(Part::Head.id()), Some(PART_COLORS[0]));
    }

    #[test]
    fn depth_colors_run_from_red_to_blue() {
        let near = depth_color(1.0, 1.0, 5.0);
        let far = depth_color(5.0, 1.0, 5.0);
        assert!(near[0] > near[2], "{near:?}");
        assert!(far[2] > far[0], "{far:?}");
        assert_eq!(depth_color(0.0, 1.0, 5.0), near);
    }
}
