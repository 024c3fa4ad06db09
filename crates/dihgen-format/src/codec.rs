//! Image codecs of the on-disk formats: 16-bit millimeter depth PNG (0 = no data), 8-bit mask
//! PNG, float32 meter depth EXR, and the meter-to-millimeter conversion.

use std::io::Cursor;

use anyhow::{anyhow, bail, ensure, Context, Result};
use image::codecs::png::{CompressionType, FilterType, PngDecoder, PngEncoder};
use image::{ColorType, ExtendedColorType, ImageDecoder, ImageEncoder};

use dihgen_types::bounds::MAX_IMAGE_SIDE;

/// Largest depth a 16-bit millimeter PNG can hold, in meters; anything farther is stored as 0.
pub const MAX_DEPTH_M: f32 = 65.535;

/// A decoded single-channel image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Plane<T> {
    pub width: u32,
    pub height: u32,
    pub data: Vec<T>,
}

pub(crate) fn check_len(what: &str, len: usize, width: u32, height: u32) -> Result<()> {
    let expected = width as u64 * height as u64;
    ensure!(
        width > 0 && height > 0,
        "{what}: empty image size {width}×{height}"
    );
    ensure!(
        len as u64 == expected,
        "{what}: buffer has {len} pixels, but {width}×{height} needs {expected}"
    );
    Ok(())
}

/// Depth in meters to the 16-bit millimeter value stored in depth PNGs.
///
/// Rounds to the nearest millimeter. Zero, negative and non-finite depths, and depths beyond
/// [`MAX_DEPTH_M`] (which do not fit in 16 bits), become 0 = no data.
pub fn depth_m_to_mm(depth_m: f32) -> u16 {
    // Most pixels of a render are background, so this is hot; NaN fails `is_gt` too.
    if depth_m.partial_cmp(&0.0).is_none_or(|o| o.is_le()) {
        return 0;
    }
    // Adding 0.5 and truncating rounds half up, as `round` does for positive values.
    let mm = depth_m as f64 * 1000.0 + 0.5;
    if mm < u16::MAX as f64 + 1.0 {
        mm as u16
    } else {
        0
    }
}

/// Converts a whole depth image from meters to millimeters with [`depth_m_to_mm`].
pub fn depth_image_m_to_mm(depth_m: &[f32]) -> Vec<u16> {
    depth_m.iter().map(|&d| depth_m_to_mm(d)).collect()
}

fn png_encoder(out: &mut Vec<u8>) -> PngEncoder<&mut Vec<u8>> {
    // Fast (fdeflate) compression with the Up filter: depth and masks are mostly flat runs of
    // zeros with smooth blobs, which Up turns into long zero runs cheaply.
    PngEncoder::new_with_quality(out, CompressionType::Fast, FilterType::Up)
}

/// Encodes a depth image in meters as a 16-bit grayscale millimeter PNG (see [`depth_m_to_mm`]).
pub fn encode_depth_png(depth_m: &[f32], width: u32, height: u32) -> Result<Vec<u8>> {
    check_len("depth image", depth_m.len(), width, height)?;
    encode_depth_mm_png(&depth_image_m_to_mm(depth_m), width, height)
}

/// Encodes a depth image already in millimeters (0 = no data) as a 16-bit grayscale PNG.
pub fn encode_depth_mm_png(depth_mm: &[u16], width: u32, height: u32) -> Result<Vec<u8>> {
    check_len("depth image", depth_mm.len(), width, height)?;
    let mut out = Vec::with_capacity(depth_mm.len() / 4);
    png_encoder(&mut out)
        .write_image(
            bytemuck::cast_slice(depth_mm),
            width,
            height,
            ExtendedColorType::L16,
        )
        .context("encoding depth PNG")?;
    Ok(out)
}

