//! Loading and saving images by file extension, with typed errors and size limits.
//!
//! Formats: Radiance `.hdr`/`.pic` ([`hdr`]), OpenEXR `.exr` ([`exr`]), LDR `.png`,
//! `.jpg`/`.jpeg` ([`ldr`], decoded from sRGB to linear and flagged), and GPU textures `.ktx2`
//! ([`ktx2`]) and `.dds` ([`dds`]), decoded by [`texture`]. A cube texture opens as a map in
//! the `cube-strip` layout (its level 0's six faces side by side, KTX2 face order); its whole
//! chain is read with [`load_texture`]. The extension picks the
//! format and the file's content must agree with it (a file whose content is another known
//! format is refused with the name to give it). Only regular files are read (a FIFO or a device
//! would never end), their size is checked before they are read, and every header size is
//! checked against [`Limits`] before pixels are allocated.
//!
//! Every file is written atomically ([`write_atomic`]): to a hidden temporary file beside the
//! target, then renamed, so an interrupted run never leaves a half-written file under the final
//! name. Half-float outputs clamp to the largest finite half, 65504 ([`half_clamped`]), never
//! Inf; callers report how much was clamped ([`crate::stats::HalfOverflow`]).

pub mod dds;
pub mod exr;
mod exr_zip;
pub mod hdr;
pub mod ktx2;
pub mod ldr;
pub mod texture;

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
    /// The largest file that is read into memory whole (every format but EXR, which streams):
    /// 8 bytes a texel (16-bit RGBA PNG, uncompressed) plus room for headers.
    pub fn max_file_bytes(&self) -> u64 {
        self.max_texels.saturating_mul(8).saturating_add(64 << 20)
    }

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
    Ktx2,
    Dds,
}

impl FileFormat {
    pub fn from_path(path: &Path) -> Result<FileFormat, ErrorKind> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        match ext.as_str() {
            "hdr" | "pic" | "rgbe" => Ok(FileFormat::Hdr),
            "exr" => Ok(FileFormat::Exr),
            "png" => Ok(FileFormat::Png),
            "jpg" | "jpeg" => Ok(FileFormat::Jpeg),
            "ktx2" => Ok(FileFormat::Ktx2),
            "dds" => Ok(FileFormat::Dds),
            _ => {
                Err(ErrorKind::UnknownFormat(if ext.is_empty() { "(no extension)".into() } else { format!(".{ext}") }))
            }
        }
    }

    pub fn is_ldr(self) -> bool {
        matches!(self, FileFormat::Png | FileFormat::Jpeg)
    }

    /// The format the first bytes of a file say it is (None: none of the known formats).
    pub fn sniff(head: &[u8]) -> Option<FileFormat> {
        if head.starts_with(&exr::MAGIC) {
            Some(FileFormat::Exr)
        } else if head.starts_with(b"#?RADIANCE") || head.starts_with(b"#?RGBE") {
            Some(FileFormat::Hdr)
        } else if head.starts_with(&[0x89, b'P', b'N', b'G']) {
            Some(FileFormat::Png)
        } else if head.starts_with(&[0xFF, 0xD8, 0xFF]) {
            Some(FileFormat::Jpeg)
        } else if head.starts_with(&[0xAB, b'K', b'T', b'X', b' ', b'2', b'0', 0xBB]) {
            Some(FileFormat::Ktx2)
        } else if head.starts_with(b"DDS ") {
            Some(FileFormat::Dds)
        } else {
            None
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            FileFormat::Hdr => "Radiance HDR",
            FileFormat::Exr => "OpenEXR",
            FileFormat::Png => "PNG",
            FileFormat::Jpeg => "JPEG",
            FileFormat::Ktx2 => "KTX2",
            FileFormat::Dds => "DDS",
        }
    }

    /// The usual extension.
    pub fn extension(self) -> &'static str {
        match self {
            FileFormat::Hdr => "hdr",
            FileFormat::Exr => "exr",
            FileFormat::Png => "png",
            FileFormat::Jpeg => "jpg",
            FileFormat::Ktx2 => "ktx2",
            FileFormat::Dds => "dds",
        }
    }
}

/// What kind of file system object `meta` describes, for errors about files that are not
/// regular files.
fn describe_non_regular(meta: &std::fs::Metadata) -> &'static str {
    let t = meta.file_type();
    if t.is_dir() {
        return "a directory";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    "not a file"
}

