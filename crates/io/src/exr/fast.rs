//! The fast path of the OpenEXR reader, for parts without subsampled channels whose pixels
//! are RGB(A) or Y: each chunk is decompressed and converted straight into the final
//! interleaved `f32` rows, in parallel (the caller splits the rows between chunks), with no
//! per-line planes in between.
//!
//! ZIP and ZIPS chunks (the most common compression) are inflated by libdeflate, about 1.5×
//! faster than the `exr` crate's inflater here, and the OpenEXR predictor and byte
//! interleaving are undone in one pass ([`unpredict`]); PIZ chunks go through `piz`, written
//! for speed, B44/B44A chunks through `b44` and DWAA/DWAB chunks through `dwa`; every other
//! compression (RLE, PXR24) goes through the crate's own decompressor. All give the same bytes
//! (tested on the corpus and on every compression the writers of the test-suite produce).

use exr::compression::Compression;
use exr::meta::attribute::{IntegerBounds, SampleType};
use exr::meta::header::Header;
use half::f16;
use half::slice::HalfFloatSliceExt;

/// Where each stored channel goes in an output pixel.
#[derive(Debug, Clone)]
pub(super) struct Layout {
    /// Per header channel: its sample type and the plane it is converted into, if it is read.
    targets: Vec<(SampleType, Option<usize>)>,
    /// Planes a line needs (channels read).
    planes: usize,
    /// Per output position (3 or 4 of them): the plane it copies, `None` for 0 (a missing
    /// R, G or B reads as 0, as in OpenEXR's `RgbaInputFile`).
    sources: Vec<Option<usize>>,
    /// The conversion to linear Rec.709, if the file's primaries differ.
    matrix: Option<[[f32; 3]; 3]>,
    /// Per output position, where its channel starts in a line, in bytes per pixel of width
    /// (`None` for 0), when every channel read is half and there is no matrix: such lines
    /// are copied to `f16` pixels as they are, with no conversion.
    half_starts: Option<Vec<Option<usize>>>,
}

/// Where a block's pixels go: line `j` of the block at `out[j * stride + x0 * channels ..]`.
pub(super) struct Dest<'a, T> {
    pub(super) out: &'a mut [T],
    pub(super) stride: usize,
    pub(super) x0: usize,
}

/// A sample type the fast path decodes into: `f32` (the rows every reader gives), or `f16`
/// for a picture held compactly ([`crate::RowReader::read_rest_half`]).
pub(super) trait Sample: Copy + Default + Send + Sync + 'static {
    /// Writes the pixels of one stored `line` into `dst`.
    fn store(layout: &Layout, line: &[u8], little_endian: bool, s: &mut Scratch, dst: &mut [Self]);
}

/// A decoding thread's buffers for one block's lines.
#[derive(Default)]
pub(super) struct Scratch {
    /// One plane per channel read, and a plane of zeros for missing ones.
    planes: Vec<Vec<f32>>,
    /// Half samples' bits, for their slice conversion.
    bits: Vec<u16>,
    /// A line as `f32`, for `f16` outputs that need the conversion.
    line: Vec<f32>,
}

impl Sample for f32 {
    fn store(layout: &Layout, line: &[u8], little_endian: bool, s: &mut Scratch, dst: &mut [f32]) {
        layout.line_f32(line, little_endian, &mut s.planes, &mut s.bits, dst);
    }
}

impl Sample for f16 {
    fn store(layout: &Layout, line: &[u8], little_endian: bool, s: &mut Scratch, dst: &mut [f16]) {
        let Some(starts) = &layout.half_starts else {
            let Scratch {
                planes,
                bits,
                line: row,
            } = s;
            row.resize(dst.len(), 0.0);
            layout.line_f32(line, little_endian, planes, bits, row);
            dst.convert_from_f32_slice(row);
            return;
        };
        let width = dst.len() / starts.len();
        let channel = |p: usize| starts[p].map(|at| &line[at * width..(at + 2) * width]);
        if starts.len() == 4 {
            copy_half(
                [channel(0), channel(1), channel(2), channel(3)],
                little_endian,
                dst,
            );
        } else {
            copy_half([channel(0), channel(1), channel(2)], little_endian, dst);
        }
    }
}

