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

/// Bytes read from the start of a file to find its headers (header sizes are bounded by the
/// attribute sizes real files use; a longer header is left to the decoder).
const HEADER_SCAN_BYTES: u64 = 1 << 20;

/// What the headers say about where the data lies.
struct ScannedParts {
    /// Where the offset tables start.
    headers_end: u64,
    /// Chunks per part, where the header gives it (`chunkCount`) or it follows from a
    /// scanline part's data window and compression.
    chunks: Vec<Option<u64>>,
}

fn is_truncation(e: &ErrorKind) -> bool {
    match e {
        ErrorKind::Truncated(_) => true,
        ErrorKind::Exr(m) => m.contains("missing bytes") || m.contains("end of file") || m.contains("unexpected end"),
        _ => false,
    }
}

/// Scanline rows per chunk of a compression (OpenEXR file layout, "Compression").
fn lines_per_chunk(compression: u8) -> Option<u64> {
    match compression {
        0..=2 => Some(1),          // none, RLE, ZIPS
        3 | 5 => Some(16),         // ZIP, PXR24
        4 | 6 | 7 | 8 => Some(32), // PIZ, B44, B44A, DWAA
        9 => Some(256),            // DWAB
        _ => None,
    }
}

/// Walk the header attributes (`name\0 type\0 size value`) of every part; check each data
/// window. `Err(Truncated)` when the headers run past the bytes scanned, `Err(Malformed)` for a
/// data window whose max is below its min.
fn scan_headers(bytes: &[u8], file_len: u64) -> Result<ScannedParts, ErrorKind> {
    let short = || ErrorKind::Truncated(format!("the file ends inside its header ({file_len} bytes)"));
    if bytes.len() < 8 {
        return Err(short());
    }
    let version = u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]);
    let (tiled, multipart) = (version & 0x200 != 0, version & 0x1000 != 0);
    let mut at = 8usize;
    let mut chunks = Vec::new();
    loop {
        let cstr = |at: &mut usize| -> Result<String, ErrorKind> {
            let end = bytes[*at..].iter().position(|&b| b == 0).ok_or_else(short)?;
            let s = String::from_utf8_lossy(&bytes[*at..*at + end]).into_owned();
            *at += end + 1;
            Ok(s)
        };
        if *bytes.get(at).ok_or_else(short)? == 0 {
            break; // the end of the header list (multi-part) or of the only header
        }
        let (mut window, mut compression, mut count, mut part_tiled) = (None, 0u8, None, tiled);
        loop {
            let name = cstr(&mut at)?;
            if name.is_empty() {
                break;
            }
            let kind = cstr(&mut at)?;
            let size = bytes.get(at..at + 4).ok_or_else(short)?;
            let size = i32::from_le_bytes([size[0], size[1], size[2], size[3]]).max(0) as usize;
            at += 4;
            let value = bytes.get(at..at + size).ok_or_else(short)?;
            at += size;
            let i32_at = |k: usize| value.get(4 * k..4 * k + 4).map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            match (name.as_str(), kind.as_str()) {
                ("dataWindow", "box2i") => {
                    if let (Some(x0), Some(y0), Some(x1), Some(y1)) = (i32_at(0), i32_at(1), i32_at(2), i32_at(3)) {
                        if x1 < x0 || y1 < y0 {
                            return Err(ErrorKind::Malformed(format!(
                                "the data window ({x0}, {y0}) - ({x1}, {y1}) has its max below its min"
                            )));
                        }
                        window = Some((y1 as i64 - y0 as i64 + 1) as u64);
                    }
                }
                ("compression", _) => compression = value.first().copied().unwrap_or(0),
                ("chunkCount", _) => count = i32_at(0).map(|c| c.max(0) as u64),
                ("type", _) => part_tiled = String::from_utf8_lossy(value).contains("tile"),
                _ => {}
            }
        }
        let from_window =
            (!part_tiled).then(|| window.zip(lines_per_chunk(compression)).map(|(h, l)| h.div_ceil(l))).flatten();
        chunks.push(count.or(from_window));
        if !multipart {
            break;
        }
    }
    let headers_end = at as u64 + multipart as u64;
    Ok(ScannedParts { headers_end, chunks })
}