/// Check that `path` is a regular file (following symlinks) whose content is the format its
/// extension says, and that a format read whole is within the size limits.
fn check_input(path: &Path, format: FileFormat, limits: &Limits) -> Result<(), ErrorKind> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(ErrorKind::NotRegularFile(describe_non_regular(&meta)));
    }
    if format != FileFormat::Exr && meta.len() > limits.max_file_bytes() {
        return Err(ErrorKind::FileTooLarge { bytes: meta.len(), max: limits.max_file_bytes() });
    }
    let mut head = [0u8; 16];
    let n = {
        use std::io::Read;
        let mut f = std::fs::File::open(path)?;
        let mut n = 0;
        while n < head.len() {
            match f.read(&mut head[n..])? {
                0 => break,
                k => n += k,
            }
        }
        n
    };
    match FileFormat::sniff(&head[..n]) {
        Some(content) if content != format => Err(ErrorKind::ExtensionMismatch {
            extension: path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default(),
            content: content.name(),
            suggested: content.extension(),
        }),
        _ => Ok(()),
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
    /// A KTX2 / DDS texture's container, format, shape and level count (the image is its
    /// level 0).
    pub texture: Option<texture::TextureSummary>,
}

/// Decode an image held in memory.
pub fn load_bytes(bytes: &[u8], format: FileFormat, limits: &Limits) -> Result<Loaded, ErrorKind> {
    match format {
        FileFormat::Hdr => {
            let (image, header) = hdr::decode(bytes, limits)?;
            Ok(Loaded {
                image,
                format,
                channels: "RGBE".into(),
                layer: None,
                detail: header.orientation,
                ldr: false,
                texture: None,
            })
        }
        FileFormat::Exr => {
            let (image, info) = exr::decode(std::io::Cursor::new(bytes), limits)?;
            Ok(exr_loaded(image, info))
        }
        FileFormat::Png | FileFormat::Jpeg => {
            let (image, colour) = ldr::decode(bytes, limits)?;
            Ok(Loaded { image, format, channels: colour, layer: None, detail: String::new(), ldr: true, texture: None })
        }
        FileFormat::Ktx2 | FileFormat::Dds => {
            let t = decode_texture(bytes, format, limits)?;
            let mut detail = t.describe();
            for w in &t.warnings {
                detail.push_str(&format!("; read leniently: {w}"));
            }
            Ok(Loaded {
                image: t.level_image(0),
                format,
                channels: t.format.name().to_string(),
                layer: None,
                detail,
                ldr: false,
                texture: Some(t.summary()),
            })
        }
    }
}

fn decode_texture(bytes: &[u8], format: FileFormat, limits: &Limits) -> Result<texture::Texture, ErrorKind> {
    match format {
        FileFormat::Ktx2 => ktx2::decode(bytes, limits),
        FileFormat::Dds => dds::decode(bytes, limits),
        other => Err(ErrorKind::Invalid(format!("{} is an image, not a texture (.ktx2 or .dds)", other.name()))),
    }
}

/// Load a `.ktx2` or `.dds` texture with its whole mip chain.
pub fn load_texture(path: impl AsRef<Path>, limits: &Limits) -> Result<texture::Texture, Error> {
    let path = path.as_ref();
    let format = FileFormat::from_path(path).with_path(path)?;
    if !matches!(format, FileFormat::Ktx2 | FileFormat::Dds) {
        return Err(ErrorKind::Invalid(format!("a baked cube is read from .ktx2 or .dds, not {}", format.name())))
            .with_path(path);
    }
    check_input(path, format, limits).with_path(path)?;
    let bytes = std::fs::read(path).with_path(path)?;
    decode_texture(&bytes, format, limits).with_path(path)
}

fn exr_loaded(image: HdrImage, info: exr::ExrInfo) -> Loaded {
    let detail = format!(
        "{} {}, part {} of {}",
        info.compression,
        if info.tiled { "tiles" } else { "scanlines" },
        info.part + 1,
        info.parts
    );
    Loaded {
        image,
        format: FileFormat::Exr,
        channels: info.channels,
        layer: info.layer,
        detail,
        ldr: false,
        texture: None,
    }
}

/// Load an image file; the extension picks the decoder.
pub fn load(path: impl AsRef<Path>, limits: &Limits) -> Result<Loaded, Error> {
    load_with(path, limits, |_, _| None::<NoSink>).map(|(loaded, _)| loaded)
}

/// Receives an image's rows once they are decoded: in bands of [`Self::band_rows`] rows (the
/// last band may be shorter), each band once, possibly on several threads at a time. What
/// derives from every texel (statistics, histograms, a reduced copy) is computed there while
/// the rows are still in cache, instead of in passes over memory afterwards.
pub trait RowSink: Sync {
    fn band_rows(&self) -> usize;
    /// Rows `y0..` of an image `width` wide (row-major).
    fn band(&self, y0: usize, width: usize, rows: &[crate::image::Rgb]);
}

/// The sink of callers that want none.
pub struct NoSink;

impl RowSink for NoSink {
    fn band_rows(&self) -> usize {
        1
    }
    fn band(&self, _: usize, _: usize, _: &[crate::image::Rgb]) {}
}

/// Give every band of `img` to `sink`, in parallel (for decoders that do not stream rows).
pub fn feed_bands<S: RowSink>(img: &HdrImage, sink: &S) {
    use rayon::prelude::*;
    let (w, band) = (img.width(), sink.band_rows().max(1));
    if w == 0 {
        return;
    }
    img.pixels().par_chunks(band * w).enumerate().for_each(|(i, rows)| sink.band(i * band, w, rows));
}

