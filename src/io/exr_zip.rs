//! ZIP-compressed EXR scanline blocks (`ZIP` of 16 lines, `ZIPS` of one) decoded straight into
//! image rows, for the parallel scanline reader in [`super::exr`].
//!
//! A block is zlib data holding the block's samples after two reversible steps (OpenEXR's
//! `ImfZip`): the bytes were split into two halves (even-indexed bytes first, then odd), and
//! each byte then replaced by its difference to the one before plus 128. Decoding inflates with
//! libdeflate (1.4x the throughput of the `exr` crate's inflater on an 8K float map here), undoes
//! the differences 16 bytes at a time, and reads every sample from the two halves in place
//! instead of interleaving them into a third buffer first. A block that zlib could not shrink is
//! stored raw (its length then equals the block's), as the format allows.
//!
//! Uncompressed sample order within a block: line by line, and within a line channel by channel
//! in the header's (alphabetical) order, `width` little-endian samples each.

use crate::error::ErrorKind;
use crate::image::Rgb;
use exr::meta::attribute::{ChannelList, SampleType};

/// One thread's inflater and byte buffer, reused from block to block.
pub(super) struct ZipBlockDecoder {
    inflater: libdeflater::Decompressor,
    bytes: Vec<u8>,
}

impl ZipBlockDecoder {
    pub(super) fn new() -> Self {
        ZipBlockDecoder { inflater: libdeflater::Decompressor::new(), bytes: Vec::new() }
    }

    /// Decode a block of `lines` rows, `width` samples per channel each, into `rows` (the
    /// block's rows of the image, `lines * width` texels): `rgb` gives the channel index and
    /// sample type (f32 or f16) of R, G and B; other channels are skipped. `y` (the block's
    /// first row) only names the block in errors.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn decode_into(
        &mut self,
        compressed: &[u8],
        channels: &ChannelList,
        rgb: [(usize, SampleType); 3],
        width: usize,
        lines: usize,
        y: usize,
        rows: &mut [Rgb],
    ) -> Result<(), ErrorKind> {
        let sizes: Vec<usize> = channels.list.iter().map(|c| c.sample_type.bytes_per_sample()).collect();
        let line_bytes = width * sizes.iter().sum::<usize>();
        let expected = lines * line_bytes;
        if rows.len() != lines * width {
            return Err(ErrorKind::Malformed(format!("the block of row {y} does not fit the image")));
        }
        // The byte offset of each channel's run within a line.
        let mut offsets = Vec::with_capacity(sizes.len());
        let mut at = 0;
        for s in &sizes {
            offsets.push(at);
            at += width * s;
        }
        if compressed.len() == expected {
            // Stored raw: the samples in order, no halves and no differences.
            for line in 0..lines {
                let row = &mut rows[line * width..(line + 1) * width];
                for (slot, &(channel, kind)) in rgb.iter().enumerate() {
                    let start = line * line_bytes + offsets[channel];
                    read_raw(&compressed[start..start + width * sizes[channel]], kind, slot, row);
                }
            }
            return Ok(());
        }
        self.bytes.resize(expected, 0);
        let bad = || ErrorKind::Malformed(format!("the zlib data of the block at row {y} is malformed"));
        let n = self.inflater.zlib_decompress(compressed, &mut self.bytes).map_err(|_| bad())?;
        if n != expected {
            return Err(ErrorKind::Malformed(format!(
                "the block at row {y} inflates to {n} bytes, not the {expected} its rows hold"
            )));
        }
        undo_differences(&mut self.bytes);
        let (even, odd) = self.bytes.split_at(expected.div_ceil(2));
        for line in 0..lines {
            let row = &mut rows[line * width..(line + 1) * width];
            for (slot, &(channel, kind)) in rgb.iter().enumerate() {
                // Logical byte j of the block lies in `even[j / 2]` for even j, `odd[j / 2]`
                // for odd j; every sample starts at an even j (samples are 2 or 4 bytes).
                let half = (line * line_bytes + offsets[channel]) / 2;
                read_halves(even, odd, half, kind, slot, row);
            }
        }
        Ok(())
    }
}