/// Encodes a person mask (0 background, k = person k) as an 8-bit grayscale PNG.
pub fn encode_mask_png(mask: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    check_len("mask image", mask.len(), width, height)?;
    let mut out = Vec::with_capacity(mask.len() / 16);
    png_encoder(&mut out)
        .write_image(mask, width, height, ExtendedColorType::L8)
        .context("encoding mask PNG")?;
    Ok(out)
}

/// Refuses an image whose header declares more than [`MAX_IMAGE_SIDE`] pixels a side, before
/// any pixel is decoded (a small file can declare gigabytes).
fn check_declared_size(what: &str, format: &str, width: u64, height: u64) -> Result<()> {
    let max = MAX_IMAGE_SIDE as u64;
    ensure!(
        width <= max && height <= max,
        "{what}: the {format} header declares {width}×{height} pixels, more than the largest \
         accepted image ({max}×{max}); resize it first"
    );
    Ok(())
}

fn decode_png(bytes: &[u8], what: &str, want: ColorType) -> Result<(u32, u32, Vec<u8>)> {
    let decoder =
        PngDecoder::new(Cursor::new(bytes)).with_context(|| format!("{what}: not a valid PNG"))?;
    let (width, height) = decoder.dimensions();
    check_declared_size(what, "PNG", width as u64, height as u64)?;
    let original = decoder.original_color_type();
    let want_ext = match want {
        ColorType::L16 => ExtendedColorType::L16,
        _ => ExtendedColorType::L8,
    };
    ensure!(
        original == want_ext && decoder.color_type() == want,
        "{what}: PNG is {original:?}, expected {want_ext:?} (single-channel {}-bit grayscale)",
        want.bits_per_pixel()
    );
    ensure!(
        width > 0 && height > 0,
        "{what}: PNG has empty size {width}×{height}"
    );
    let mut buf = vec![0u8; decoder.total_bytes() as usize];
    decoder
        .read_image(&mut buf)
        .with_context(|| format!("{what}: corrupt PNG data"))?;
    Ok((width, height, buf))
}

/// Decodes a 16-bit grayscale millimeter depth PNG; any other PNG type is an error.
pub fn decode_depth_png(bytes: &[u8]) -> Result<Plane<u16>> {
    let (width, height, buf) = decode_png(bytes, "depth PNG", ColorType::L16)?;
    // The decoder returns native-endian samples; `u16::from_ne_bytes` avoids alignment issues.
    let data = buf
        .chunks_exact(2)
        .map(|c| u16::from_ne_bytes([c[0], c[1]]))
        .collect();
    Ok(Plane {
        width,
        height,
        data,
    })
}

/// Decodes an 8-bit grayscale mask PNG; any other PNG type is an error.
pub fn decode_mask_png(bytes: &[u8]) -> Result<Plane<u8>> {
    let (width, height, data) = decode_png(bytes, "mask PNG", ColorType::L8)?;
    Ok(Plane {
        width,
        height,
        data,
    })
}

/// Encodes a float32 depth image in meters as a single-channel (`Z`) ZIP-compressed OpenEXR.
///
/// Zero, negative and non-finite depths are stored as 0 = no data.
pub fn encode_depth_exr(depth_m: &[f32], width: u32, height: u32) -> Result<Vec<u8>> {
    use exr::prelude::*;
    check_len("EXR depth image", depth_m.len(), width, height)?;
    let data: Vec<f32> = depth_m
        .iter()
        .map(|&d| if d.is_finite() && d > 0.0 { d } else { 0.0 })
        .collect();
    let channels = AnyChannels::sort(SmallVec::from_vec(vec![AnyChannel::new(
        "Z",
        FlatSamples::F32(data),
    )]));
    let encoding = Encoding {
        compression: Compression::ZIP16,
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    };
    let layer = Layer::new(
        (width as usize, height as usize),
        LayerAttributes::default(),
        encoding,
        channels,
    );
    let mut out = Cursor::new(Vec::new());
    // Sequential writing keeps the block order, and therefore the bytes, deterministic.
    Image::from_layer(layer)
        .write()
        .non_parallel()
        .to_buffered(&mut out)
        .map_err(|e| anyhow!("encoding depth EXR: {e}"))?;
    Ok(out.into_inner())
}

