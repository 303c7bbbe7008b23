//! Scanlines: flat, old-style and new-style RLE decoding (`freadcolrs`), and RLE encoding
//! (`fwritecolrs`).

use super::Src;
use crate::{Error, Result};
use std::io::Read;
use std::path::Path;

/// Scanline lengths that new-style RLE can encode (Radiance's `MINELEN`, `MAXELEN`).
const MIN_RLE_LEN: usize = 8;
const MAX_RLE_LEN: usize = 0x7fff;
/// Shortest repeat the writer encodes as a run (Radiance's `MINRUN`).
const MIN_RUN: usize = 4;

/// Decodes file scanlines of one length into four planes (R, G, B, E), reporting errors
/// against a path and scanline number.
pub(super) struct ScanDecoder<'a, R> {
    pub(super) src: &'a mut Src<R>,
    pub(super) path: &'a Path,
    pub(super) scan: usize,
}

impl<R: Read> ScanDecoder<'_, R> {
    #[cold]
    fn eof(&self) -> Error {
        Error::truncated(
            self.path,
            &format!("scanline {}", self.scan),
            Some(self.src.offset()),
        )
    }

    #[cold]
    fn bad(&self, message: &str, at: u64) -> Error {
        Error::format(
            self.path,
            format!("scanline {}: {message}", self.scan),
            Some(at),
        )
    }

    #[inline]
    fn byte(&mut self) -> Result<u8> {
        match self.src.byte() {
            Ok(Some(b)) => Ok(b),
            Ok(None) => Err(self.eof()),
            Err(e) => Err(Error::io(self.path, e)),
        }
    }

    #[inline]
    fn fill(&mut self, dst: &mut [u8]) -> Result<()> {
        match self.src.read_exact(dst) {
            Ok(true) => Ok(()),
            Ok(false) => Err(self.eof()),
            Err(e) => Err(Error::io(self.path, e)),
        }
    }

    #[inline]
    fn pass(&mut self, n: usize) -> Result<()> {
        match self.src.skip(n) {
            Ok(true) => Ok(()),
            Ok(false) => Err(self.eof()),
            Err(e) => Err(Error::io(self.path, e)),
        }
    }

    /// Reads one scanline of `planes.len() / 4` pixels, in whichever encoding it uses
    /// (Radiance's `freadcolrs`).
    pub(super) fn scanline(&mut self, planes: &mut [u8]) -> Result<()> {
        self.read_or_skip(planes, false)
    }

    /// Passes over one scanline as [`ScanDecoder::scanline`] reads it, with the same checks
    /// and errors, but a new-style RLE scanline's bytes are neither copied nor expanded (its
    /// runs are walked). Old-style and flat scanlines are decoded into `planes`: any pixel
    /// may be a repeat, so they cannot be walked faster. Pass 1 skips nine rows in ten.
    pub(super) fn skip(&mut self, planes: &mut [u8]) -> Result<()> {
        self.read_or_skip(planes, true)
    }

    fn read_or_skip(&mut self, planes: &mut [u8], skip: bool) -> Result<()> {
        let len = planes.len() / 4;
        let start = self.src.offset();
        let mut first = [0u8; 4];
        self.fill(&mut first)?;
        if (MIN_RLE_LEN..=MAX_RLE_LEN).contains(&len)
            && first[0] == 2
            && first[1] == 2
            && first[2] & 0x80 == 0
        {
            let n = usize::from(first[2]) << 8 | usize::from(first[3]);
            if n != len {
                return Err(self.bad(
                    &format!("RLE header gives a length of {n}, the image {len}"),
                    start,
                ));
            }
            self.new_rle((!skip).then_some(planes), len)
        } else {
            self.old_rle(planes, len, first, start)
        }
    }

    /// New-style RLE: four planes, each a sequence of runs (`128 + n`, value) and literals
    /// (`n`, n values), expanded into `planes`, or only walked (with the same checks) if
    /// there are none.
    fn new_rle(&mut self, mut planes: Option<&mut [u8]>, len: usize) -> Result<()> {
        for c in 0..4 {
            let mut plane = planes
                .as_deref_mut()
                .map(|p| &mut p[c * len..(c + 1) * len]);
            let mut j = 0;
            while j < len {
                let at = self.src.offset();
                let code = self.byte()?;
                if code > 128 {
                    let n = usize::from(code - 128);
                    let val = self.byte()?;
                    if n > len - j {
                        return Err(self.bad("RLE run overflows the scanline", at));
                    }
                    if let Some(p) = plane.as_deref_mut() {
                        p[j..j + n].fill(val);
                    }
                    j += n;
                } else {
                    let n = usize::from(code);
                    if n == 0 {
                        return Err(self.bad("RLE literal of length 0", at));
                    }
                    if n > len - j {
                        return Err(self.bad("RLE literal overflows the scanline", at));
                    }
                    match plane.as_deref_mut() {
                        Some(p) => self.fill(&mut p[j..j + n])?,
                        None => self.pass(n)?,
                    }
                    j += n;
                }
            }
        }
        Ok(())
    }

    /// Flat pixels, where a pixel `1,1,1,n` repeats the previous pixel `n << shift` times and
    /// `shift` grows by 8 for each consecutive repeat (Radiance's `oldreadcolrs`).
    fn old_rle(&mut self, planes: &mut [u8], len: usize, first: [u8; 4], start: u64) -> Result<()> {
        let (r, rest) = planes.split_at_mut(len);
        let (g, rest) = rest.split_at_mut(len);
        let (b, e) = rest.split_at_mut(len);
        let mut px = first;
        let mut at = start;
        let mut x = 0;
        let mut shift = 0u32;
        loop {
            if px[0] == 1 && px[1] == 1 && px[2] == 1 {
                if x == 0 {
                    // Radiance would copy from before the buffer; there is no previous pixel.
                    return Err(self.bad("old-style RLE repeat with no pixel before it", at));
                }
                // Past a shift of 32 any non-zero count exceeds every scanline.
                let count = match px[3] {
                    0 => 0,
                    n if shift < 32 => u64::from(n) << shift,
                    _ => u64::MAX,
                };
                if count > (len - x) as u64 {
                    return Err(self.bad("old-style RLE run overflows the scanline", at));
                }
                let n = count as usize;
                let p = x - 1;
                let (pr, pg, pb, pe) = (r[p], g[p], b[p], e[p]);
                r[x..x + n].fill(pr);
                g[x..x + n].fill(pg);
                b[x..x + n].fill(pb);
                e[x..x + n].fill(pe);
                x += n;
                shift = (shift + 8).min(32);
            } else {
                r[x] = px[0];
                g[x] = px[1];
                b[x] = px[2];
                e[x] = px[3];
                x += 1;
                shift = 0;
            }
            if x == len {
                return Ok(());
            }
            // Flat pixels already in the buffer are transposed in one tight loop (a flat file
            // is mostly that); a repeat, or the buffer's end, goes back to the pixel loop.
            let avail = self.src.buffered();
            let bulk = avail.len().min((len - x) * 4) / 4 * 4;
            let mut used = 0;
            for q in avail[..bulk].chunks_exact(4) {
                if q[0] == 1 && q[1] == 1 && q[2] == 1 {
                    break;
                }
                r[x] = q[0];
                g[x] = q[1];
                b[x] = q[2];
                e[x] = q[3];
                x += 1;
                used += 4;
            }
            if used > 0 {
                self.src.consume(used);
                shift = 0;
                if x == len {
                    return Ok(());
                }
            }
            at = self.src.offset();
            self.fill(&mut px)?;
        }
    }
}

