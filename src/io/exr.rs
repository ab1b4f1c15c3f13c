//! OpenEXR reading and writing through the `exr` crate.
//!
//! Reading takes every compression the crate decodes (DWAA and DWAB included), half, float and
//! uint channels, scanline and tiled files (the largest resolution level of mip-mapped ones),
//! and picks the first part (layer) that has `R`, `G` and `B` channels (alpha is ignored), or
//! failing that the first with a `Y` channel, which is read as grey. Headers are checked against
//! [`Limits`] before any pixel is allocated. Writing produces one ZIP-compressed scanline part
//! with `R, G, B` in half or float and optional text attributes.

use super::Limits;
use crate::error::ErrorKind;
use crate::image::{HdrImage, Rgb};
use exr::prelude::*;
use std::io::{Read, Seek, SeekFrom};
use std::result::Result;

pub const MAGIC: [u8; 4] = [0x76, 0x2f, 0x31, 0x01];

/// What was read, beside the pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct ExrInfo {
    /// `"RGB"`, `"RGBA"` or `"Y"`, followed by the sample type, e.g. `"RGBA half"`.
    pub channels: String,
    /// The part's layer name, if it has one.
    pub layer: Option<String>,
    /// Index of the part that was read.
    pub part: usize,
    pub parts: usize,
    pub compression: String,
    pub tiled: bool,
}

fn exr_err(e: exr::error::Error) -> ErrorKind {
    match e {
        exr::error::Error::Io(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            ErrorKind::Truncated("file ends inside the OpenEXR data".into())
        }
        exr::error::Error::NotSupported(what) => ErrorKind::Unsupported(format!("OpenEXR {what}")),
        other => ErrorKind::Exr(other.to_string()),
    }
}

fn sample_type_name(t: exr::meta::attribute::SampleType) -> &'static str {
    match t {
        exr::meta::attribute::SampleType::F16 => "half",
        exr::meta::attribute::SampleType::F32 => "float",
        exr::meta::attribute::SampleType::U32 => "uint",
    }
}

enum Pick {
    Rgb { part: usize, alpha: bool },
    Y { part: usize },
}

/// Decode an OpenEXR stream.
pub fn decode<R: Read + Seek>(mut reader: R, limits: &Limits) -> Result<(HdrImage, ExrInfo), ErrorKind> {
    let mut magic = [0u8; 4];
    reader
        .read_exact(&mut magic)
        .map_err(|_| ErrorKind::Truncated("shorter than the 4-byte OpenEXR magic number".into()))?;
    if magic != MAGIC {
        return Err(ErrorKind::BadMagic {
            format: "OpenEXR",
            detail: format!("magic number is {magic:02x?}, expected 76 2f 31 01"),
        });
    }
    reader.seek(SeekFrom::Start(0))?;
    // The exr crate can panic on some malformed input; a broken file must never take the
    // program down, so a panic becomes an error naming the decoder.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| decode_inner(&mut reader, limits)));
    match result {
        Ok(r) => r,
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            Err(ErrorKind::Malformed(format!("OpenEXR decoder failed: {msg}")))
        }
    }
}

