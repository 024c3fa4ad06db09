//! Overlay images of `dihgen infer --overlay`: the colorized depth frame with the predicted
//! skeletons drawn on top.
//!
//! Depth is colored with the turbo colormap stretched between the frame's nearest and farthest
//! valid depth (near warm, far cool); no data (0 or 65535 mm) is black. Limbs (`label::LIMBS`
//! with both ends found) are 3-pixel lines in the colour of their limb type (`LIMB_COLORS`, the
//! same for everyone) inside a 1-pixel border in the person's colour (`PALETTE`, in output
//! order); keypoints are discs of radius 3 in the person's colour with a white centre. So a
//! limb's type reads from its core and its owner from its border.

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

/// Limb-type colors (`label::LIMBS` order): evenly spaced hues, so that each limb type has its
/// own color in every person.
pub(crate) const LIMB_COLORS: [[u8; 3]; 16] = {
    let mut c = [[0u8; 3]; 16];
    let mut l = 0;
    while l < 16 {
        // Hue (l + ½)/16 of the full-saturation HSV circle: never one of the person colors.
        let h6 = (2 * l + 1) * 3 * 255 / 16;
        let (sector, f) = (h6 / 255, (h6 % 255) as u8);
        c[l] = match sector {
            0 => [255, f, 0],
            1 => [255 - f, 255, 0],
            2 => [0, 255, f],
            3 => [0, 255 - f, 255],
            4 => [f, 0, 255],
            _ => [255, 0, 255 - f],
        };
        l += 1;
    }
    c
};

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
    let mut disc = |cx: i64, cy: i64, r: i64, c: [u8; 3]| {
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy <= r * r {
                    put(cx + dx, cy + dy, c);
                }
            }
        }
    };
    for (n, person) in people.iter().enumerate() {
        let color = PALETTE[n % PALETTE.len()];
        // Borders first, then cores, so that a limb's core is not covered by the next one's border.
        for (radius, core) in [(2, false), (1, true)] {
            for (l, &(a, b)) in LIMBS.iter().enumerate() {
                let (Some(p), Some(q)) = (person.keypoints[a], person.keypoints[b]) else {
                    continue;
                };
                let c = if core { LIMB_COLORS[l] } else { color };
                let steps = (q.x - p.x).abs().max((q.y - p.y).abs()).ceil().max(1.0) as i64;
                for s in 0..=steps {
                    let t = s as f32 / steps as f32;
                    let x = (p.x + t * (q.x - p.x)).round() as i64;
                    let y = (p.y + t * (q.y - p.y)).round() as i64;
                    disc(x, y, radius, c);
                }
            }
        }
        for k in person.keypoints.iter().flatten() {
            let (cx, cy) = (k.x.round() as i64, k.y.round() as i64);
            disc(cx, cy, 3, color);
            disc(cx, cy, 0, [255, 255, 255]);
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
        // No data is black; the limb Neck–Head (limb 0) has its type's color in a 3-pixel
        // core and the first person's color in a 1-pixel border on each side.
        assert_eq!(px(15, 15), [0, 0, 0]);
        for x in 4..=6 {
            assert_eq!(px(x, 15), LIMB_COLORS[0], "core at x = {x}");
        }
        assert_eq!(px(3, 15), PALETTE[0]);
        assert_eq!(px(7, 15), PALETTE[0]);
        assert_eq!(px(2, 15), [0, 0, 0]);
        assert_eq!(px(15, 5), [0, 0, 0]);
        // Keypoints: a disc in the person's color with a white centre.
        assert_eq!(px(5, 5), [255, 255, 255]);
        assert_eq!(px(5, 2), PALETTE[0]);
        // Nearest and farthest depth get the colormap's ends.
        assert_eq!(px(20, 0), turbo(NEAR_T));
        assert_eq!(px(39, 0), turbo(FAR_T));
        // Limb types and people never share a color.
        for (l, c) in LIMB_COLORS.iter().enumerate() {
            assert!(!PALETTE.contains(c), "limb {l}");
            assert!(!LIMB_COLORS[..l].contains(c), "limb {l}");
        }
        let png = overlay_png(&depth, &people).unwrap();
        let back = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!(back.into_raw(), rgb);
    }
}