/// Appends one plane (one channel of a scanline) in new-style RLE: runs of 4 to 127 equal
/// bytes as `128 + n, value`, everything else as literals of at most 128 bytes.
fn encode_plane(src: &[u8], out: &mut Vec<u8>) {
    fn literals(s: &[u8], out: &mut Vec<u8>) {
        for chunk in s.chunks(128) {
            out.push(chunk.len() as u8);
            out.extend_from_slice(chunk);
        }
    }
    let mut lit_start = 0;
    let mut i = 0;
    while i < src.len() {
        let v = src[i];
        let mut run = 1;
        while run < 127 && i + run < src.len() && src[i + run] == v {
            run += 1;
        }
        if run >= MIN_RUN {
            literals(&src[lit_start..i], out);
            out.push(128 + run as u8);
            out.push(v);
            lit_start = i + run;
        }
        i += run;
    }
    literals(&src[lit_start..], out);
}

/// Appends one scanline of interleaved RGBE pixels as Radiance's `fwritecolrs` would: new-style
/// RLE for lengths 8 to 32767, flat otherwise. `planes` is scratch of `4 × len` bytes.
pub fn encode_scanline(pixels: &[[u8; 4]], planes: &mut Vec<u8>, out: &mut Vec<u8>) {
    let len = pixels.len();
    if !(MIN_RLE_LEN..=MAX_RLE_LEN).contains(&len) {
        out.extend(pixels.iter().flatten());
        return;
    }
    out.extend_from_slice(&[2, 2, (len >> 8) as u8, (len & 0xff) as u8]);
    planes.clear();
    for c in 0..4 {
        planes.extend(pixels.iter().map(|p| p[c]));
    }
    for plane in planes.chunks_exact(len) {
        encode_plane(plane, out);
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_files::{decode, expect_format_error, file};
    use super::*;
    use crate::rgbe::rgbe_to_rgb;

    #[test]
    fn flat_scanlines() {
        // Width 2 < 8: always flat.
        let (info, data) = decode(&file("-Y 1 +X 2", &[128, 64, 32, 129, 0, 0, 0, 0])).unwrap();
        assert_eq!((info.width, info.height, info.channels), (2, 1, 3));
        assert_eq!(
            data,
            [128.5 / 128.0, 64.5 / 128.0, 32.5 / 128.0, 0.0, 0.0, 0.0]
        );
        assert_eq!(info.luminance_scale, None);
        assert!(info.streaming);
    }

    #[test]
    fn new_rle_runs_and_literals() {
        // Width 8. R: run of 8 × 128; G: literal 8 bytes; B: run 3 of 0 + literal 5; E: run 8 of 129.
        let mut d = vec![2, 2, 0, 8];
        d.extend([128 + 8, 128]);
        d.extend([8, 0, 1, 2, 3, 4, 5, 6, 7]);
        d.extend([128 + 3, 0, 5, 10, 11, 12, 13, 14]);
        d.extend([128 + 8, 129]);
        let (_, data) = decode(&file("-Y 1 +X 8", &d)).unwrap();
        let g = [0u8, 1, 2, 3, 4, 5, 6, 7];
        let b = [0u8, 0, 0, 10, 11, 12, 13, 14];
        for x in 0..8 {
            assert_eq!(
                [data[3 * x], data[3 * x + 1], data[3 * x + 2]],
                rgbe_to_rgb([128, g[x], b[x], 129])
            );
        }
    }

    #[test]
    fn old_rle_repeats_with_growing_shift() {
        // Width 300: pixel A, then 1,1,1,3 (3 repeats), 1,1,1,1 (1 << 8 = 256 more), then
        // 40 flat pixels B: 1 + 3 + 256 + 40 = 300.
        let a = [128, 64, 32, 129];
        let b = [10, 20, 30, 140];
        let mut d = a.to_vec();
        d.extend([1, 1, 1, 3, 1, 1, 1, 1]);
        for _ in 0..40 {
            d.extend(b);
        }
        let (_, data) = decode(&file("-Y 1 +X 300", &d)).unwrap();
        let (fa, fb) = (rgbe_to_rgb(a), rgbe_to_rgb(b));
        for x in 0..300 {
            let want = if x < 260 { fa } else { fb };
            assert_eq!(&data[3 * x..3 * x + 3], &want, "x={x}");
        }
    }

    #[test]
    fn flat_pixels_and_repeats_decode_across_buffer_ends() {
        // 1000 × 100 flat pixels (400 kB: the 256 kB buffer ends mid-pixel) with single and
        // consecutive old-style repeats at irregular places, against a pixel-by-pixel model.
        let (w, h) = (1000usize, 100usize);
        let mut d = Vec::new();
        let mut want = Vec::with_capacity(w * h);
        let mut seed = 12345u32;
        let mut next = || {
            seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
            (seed >> 16) as u8
        };
        for _ in 0..h {
            let (mut x, mut after_repeat) = (0, false);
            while x < w {
                let r = next();
                // A repeat right after a repeat would shift its count: a flat pixel between.
                if x > 0 && r < 20 && w - x >= 3 && !after_repeat {
                    after_repeat = true;
                    // 1,1,1,2 then 1,1,1,0: 2 + (0 << 8) repeats of the previous pixel.
                    d.extend([1, 1, 1, 2, 1, 1, 1, 0]);
                    let prev = *want.last().unwrap();
                    want.extend([prev, prev]);
                    x += 2;
                } else {
                    // Never 1,1,1 (a repeat): the red byte is at least 2.
                    let px = [r.max(2), next(), next(), 120 + next() % 16];
                    d.extend(px);
                    want.push(px);
                    x += 1;
                    after_repeat = false;
                }
            }
        }
        let (_, data) = decode(&file(&format!("-Y {h} +X {w}"), &d)).unwrap();
        for (i, px) in want.iter().enumerate() {
            assert_eq!(&data[3 * i..3 * i + 3], &rgbe_to_rgb(*px), "pixel {i}");
        }
    }

    #[test]
    fn mixed_encodings_per_scanline() {
        // Width 8, three scanlines: new RLE, flat with an old repeat, flat starting with a
        // byte 2 that is not an RLE header (2, 3, ...).
        let mut d = vec![2, 2, 0, 8, 136, 1, 136, 2, 136, 3, 136, 130];
        d.extend([5, 6, 7, 131, 1, 1, 1, 7]);
        for _ in 0..8 {
            d.extend([2, 3, 4, 132]);
        }
        let (_, data) = decode(&file("-Y 3 +X 8", &d)).unwrap();
        let rows = [[1u8, 2, 3, 130], [5, 6, 7, 131], [2, 3, 4, 132]];
        for (y, px) in rows.iter().enumerate() {
            for x in 0..8 {
                let i = (y * 8 + x) * 3;
                assert_eq!(&data[i..i + 3], &rgbe_to_rgb(*px), "y={y} x={x}");
            }
        }
    }

    #[test]
    fn malformed_scanlines_are_errors() {
        let head = [2u8, 2, 0, 8];
        // Run of 9 in a row of 8.
        let mut d = head.to_vec();
        d.extend([128 + 9, 0]);
        expect_format_error(&file("-Y 1 +X 8", &d), "run overflows");
        // Literal of 9.
        let mut d = head.to_vec();
        d.extend([9, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
        expect_format_error(&file("-Y 1 +X 8", &d), "literal overflows");
        // Literal of 0.
        let mut d = head.to_vec();
        d.push(0);
        expect_format_error(&file("-Y 1 +X 8", &d), "length 0");
        // Length mismatch in the 2,2 header.
        expect_format_error(&file("-Y 1 +X 8", &[2, 2, 0, 9]), "RLE header");
        // Premature end, inside a plane and inside a flat pixel.
        let mut d = head.to_vec();
        d.extend([128 + 8, 0, 4, 1]);
        expect_format_error(&file("-Y 1 +X 8", &d), "truncated");
        expect_format_error(&file("-Y 1 +X 2", &[1, 2, 3, 4, 5]), "truncated");
        // Old repeat first in a scanline, and one that overflows.
        expect_format_error(&file("-Y 1 +X 2", &[1, 1, 1, 1]), "no pixel before");
        expect_format_error(&file("-Y 1 +X 3", &[9, 9, 9, 9, 1, 1, 1, 3]), "overflows");
        // Consecutive repeats whose shift would pass 64 bits.
        let mut d = vec![9, 9, 9, 9];
        for _ in 0..20 {
            d.extend([1, 1, 1, 0]);
        }
        d.extend([1, 1, 1, 1]);
        expect_format_error(&file("-Y 1 +X 3", &d), "overflows");
    }

    #[test]
    fn encode_plane_round_trips_through_the_decoder() {
        let plane: Vec<u8> = (0..300u32)
            .map(|i| {
                if (40..200).contains(&i) {
                    7
                } else {
                    (i * 31 % 251) as u8
                }
            })
            .collect();
        let mut out = Vec::new();
        encode_plane(&plane, &mut out);
        assert!(out.len() < plane.len());
        // Decode four copies of the plane as a scanline's four channels.
        let all = out.repeat(4);
        let mut src = Src::new(&all[..]);
        let mut back = vec![0u8; 300 * 4];
        let mut dec = ScanDecoder {
            src: &mut src,
            path: Path::new("x"),
            scan: 0,
        };
        dec.new_rle(Some(&mut back), 300).unwrap();
        for c in 0..4 {
            assert_eq!(&back[c * 300..(c + 1) * 300], &plane[..]);
        }
    }
}
