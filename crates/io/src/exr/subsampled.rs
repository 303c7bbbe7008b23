//! The general path, for parts with subsampled channels (luminance/chroma files): chunks
//! decompressed per slot, lines queued, chroma upsampled bilinearly.

use super::chunk::Part;
use super::select::Mode;
use super::{color, invalid, map_exr_error, sample_to_f32, ExrReader, BATCH_LINES};
use crate::Result;
use exr::compression::Compression;
use exr::math::Vec2;
use exr::meta::attribute::{ChannelDescription, ChannelList, IntegerBounds, SampleType};
use exr::meta::header::Header;
use exr::meta::BlockDescription;
use rayon::prelude::*;
use std::io::{Read, Seek};

/// One decoded scanline: per slot, the channel's samples on this line (empty where the
/// channel is subsampled and has no samples on it).
#[derive(Debug)]
pub(super) struct Line {
    pub(super) samples: Vec<Vec<f32>>,
}

/// A decompressed chunk: its planes (one per slot) and bounds.
type DecodedChunk = (Vec<Vec<f32>>, IntegerBounds);

/// Number of `i` in `start..start + len` with `i % step == 0` (`start ≥ 0`).
pub(super) fn sample_count(start: usize, len: usize, step: usize) -> usize {
    (start + len).div_ceil(step) - start.div_ceil(step)
}

impl<R: Read + Seek> ExrReader<R> {
    /// Reads chunk `index` of the part into `buf` (recycled: fresh buffers for every chunk
    /// cost page faults) and checks that it is the block expected there.
    fn read_chunk(
        &mut self,
        index: usize,
        expect: (usize, usize),
        buf: Vec<u8>,
    ) -> Result<(Vec<u8>, IntegerBounds, u64)> {
        let part = Part {
            path: &self.path,
            meta: &self.meta,
            part: self.part,
            offsets: &self.offsets,
            block_height: self.block_height,
        };
        part.read_chunk(&mut self.src, index, expect, buf)
    }

    /// Decodes chunk rows `k0..k0 + n` into lines appended to the queue: the compressed
    /// chunks are read in order, decompressed in parallel (rayon), then assembled.
    fn load_block_rows(&mut self, k0: usize, n: usize) -> Result<()> {
        let (width, height) = (self.info.width, self.info.height);
        let mut chunks = Vec::with_capacity(n * self.blocks_across);
        for k in k0..k0 + n {
            for tx in 0..self.blocks_across {
                let index = k * self.blocks_across + tx;
                chunks.push(self.read_chunk(index, (tx, k), Vec::new())?);
            }
        }
        let decoded: Vec<Result<DecodedChunk>> = {
            let header = &self.meta.headers[self.part];
            let slots = &self.slots;
            let path = &self.path;
            chunks
                .into_par_iter()
                .map(|(data, bounds, at)| {
                    decode_block(header, slots, data, bounds)
                        .map(|planes| (planes, bounds))
                        .map_err(|e| map_exr_error(path, e, Some(at)))
                })
                .collect()
        };
        let y_first = k0 * self.block_height;
        let y_end = height.min((k0 + n) * self.block_height);
        let mut lines: Vec<Line> = (y_first..y_end)
            .map(|y| Line {
                samples: self
                    .sampling
                    .iter()
                    .map(|&(sx, sy)| {
                        if y % sy == 0 {
                            vec![0.0; width / sx]
                        } else {
                            Vec::new()
                        }
                    })
                    .collect(),
            })
            .collect();
        for d in decoded {
            let (planes, bounds) = d?;
            let bx = bounds.position.x() as usize;
            let by = bounds.position.y() as usize;
            let (bw, bh) = (bounds.size.x(), bounds.size.y());
            for (slot, plane) in planes.iter().enumerate() {
                let (sx, sy) = self.sampling[slot];
                let nx = sample_count(bx, bw, sx);
                let x0 = bx.div_ceil(sx);
                let mut rows = plane.chunks_exact(nx.max(1));
                for y in (by..by + bh).filter(|y| y % sy == 0) {
                    let dst = &mut lines[y - y_first].samples[slot];
                    let src = rows.next().unwrap_or(&[]);
                    if nx > 0 {
                        dst[x0..x0 + nx].copy_from_slice(src);
                    }
                }
            }
        }
        if self.lines.is_empty() {
            self.lines_start = y_first;
        }
        self.lines.extend(lines);
        self.loaded_end = y_end;
        Ok(())
    }