/// Interleaves `C` stored half channels (`None`: zeros) into pixels of `C` values, bit for
/// bit. Little-endian lines with every channel present (all but a file missing R, G or B)
/// take runs of [`RUN`] pixels: each channel's samples into a local array, then the
/// interleave from those arrays, with no bounds checks left in either loop.
fn copy_half<const C: usize>(channels: [Option<&[u8]>; C], little_endian: bool, dst: &mut [f16]) {
    let width = dst.len() / C;
    // Each channel's line, when every channel is stored.
    let stored = || {
        let mut lines = [&[][..]; C];
        for (line, c) in lines.iter_mut().zip(&channels) {
            *line = &(*c)?[..2 * width];
        }
        Some(lines)
    };
    let native = little_endian || cfg!(target_endian = "little");
    if let Some(lines) = stored().filter(|_| native) {
        let mut lanes = [[0u16; RUN]; C];
        for (run, out) in dst.chunks_mut(RUN * C).enumerate() {
            let n = (out.len() / C).min(RUN);
            for (lane, line) in lanes.iter_mut().zip(&lines) {
                let bytes = &line[2 * RUN * run..][..2 * n];
                for (l, b) in lane[..n].iter_mut().zip(bytes.chunks_exact(2)) {
                    *l = u16::from_le_bytes([b[0], b[1]]);
                }
            }
            for (i, px) in out.chunks_exact_mut(C).take(n).enumerate() {
                for (v, lane) in px.iter_mut().zip(&lanes) {
                    *v = f16::from_bits(lane[i]);
                }
            }
        }
        return;
    }
    for (x, px) in dst.chunks_exact_mut(C).enumerate() {
        for (v, c) in px.iter_mut().zip(&channels) {
            *v = c.map_or(f16::ZERO, |c| {
                f16::from_bits(super::half_bits(&c[2 * x..], little_endian))
            });
        }
    }
}

/// Pixels [`copy_half`] interleaves at a time.
const RUN: usize = 64;

impl Layout {
    /// A layout from the header channel index feeding each output position (`None` where
    /// none does), for `channels` output values a pixel (3 or 4).
    pub(super) fn new(
        header: &Header,
        sources: &[Option<usize>],
        channels: usize,
        matrix: Option<[[f32; 3]; 3]>,
    ) -> Self {
        let mut planes = 0;
        let list = &header.channels.list;
        let mut plane_of = vec![None; list.len()];
        for &c in sources[..channels].iter().flatten() {
            if plane_of[c].is_none() {
                plane_of[c] = Some(planes);
                planes += 1;
            }
        }
        let all_half = sources[..channels]
            .iter()
            .flatten()
            .all(|&c| list[c].sample_type == SampleType::F16);
        let half_starts = (all_half && matrix.is_none()).then(|| {
            sources[..channels]
                .iter()
                .map(|s| {
                    s.map(|c| {
                        list[..c]
                            .iter()
                            .map(|d| d.sample_type.bytes_per_sample())
                            .sum()
                    })
                })
                .collect()
        });
        Layout {
            targets: list
                .iter()
                .zip(&plane_of)
                .map(|(d, &p)| (d.sample_type, p))
                .collect(),
            planes,
            sources: sources[..channels]
                .iter()
                .map(|s| s.and_then(|c| plane_of[c]))
                .collect(),
            matrix,
            half_starts,
        }
    }

