//! Contact sheets of dataset samples, for eyeballing renders and labels.
//!
//! Each tile shows one sample: depth colorized with the turbo colormap over the sample's person
//! depth range (near = red, far = blue; background black; mask pixels without depth grey), the
//! silhouette outline in white (mask pixels with a 4-neighbour of another value, or on the image
//! edge), the 16 limbs in magenta between keypoints with visibility > 0, and the keypoints:
//! visible ones as filled green dots, occluded ones as hollow red rings. Tiles are separated and
//! framed by [`GAP`] grey pixels.

use std::io::Cursor;
use std::path::Path;

use anyhow::{bail, ensure, Context, Result};
use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder};

use dihgen_format::atomic::write_atomic;
use dihgen_format::manifest::Dataset;
use dihgen_format::shard::SampleRecord;
use dihgen_types::draw::turbo;
use dihgen_types::label::LIMBS;

use crate::draw::on_outline;

/// Width in pixels of the grey frame between and around tiles.
pub const GAP: u32 = 2;
/// Colour of the frame between tiles.
pub const GAP_COLOR: [u8; 3] = [48, 48, 48];
/// Colour of silhouette outline pixels.
pub const OUTLINE_COLOR: [u8; 3] = [255, 255, 255];
/// Colour of skeleton limbs.
pub const LIMB_COLOR: [u8; 3] = [255, 0, 255];
/// Colour of visible keypoints (filled dots).
pub const VISIBLE_COLOR: [u8; 3] = [0, 255, 0];
/// Colour of occluded keypoints (hollow rings).
pub const OCCLUDED_COLOR: [u8; 3] = [255, 0, 0];
/// Colour of mask pixels that have no depth.
pub(crate) const NO_DEPTH_COLOR: [u8; 3] = [96, 96, 96];

/// Contact sheet settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreviewOptions {
    /// Number of samples to show (the first ones of the dataset; fewer if it has fewer).
    pub count: usize,
    /// Tiles per row (reduced to the number of samples shown if larger).
    pub columns: usize,
    /// Tile size relative to the image size (nearest-neighbour resampling), in (0, 4].
    pub scale: f32,
}

/// The geometry of a written sheet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SheetLayout {
    pub samples: usize,
    pub columns: usize,
    pub rows: usize,
    pub tile_width: u32,
    pub tile_height: u32,
    /// Sheet size: `columns · (tile_width + GAP) + GAP` by `rows · (tile_height + GAP) + GAP`.
    pub width: u32,
    pub height: u32,
}

impl SheetLayout {
    /// Top-left sheet pixel of tile `i` (row-major).
    pub(crate) fn tile_origin(&self, i: usize) -> (u32, u32) {
        let (c, r) = ((i % self.columns) as u32, (i / self.columns) as u32);
        (
            GAP + c * (self.tile_width + GAP),
            GAP + r * (self.tile_height + GAP),
        )
    }
}

/// Writes a contact sheet PNG of the first `count` samples of a dataset, `columns` per row, at
/// full resolution.
pub fn preview(dataset_dir: &Path, out_png: &Path, count: usize, columns: usize) -> Result<()> {
    preview_with(
        dataset_dir,
        out_png,
        &PreviewOptions {
            count,
            columns,
            scale: 1.0,
        },
    )?;
    Ok(())
}

/// Writes a contact sheet PNG with explicit [`PreviewOptions`]; returns its layout.
pub fn preview_with(
    dataset_dir: &Path,
    out_png: &Path,
    opts: &PreviewOptions,
) -> Result<SheetLayout> {
    ensure!(opts.count > 0, "preview: count must be at least 1");
    ensure!(opts.columns > 0, "preview: columns must be at least 1");
    ensure!(
        opts.scale.is_finite() && opts.scale > 0.0 && opts.scale <= 4.0,
        "preview: scale {} is outside (0, 4]",
        opts.scale
    );
    let dataset = Dataset::open(dataset_dir)?;
    let records: Vec<SampleRecord> = dataset.samples().take(opts.count).collect::<Result<_>>()?;
    let Some(first) = records.first() else {
        bail!(
            "{}: the dataset has no samples to preview",
            dataset_dir.display()
        );
    };
    let (w, h) = first.size();
    let tile_width = ((w as f32 * opts.scale).round() as u32).max(1);
    let tile_height = ((h as f32 * opts.scale).round() as u32).max(1);
    let columns = opts.columns.min(records.len());
    let rows = records.len().div_ceil(columns);
    let layout = SheetLayout {
        samples: records.len(),
        columns,
        rows,
        tile_width,
        tile_height,
        width: columns as u32 * (tile_width + GAP) + GAP,
        height: rows as u32 * (tile_height + GAP) + GAP,
    };
    let mut sheet = Canvas::new(layout.width, layout.height, GAP_COLOR);
    for (i, rec) in records.iter().enumerate() {
        ensure!(
            rec.size() == (w, h),
            "preview: sample {} is {}×{}, but the first sample is {w}×{h} (tiles share one size)",
            rec.key,
            rec.size().0,
            rec.size().1
        );
        let tile = render_tile(rec, tile_width, tile_height);
        let (ox, oy) = layout.tile_origin(i);
        sheet.blit(&tile, ox, oy);
    }
    let mut png = Vec::new();
    PngEncoder::new(Cursor::new(&mut png))
        .write_image(
            &sheet.rgb,
            sheet.width,
            sheet.height,
            ExtendedColorType::Rgb8,
        )
        .context("encoding preview PNG")?;
    write_atomic(out_png, &png).with_context(|| format!("writing {}", out_png.display()))?;
    Ok(layout)
}