    /// Fills `out` (full width) with slot `slot` at row `y`, upsampling bilinearly between
    /// the nearest samples when the channel is subsampled.
    fn slot_row(&self, slot: usize, y: usize, out: &mut [f32]) {
        let (sx, sy) = self.sampling[slot];
        let line = |y: usize| &self.lines[y - self.lines_start].samples[slot];
        if (sx, sy) == (1, 1) {
            out.copy_from_slice(line(y));
            return;
        }
        let r0 = y - y % sy;
        let r1 = if r0 + sy < self.info.height {
            r0 + sy
        } else {
            r0
        };
        let ty = (y - r0) as f32 / sy as f32;
        let (a, b) = (line(r0), line(r1));
        let n = a.len();
        for (x, o) in out.iter_mut().enumerate() {
            let i0 = (x / sx).min(n - 1);
            let i1 = (i0 + 1).min(n - 1);
            let tx = (x % sx) as f32 / sx as f32;
            let top = lerp(a[i0], a[i1], tx);
            let bottom = lerp(b[i0], b[i1], tx);
            *o = lerp(top, bottom, ty);
        }
    }

    /// Row `y` from the queued lines, loading chunk rows as needed.
    pub(super) fn subsampled_row(&mut self, y: usize, dst: &mut [f32]) -> Result<()> {
        // Subsampled channels interpolate towards the next sampled line: load up to it.
        let need = (self.info.height - 1).min(y + self.max_y_sampling);
        while self.loaded_end <= need {
            // A batch of chunk rows covering at least BATCH_LINES lines (or what is left),
            // decompressed in parallel.
            let k = self.next_block_row;
            let rows_left = self.info.height.div_ceil(self.block_height) - k;
            let n = BATCH_LINES
                .div_ceil(self.block_height)
                .clamp(1, rows_left.max(1));
            self.load_block_rows(k, n)?;
            self.next_block_row += n;
        }
        while self.lines_start + self.max_y_sampling <= y {
            self.lines.pop_front();
            self.lines_start += 1;
        }
        let mut scratch = std::mem::take(&mut self.scratch);
        for (slot, out) in scratch.iter_mut().enumerate() {
            self.slot_row(slot, y, out);
        }
        let value = |s: Option<usize>, x: usize| s.map_or(0.0, |s| scratch[s][x]);
        let channels = self.info.channels;
        for (x, px) in dst.chunks_exact_mut(channels).enumerate() {
            let rgb = match self.mode {
                Mode::Rgb([r, g, b]) => [value(r, x), value(g, x), value(b, x)],
                Mode::Luma(l) => [scratch[l][x]; 3],
                Mode::LumaChroma { y, ry, by, yw } => {
                    color::yca_to_rgb(scratch[y][x], value(ry, x), value(by, x), yw)
                }
            };
            let rgb = match &self.matrix {
                Some(m) => {
                    [0, 1, 2].map(|i| m[i][0] * rgb[0] + m[i][1] * rgb[1] + m[i][2] * rgb[2])
                }
                None => rgb,
            };
            px[..3].copy_from_slice(&rgb);
            if channels == 4 {
                px[3] = value(self.alpha, x);
            }
        }
        self.scratch = scratch;
        Ok(())
    }
}

/// `a + (b − a) t`, exactly `a` at `t = 0` (so a non-finite `b` does not leak).
#[inline]
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    if t == 0.0 {
        a
    } else {
        a * (1.0 - t) + b * t
    }
}

