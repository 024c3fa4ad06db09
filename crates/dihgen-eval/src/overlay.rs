//! Overlay images of `dihgen infer --overlay`: the colorized depth frame with the predicted
//! skeletons drawn on top.
//!
//! Depth is colored with the turbo colormap stretched between the frame's nearest and farthest
//! valid depth (near warm, far cool); no data (0 or 65535 mm) is black. Each person gets a color
//! of `PALETTE` in output order; limbs (`label::LIMBS` with both ends found) are 3-pixel lines,
//! keypoints discs of radius 3 with a white centre.

use anyhow::{Context, Result};

use dihgen_format::codec::Plane;
use dihgen_types::draw::turbo;
use dihgen_types::label::LIMBS;

use crate::predictions::PredictedPerson;

/// Person colors, cycled in output order.
pub(crate) const PALETTE: [[u8; 3]; 6] = [
    [255, 255, 255],
    [255, 0, 255],
    [0, 255, 0],
    [255, 255, 0],
    [0, 255, 255],
    [255, 128, 0],
];

/// Turbo positions of the farthest and nearest depth (the colormap without its dark ends).
const FAR_T: f32 = 0.1;
const NEAR_T: f32 = 0.93;

fn valid(mm: u16) -> bool {
    mm != 0 && mm != u16::MAX
}

/// The RGB image (row-major, 3 bytes a pixel) of the colorized depth with skeletons.
pub(crate) fn overlay_rgb(depth: &Plane<u16>, people: &[PredictedPerson]) -> Vec<u8> {
    let (w, h) = (depth.width as i64, depth.height as i64);
    let (mut near, mut far) = (u16::MAX, 0u16);
    for &d in depth.data.iter().filter(|&&d| valid(d)) {
        near = near.min(d);
        far = far.max(d);
    }
    let span = (far as f32 - near as f32).max(1.0);
    let mut rgb = Vec::with_capacity(depth.data.len() * 3);
    for &d in &depth.data {
        if valid(d) {
            let f = (d as f32 - near as f32) / span;
            rgb.extend(turbo(NEAR_T - f * (NEAR_T - FAR_T)));
        } else {
            rgb.extend([0, 0, 0]);
        }
    }
    let mut put = |x: i64, y: i64, c: [u8; 3]| {
        if x >= 0 && y >= 0 && x < w && y < h {
            let i = 3 * (y * w + x) as usize;
            rgb[i..i + 3].copy_from_slice(&c);
        }
    };
    for (n, person) in people.iter().enumerate() {
        let color = PALETTE[n % PALETTE.len()];
        for &(a, b) in &LIMBS {
            let (Some(p), Some(q)) = (person.keypoints[a], person.keypoints[b]) else {
                continue;
            };
            let steps = (q.x - p.x).abs().max((q.y - p.y).abs()).ceil().max(1.0) as i64;
            for s in 0..=steps {
                let t = s as f32 / steps as f32;
                let x = (p.x + t * (q.x - p.x)).round() as i64;
                let y = (p.y + t * (q.y - p.y)).round() as i64;
                for (dx, dy) in [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)] {
                    put(x + dx, y + dy, color);
                }
            }
        }
        for k in person.keypoints.iter().flatten() {
            let (cx, cy) = (k.x.round() as i64, k.y.round() as i64);
            for dy in -3..=3i64 {
                for dx in -3..=3i64 {
                    if dx * dx + dy * dy <= 9 {
                        put(cx + dx, cy + dy, color);
                    }
                }
            }
            put(cx, cy, [255, 255, 255]);
        }
    }
    rgb
}

/// The overlay as PNG bytes.
pub(crate) fn overlay_png(depth: &Plane<u16>, people: &[PredictedPerson]) -> Result<Vec<u8>> {
    let rgb = overlay_rgb(depth, people);
    let img = image::RgbImage::from_raw(depth.width, depth.height, rgb)
        .context("overlay: image buffer size")?;
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .context("encoding overlay PNG")?;
    Ok(out.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::predictions::PredictedKeypoint;

    #[test]
    fn skeleton_is_drawn_over_colorized_depth() {
        let (w, h) = (40u32, 30u32);
        let mut data = vec![0u16; (w * h) as usize];
        for (i, d) in data.iter_mut().enumerate() {
            if i % w as usize >= 20 {
                *d = 1000 + (i % w as usize) as u16 * 10;
            }
        }
        let depth = Plane {
            width: w,
            height: h,
            data,
        };
        let mut keypoints = [None; 17];
        keypoints[0] = Some(PredictedKeypoint::new(5.0, 5.0, 1.0));
        keypoints[1] = Some(PredictedKeypoint::new(5.0, 25.0, 1.0));
        let people = [PredictedPerson {
            keypoints,
            score: 2.0,
        }];
        let rgb = overlay_rgb(&depth, &people);
        let px = |x: u32, y: u32| {
            let i = 3 * (y * w + x) as usize;
            [rgb[i], rgb[i + 1], rgb[i + 2]]
        };
        // No data is black, the limb Neck–Head is drawn in the first person's color.
        assert_eq!(px(15, 15), [0, 0, 0]);
        assert_eq!(px(5, 15), PALETTE[0]);
        assert_eq!(px(15, 5), [0, 0, 0]);
        // Nearest and farthest depth get the colormap's ends.
        assert_eq!(px(20, 0), turbo(NEAR_T));
        assert_eq!(px(39, 0), turbo(FAR_T));
        let png = overlay_png(&depth, &people).unwrap();
        let back = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!(back.into_raw(), rgb);
    }
}