/// [`load`], handing the rows to the sink `make_sink` returns for the image's size (see
/// [`RowSink`]); EXR scanline files feed it from the decoding threads.
pub fn load_with<S: RowSink>(
    path: impl AsRef<Path>,
    limits: &Limits,
    make_sink: impl FnOnce(usize, usize) -> Option<S>,
) -> Result<(Loaded, Option<S>), Error> {
    let path = path.as_ref();
    let format = FileFormat::from_path(path).with_path(path)?;
    check_input(path, format, limits).with_path(path)?;
    if format == FileFormat::Exr {
        // Stream EXR from the file: its chunks are decoded in parallel as they are read.
        let file = std::fs::File::open(path).with_path(path)?;
        let (image, info, sink) = exr::decode_with(std::io::BufReader::new(file), limits, make_sink).with_path(path)?;
        return Ok((exr_loaded(image, info), sink));
    }
    let bytes = std::fs::read(path).with_path(path)?;
    let loaded = load_bytes(&bytes, format, limits).with_path(path)?;
    let sink = make_sink(loaded.image.width(), loaded.image.height());
    if let Some(sink) = &sink {
        feed_bands(&loaded.image, sink);
    }
    Ok((loaded, sink))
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
        // One 2D level in 32-bit float: what a texture tool reads back losslessly.
        FileFormat::Ktx2 => out = ktx2::encode(&[ktx2::KtxLevel { faces: vec![img] }], ktx2::KtxFormat::Rgba32F, &[])?,
        FileFormat::Dds => {
            return Err(ErrorKind::Unsupported(
                "writing a DDS image (`envscope bake --format dds` writes the baked cubes as DDS)".into(),
            ))
        }
    }
    Ok(out)
}

/// Write an image; the extension picks the encoder ([`write_atomic`]).
pub fn save(path: impl AsRef<Path>, img: &HdrImage, opts: &SaveOptions) -> Result<(), Error> {
    let path = path.as_ref();
    let format = FileFormat::from_path(path).with_path(path)?;
    let bytes = save_bytes(img, format, opts).with_path(path)?;
    write_atomic(path, &bytes)
}

/// Temporary files being written, removed by [`remove_partial_files`] when the process is
/// interrupted.
static PARTIAL: std::sync::Mutex<Vec<std::path::PathBuf>> = std::sync::Mutex::new(Vec::new());

/// Write `bytes` to `path` atomically: into a hidden temporary file in the same folder
/// (`.NAME.XXXXXX.partial`), then renamed over the target. A failure, or an interrupt that
/// [`remove_partial_files`] handles, leaves the target as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    use std::io::Write;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut tmp =
        tempfile::Builder::new().prefix(&format!(".{name}.")).suffix(".partial").tempfile_in(dir).with_path(path)?;
    let tmp_path = tmp.path().to_path_buf();
    if let Ok(mut p) = PARTIAL.lock() {
        p.push(tmp_path.clone());
    }
    let result = tmp
        .write_all(bytes)
        .and_then(|_| tmp.flush())
        .with_path(path)
        .and_then(|_| tmp.persist(path).map(|_| ()).map_err(|e| Error::new(path, e.error)));
    if let Ok(mut p) = PARTIAL.lock() {
        p.retain(|t| *t != tmp_path);
    }
    result
}

/// Whether `a` and `b` name the same file: the same path after resolving links, or another
/// name of it (a hard link). A path that does not exist is no other file.
pub fn same_file(a: &Path, b: &Path) -> bool {
    matches!((file_identity(a), file_identity(b)), (Some(x), Some(y)) if x == y)
}

/// What identifies an existing file whatever name it is reached by: device and inode on Unix,
/// the canonical path elsewhere; None for a path that does not exist.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct FileIdentity(#[cfg(unix)] (u64, u64), #[cfg(not(unix))] std::path::PathBuf);

/// The identity of the file at `path` (one `stat`), for comparing many paths at once.
pub fn file_identity(path: &Path) -> Option<FileIdentity> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        let m = std::fs::metadata(path).ok()?;
        Some(FileIdentity((m.dev(), m.ino())))
    }
    #[cfg(not(unix))]
    {
        path.canonicalize().ok().map(FileIdentity)
    }
}

/// Remove the temporary files of writes under way (the CLI calls this when interrupted).
pub fn remove_partial_files() {
    if let Ok(p) = PARTIAL.lock() {
        for t in p.iter() {
            let _ = std::fs::remove_file(t);
        }
    }
}

/// `v` as a half float, clamped to the finite half range: a value above 65504 is stored as
/// 65504, never as Inf. NaN stays NaN (an image that holds one is written as it is; products
/// are sanitized before they are written).
#[inline]
pub fn half_clamped(v: f32) -> half::f16 {
    if v.is_nan() {
        return half::f16::NAN;
    }
    half::f16::from_f32(v.clamp(-half::f16::MAX.to_f32(), half::f16::MAX.to_f32()))
}
