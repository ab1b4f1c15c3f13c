//! LDR images (PNG, JPEG) through the `image` crate: decoded from sRGB to linear on load
//! (and flagged as LDR), and PNG previews written with exposure and a tone map.

use super::Limits;
use crate::error::ErrorKind;
use crate::image::HdrImage;
use crate::tonemap::{srgb_decode, to_u8, ToneMap};
use std::io::Cursor;

fn image_err(e: image::ImageError) -> ErrorKind {
    match e {
        image::ImageError::Limits(l) => ErrorKind::Image(format!("over the decoder's limits: {l}")),
        image::ImageError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            ErrorKind::Truncated("image data ends early".into())
        }
        other => ErrorKind::Image(other.to_string()),
    }
}

/// Decode a PNG or JPEG held in memory; returns the linear image and the colour type name.
pub fn decode(bytes: &[u8], limits: &Limits) -> Result<(HdrImage, String), ErrorKind> {
    let reader = image::ImageReader::new(Cursor::new(bytes)).with_guessed_format().map_err(ErrorKind::Io)?;
    if reader.format().is_none() {
        return Err(ErrorKind::BadMagic { format: "PNG or JPEG", detail: "unrecognised signature".into() });
    }
    if reader.format() == Some(image::ImageFormat::Jpeg) {
        check_jpeg_complete(bytes)?;
    }
    let (w, h) = image::ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(ErrorKind::Io)?
        .into_dimensions()
        .map_err(image_err)?;
    limits.check(w as u64, h as u64)?;
    let mut reader = reader;
    let mut lim = image::Limits::default();
    lim.max_image_width = Some(limits.max_width.min(u32::MAX as u64) as u32);
    lim.max_image_height = Some(limits.max_height.min(u32::MAX as u64) as u32);
    lim.max_alloc = Some(limits.max_texels.saturating_mul(16));
    reader.limits(lim);
    let decoded = reader.decode().map_err(image_err)?;
    let colour = format!("{:?}", decoded.color());
    let rgb = decoded.into_rgb32f();
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    let pixels =
        rgb.into_raw().chunks_exact(3).map(|c| [srgb_decode(c[0]), srgb_decode(c[1]), srgb_decode(c[2])]).collect();
    Ok((HdrImage::from_pixels(w, h, pixels).expect("decoder size"), colour))
}

/// A JPEG decoder fills a cut-short scan with grey and reports nothing, so a JPEG must reach
/// its end-of-image marker (FF D9) after its last start-of-scan (FF DA).
fn check_jpeg_complete(bytes: &[u8]) -> Result<(), ErrorKind> {
    let marker = |m: u8| bytes.windows(2).rposition(|w| w == [0xFF, m]);
    match (marker(0xDA), marker(0xD9)) {
        (None, _) => Err(ErrorKind::Truncated(format!("the JPEG ends before its scan data ({} bytes)", bytes.len()))),
        (Some(sos), eoi) if eoi.is_none_or(|e| e < sos) => Err(ErrorKind::Truncated(format!(
            "the JPEG ends inside its scan data at byte {} (no end-of-image marker)",
            bytes.len()
        ))),
        _ => Ok(()),
    }
}

/// Encode a tone-mapped 8-bit sRGB PNG preview.
pub fn encode_png(img: &HdrImage, tonemap: ToneMap, exposure_ev: f32, out: &mut Vec<u8>) -> Result<(), ErrorKind> {
    use rayon::prelude::*;
    let bytes: Vec<u8> =
        img.pixels().par_iter().flat_map_iter(|&p| to_u8(tonemap.apply(p, exposure_ev, 0.0))).collect();
    let buf = image::RgbImage::from_raw(img.width() as u32, img.height() as u32, bytes).expect("buffer size");
    buf.write_to(&mut Cursor::new(out), image::ImageFormat::Png).map_err(image_err)
}
