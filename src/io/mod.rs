//! Loading and saving images by file extension, with typed errors and size limits.
//!
//! Formats: Radiance `.hdr`/`.pic` ([`hdr`]), OpenEXR `.exr` ([`exr`]), and LDR `.png`,
//! `.jpg`/`.jpeg` ([`ldr`], decoded from sRGB to linear and flagged). The extension picks the
//! format and the file's magic number must agree with it. Every header size is checked against
//! [`Limits`] before pixels are allocated.

pub mod dds;
pub mod exr;
pub mod hdr;
pub mod ktx2;
pub mod ldr;

use crate::error::{Error, ErrorKind, WithPath};
use crate::image::HdrImage;
use crate::tonemap::ToneMap;
use serde::Serialize;
use std::path::Path;

/// Largest image accepted, checked before allocating.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    pub max_width: u64,
    pub max_height: u64,
    pub max_texels: u64,
}

impl Default for Limits {
    /// 32768 x 32768 and at most 2^30 texels (12 GiB of linear RGB f32).
    fn default() -> Self {
        Self { max_width: 32768, max_height: 32768, max_texels: 1 << 30 }
    }
}

impl Limits {
    /// Refuse zero sizes and sizes over the limits.
    pub fn check(&self, width: u64, height: u64) -> Result<(), ErrorKind> {
        if width == 0 || height == 0 {
            return Err(ErrorKind::ZeroSize { width, height });
        }
        let texels = width.saturating_mul(height);
        if width > self.max_width || height > self.max_height || texels > self.max_texels {
            return Err(ErrorKind::TooLarge {
                width,
                height,
                texels,
                max_width: self.max_width,
                max_height: self.max_height,
                max_texels: self.max_texels,
            });
        }
        Ok(())
    }
}

/// File formats by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FileFormat {
    Hdr,
    Exr,
    Png,
    Jpeg,
}

impl FileFormat {
    pub fn from_path(path: &Path) -> Result<FileFormat, ErrorKind> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        match ext.as_str() {
            "hdr" | "pic" | "rgbe" => Ok(FileFormat::Hdr),
            "exr" => Ok(FileFormat::Exr),
            "png" => Ok(FileFormat::Png),
            "jpg" | "jpeg" => Ok(FileFormat::Jpeg),
            _ => {
                Err(ErrorKind::UnknownFormat(if ext.is_empty() { "(no extension)".into() } else { format!(".{ext}") }))
            }
        }
    }

    pub fn is_ldr(self) -> bool {
        matches!(self, FileFormat::Png | FileFormat::Jpeg)
    }
}

/// An image and what is known about where it came from.
#[derive(Clone, Debug)]
pub struct Loaded {
    pub image: HdrImage,
    pub format: FileFormat,
    /// Channels read, e.g. `"RGB float"`, `"RGBA half"`, `"Y half"`, `"RGBE"`, `"Rgb8"`.
    pub channels: String,
    /// EXR layer (part) name, if the part read has one.
    pub layer: Option<String>,
    /// Format details: EXR compression and part, HDR orientation.
    pub detail: String,
    /// Decoded from an 8-bit (or 16-bit) sRGB file rather than HDR data.
    pub ldr: bool,
}

/// Decode an image held in memory.
pub fn load_bytes(bytes: &[u8], format: FileFormat, limits: &Limits) -> Result<Loaded, ErrorKind> {
    match format {
        FileFormat::Hdr => {
            let (image, header) = hdr::decode(bytes, limits)?;
            Ok(Loaded { image, format, channels: "RGBE".into(), layer: None, detail: header.orientation, ldr: false })
        }
        FileFormat::Exr => {
            let (image, info) = exr::decode(std::io::Cursor::new(bytes), limits)?;
            Ok(exr_loaded(image, info))
        }
        FileFormat::Png | FileFormat::Jpeg => {
            let (image, colour) = ldr::decode(bytes, limits)?;
            Ok(Loaded { image, format, channels: colour, layer: None, detail: String::new(), ldr: true })
        }
    }
}

fn exr_loaded(image: HdrImage, info: exr::ExrInfo) -> Loaded {
    let detail = format!(
        "{} {}, part {} of {}",
        info.compression,
        if info.tiled { "tiles" } else { "scanlines" },
        info.part + 1,
        info.parts
    );
    Loaded { image, format: FileFormat::Exr, channels: info.channels, layer: info.layer, detail, ldr: false }
}

/// Load an image file; the extension picks the decoder.
pub fn load(path: impl AsRef<Path>, limits: &Limits) -> Result<Loaded, Error> {
    let path = path.as_ref();
    let format = FileFormat::from_path(path).with_path(path)?;
    if format == FileFormat::Exr {
        // Stream EXR from the file: its chunks are decoded in parallel as they are read.
        let file = std::fs::File::open(path).with_path(path)?;
        let (image, info) = exr::decode(std::io::BufReader::new(file), limits).with_path(path)?;
        return Ok(exr_loaded(image, info));
    }
    let bytes = std::fs::read(path).with_path(path)?;
    load_bytes(&bytes, format, limits).with_path(path)
}

/// The default environment shipped in `assets/` and embedded in the binary: Greg Zaal's
/// "sunset" (CC0, Poly Haven), 1024 x 512 equirect, DWAB-compressed EXR.
pub const DEFAULT_HDRI: &[u8] = include_bytes!("../../assets/sunset_1k.exr");
pub const DEFAULT_HDRI_NAME: &str = "sunset_1k.exr (embedded)";

/// Decode the embedded default environment.
pub fn load_default() -> Loaded {
    load_bytes(DEFAULT_HDRI, FileFormat::Exr, &Limits::default()).expect("the embedded default HDRI decodes")
}

/// How to write an image.
#[derive(Clone, Debug, Default)]
pub struct SaveOptions {
    /// EXR sample precision.
    pub exr_precision: exr::ExrPrecision,
    /// EXR text attributes (e.g. a LUT's axis conventions).
    pub exr_attributes: Vec<(String, String)>,
    /// PNG preview: tone map and exposure in stops.
    pub tonemap: ToneMap,
    pub exposure_ev: f32,
}

/// Encode to bytes in `format`.
pub fn save_bytes(img: &HdrImage, format: FileFormat, opts: &SaveOptions) -> Result<Vec<u8>, ErrorKind> {
    if img.width() == 0 || img.height() == 0 {
        return Err(ErrorKind::ZeroSize { width: img.width() as u64, height: img.height() as u64 });
    }
    let mut out = Vec::new();
    match format {
        FileFormat::Exr => exr::encode(img, opts.exr_precision, &opts.exr_attributes, std::io::Cursor::new(&mut out))?,
        FileFormat::Hdr => hdr::encode(img, &mut out)?,
        FileFormat::Png => ldr::encode_png(img, opts.tonemap, opts.exposure_ev, &mut out)?,
        FileFormat::Jpeg => return Err(ErrorKind::Unsupported("writing JPEG (use .png for previews)".into())),
    }
    Ok(out)
}

/// Write an image; the extension picks the encoder. The file is written to a temporary name
/// beside the target and renamed, so a failed write never leaves a half file.
pub fn save(path: impl AsRef<Path>, img: &HdrImage, opts: &SaveOptions) -> Result<(), Error> {
    let path = path.as_ref();
    let format = FileFormat::from_path(path).with_path(path)?;
    let bytes = save_bytes(img, format, opts).with_path(path)?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    std::fs::write(&tmp, &bytes).with_path(path)?;
    std::fs::rename(&tmp, path).with_path(path)
}