/// An RGB8 image.
struct Canvas {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

impl Canvas {
    fn new(width: u32, height: u32, fill: [u8; 3]) -> Self {
        let rgb = fill
            .iter()
            .copied()
            .cycle()
            .take(width as usize * height as usize * 3)
            .collect();
        Canvas { width, height, rgb }
    }

    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && x < self.width as i64 && y < self.height as i64 {
            let i = (y as usize * self.width as usize + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    fn blit(&mut self, src: &Canvas, ox: u32, oy: u32) {
        let row = src.width as usize * 3;
        for y in 0..src.height as usize {
            let dst = ((oy as usize + y) * self.width as usize + ox as usize) * 3;
            self.rgb[dst..dst + row].copy_from_slice(&src.rgb[y * row..(y + 1) * row]);
        }
    }

    fn line(&mut self, a: [f32; 2], b: [f32; 2], c: [u8; 3]) {
        let steps = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil().max(1.0) as i64;
        for s in 0..=steps {
            let t = s as f32 / steps as f32;
            let x = a[0] + (b[0] - a[0]) * t;
            let y = a[1] + (b[1] - a[1]) * t;
            self.put(x.round() as i64, y.round() as i64, c);
        }
    }

    /// Filled disc (`hollow = false`) or one-pixel ring of radius `r` around the pixel `centre`.
    fn dot(&mut self, centre: [i64; 2], r: i64, hollow: bool, c: [u8; 3]) {
        for dy in -r..=r {
            for dx in -r..=r {
                let d2 = dx * dx + dy * dy;
                if d2 <= r * r && (!hollow || d2 > (r - 1) * (r - 1)) {
                    self.put(centre[0] + dx, centre[1] + dy, c);
                }
            }
        }
    }
}

/// Colormap positions of the farthest and nearest person depth: turbo without its dark ends.
const FAR_T: f32 = 0.1;
const NEAR_T: f32 = 0.93;

/// Renders one sample into a `tw`×`th` tile.
fn render_tile(rec: &SampleRecord, tw: u32, th: u32) -> Canvas {
    let (w, h) = rec.size();
    let sx = w as f32 / tw as f32;
    let sy = h as f32 / th as f32;
    let src_index = |x: u32, y: u32| {
        let u = ((x as f32 * sx) as u32).min(w - 1);
        let v = ((y as f32 * sy) as u32).min(h - 1);
        (v * w + u) as usize
    };
    let (mut lo, mut hi) = (u16::MAX, 0u16);
    for (&d, &m) in rec.depth_mm.iter().zip(&rec.mask) {
        if m != 0 && d != 0 {
            lo = lo.min(d);
            hi = hi.max(d);
        }
    }
    let span = (hi as f32 - lo as f32).max(1.0);
    let (twu, thu) = (tw as usize, th as usize);
    let mask: Vec<u8> = (0..th)
        .flat_map(|y| (0..tw).map(move |x| (x, y)))
        .map(|(x, y)| rec.mask[src_index(x, y)])
        .collect();
    let mut tile = Canvas::new(tw, th, [0, 0, 0]);
    for y in 0..thu {
        for x in 0..twu {
            let m = mask[y * twu + x];
            if m == 0 {
                continue;
            }
            let colour = if on_outline([twu, thu], x, y, |x, y| mask[y * twu + x]) {
                OUTLINE_COLOR
            } else {
                match rec.depth_mm[src_index(x as u32, y as u32)] {
                    0 => NO_DEPTH_COLOR,
                    d => turbo(NEAR_T + (FAR_T - NEAR_T) * (d as f32 - lo as f32) / span),
                }
            };
            tile.put(x as i64, y as i64, colour);
        }
    }
    // Pixel centres map as (p + 0.5) / s - 0.5 under the OpenCV convention.
    let to_tile = |p: [f32; 2]| [(p[0] + 0.5) / sx - 0.5, (p[1] + 0.5) / sy - 0.5];
    let radius = ((3.0 / sx.max(sy)).round() as i64).clamp(2, 6);
    for person in &rec.meta.people {
        let kps = &person.keypoints;
        for &(a, b) in &LIMBS {
            if kps[a].visibility > 0 && kps[b].visibility > 0 {
                tile.line(to_tile(kps[a].pixel), to_tile(kps[b].pixel), LIMB_COLOR);
            }
        }
    }
    // Occluded rings first, so visible dots stay complete where they overlap.
    for (visibility, hollow, colour) in [(1, true, OCCLUDED_COLOR), (2, false, VISIBLE_COLOR)] {
        for person in &rec.meta.people {
            for kp in person
                .keypoints
                .iter()
                .filter(|k| k.visibility == visibility)
            {
                let p = to_tile(kp.pixel);
                tile.dot(
                    [p[0].round() as i64, p[1].round() as i64],
                    radius,
                    hollow,
                    colour,
                );
            }
        }
    }
    tile
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_is_hollow_and_disc_is_filled() {
        let mut c = Canvas::new(11, 11, [0, 0, 0]);
        c.dot([5, 5], 3, true, [255, 0, 0]);
        let px = |c: &Canvas, x: usize, y: usize| c.rgb[(y * 11 + x) * 3];
        assert_eq!(px(&c, 5, 5), 0);
        assert_eq!(px(&c, 8, 5), 255);
        assert_eq!(px(&c, 5, 2), 255);
        c.dot([5, 5], 3, false, [255, 0, 0]);
        assert_eq!(px(&c, 5, 5), 255);
    }
}