    /// Decompresses `compressed` (the block `bounds` of `header`; the crate's decompressor,
    /// for other compressions than ZIP, takes the buffer) and writes the pixels of its lines
    /// `j` for which `wanted(j)` into `dest`.
    pub(super) fn decode_into<T: Sample>(
        &self,
        header: &Header,
        compressed: &mut Vec<u8>,
        bounds: IntegerBounds,
        dest: Dest<'_, T>,
        wanted: &(dyn Fn(usize) -> bool + Sync),
    ) -> exr::error::Result<()> {
        let Dest { out, stride, x0 } = dest;
        let (bw, bh) = (bounds.size.x(), bounds.size.y());
        let ch = self.sources.len();
        let line_bytes: usize = self
            .targets
            .iter()
            .map(|(t, _)| bw * t.bytes_per_sample())
            .sum();
        let lines = Lines {
            bytes: line_bytes,
            wanted,
        };
        decompress(
            header,
            compressed,
            bounds,
            &lines,
            |bytes, little_endian| {
                if bytes.len() != line_bytes * bh {
                    return Err(super::invalid("decompressed block size"));
                }
                let mut scratch = Scratch::default();
                for (j, line) in bytes.chunks_exact(line_bytes.max(1)).take(bh).enumerate() {
                    if !wanted(j) {
                        continue;
                    }
                    let start = j * stride + x0 * ch;
                    let dst = out
                        .get_mut(start..start + bw * ch)
                        .ok_or_else(|| super::invalid("block outside the rows"))?;
                    T::store(self, line, little_endian, &mut scratch, dst);
                }
                Ok(())
            },
        )
    }

    /// Converts one stored `line` (its channels one after the other) to interleaved `f32`
    /// pixels in `dst`, through the matrix if there is one.
    fn line_f32(
        &self,
        line: &[u8],
        little_endian: bool,
        planes: &mut Vec<Vec<f32>>,
        bits: &mut Vec<u16>,
        dst: &mut [f32],
    ) {
        let ch = self.sources.len();
        let bw = dst.len() / ch;
        if planes.len() != self.planes + 1 || planes[0].len() != bw {
            *planes = vec![vec![0f32; bw]; self.planes + 1];
        }
        let mut pos = 0;
        for &(kind, plane) in &self.targets {
            let n = bw * kind.bytes_per_sample();
            if let Some(p) = plane {
                to_f32(
                    kind,
                    &line[pos..pos + n],
                    little_endian,
                    bits,
                    &mut planes[p],
                );
            }
            pos += n;
        }
        let source = |p: usize| match self.sources[p] {
            Some(i) => planes[i].as_slice(),
            None => planes[self.planes].as_slice(),
        };
        if ch == 4 {
            interleave([source(0), source(1), source(2), source(3)], dst);
        } else {
            interleave([source(0), source(1), source(2)], dst);
        }
        if let Some(m) = &self.matrix {
            for px in dst.chunks_exact_mut(ch) {
                let rgb = [px[0], px[1], px[2]];
                for (i, row) in m.iter().enumerate() {
                    px[i] = row[0] * rgb[0] + row[1] * rgb[1] + row[2] * rgb[2];
                }
            }
        }
    }
}

/// Interleaves `C` planes into pixels of `C` values.
fn interleave<const C: usize>(planes: [&[f32]; C], dst: &mut [f32]) {
    for (x, px) in dst.chunks_exact_mut(C).enumerate() {
        for (v, plane) in px.iter_mut().zip(&planes) {
            *v = plane[x];
        }
    }
}

/// Converts stored samples (little-endian, or native-endian after the crate's decompressor)
/// to `f32`: halves through `half`'s slice conversion (F16C when the CPU has it, `bits` is its
/// scratch), the others as the per-line path converts them.
fn to_f32(
    kind: SampleType,
    bytes: &[u8],
    little_endian: bool,
    bits: &mut Vec<u16>,
    out: &mut [f32],
) {
    if kind != SampleType::F16 {
        let size = kind.bytes_per_sample();
        out.iter_mut()
            .zip(bytes.chunks_exact(size))
            .for_each(|(o, b)| *o = super::sample_to_f32(kind, b, little_endian));
        return;
    }
    bits.clear();
    bits.extend(
        bytes
            .chunks_exact(2)
            .map(|b| super::half_bits(b, little_endian)),
    );
    use half::slice::HalfBitsSliceExt;
    bits.reinterpret_cast::<half::f16>()
        .convert_to_f32_slice(&mut out[..bits.len()]);
}

/// The lines of a block a caller wants (the others may be left undecoded), and the bytes a
/// line takes.
pub(super) struct Lines<'a> {
    pub(super) bytes: usize,
    pub(super) wanted: &'a (dyn Fn(usize) -> bool + Sync),
}