fn unsupported(message: impl Into<String>) -> exr::error::Error {
    exr::error::Error::NotSupported(message.into().into())
}

/// Decompresses one block and returns, per slot, its samples row-major (`nx × ny` for the
/// channel's sampling).
///
/// Without subsampling this is the crate's own decompressor. With subsampling (which the
/// crate's size bookkeeping ignores): raw blocks are read directly; PIZ, RLE, ZIP(S) and DWA
/// decode subsampled planes correctly once told the true decompressed size, which the
/// crate derives from `bytes_per_pixel`, so a copy of the header carries the true size per
/// pixel (exact whenever the sampling divides the block, as OpenEXR's own rules ensure for
/// 2×2 chroma; otherwise `NotSupported`). B44 (whose crate decoder miscounts subsampled
/// channels) is split into its per-channel streams and each decoded as its own
/// unsubsampled image padded to whole 4×4 blocks. PXR24 with subsampling is refused.
pub(super) fn decode_block(
    header: &Header,
    slots: &[usize],
    compressed: Vec<u8>,
    bounds: IntegerBounds,
) -> exr::error::Result<Vec<Vec<f32>>> {
    let (bx, by) = (bounds.position.x() as usize, bounds.position.y() as usize);
    let (bw, bh) = (bounds.size.x(), bounds.size.y());
    let channels = &header.channels.list;
    let counts: Vec<(usize, usize)> = channels
        .iter()
        .map(|c| {
            (
                sample_count(bx, bw, c.sampling.x()),
                sample_count(by, bh, c.sampling.y()),
            )
        })
        .collect();
    let true_size: usize = channels
        .iter()
        .zip(&counts)
        .map(|(c, (nx, ny))| nx * ny * c.sample_type.bytes_per_sample())
        .sum();
    let subsampled = channels.iter().any(|c| c.sampling != Vec2(1, 1));

    let (bytes, little_endian) = if !subsampled {
        (
            header
                .compression
                .decompress_image_section_from_le(header, compressed, bounds, false)?,
            false,
        )
    } else if compressed.len() == true_size {
        (compressed, true)
    } else {
        match header.compression {
            Compression::B44 | Compression::B44A => {
                return decode_b44_subsampled(header, slots, &compressed, &counts);
            }
            Compression::PIZ
            | Compression::RLE
            | Compression::ZIP1
            | Compression::ZIP16
            | Compression::DWAA(_)
            | Compression::DWAB(_) => {
                let area = bw * bh;
                if area == 0 || !true_size.is_multiple_of(area) {
                    return Err(unsupported(
                        "subsampled channels that do not divide the block evenly",
                    ));
                }
                let mut sized = header.clone();
                sized.channels.bytes_per_pixel = true_size / area;
                (
                    sized
                        .compression
                        .decompress_image_section_from_le(&sized, compressed, bounds, false)?,
                    false,
                )
            }
            other => {
                return Err(unsupported(format!("subsampled channels with {other}")));
            }
        }
    };
    if bytes.len() != true_size {
        return Err(invalid("decompressed block size"));
    }

    // Layout: for each line, for each channel sampled on it, its samples on that line.
    let mut planes: Vec<Vec<f32>> = slots
        .iter()
        .map(|&c| Vec::with_capacity(counts[c].0 * counts[c].1))
        .collect();
    let mut pos = 0;
    for y in by..by + bh {
        for (c, channel) in channels.iter().enumerate() {
            if y % channel.sampling.y() != 0 {
                continue;
            }
            let size = channel.sample_type.bytes_per_sample();
            let n = counts[c].0 * size;
            let line = bytes
                .get(pos..pos + n)
                .ok_or_else(|| invalid("block data"))?;
            pos += n;
            if let Some(slot) = slots.iter().position(|&s| s == c) {
                planes[slot].extend(
                    line.chunks_exact(size)
                        .map(|b| sample_to_f32(channel.sample_type, b, little_endian)),
                );
            }
        }
    }
    Ok(planes)
}