/// Where a file the decoder found short is cut: in the header, in the offset tables, or in the
/// pixel data of a chunk (read from the offset table).
fn truncation_site<R: Read + Seek>(reader: &mut R, len: u64, scan: Option<ScannedParts>) -> String {
    let Some(scan) = scan else {
        return format!("the file ends inside its header ({len} bytes)");
    };
    let total: Option<u64> = scan.chunks.iter().copied().sum();
    let Some(total) = total else {
        return format!("the file ends inside its pixel data ({len} bytes; the header describes more)");
    };
    let table_end = scan.headers_end + 8 * total;
    if table_end > len {
        return format!(
            "the file ends inside its offset table ({len} bytes; the table of {total} chunks ends at byte {table_end})"
        );
    }
    let mut table = vec![0u8; (8 * total) as usize];
    if reader.seek(SeekFrom::Start(scan.headers_end)).is_err() || reader.read_exact(&mut table).is_err() {
        return format!("the file ends inside its offset table ({len} bytes)");
    }
    for (i, o) in table.chunks_exact(8).enumerate() {
        let offset = u64::from_le_bytes(o.try_into().expect("8 bytes"));
        if offset + 8 > len {
            return format!("chunk {} of {total} starts at byte {offset}, past the end of the {len}-byte file", i + 1);
        }
        // A scanline chunk: y (4 bytes), data size (4 bytes), data.
        let mut sz = [0u8; 4];
        if reader.seek(SeekFrom::Start(offset + 4)).is_ok() && reader.read_exact(&mut sz).is_ok() {
            let end = offset + 8 + u32::from_le_bytes(sz) as u64;
            if end > len {
                return format!(
                    "chunk {} of {total} (at byte {offset}) needs bytes up to {end}, but the file ends at byte {len}",
                    i + 1
                );
            }
        }
    }
    format!("the pixel data is cut short ({len} bytes)")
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
pub fn decode<R: Read + Seek>(reader: R, limits: &Limits) -> Result<(HdrImage, ExrInfo), ErrorKind> {
    decode_with(reader, limits, |_, _| None::<super::NoSink>).map(|(img, info, _)| (img, info))
}

/// [`decode`], handing the rows to the sink `make_sink` returns for the image's size (if any)
/// as they are decoded: on worker threads, while they are in cache, for scanline files with
/// float or half RGB; after the decode for the others.
pub fn decode_with<R: Read + Seek, S: super::RowSink>(
    mut reader: R,
    limits: &Limits,
    make_sink: impl FnOnce(usize, usize) -> Option<S>,
) -> Result<(HdrImage, ExrInfo, Option<S>), ErrorKind> {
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
    let len = reader.seek(SeekFrom::End(0))?;
    // The header says what the file should hold: check it before the decoder reads pixels, and
    // say where a file is cut short in its own terms.
    let mut head = vec![0u8; len.min(HEADER_SCAN_BYTES) as usize];
    reader.seek(SeekFrom::Start(0))?;
    reader.read_exact(&mut head)?;
    let scan = scan_headers(&head, len);
    if let Err(ErrorKind::Malformed(m)) = &scan {
        return Err(ErrorKind::Malformed(m.clone()));
    }
    reader.seek(SeekFrom::Start(0))?;
    // The exr crate can panic on some malformed input; a broken file must never take the
    // program down, so a panic becomes an error naming the decoder.
    let result =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| decode_inner(&mut reader, limits, make_sink)));
    match result {
        Ok(Err(e)) if is_truncation(&e) => Err(ErrorKind::Truncated(truncation_site(&mut reader, len, scan.ok()))),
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

fn decode_inner<R: Read + Seek, S: super::RowSink>(
    reader: &mut R,
    limits: &Limits,
    make_sink: impl FnOnce(usize, usize) -> Option<S>,
) -> Result<(HdrImage, ExrInfo, Option<S>), ErrorKind> {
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
    let (w, h) = (header.layer_size.width(), header.layer_size.height());
    let sink = make_sink(w, h);
    reader.seek(SeekFrom::Start(0))?;
    if let Pick::Rgb { .. } = pick {
        if let Some(image) = decode_scanlines_parallel(&mut *reader, &meta, part, sink.as_ref())? {
            return Ok((image, info, sink));
        }
        reader.seek(SeekFrom::Start(0))?;
    }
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
    if let Some(sink) = &sink {
        super::feed_bands(&image, sink);
    }
    Ok((image, info, sink))
}

/// The common case at full speed: a scanline part with float or half R, G and B. Chunks are
/// read in file order on this thread; each group of consecutive blocks that fills whole sink
/// bands is decompressed, converted into its rows and given to the sink on a rayon worker as
/// soon as its last chunk is read (ZIP blocks by [`super::exr_zip`], others by the crate).
/// `Ok(None)`: the part is not of this kind (the generic reader takes it).
fn decode_scanlines_parallel<R: Read + Seek, S: super::RowSink>(
    reader: &mut R,
    meta: &exr::meta::MetaData,
    part: usize,
    sink: Option<&S>,
) -> Result<Option<HdrImage>, ErrorKind> {
    use exr::block::chunk::CompressedBlock;
    use exr::block::reader::ChunksReader;
    use exr::meta::attribute::SampleType;
    let header = &meta.headers[part];
    if header.deep || !matches!(header.blocks, exr::meta::BlockDescription::ScanLines) {
        return Ok(None);
    }
    // Channel index and type of R, G and B; subsampled or integer channels go the generic way.
    let mut rgb = [(usize::MAX, SampleType::F32); 3];
    for (i, c) in header.channels.list.iter().enumerate() {
        let slot = ["R", "G", "B"].iter().position(|n| c.name.eq(n));
        if let Some(slot) = slot {
            if c.sampling != Vec2(1, 1) || c.sample_type == SampleType::U32 {
                return Ok(None);
            }
            rgb[slot] = (i, c.sample_type);
        }
    }
    if rgb.iter().any(|c| c.0 == usize::MAX) {
        return Ok(None);
    }
    let (w, h) = (header.layer_size.width(), header.layer_size.height());
    let lines = header.compression.scan_lines_per_block();
    // ZIP blocks of files without subsampled channels are decoded here (`exr_zip`), the rest
    // by the crate.
    let zip = matches!(header.compression, Compression::ZIP1 | Compression::ZIP16)
        && header.channels.list.iter().all(|c| c.sampling == Vec2(1, 1));
    let band = sink.map_or(1, |s| s.band_rows()).max(1);
    // Blocks per task: whole bands, and at least ~1 MB of pixels so tasks are worth spawning.
    let lcm = lines / gcd(lines, band) * band;
    let rows_per_task = lcm * (((1 << 20) / (12 * w.max(1))).max(1)).div_ceil(lcm);
    let blocks_per_task = rows_per_task / lines;
    let blocks = h.div_ceil(lines);
    let tasks = blocks.div_ceil(blocks_per_task);
    let mut image = HdrImage::new(w, h);
    let mut slices: Vec<Option<&mut [Rgb]>> = image.pixels_mut().chunks_mut(rows_per_task * w).map(Some).collect();
    let mut pending: Vec<Vec<Option<exr::block::chunk::Chunk>>> =
        (0..tasks).map(|t| (0..blocks_per_task.min(blocks - t * blocks_per_task)).map(|_| None).collect()).collect();
    let mut missing: Vec<usize> = pending.iter().map(Vec::len).collect();
    let failure: std::sync::Mutex<Option<ErrorKind>> = std::sync::Mutex::new(None);
    let in_flight = std::sync::atomic::AtomicUsize::new(0);
    let max_in_flight = 2 * rayon::current_num_threads() + 2;
    let y_origin = header.own_attributes.layer_position.y() as i64;
    let mut chunks = exr::block::read(&mut *reader, false)
        .map_err(exr_err)?
        .filter_chunks(false, |_, _, block| block.layer == part)
        .map_err(exr_err)?;
    let read_result = rayon::in_place_scope(|scope| -> Result<(), ErrorKind> {
        while let Some(chunk) = chunks.read_next_chunk() {
            let chunk = chunk.map_err(exr_err)?;
            let CompressedBlock::ScanLine(block) = &chunk.compressed_block else {
                return Err(ErrorKind::Malformed("a scanline part holds a non-scanline chunk".into()));
            };
            let y = block.y_coordinate as i64 - y_origin;
            if y < 0 || y >= h as i64 || y as usize % lines != 0 {
                return Err(ErrorKind::Malformed(format!("a chunk starts at row {y}, outside the data window")));
            }
            let index = y as usize / lines;
            let (task, slot) = (index / blocks_per_task, index % blocks_per_task);
            if pending[task][slot].is_some() || slices[task].is_none() {
                return Err(ErrorKind::Malformed(format!("the chunk of row {y} appears twice")));
            }
            pending[task][slot] = Some(chunk);
            missing[task] -= 1;
            if missing[task] == 0 {
                // Back-pressure: reading outruns decompressing, and without a bound the whole
                // compressed file (a GB at 16K) would wait in memory. This thread helps with the
                // queued work instead.
                while in_flight.load(std::sync::atomic::Ordering::Acquire) >= max_in_flight {
                    if rayon::yield_now() != Some(rayon::Yield::Executed) {
                        std::thread::sleep(std::time::Duration::from_micros(100));
                    }
                }
                in_flight.fetch_add(1, std::sync::atomic::Ordering::AcqRel);
                let in_flight = &in_flight;
                let group: Vec<exr::block::chunk::Chunk> = pending[task].drain(..).flatten().collect();
                let rows = slices[task].take().expect("checked above");
                let failure = &failure;
                scope.spawn(move |_| {
                    let y0 = task * rows_per_task;
                    let mut zip = zip.then(super::exr_zip::ZipBlockDecoder::new);
                    let done = group.into_iter().try_for_each(|chunk| {
                        if let (Some(zip), CompressedBlock::ScanLine(block)) = (zip.as_mut(), &chunk.compressed_block) {
                            let y = (block.y_coordinate as i64 - y_origin) as usize;
                            let lines = lines.min(h - y);
                            let texels = ((y - y0) * w)..((y - y0 + lines) * w);
                            let Some(block_rows) = rows.get_mut(texels) else {
                                return Err(ErrorKind::Malformed(format!(
                                    "the block of row {y} lies outside its rows"
                                )));
                            };
                            let data = &block.compressed_pixels_le;
                            return zip.decode_into(data, &header.channels, rgb, w, lines, y, block_rows);
                        }
                        let block =
                            exr::block::UncompressedBlock::decompress_chunk(chunk, meta, false).map_err(exr_err)?;
                        convert_block(&block, &header.channels, rgb, w, y0, rows)
                    });
                    match done {
                        Ok(()) => {
                            if let Some(sink) = sink {
                                for (i, band_rows) in rows.chunks(band * w).enumerate() {
                                    sink.band(y0 + i * band, w, band_rows);
                                }
                            }
                        }
                        Err(e) => {
                            if let Ok(mut f) = failure.lock() {
                                f.get_or_insert(e);
                            }
                        }
                    }
                    in_flight.fetch_sub(1, std::sync::atomic::Ordering::AcqRel);
                });
            }
        }
        Ok(())
    });
    read_result?;
    if let Some(e) = failure.into_inner().ok().flatten() {
        return Err(e);
    }
    if let Some(task) = missing.iter().position(|&m| m > 0) {
        return Err(ErrorKind::Truncated(format!("the chunks of rows from {} on are missing", task * rows_per_task)));
    }
    Ok(Some(image))
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// Copy R, G and B of an uncompressed block (native-endian, one line per channel per row)
/// into `rows`, the image rows from `y0` on.
fn convert_block(
    block: &exr::block::UncompressedBlock,
    channels: &exr::meta::attribute::ChannelList,
    rgb: [(usize, exr::meta::attribute::SampleType); 3],
    width: usize,
    y0: usize,
    rows: &mut [Rgb],
) -> Result<(), ErrorKind> {
    use exr::meta::attribute::SampleType;
    for line in block.lines(channels) {
        let Some(slot) = rgb.iter().position(|c| c.0 == line.location.channel) else { continue };
        let (x, y) = (line.location.position.x(), line.location.position.y());
        let n = line.location.sample_count;
        if y < y0 || x + n > width || (y - y0 + 1) * width > rows.len() {
            return Err(ErrorKind::Malformed(format!("a block's line at row {y} lies outside its rows")));
        }
        let row = &mut rows[(y - y0) * width + x..][..n];
        match rgb[slot].1 {
            SampleType::F32 => {
                for (p, b) in row.iter_mut().zip(line.value.chunks_exact(4)) {
                    p[slot] = f32::from_ne_bytes([b[0], b[1], b[2], b[3]]);
                }
            }
            SampleType::F16 => {
                for (p, b) in row.iter_mut().zip(line.value.chunks_exact(2)) {
                    p[slot] = half::f16::from_bits(u16::from_ne_bytes([b[0], b[1]])).to_f32();
                }
            }
            SampleType::U32 => unreachable!("integer channels take the generic reader"),
        }
    }
    Ok(())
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
                (super::half_clamped(p[0]), super::half_clamped(p[1]), super::half_clamped(p[2]))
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
