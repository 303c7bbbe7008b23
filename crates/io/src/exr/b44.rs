//! OpenEXR's B44 and B44A decompression, written for speed.
//!
//! Why by hand: the `exr` crate's decoder unpacks each 4 × 4 block into a fresh buffer of
//! the chunk, then copies every sample once more through its byte-order traits into a
//! second one and converts it a third time to native order; on `bench/matrix.py`'s B44
//! photograph that was a quarter of the whole run's CPU. Here blocks unpack straight into
//! the chunk's line layout, in a buffer kept per thread. The output is the same bytes as the
//! crate's `decompress_image_section_from_le` (tested on the corpus and on random images the
//! crate writes, `crates/io/tests/b44.rs`), but little-endian.
//!
//! The format (OpenEXR's `ImfB44Compressor.cpp`), channel after channel:
//! - a half channel as 4 × 4 blocks, left to right and top to bottom (blocks at the right and
//!   bottom edges padded by the encoder, their extra samples dropped here), each either 14
//!   bytes (a 16-bit first value, a 6-bit shift, then 15 differences of 6 bits, down the first
//!   column and then along each row) or, when its third byte is at least `13 << 2`, 3 bytes of
//!   one value for the whole block (B44A's flat blocks). Values are stored in an ordered form
//!   (negative halves complemented, positive ones with the sign bit set), so that differences
//!   of neighbouring values are small;
//! - any other channel (float, uint) stored raw, line after line.
//!
//! A half channel flagged `pLinear` ("perceptually linear": the encoder stored `e^(v/8)` to
//! quantise it evenly) is brought back by OpenEXR's `logTable`, `8·ln(v)` rounded to a half,
//! built here once (`f64` logarithm, rounded to `f32` then to `f16`, as OpenEXR's generator
//! does: the same as the table the `exr` crate ships, tested on all 2¹⁶ values). The `exr`
//! crate sets the flag on every channel it writes whose name is not R, G, B, L, Y, X or Z, so
//! its RGBA files have it on alpha.
//!
//! Not handled, for `subsampled` to take: subsampled channels.

use super::fast::Need;
use exr::error::{Error, Result};
use exr::meta::attribute::{IntegerBounds, SampleType};
use exr::meta::header::Header;
use std::cell::RefCell;

fn invalid(message: &'static str) -> Error {
    Error::Invalid(message.into())
}

/// Whether [`decompress`] handles `header`'s channels (none subsampled).
pub fn handles(header: &Header) -> bool {
    header
        .channels
        .list
        .iter()
        .all(|c| c.sampling == exr::math::Vec2(1, 1))
}

/// OpenEXR's `logTable` for `pLinear` half channels: `8·ln(v)` for finite `v > 0`, −∞ for
/// ±0, and 0 for negative values, infinities and NaNs, as half bits.
fn log_table() -> &'static [u16] {
    static TABLE: std::sync::OnceLock<Vec<u16>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        (0..=u16::MAX)
            .map(|bits| {
                let v = half::f16::from_bits(bits);
                if bits & 0x7fff == 0 {
                    half::f16::NEG_INFINITY.to_bits()
                } else if v.is_finite() && v > half::f16::ZERO {
                    // Rounded twice, through f32, as OpenEXR's table generator rounds.
                    let l = (8.0 * f64::from(v.to_f32()).ln()) as f32;
                    half::f16::from_f32(l).to_bits()
                } else {
                    0
                }
            })
            .collect()
    })
}

/// Decompresses the B44 or B44A chunk `compressed` (the block `bounds` of `header`, whose
/// channels [`handles`] must accept) into its uncompressed little-endian bytes: per line,
/// channel after channel. A chunk as long as the uncompressed data is raw (OpenEXR stores
/// one so when compressing does not pay) and is returned as it is.
pub fn decompress(header: &Header, compressed: &[u8], bounds: IntegerBounds) -> Result<Vec<u8>> {
    decompress_lines(header, compressed, bounds, &|_| true)
}