/// B44/B44A with subsampled channels: the stream is each channel's 4×4 blocks in turn (3 or
/// 14 bytes each, 3 when byte 2 ≥ 13 << 2; float and uint channels stored raw), so it is cut
/// into per-channel streams, each decoded by the crate as a one-channel image of whole blocks.
fn decode_b44_subsampled(
    header: &Header,
    slots: &[usize],
    compressed: &[u8],
    counts: &[(usize, usize)],
) -> exr::error::Result<Vec<Vec<f32>>> {
    let mut planes = vec![Vec::new(); slots.len()];
    let mut pos = 0;
    for (c, channel) in header.channels.list.iter().enumerate() {
        let (nx, ny) = counts[c];
        if nx == 0 || ny == 0 {
            continue;
        }
        let slot = slots.iter().position(|&s| s == c);
        if channel.sample_type != SampleType::F16 {
            let n = nx * ny * 4;
            let raw = compressed
                .get(pos..pos + n)
                .ok_or_else(|| invalid("b44 data"))?;
            pos += n;
            if let Some(slot) = slot {
                planes[slot] = raw
                    .chunks_exact(4)
                    .map(|b| sample_to_f32(channel.sample_type, b, true))
                    .collect();
            }
            continue;
        }
        let start = pos;
        for _ in 0..nx.div_ceil(4) * ny.div_ceil(4) {
            let shift = *compressed.get(pos + 2).ok_or_else(|| invalid("b44 data"))?;
            pos += if shift >= 13 << 2 { 3 } else { 14 };
        }
        let piece = compressed
            .get(start..pos)
            .ok_or_else(|| invalid("b44 data"))?;
        let Some(slot) = slot else { continue };
        // Whole 4×4 blocks: the same blocks decode, and the padded raw size (32 bytes a block)
        // can never equal the compressed size, which the crate would take for raw data.
        let (px, py) = (nx.div_ceil(4) * 4, ny.div_ceil(4) * 4);
        let mut single = header.clone();
        single.channels =
            ChannelList::new(exr::prelude::SmallVec::from_vec(vec![ChannelDescription {
                name: channel.name.clone(),
                sample_type: SampleType::F16,
                quantize_linearly: channel.quantize_linearly,
                sampling: Vec2(1, 1),
            }]));
        single.layer_size = Vec2(px, py.max(header.compression.scan_lines_per_block()));
        single.blocks = BlockDescription::ScanLines;
        let section = IntegerBounds::new(Vec2(0, 0), Vec2(px, py));
        let bytes = single.compression.decompress_image_section_from_le(
            &single,
            piece.to_vec(),
            section,
            false,
        )?;
        if bytes.len() != px * py * 2 {
            return Err(invalid("b44 data"));
        }
        let plane = &mut planes[slot];
        plane.reserve(nx * ny);
        for row in bytes.chunks_exact(px * 2).take(ny) {
            plane.extend(
                row[..nx * 2]
                    .chunks_exact(2)
                    .map(|b| sample_to_f32(SampleType::F16, b, false)),
            );
        }
    }
    if pos != compressed.len() {
        return Err(invalid("b44 data length"));
    }
    Ok(planes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_count_counts_multiples_of_the_step() {
        // 0..6 step 2: 0, 2, 4 → 3; 3..8 step 2: 4, 6 → 2; 5..6 step 2: none.
        assert_eq!(sample_count(0, 6, 2), 3);
        assert_eq!(sample_count(3, 5, 2), 2);
        assert_eq!(sample_count(5, 1, 2), 0);
        assert_eq!(sample_count(7, 9, 1), 9);
    }

    #[test]
    fn lerp_keeps_the_first_sample_exactly_at_zero() {
        assert_eq!(lerp(2.0, f32::INFINITY, 0.0), 2.0);
        assert_eq!(lerp(2.0, 4.0, 0.5), 3.0);
    }
}