/// Decodes a depth EXR written by [`encode_depth_exr`]: one float32 channel (`Z`), meters.
pub fn decode_depth_exr(bytes: &[u8]) -> Result<Plane<f32>> {
    use exr::prelude::*;
    let meta = exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false)
        .map_err(|e| anyhow!("depth EXR: not a valid OpenEXR file: {e}"))?;
    for h in &meta.headers {
        let size = h.layer_size;
        check_declared_size(
            "depth EXR",
            "EXR",
            size.width() as u64,
            size.height() as u64,
        )?;
    }
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_buffered(Cursor::new(bytes))
        .map_err(|e| anyhow!("depth EXR: not a valid OpenEXR file: {e}"))?;
    let layer = image.layer_data;
    let names: Vec<String> = layer
        .channel_data
        .list
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    ensure!(
        names.len() == 1,
        "depth EXR: expected exactly one channel (Z), found {}: {names:?}",
        names.len()
    );
    let channel = &layer.channel_data.list[0];
    let FlatSamples::F32(data) = &channel.sample_data else {
        bail!("depth EXR: channel {} is not float32", names[0]);
    };
    let (width, height) = (layer.size.width() as u32, layer.size.height() as u32);
    check_len("depth EXR", data.len(), width, height)?;
    Ok(Plane {
        width,
        height,
        data: data.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn images_larger_than_the_largest_render_are_refused_from_their_header() {
        let wide = vec![1.0f32; MAX_IMAGE_SIDE as usize + 1];
        let side = MAX_IMAGE_SIDE + 1;
        let png = encode_depth_png(&wide, side, 1).unwrap();
        let e = decode_depth_png(&png).unwrap_err().to_string();
        assert!(e.contains("8193×1") && e.contains("8192×8192"), "{e}");
        let exr = encode_depth_exr(&wide, 1, side).unwrap();
        let e = decode_depth_exr(&exr).unwrap_err().to_string();
        assert!(e.contains("1×8193") && e.contains("8192×8192"), "{e}");
        let ok = encode_depth_png(&wide[..8192], 8192, 1).unwrap();
        assert_eq!(decode_depth_png(&ok).unwrap().width, 8192);
    }

    #[test]
    fn depth_conversion_rounds_and_clamps() {
        assert_eq!(depth_m_to_mm(1.2344), 1234);
        assert_eq!(depth_m_to_mm(1.2346), 1235);
        assert_eq!(depth_m_to_mm(0.0), 0);
        assert_eq!(depth_m_to_mm(-1.0), 0);
        assert_eq!(depth_m_to_mm(f32::NAN), 0);
        assert_eq!(depth_m_to_mm(f32::INFINITY), 0);
        assert_eq!(depth_m_to_mm(65.535), 65535);
        assert_eq!(depth_m_to_mm(65.6), 0);
        assert_eq!(depth_m_to_mm(0.0004), 0);
    }

    #[test]
    fn png_round_trip_and_type_checks() {
        let (w, h) = (7, 5);
        let depth: Vec<u16> = (0..w * h).map(|i| (i * 1000) as u16).collect();
        let png = encode_depth_mm_png(&depth, w, h).unwrap();
        let back = decode_depth_png(&png).unwrap();
        assert_eq!((back.width, back.height), (w, h));
        assert_eq!(back.data, depth);
        let err = decode_mask_png(&png).unwrap_err();
        assert!(format!("{err:#}").contains("L16"), "{err:#}");
        let mask: Vec<u8> = (0..w * h).map(|i| (i % 3) as u8).collect();
        let png = encode_mask_png(&mask, w, h).unwrap();
        assert_eq!(decode_mask_png(&png).unwrap().data, mask);
        assert!(decode_depth_png(&png).is_err());
        assert!(encode_mask_png(&mask, w + 1, h).is_err());
    }
}