/// [`Lines::wanted`] of a block of `height` lines as a running count: `count[y]` wanted lines
/// before line `y` (`None`: every line), for the codecs that skip work per group of lines.
pub(super) struct Need(Option<Vec<u32>>);

impl Need {
    pub(super) fn new(height: usize, wanted: &(dyn Fn(usize) -> bool + Sync)) -> Self {
        Need((!(0..height).all(wanted)).then(|| {
            let mut count = Vec::with_capacity(height + 1);
            let mut n = 0;
            count.push(0);
            for y in 0..height {
                n += u32::from(wanted(y));
                count.push(n);
            }
            count
        }))
    }

    /// Whether a line of `lines` is wanted.
    pub(super) fn any(&self, lines: std::ops::Range<usize>) -> bool {
        self.0
            .as_ref()
            .is_none_or(|c| c[lines.end] > c[lines.start])
    }
}

/// Calls `f` with the uncompressed bytes of a block and whether they are little-endian
/// (`true`) or native-endian (`false`: the crate's decompressor converts).
fn decompress<T>(
    header: &Header,
    compressed: &mut Vec<u8>,
    bounds: IntegerBounds,
    lines: &Lines<'_>,
    f: impl FnOnce(&[u8], bool) -> exr::error::Result<T>,
) -> exr::error::Result<T> {
    let expected = bounds.size.area() * header.channels.bytes_per_pixel;
    match header.compression {
        // OpenEXR stores a chunk raw when compressing would not make it smaller.
        Compression::ZIP1 | Compression::ZIP16 if compressed.len() != expected => {
            inflate_zip(compressed, expected, lines, |bytes| f(bytes, true))
        }
        Compression::ZIP1 | Compression::ZIP16 => f(compressed, true),
        Compression::PIZ if compressed.len() != expected => {
            let wanted = lines.wanted;
            super::piz::with_decompressed(header, compressed, bounds, wanted, |bytes| {
                f(bytes, true)
            })
        }
        Compression::PIZ => f(compressed, true),
        Compression::DWAA(_) | Compression::DWAB(_) => {
            super::dwa::with_decompressed(header, compressed, bounds, |bytes| f(bytes, true))
        }
        // The fast path has no subsampled channels: every B44 chunk of it is `b44`'s.
        Compression::B44 | Compression::B44A => {
            let wanted = lines.wanted;
            super::b44::with_decompressed(header, compressed, bounds, wanted, |bytes| {
                f(bytes, true)
            })
        }
        _ => f(
            &header.compression.decompress_image_section_from_le(
                header,
                std::mem::take(compressed),
                bounds,
                false,
            )?,
            false,
        ),
    }
}

/// Inflates a ZIP/ZIPS chunk (a zlib stream) of `expected` bytes, undoes the predictor and
/// the byte interleaving (of the wanted `lines` only, when not all are), and calls `f` with
/// the result. The inflater and its buffers are kept per thread: fresh buffers for every
/// chunk cost more in page faults than inflating.
pub(super) fn inflate_zip<T>(
    compressed: &[u8],
    expected: usize,
    lines: &Lines<'_>,
    f: impl FnOnce(&[u8]) -> exr::error::Result<T>,
) -> exr::error::Result<T> {
    thread_local! {
        static INFLATER: std::cell::RefCell<(libdeflater::Decompressor, Vec<u8>, Vec<u8>)> =
            std::cell::RefCell::new((libdeflater::Decompressor::new(), Vec::new(), Vec::new()));
    }
    INFLATER.with_borrow_mut(|(decompressor, inflated, out)| {
        inflate_exact(
            decompressor,
            compressed,
            expected,
            inflated,
            ["zip data", "zip data size"],
        )?;
        out.resize(expected, 0);
        let count = expected / lines.bytes.max(1);
        if lines.bytes.is_multiple_of(2) && (0..count).any(|j| !(lines.wanted)(j)) {
            unpredict_lines(
                inflated,
                out,
                lines.bytes,
                (0..count).filter(|&j| (lines.wanted)(j)),
            );
        } else {
            unpredict(inflated, out);
        }
        f(out)
    })
}