/// [`decompress`] with only the lines `j` of the block for which `wanted(j)` unpacked (the
/// blocks of four lines none of which is wanted are skipped, their sizes still checked): the
/// bytes of the others are left as they are.
#[doc(hidden)]
pub fn decompress_lines(
    header: &Header,
    compressed: &[u8],
    bounds: IntegerBounds,
    wanted: &(dyn Fn(usize) -> bool + Sync),
) -> Result<Vec<u8>> {
    with_decompressed(header, compressed, bounds, wanted, |bytes| {
        Ok(bytes.to_vec())
    })
}

/// [`decompress_lines`] into a buffer kept per thread, passed to `f`.
pub(super) fn with_decompressed<T>(
    header: &Header,
    compressed: &[u8],
    bounds: IntegerBounds,
    wanted: &(dyn Fn(usize) -> bool + Sync),
    f: impl FnOnce(&[u8]) -> Result<T>,
) -> Result<T> {
    thread_local! {
        static OUT: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
    }
    OUT.with_borrow_mut(|out| {
        decode(header, compressed, bounds, wanted, out)?;
        f(out)
    })
}

fn decode(
    header: &Header,
    compressed: &[u8],
    bounds: IntegerBounds,
    wanted: &(dyn Fn(usize) -> bool + Sync),
    out: &mut Vec<u8>,
) -> Result<()> {
    if !handles(header) {
        return Err(Error::NotSupported("B44 with subsampled channels".into()));
    }
    let (w, h) = (bounds.size.x(), bounds.size.y());
    let line = w * header.channels.bytes_per_pixel;
    out.clear();
    if compressed.len() == line * h {
        out.extend_from_slice(compressed);
        return Ok(());
    }
    if line == 0 || h == 0 {
        return Err(invalid("b44 chunk of no pixels"));
    }
    out.resize(line * h, 0);
    let need = Need::new(h, wanted);
    let mut pos = 0;
    // Where the current channel starts within a line.
    let mut offset = 0;
    for channel in &header.channels.list {
        let size = channel.sample_type.bytes_per_sample();
        let run = w * size;
        if channel.sample_type != SampleType::F16 {
            let raw = compressed
                .get(pos..pos + run * h)
                .ok_or_else(|| invalid("b44 data"))?;
            pos += run * h;
            let lines = out.chunks_exact_mut(line).zip(raw.chunks_exact(run));
            for (_, (dst, src)) in lines.enumerate().filter(|&(j, _)| need.any(j..j + 1)) {
                dst[offset..offset + run].copy_from_slice(src);
            }
        } else {
            let log = channel.quantize_linearly.then(log_table);
            for by in (0..h).step_by(4) {
                let rows = (h - by).min(4);
                if !need.any(by..by + rows) {
                    for _ in (0..w).step_by(4) {
                        pos += skip(compressed.get(pos..).unwrap_or(&[]))?;
                    }
                    continue;
                }
                for bx in (0..w).step_by(4) {
                    let (mut block, used) = unpack(compressed.get(pos..).unwrap_or(&[]))?;
                    pos += used;
                    if let Some(table) = log {
                        block = block.map(|v| table[usize::from(v)]);
                    }
                    let cols = (w - bx).min(4);
                    for r in (0..rows).filter(|&r| need.any(by + r..by + r + 1)) {
                        let start = (by + r) * line + offset + bx * 2;
                        let dst = &mut out[start..start + cols * 2];
                        for (d, v) in dst.chunks_exact_mut(2).zip(&block[r * 4..]) {
                            d.copy_from_slice(&v.to_le_bytes());
                        }
                    }
                }
            }
        }
        offset += run;
    }
    // Bytes past the last block are ignored, as OpenEXR and the crate ignore them.
    Ok(())
}