fn decode_inner<R: Read + Seek>(reader: &mut R, limits: &Limits) -> Result<(HdrImage, ExrInfo), ErrorKind> {
    let meta = exr::meta::MetaData::read_from_buffered(&mut *reader, false).map_err(exr_err)?;
    for h in &meta.headers {
        limits.check(h.layer_size.width() as u64, h.layer_size.height() as u64)?;
    }
    let has = |h: &exr::meta::header::Header, name: &str| h.channels.list.iter().any(|c| c.name.eq(name));
    let pick = meta
        .headers
        .iter()
        .position(|h| !h.deep && has(h, "R") && has(h, "G") && has(h, "B"))
        .map(|part| Pick::Rgb { part, alpha: has(&meta.headers[part], "A") })
        .or_else(|| meta.headers.iter().position(|h| !h.deep && has(h, "Y")).map(|part| Pick::Y { part }));
    let Some(pick) = pick else {
        let names: Vec<String> =
            meta.headers.iter().flat_map(|h| h.channels.list.iter().map(|c| c.name.to_string())).collect();
        return Err(ErrorKind::Unsupported(format!(
            "no part with R, G, B or Y channels (channels found: {})",
            if names.is_empty() { "none".to_string() } else { names.join(", ") }
        )));
    };
    let part = match pick {
        Pick::Rgb { part, .. } | Pick::Y { part } => part,
    };
    let header = &meta.headers[part];
    let sample = |name: &str| {
        header.channels.list.iter().find(|c| c.name.eq(name)).map(|c| sample_type_name(c.sample_type)).unwrap_or("?")
    };
    let (channels, first) = match pick {
        Pick::Rgb { alpha, .. } => (if alpha { "RGBA" } else { "RGB" }, "R"),
        Pick::Y { .. } => ("Y", "Y"),
    };
    let info = ExrInfo {
        channels: format!("{channels} {}", sample(first)),
        layer: header.own_attributes.layer_name.as_ref().map(|t| t.to_string()),
        part,
        parts: meta.headers.len(),
        compression: format!("{:?}", header.compression),
        tiled: matches!(header.blocks, exr::meta::BlockDescription::Tiles(_)),
    };
    reader.seek(SeekFrom::Start(0))?;
    let create = |size: Vec2<usize>| HdrImage::new(size.width(), size.height());
    let image = match pick {
        Pick::Rgb { .. } => {
            read()
                .no_deep_data()
                .largest_resolution_level()
                .specific_channels()
                .required("R")
                .required("G")
                .required("B")
                .collect_pixels(
                    move |size, _| create(size),
                    |img: &mut HdrImage, pos, (r, g, b): (f32, f32, f32)| img.set(pos.x(), pos.y(), [r, g, b]),
                )
                .first_valid_layer()
                .all_attributes()
                .from_buffered(&mut *reader)
                .map_err(exr_err)?
                .layer_data
                .channel_data
                .pixels
        }
        Pick::Y { .. } => {
            read()
                .no_deep_data()
                .largest_resolution_level()
                .specific_channels()
                .required("Y")
                .collect_pixels(
                    move |size, _| create(size),
                    |img: &mut HdrImage, pos, (y,): (f32,)| img.set(pos.x(), pos.y(), [y, y, y]),
                )
                .first_valid_layer()
                .all_attributes()
                .from_buffered(&mut *reader)
                .map_err(exr_err)?
                .layer_data
                .channel_data
                .pixels
        }
    };
    Ok((image, info))
}

/// Sample precision of a written EXR.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ExrPrecision {
    #[default]
    Half,
    Float,
}

/// Write `img` as a single-part, ZIP-compressed RGB EXR. `attributes` become text attributes
/// (names and values must be Latin-1; others are refused).
pub fn encode<W: std::io::Write + Seek>(
    img: &HdrImage,
    precision: ExrPrecision,
    attributes: &[(String, String)],
    writer: W,
) -> Result<(), ErrorKind> {
    if img.width() == 0 || img.height() == 0 {
        return Err(ErrorKind::ZeroSize { width: img.width() as u64, height: img.height() as u64 });
    }
    let mut attrs = LayerAttributes::default();
    for (k, v) in attributes {
        let (Some(k), Some(v)) = (Text::new_or_none(k), Text::new_or_none(v)) else {
            return Err(ErrorKind::Invalid(format!("EXR attribute {k:?} is not Latin-1 text")));
        };
        attrs.other.insert(k, exr::meta::attribute::AttributeValue::Text(v));
    }
    let encoding =
        Encoding { compression: Compression::ZIP16, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing };
    let size = (img.width(), img.height());
    let get = |pos: Vec2<usize>| -> Rgb { img.get(pos.x(), pos.y()) };
    let result = match precision {
        ExrPrecision::Half => {
            let channels = SpecificChannels::rgb(|pos: Vec2<usize>| {
                let p = get(pos);
                (f16::from_f32(p[0]), f16::from_f32(p[1]), f16::from_f32(p[2]))
            });
            Image::from_layer(Layer::new(size, attrs, encoding, channels)).write().to_buffered(writer)
        }
        ExrPrecision::Float => {
            let channels = SpecificChannels::rgb(|pos: Vec2<usize>| {
                let p = get(pos);
                (p[0], p[1], p[2])
            });
            Image::from_layer(Layer::new(size, attrs, encoding, channels)).write().to_buffered(writer)
        }
    };
    result.map_err(exr_err)
}