/// Inflates the zlib stream `compressed` into exactly `size` bytes of `out` (resized to
/// them): `errors` are the messages for a corrupt stream and for one of another size.
pub(super) fn inflate_exact(
    inflater: &mut libdeflater::Decompressor,
    compressed: &[u8],
    size: usize,
    out: &mut Vec<u8>,
    errors: [&'static str; 2],
) -> exr::error::Result<()> {
    out.resize(size, 0);
    let n = inflater
        .zlib_decompress(compressed, out)
        .map_err(|_| super::invalid(errors[0]))?;
    if n != size {
        return Err(super::invalid(errors[1]));
    }
    Ok(())
}

/// Undoes OpenEXR's ZIP preprocessing in one pass: the stored bytes are running
/// differences (`t[i] = t[i−1] + d[i] − 128`, modulo 256, `t[−1] = 128`) of a buffer whose
/// first half holds the even bytes of the original and whose second half the odd ones.
///
/// The second half's running value starts from a plain sum over the first (which the
/// compiler vectorises); both halves then advance together, 16 bytes at a time
/// ([`hdrtm_core::running_sums_interleaved`]).
#[inline(never)]
pub(super) fn unpredict(d: &[u8], out: &mut [u8]) {
    let n = d.len();
    assert_eq!(out.len(), n, "unpredict: output length");
    let half = n.div_ceil(2);
    let b = steps_sum(&d[..half]).wrapping_add(128);
    unpredict_from(d, 0, half, 128, b, out);
}

/// [`unpredict`] for the bytes of some lines only (`line_bytes` each, even): the running
/// values where each line starts come from plain sums over the bytes before it.
pub(super) fn unpredict_lines(
    d: &[u8],
    out: &mut [u8],
    line_bytes: usize,
    lines: impl Iterator<Item = usize>,
) {
    let n = d.len();
    assert_eq!(out.len(), n, "unpredict: output length");
    let half = n.div_ceil(2);
    // Running values before first-half index `i` and before `half + i`, kept incrementally.
    let (mut ia, mut a) = (0, 128u8);
    let (mut ib, mut b) = (half, steps_sum(&d[..half]).wrapping_add(128));
    for j in lines {
        let (i0, i1) = (
            (j * line_bytes / 2).min(half),
            ((j + 1) * line_bytes / 2).min(half),
        );
        if i0 < ia {
            continue;
        }
        a = a.wrapping_add(steps_sum(&d[ia..i0]));
        b = b.wrapping_add(steps_sum(&d[ib..(half + i0).min(n)]));
        unpredict_from(d, i0, i1, a, b, out);
        a = a.wrapping_add(steps_sum(&d[i0..i1]));
        b = b.wrapping_add(steps_sum(&d[(half + i0).min(n)..(half + i1).min(n)]));
        (ia, ib) = (i1, (half + i1).min(n));
    }
}

/// `Σ (x − 128)` modulo 256 over `r`: how much the running value advances across `r` (a plain
/// sum, which the compiler vectorises).
fn steps_sum(r: &[u8]) -> u8 {
    let s = r.iter().fold(0u8, |a, &x| a.wrapping_add(x));
    s.wrapping_sub(if r.len() % 2 == 1 { 128 } else { 0 })
}

/// The running values at first-half positions `start..end`, from `a` (first half, before
/// `start`) and `b` (second half, before `half + start`), written to their even and odd
/// places.
fn unpredict_from(d: &[u8], start: usize, end: usize, a: u8, b: u8, out: &mut [u8]) {
    let n = d.len();
    let half = n.div_ceil(2);
    // Positions with a byte in both halves; the first half may have one more, at its end.
    let paired = end.min(n - half).max(start);
    let (evens, odds) = (&d[start..paired], &d[half + start..half + paired]);
    let pairs = &mut out[2 * start..2 * paired];
    let (mut a, _) = hdrtm_core::running_sums_interleaved(evens, odds, a, b, pairs);
    for i in paired..end {
        a = a.wrapping_add(d[i] ^ 0x80);
        out[2 * i] = a;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every width from 1 to 200 (runs of 64 and the partial run at the end), 3 and 4
    /// channels, each channel present or missing, both byte orders: each pixel's values are
    /// the stored bits of its channels, 0 for a missing one.
    #[test]
    fn copy_half_interleaves_the_stored_bits_of_every_channel() {
        let mut x = 0x9e37_79b9u32;
        let mut bytes = |n: usize| -> Vec<u8> {
            (0..n)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    x as u8
                })
                .collect()
        };
        for width in 1..=200 {
            let lines: Vec<Vec<u8>> = (0..4).map(|_| bytes(2 * width)).collect();
            for missing in [None, Some(1)] {
                for little_endian in [true, false] {
                    let present = |k: usize| (missing != Some(k)).then(|| &lines[k][..]);
                    let bits = |k: usize, i: usize| {
                        present(k)
                            .map_or(0, |l| super::super::half_bits(&l[2 * i..], little_endian))
                    };
                    let mut three = vec![f16::ZERO; 3 * width];
                    copy_half(
                        [present(0), present(1), present(2)],
                        little_endian,
                        &mut three,
                    );
                    let mut four = vec![f16::ZERO; 4 * width];
                    let all = [present(0), present(1), present(2), present(3)];
                    copy_half(all, little_endian, &mut four);
                    for i in 0..width {
                        for k in 0..4 {
                            assert_eq!(four[4 * i + k].to_bits(), bits(k, i), "{width} {k}");
                            if k < 3 {
                                assert_eq!(three[3 * i + k].to_bits(), bits(k, i), "{width} {k}");
                            }
                        }
                    }
                }
            }
        }
    }

    /// OpenEXR's own two steps (ImfZip.cpp): the predictor in place, then the reorder.
    fn reference(d: &[u8]) -> Vec<u8> {
        let mut t = d.to_vec();
        for i in 1..t.len() {
            t[i] = (i32::from(t[i - 1]) + i32::from(t[i]) - 128) as u8;
        }
        let half = t.len().div_ceil(2);
        let mut out = Vec::with_capacity(t.len());
        let (mut i1, mut i2) = (0, half);
        while out.len() < t.len() {
            out.push(t[i1]);
            i1 += 1;
            if out.len() < t.len() {
                out.push(t[i2]);
                i2 += 1;
            }
        }
        out
    }

    /// `n` bytes of xorshift noise from state `x`.
    fn noise(x: &mut u32, n: usize) -> Vec<u8> {
        (0..n)
            .map(|_| {
                *x ^= *x << 13;
                *x ^= *x >> 17;
                *x ^= *x << 5;
                *x as u8
            })
            .collect()
    }

    #[test]
    fn unpredict_matches_openexr_on_every_length() {
        let mut x = 0x1234_5678u32;
        for n in (0..300).chain([1000, 4095, 4096, 4097, 65_535, 65_536]) {
            let d = noise(&mut x, n);
            let mut out = vec![0; n];
            unpredict(&d, &mut out);
            assert_eq!(out, reference(&d), "length {n}");
        }
    }

    #[test]
    fn unpredict_lines_matches_the_whole_on_the_lines_asked_for() {
        let mut x = 0x9e37_79b9u32;
        for (lines, line_bytes) in [(1, 8), (16, 24), (16, 12), (32, 40), (3, 2)] {
            let n = lines * line_bytes;
            let d = noise(&mut x, n);
            let whole = reference(&d);
            for wanted in [
                vec![0],
                vec![lines - 1],
                (0..lines).step_by(5).collect::<Vec<_>>(),
            ] {
                let mut out = vec![0; n];
                unpredict_lines(&d, &mut out, line_bytes, wanted.iter().copied());
                for &j in &wanted {
                    let r = j * line_bytes..(j + 1) * line_bytes;
                    assert_eq!(out[r.clone()], whole[r], "{lines}×{line_bytes}, line {j}");
                }
            }
        }
    }

    #[test]
    fn corrupt_zip_data_is_an_error() {
        let all = Lines {
            bytes: 8,
            wanted: &|_| true,
        };
        assert!(inflate_zip(&[0x78, 0x9c, 1, 2, 3], 64, &all, |_| Ok(())).is_err());
        assert!(inflate_zip(&[], 16, &all, |_| Ok(())).is_err());
    }
}