/// One block from the start of `b`: its 16 half values (row after row) and the bytes it took.
#[inline]
fn unpack(b: &[u8]) -> Result<([u16; 16], usize)> {
    let head = b.get(..3).ok_or_else(|| invalid("b44 data"))?;
    let first = u16::from_be_bytes([head[0], head[1]]);
    if head[2] >= 13 << 2 {
        return Ok(([from_ordered(first); 16], 3));
    }
    let b: &[u8; 14] = b
        .get(..14)
        .and_then(|s| s.try_into().ok())
        .ok_or_else(|| invalid("b44 data"))?;
    // The 112 bits as one big-endian number: 16 bits of the first value, 6 of the shift,
    // then the 15 six-bit differences.
    let mut wide = [0u8; 16];
    wide[..14].copy_from_slice(b);
    let bits = u128::from_be_bytes(wide);
    let shift = u32::from(b[2] >> 2);
    let bias = 0x20u32 << shift;
    let field = |k: u32| ((bits >> (128 - 28 - 6 * k)) as u32 & 0x3f) << shift;
    let mut s = [0u16; 16];
    s[0] = first;
    let step = |prev: u16, k: u32| (u32::from(prev) + field(k)).wrapping_sub(bias) as u16;
    // Down the first column, then along each row, as the encoder took the differences.
    for r in 1..4 {
        s[4 * r] = step(s[4 * (r - 1)], r as u32 - 1);
    }
    for j in 1..4 {
        for r in 0..4 {
            s[4 * r + j] = step(s[4 * r + j - 1], 3 + 4 * (j as u32 - 1) + r as u32);
        }
    }
    Ok((s.map(from_ordered), 14))
}

/// The bytes of the block at the start of `b` (3 flat, 14 otherwise), as [`unpack`] would
/// take them, with its errors.
#[inline]
fn skip(b: &[u8]) -> Result<usize> {
    let used = match b.get(2) {
        Some(&shift) if shift >= 13 << 2 => 3,
        _ => 14,
    };
    if b.len() < used {
        return Err(invalid("b44 data"));
    }
    Ok(used)
}

/// The half whose ordered form (sign bit set for positive values, complemented for negative
/// ones) is `v`.
#[inline]
fn from_ordered(v: u16) -> u16 {
    if v & 0x8000 != 0 {
        v & 0x7fff
    } else {
        !v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_block_repeats_its_value() {
        // 0xbc00 is 1.0 (0x3c00) in the ordered form; 0x43ff is −1.0 (0xbc00) complemented.
        assert_eq!(unpack(&[0xbc, 0x00, 0xfc]).unwrap(), ([0x3c00; 16], 3));
        assert_eq!(unpack(&[0x43, 0xff, 13 << 2]).unwrap(), ([0xbc00; 16], 3));
    }

    #[test]
    fn zero_differences_repeat_the_first_value_and_fields_land_where_the_encoder_put_them() {
        // Shift 0: bias 32, so a field of 32 is a zero difference.
        let pack = |fields: [u32; 15]| {
            // The first value 0xbc00 (1.0), shift 0.
            let mut bits: u128 = 0xbc00u128 << 112;
            for (k, f) in fields.iter().enumerate() {
                bits |= u128::from(*f) << (128 - 28 - 6 * k);
            }
            let bytes = bits.to_be_bytes();
            let mut b = [0u8; 14];
            b.copy_from_slice(&bytes[..14]);
            b
        };
        let (s, used) = unpack(&pack([32; 15])).unwrap();
        assert_eq!((s, used), ([0x3c00; 16], 14));
        // One step of +1 in field 3 (s[1] from s[0]) moves s[1], s[2], s[3] (each taken from
        // its left neighbour) and nothing else.
        let mut f = [32; 15];
        f[3] = 33;
        let (s, _) = unpack(&pack(f)).unwrap();
        let want: Vec<u16> = (0..16)
            .map(|i| if i % 4 != 0 && i < 4 { 0x3c01 } else { 0x3c00 })
            .collect();
        assert_eq!(s.to_vec(), want);
        // Field 0 (s[4] from s[0]) moves the whole second row, taken from s[4] rightwards,
        // and the rows below it.
        let mut f = [32; 15];
        f[0] = 34;
        let (s, _) = unpack(&pack(f)).unwrap();
        let want: Vec<u16> = (0..16)
            .map(|i| if i >= 4 { 0x3c02 } else { 0x3c00 })
            .collect();
        assert_eq!(s.to_vec(), want);
    }

    #[test]
    fn short_blocks_are_errors() {
        assert!(unpack(&[]).is_err());
        assert!(unpack(&[0xbc, 0x00]).is_err());
        assert!(unpack(&[0xbc, 0x00, 0x00, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]).is_err());
    }
}