/// Channel `slot` of `row` from `width` raw little-endian samples.
fn read_raw(bytes: &[u8], kind: SampleType, slot: usize, row: &mut [Rgb]) {
    match kind {
        SampleType::F32 => {
            for (p, b) in row.iter_mut().zip(bytes.chunks_exact(4)) {
                p[slot] = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            }
        }
        SampleType::F16 => {
            for (p, b) in row.iter_mut().zip(bytes.chunks_exact(2)) {
                p[slot] = half::f16::from_bits(u16::from_le_bytes([b[0], b[1]])).to_f32();
            }
        }
        SampleType::U32 => unreachable!("integer R, G or B take the generic reader"),
    }
}

/// Channel `slot` of `row` from samples whose first byte is logical byte `2 * half` of the
/// split halves: an f32 is `even[k], odd[k], even[k + 1], odd[k + 1]`, an f16 `even[k], odd[k]`.
fn read_halves(even: &[u8], odd: &[u8], half: usize, kind: SampleType, slot: usize, row: &mut [Rgb]) {
    let n = row.len();
    match kind {
        SampleType::F32 => {
            let (e, o) = (&even[half..half + 2 * n], &odd[half..half + 2 * n]);
            for (i, p) in row.iter_mut().enumerate() {
                p[slot] = f32::from_le_bytes([e[2 * i], o[2 * i], e[2 * i + 1], o[2 * i + 1]]);
            }
        }
        SampleType::F16 => {
            let (e, o) = (&even[half..half + n], &odd[half..half + n]);
            for (i, p) in row.iter_mut().enumerate() {
                p[slot] = half::f16::from_bits(u16::from_le_bytes([e[i], o[i]])).to_f32();
            }
        }
        SampleType::U32 => unreachable!("integer R, G or B take the generic reader"),
    }
}

/// Undo the predictor in place: `b[i] = b[i - 1] + b[i] - 128` (mod 256) for every `i >= 1`.
/// Addition mod 256 is associative, so a prefix sum of `b[i] - 128` computed 16 bytes at a time
/// (four shifted adds, then the carry of the block before) gives the same bytes as the serial
/// loop, which was a chain of dependent byte additions.
pub(super) fn undo_differences(b: &mut [u8]) {
    if b.len() < 2 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    let start = {
        // SAFETY: SSE2 is part of x86-64; every load and store lies inside `b` (the loop stops
        // 16 bytes before its end).
        unsafe { undo_differences_sse2(b) }
    };
    #[cfg(not(target_arch = "x86_64"))]
    let start = 1;
    for i in start..b.len() {
        b[i] = b[i - 1].wrapping_add(b[i]).wrapping_sub(128);
    }
}

/// The 16-byte blocks of [`undo_differences`]; returns the first index it left to the caller.
#[cfg(target_arch = "x86_64")]
unsafe fn undo_differences_sse2(b: &mut [u8]) -> usize {
    use std::arch::x86_64::*;
    let bias = _mm_set1_epi8(-128i8);
    let mut carry = _mm_set1_epi8(b[0] as i8);
    let mut i = 1;
    while i + 16 <= b.len() {
        let p = b.as_mut_ptr().add(i) as *mut __m128i;
        // Adding 128 is subtracting it, mod 256.
        let mut x = _mm_add_epi8(_mm_loadu_si128(p), bias);
        x = _mm_add_epi8(x, _mm_slli_si128(x, 1));
        x = _mm_add_epi8(x, _mm_slli_si128(x, 2));
        x = _mm_add_epi8(x, _mm_slli_si128(x, 4));
        x = _mm_add_epi8(x, _mm_slli_si128(x, 8));
        x = _mm_add_epi8(x, carry);
        _mm_storeu_si128(p, x);
        // Byte 15 to all 16 lanes.
        let t = _mm_unpackhi_epi8(x, x);
        let t = _mm_unpackhi_epi16(t, t);
        carry = _mm_shuffle_epi32(t, 0xff);
        i += 16;
    }
    i
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_vector_predictor_equals_the_serial_loop() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        for len in [0usize, 1, 2, 15, 16, 17, 31, 32, 33, 100, 1000, 4099] {
            let bytes: Vec<u8> = (0..len)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    state as u8
                })
                .collect();
            let mut serial = bytes.clone();
            for i in 1..serial.len() {
                serial[i] = serial[i - 1].wrapping_add(serial[i]).wrapping_sub(128);
            }
            let mut fast = bytes.clone();
            undo_differences(&mut fast);
            assert_eq!(fast, serial, "length {len}");
        }
    }
}
