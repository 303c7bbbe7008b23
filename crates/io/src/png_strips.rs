//! PNG image data filtered and deflated in independent strips on every core, joined into the
//! one zlib stream a PNG holds.
//!
//! Written here because no crate does it at this speed: the `png` crate filters and deflates
//! one stream on one thread, and the parallel encoders (mtpng, pigz's method) need a deflater
//! that can end a strip on a byte boundary without ending the stream, which the fast ones
//! lack; zlib-style level 1 deflaters took 3.7× fdeflate's time per core here (issue #15).
//!
//! fdeflate (the `png` crate's own fast deflater) writes one dynamic-Huffman block whose table
//! is a constant, with literals and runs of zeros at distance 1 only, so a strip refers to
//! nothing before it and strips compressed apart can be joined:
//!
//! - the first strip keeps the zlib header; the others drop it (2 bytes);
//! - every strip but the last clears its block's `BFINAL` bit (the first bit after the zlib
//!   header) and is followed by an empty stored block, which brings the stream to a byte
//!   boundary (RFC 1951 §3.2.4: 3 header bits, padding to the byte, `00 00 FF FF`). The bits
//!   after a strip's end-of-block code are fdeflate's zero padding; its end-of-block code ends
//!   in a 1 bit, so the highest set bit of the strip's last byte is where the block ends, and
//!   the stored block's header lies in the zero bits after it (or in one more zero byte
//!   when fewer than 3 are left);
//! - the Adler-32 of the whole stream is combined from the strips' (zlib's
//!   `adler32_combine`).
//!
//! Whether this holds for the fdeflate that is linked is checked once at run time ([`usable`]):
//! a probe of two strips is joined and inflated by libdeflate (which checks the Adler-32).
//! If it fails, the writer falls back to the `png` crate's single stream.
//!
//! The filters are PNG's five (ISO/IEC 15948 §9.2) chosen per row as the `png` crate's
//! `Filter::Adaptive` does (the least sum of the bytes as signed magnitudes, trying Up, Sub,
//! Avg and Paeth in that order, the later one on a tie), so the filtered bytes are the ones the
//! `png` crate would have deflated. Each strip filters its first row against the previous
//! strip's last row, which it carries.

use std::collections::VecDeque;
use std::sync::mpsc;
use std::sync::OnceLock;

/// Raw bytes of image data per strip (before filtering), about.
pub(crate) const STRIP_BYTES: usize = 1 << 18;

/// Bytes of a zlib header (CMF, FLG).
const ZLIB_HEADER: usize = 2;

/// One compressed strip, ready to be written.
struct Strip {
    /// The strip's part of the zlib stream (with the zlib header for the first strip, without
    /// the Adler-32).
    bytes: Vec<u8>,
    /// Adler-32 of the strip's filtered bytes, and how many there are.
    adler: u32,
    len: u64,
}

/// The filtered, deflated image data of a PNG, strip by strip, in order.
pub(crate) struct Strips {
    row_bytes: usize,
    bpp: usize,
    strip_rows: usize,
    /// The previous strip's last row, then the raw rows of the strip being filled.
    raw: Vec<u8>,
    rows_left: usize,
    first: bool,
    /// Strips sent to be compressed, oldest first: at most `threads + 1`.
    in_flight: VecDeque<mpsc::Receiver<Result<Strip, String>>>,
    /// The strip threads' queue, once they are started (not for an image of one strip).
    jobs: Option<mpsc::Sender<Job>>,
    threads: usize,
    adler: u32,
}

/// A strip to compress, run by one of the writer's strip threads.
type Job = Box<dyn FnOnce() + Send>;

impl Strips {
    /// Data for `height` rows of `row_bytes` bytes, `bpp` bytes a pixel (1 to 8).
    pub(crate) fn new(row_bytes: usize, bpp: usize, height: usize) -> Self {
        let strip_rows = (STRIP_BYTES / row_bytes.max(1)).max(1);
        Strips {
            row_bytes,
            bpp,
            strip_rows,
            raw: {
                let mut raw = Vec::with_capacity((strip_rows + 1) * row_bytes);
                raw.resize(row_bytes, 0);
                raw
            },
            rows_left: height,
            first: true,
            in_flight: VecDeque::new(),
            jobs: None,
            threads: rayon::current_num_threads(),
            adler: 1,
        }
    }

    /// Takes the next raw row (`row_bytes` bytes, checked by the caller); `emit` receives the
    /// compressed strips that are done, in order.
    pub(crate) fn push_row(
        &mut self,
        row: &[u8],
        emit: &mut dyn FnMut(&[u8]) -> crate::Result<()>,
    ) -> Result<(), StripError> {
        debug_assert_eq!(row.len(), self.row_bytes);
        debug_assert!(self.rows_left > 0);
        self.raw.extend_from_slice(row);
        self.rows_left -= 1;
        // `raw` holds the previous row before the strip's own.
        if self.raw.len() == (self.strip_rows + 1) * self.row_bytes || self.rows_left == 0 {
            self.dispatch();
            while self.in_flight.len() > self.threads {
                self.emit_one(emit)?;
            }
        }
        Ok(())
    }

    /// Writes the strips still in flight, the last one with the stream's Adler-32. Call
    /// after the last row.
    pub(crate) fn finish(
        mut self,
        emit: &mut dyn FnMut(&[u8]) -> crate::Result<()>,
    ) -> Result<(), StripError> {
        debug_assert_eq!(self.rows_left, 0);
        while !self.in_flight.is_empty() {
            self.emit_one(emit)?;
        }
        Ok(())
    }

    /// Sends the strip being filled to the strip threads (or compresses it here if it is the
    /// image's only strip).
    fn dispatch(&mut self) {
        // The next strip's buffer, sized once: the previous row and up to `strip_rows` rows.
        let mut next = Vec::with_capacity((self.strip_rows + 1) * self.row_bytes);
        next.extend_from_slice(&self.raw[self.raw.len() - self.row_bytes..]);
        let raw = std::mem::replace(&mut self.raw, next);
        let (row_bytes, bpp) = (self.row_bytes, self.bpp);
        let (first, last) = (self.first, self.rows_left == 0);
        let (tx, rx) = mpsc::sync_channel(1);
        let job = move || {
            let strip = std::panic::catch_unwind(|| compress(&raw, row_bytes, bpp, first, last))
                .unwrap_or_else(|_| Err("the strip encoder panicked".into()));
            let _ = tx.send(strip);
        };
        if first && last {
            // One strip: nothing to overlap.
            job();
        } else {
            self.spawn(Box::new(job));
        }
        self.in_flight.push_back(rx);
        self.first = false;
    }

    /// Queues `job` for the strip threads, starting them on the first call. They are the
    /// writer's own threads, not the rayon pool's: a pool thread may be the one waiting for this
    /// writer (a sequence maps frames on the pool), and a job queued behind it would never run.
    /// They end when the queue is dropped, with the writer.
    fn spawn(&mut self, job: Job) {
        if self.jobs.is_none() && self.threads > 0 {
            let (tx, rx) = mpsc::channel::<Job>();
            let rx = std::sync::Arc::new(std::sync::Mutex::new(rx));
            let started = (0..self.threads)
                .filter(|_| {
                    let rx = std::sync::Arc::clone(&rx);
                    std::thread::Builder::new()
                        .name("hdrtm-png".into())
                        .spawn(move || loop {
                            // The lock is held while waiting, released before the job runs.
                            let next = rx.lock().map(|r| r.recv());
                            match next {
                                Ok(Ok(job)) => job(),
                                _ => return,
                            }
                        })
                        .is_ok()
                })
                .count();
            if started > 0 {
                self.jobs = Some(tx);
            } else {
                // The system would not start a thread: compress on this one from now on.
                self.threads = 0;
            }
        }
        match &self.jobs {
            Some(tx) => {
                if let Err(mpsc::SendError(job)) = tx.send(job) {
                    // No thread left to take it: run it here.
                    job();
                }
            }
            None => job(),
        }
    }

    fn emit_one(
        &mut self,
        emit: &mut dyn FnMut(&[u8]) -> crate::Result<()>,
    ) -> Result<(), StripError> {
        let Some(rx) = self.in_flight.pop_front() else {
            return Ok(());
        };
        let mut strip = rx
            .recv()
            .map_err(|_| StripError::Encoder("the strip encoder stopped".into()))?
            .map_err(StripError::Encoder)?;
        self.adler = adler32_combine(self.adler, strip.adler, strip.len);
        if self.rows_left == 0 && self.in_flight.is_empty() {
            strip.bytes.extend_from_slice(&self.adler.to_be_bytes());
        }
        emit(&strip.bytes).map_err(StripError::Write)
    }
}

/// Why the image data could not be written.
pub(crate) enum StripError {
    /// The encoder broke an invariant (a bug): the message says which.
    Encoder(String),
    /// Writing failed.
    Write(crate::Error),
}

/// Filters the rows of `raw` after its first (the previous row) and deflates them into a
/// strip of the stream.
fn compress(
    raw: &[u8],
    row_bytes: usize,
    bpp: usize,
    first: bool,
    last: bool,
) -> Result<Strip, String> {
    let rows = raw.len() / row_bytes - 1;
    // fdeflate's longest code is 12 bits: the output never outgrows 1.5 × the input plus its
    // header, so the buffer is never moved while it grows (untouched capacity costs no memory).
    let mut c = fdeflate::Compressor::new(Vec::with_capacity(raw.len() * 3 / 2 + 128))
        .map_err(|e| e.to_string())?;
    let mut line = vec![0u8; row_bytes + 1];
    let mut spare = vec![0u8; row_bytes];
    for i in 0..rows {
        let prev = &raw[i * row_bytes..(i + 1) * row_bytes];
        let cur = &raw[(i + 1) * row_bytes..(i + 2) * row_bytes];
        let (kind, data) = line.split_first_mut().expect("a row has its filter byte");
        *kind = adaptive(bpp, prev, cur, data, &mut spare);
        c.write_data(&line).map_err(|e| e.to_string())?;
    }
    let out = c.finish().map_err(|e| e.to_string())?;
    cut_strip(out, (rows * (row_bytes + 1)) as u64, first, last)
}

/// Deflates `data` with fdeflate into a strip (see the module's text).
fn deflate_strip(data: &[u8], first: bool, last: bool) -> Result<Strip, String> {
    let mut c = fdeflate::Compressor::new(Vec::new()).map_err(|e| e.to_string())?;
    c.write_data(data).map_err(|e| e.to_string())?;
    let out = c.finish().map_err(|e| e.to_string())?;
    cut_strip(out, data.len() as u64, first, last)
}

/// Cuts fdeflate's stream `out` of `len` bytes into a strip (see the module's text).
fn cut_strip(mut out: Vec<u8>, len: u64, first: bool, last: bool) -> Result<Strip, String> {
    if out.len() < ZLIB_HEADER + 1 + 4 || out[ZLIB_HEADER] & 0b111 != 0b101 {
        return Err("fdeflate's stream does not start with one final dynamic block".into());
    }
    let adler_at = out.len() - 4;
    let adler = u32::from_be_bytes(out[adler_at..].try_into().expect("4 bytes"));
    out.truncate(adler_at);
    if !last {
        out[ZLIB_HEADER] &= !1;
        let end = *out.last().expect("not empty");
        if end == 0 {
            return Err("fdeflate's block does not end in a set bit".into());
        }
        // Zero bits above the end of the block: the stored block's 3 header bits fit in
        // them, or its header takes one more (zero) byte.
        let free = end.leading_zeros();
        if free < 3 {
            out.push(0);
        }
        out.extend_from_slice(&[0, 0, 0xff, 0xff]);
    }
    if !first {
        out.drain(..ZLIB_HEADER);
    }
    Ok(Strip {
        bytes: out,
        adler,
        len,
    })
}

/// Whether strips of this fdeflate join into a valid stream: a probe checked once.
pub(crate) fn usable() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| {
        let probe: Vec<u8> = (0..5000u32).map(|i| (i * 7 % 251) as u8 & 0x3f).collect();
        let (a, b) = probe.split_at(1777);
        let (Ok(sa), Ok(sb)) = (deflate_strip(a, true, false), deflate_strip(b, false, true))
        else {
            return false;
        };
        let mut stream = sa.bytes;
        stream.extend_from_slice(&sb.bytes);
        let adler = adler32_combine(adler32_combine(1, sa.adler, sa.len), sb.adler, sb.len);
        stream.extend_from_slice(&adler.to_be_bytes());
        let mut out = vec![0u8; probe.len()];
        matches!(
            libdeflater::Decompressor::new().zlib_decompress(&stream, &mut out),
            Ok(n) if n == probe.len() && out == probe
        )
    })
}

/// zlib's `adler32_combine`: the Adler-32 of `A ‖ B` from those of `A` and `B` (`len_b`
/// bytes).
pub(crate) fn adler32_combine(a: u32, b: u32, len_b: u64) -> u32 {
    const BASE: u64 = 65_521;
    let rem = len_b % BASE;
    let (a_lo, a_hi) = (u64::from(a & 0xffff), u64::from(a >> 16));
    let (b_lo, b_hi) = (u64::from(b & 0xffff), u64::from(b >> 16));
    let lo = (a_lo + b_lo + BASE - 1) % BASE;
    let hi = (rem * a_lo % BASE + a_hi + b_hi + BASE - rem) % BASE;
    ((hi << 16) | lo) as u32
}

/// Filter type bytes (ISO/IEC 15948 §9.2).
const SUB: u8 = 1;
const UP: u8 = 2;
const AVG: u8 = 3;
const PAETH: u8 = 4;

/// Filters `cur` (previous row `prev`) into `out` with the filter the `png` crate's
/// `Filter::Adaptive` picks, and returns its type byte. `spare` is scratch of the row's length.
fn adaptive(bpp: usize, prev: &[u8], cur: &[u8], out: &mut [u8], spare: &mut [u8]) -> u8 {
    // The best so far is in `out`; each candidate is tried in `spare` and swapped in.
    let mut best = (UP, filter(UP, bpp, prev, cur, out));
    if best.1 == 0 {
        return UP;
    }
    for kind in [SUB, AVG, PAETH] {
        let cost = filter(kind, bpp, prev, cur, spare);
        if cost <= best.1 {
            best = (kind, cost);
            out.copy_from_slice(spare);
            if cost == 0 {
                break;
            }
        }
    }
    best.0
}

/// Cost of a filtered byte: its magnitude as a signed byte.
#[inline(always)]
fn cost(b: u8) -> u32 {
    u32::from((b as i8).unsigned_abs())
}

/// Bytes a step of the vector loops: fixed-length inner loops the compiler unrolls and
/// vectorises (32 measured fastest by the `png` crate, whose loops these follow).
const LANES: usize = 32;

/// The sum of [`cost`]s of `f`.
fn sum_cost(f: &[u8]) -> u64 {
    let mut chunks = f.chunks_exact(LANES);
    let mut sum = 0u64;
    for c in &mut chunks {
        // At most 32 · 128: no overflow.
        let mut acc = 0u32;
        for &b in c {
            acc += cost(b);
        }
        sum += u64::from(acc);
    }
    sum + chunks
        .remainder()
        .iter()
        .map(|&b| u64::from(cost(b)))
        .sum::<u64>()
}

/// Filters `cur` with `kind` (previous row `prev`, `bpp` bytes a pixel) into `out` and returns
/// the sum of [`cost`]s.
pub(crate) fn filter(kind: u8, bpp: usize, prev: &[u8], cur: &[u8], out: &mut [u8]) -> u64 {
    let n = cur.len();
    let (prev, out) = (&prev[..n], &mut out[..n]);
    let bpp = bpp.min(n);
    // `x` minus a prediction from `a` (left), `b` (above) and `c` (above left), over the bytes
    // that have a left neighbour, in steps of LANES.
    fn each(out: &mut [u8], cur: &[u8], prev: &[u8], bpp: usize, pred: impl Fn(u8, u8, u8) -> u8) {
        let n = cur.len();
        let mut o = out[bpp..].chunks_exact_mut(LANES);
        let mut x = cur[bpp..].chunks_exact(LANES);
        let mut a = cur[..n - bpp].chunks_exact(LANES);
        let mut b = prev[bpp..].chunks_exact(LANES);
        let mut c = prev[..n - bpp].chunks_exact(LANES);
        for ((((o, x), a), b), c) in (&mut o).zip(&mut x).zip(&mut a).zip(&mut b).zip(&mut c) {
            for i in 0..LANES {
                o[i] = x[i].wrapping_sub(pred(a[i], b[i], c[i]));
            }
        }
        for ((((o, &x), &a), &b), &c) in o
            .into_remainder()
            .iter_mut()
            .zip(x.remainder())
            .zip(a.remainder())
            .zip(b.remainder())
            .zip(c.remainder())
        {
            *o = x.wrapping_sub(pred(a, b, c));
        }
    }
    // The first pixel has no left neighbour: a = c = 0.
    let first = |out: &mut [u8], pred: &dyn Fn(u8) -> u8| {
        for ((o, &x), &b) in out[..bpp].iter_mut().zip(&cur[..bpp]).zip(&prev[..bpp]) {
            *o = x.wrapping_sub(pred(b));
        }
    };
    match kind {
        SUB => {
            first(out, &|_| 0);
            each(out, cur, prev, bpp, |a, _, _| a);
        }
        UP => {
            let mut o = out.chunks_exact_mut(LANES);
            let mut x = cur.chunks_exact(LANES);
            let mut b = prev.chunks_exact(LANES);
            for ((o, x), b) in (&mut o).zip(&mut x).zip(&mut b) {
                for i in 0..LANES {
                    o[i] = x[i].wrapping_sub(b[i]);
                }
            }
            for ((o, &x), &b) in o
                .into_remainder()
                .iter_mut()
                .zip(x.remainder())
                .zip(b.remainder())
            {
                *o = x.wrapping_sub(b);
            }
        }
        AVG => {
            first(out, &|b| b >> 1);
            // floor((a + b) / 2) without widening: (a & b) + ((a ^ b) >> 1).
            each(out, cur, prev, bpp, |a, b, _| (a & b) + ((a ^ b) >> 1));
        }
        PAETH => {
            first(out, &|b| b);
            each(out, cur, prev, bpp, paeth);
        }
        _ => out.copy_from_slice(cur),
    }
    sum_cost(out)
}

/// The Paeth predictor (§9.4) of `a` (left), `b` (above) and `c` (above left), in 8-bit
/// arithmetic only so that it vectorises: Luca Versari's form for FPNGE ("Fast lossless image
/// compression", 2021), as the `png` crate has it. |p − a| = |b − c|, |p − b| = |a − c|, and
/// |p − c| = ||b − c| − |a − c|| when c lies between a and b (otherwise it is the largest of the
/// three and never chosen).
#[inline(always)]
fn paeth(a: u8, b: u8, c: u8) -> u8 {
    let pa = b.max(c) - b.min(c);
    let pb = a.max(c) - a.min(c);
    let pc = if (a < c) == (c < b) {
        pa.max(pb) - pa.min(pb)
    } else {
        255
    };
    if pa <= pb && pa <= pc {
        a
    } else if pb <= pc {
        b
    } else {
        c
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A deterministic generator (xorshift) for test rows (and the atomic writer's tests).
    pub(crate) fn noise(seed: u64, n: usize) -> Vec<u8> {
        let mut s = seed | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 32) as u8
            })
            .collect()
    }

    fn adler32(data: &[u8]) -> u32 {
        let (mut a, mut b) = (1u64, 0u64);
        for &x in data {
            a = (a + u64::from(x)) % 65_521;
            b = (b + a) % 65_521;
        }
        ((b << 16) | a) as u32
    }

    #[test]
    fn adler_combine_matches_the_whole() {
        let data = noise(3, 200_000);
        for cut in [0, 1, 65_520, 65_521, 65_522, 131_042, 199_999, 200_000] {
            let (x, y) = data.split_at(cut);
            assert_eq!(
                adler32_combine(adler32(x), adler32(y), y.len() as u64),
                adler32(&data),
                "cut at {cut}"
            );
        }
        // All-0xff data drives both sums to their largest values.
        let ff = vec![0xffu8; 70_000];
        let (x, y) = ff.split_at(3);
        assert_eq!(
            adler32_combine(adler32(x), adler32(y), y.len() as u64),
            adler32(&ff)
        );
    }

    /// The Paeth predictor as §9.4 writes it.
    fn paeth_spec(a: u8, b: u8, c: u8) -> u8 {
        let p = i16::from(a) + i16::from(b) - i16::from(c);
        let (pa, pb, pc) = (
            (p - i16::from(a)).abs(),
            (p - i16::from(b)).abs(),
            (p - i16::from(c)).abs(),
        );
        if pa <= pb && pa <= pc {
            a
        } else if pb <= pc {
            b
        } else {
            c
        }
    }

    #[test]
    fn the_8_bit_paeth_is_the_specifications_for_every_input() {
        for a in 0..=255u8 {
            for b in 0..=255u8 {
                for c in 0..=255u8 {
                    assert_eq!(paeth(a, b, c), paeth_spec(a, b, c), "{a} {b} {c}");
                }
            }
        }
    }

    /// The scalar definitions of §9.2–9.4, byte by byte.
    fn filter_reference(kind: u8, bpp: usize, prev: &[u8], cur: &[u8]) -> Vec<u8> {
        (0..cur.len())
            .map(|i| {
                let a = if i >= bpp { cur[i - bpp] } else { 0 };
                let c = if i >= bpp { prev[i - bpp] } else { 0 };
                let b = prev[i];
                let pred = match kind {
                    SUB => a,
                    UP => b,
                    AVG => ((u16::from(a) + u16::from(b)) / 2) as u8,
                    PAETH => paeth_spec(a, b, c),
                    _ => 0,
                };
                cur[i].wrapping_sub(pred)
            })
            .collect()
    }

    #[test]
    fn filters_match_the_specification() {
        for bpp in [1, 3, 4, 6, 8] {
            for n in [1, 2, 5, 8, 9, 100, 1001] {
                let prev = noise(n as u64, n);
                let cur = noise(n as u64 + 99, n);
                for kind in 0..=4u8 {
                    let mut out = vec![0u8; n];
                    let sum = filter(kind, bpp, &prev, &cur, &mut out);
                    let want = filter_reference(kind, bpp, &prev, &cur);
                    assert_eq!(out, want, "filter {kind}, bpp {bpp}, {n} bytes");
                    let want_sum: u64 = want.iter().map(|&b| u64::from(cost(b))).sum();
                    assert_eq!(sum, want_sum);
                }
            }
        }
    }

    /// Rows made of smooth ramps, flat runs and noise, so every filter wins somewhere.
    fn picture(width: usize, height: usize, ch: usize, seed: u64) -> Vec<u8> {
        let grain = noise(seed, width * height * ch);
        let mut v = Vec::with_capacity(width * height * ch);
        for y in 0..height {
            for x in 0..width {
                for k in 0..ch {
                    let i = (y * width + x) * ch + k;
                    let val = match (y / 7 + seed as usize) % 4 {
                        0 => (x * 3 + y + k * 40) as u8,
                        1 => 0,
                        2 => grain[i],
                        _ => ((x * y) / 13) as u8 ^ (grain[i] & 3),
                    };
                    v.push(val);
                }
            }
        }
        v
    }

    /// Joins the strips of `raw` (rows of `row_bytes`) as the writer does.
    fn join(raw: &[u8], row_bytes: usize, bpp: usize, strip_rows: usize) -> Vec<u8> {
        let height = raw.len() / row_bytes;
        let mut strips = Strips::new(row_bytes, bpp, height);
        strips.strip_rows = strip_rows;
        let mut stream = Vec::new();
        let mut emit = |b: &[u8]| -> crate::Result<()> {
            stream.extend_from_slice(b);
            Ok(())
        };
        for row in raw.chunks_exact(row_bytes) {
            assert!(strips.push_row(row, &mut emit).is_ok());
        }
        assert!(strips.finish(&mut emit).is_ok());
        stream
    }

    /// Unfilters a PNG data stream (the decoder's side), for the round trip.
    fn unfilter(data: &[u8], row_bytes: usize, bpp: usize) -> Vec<u8> {
        let mut out: Vec<u8> = Vec::new();
        let mut prev = vec![0u8; row_bytes];
        for f in data.chunks_exact(row_bytes + 1) {
            let mut cur = vec![0u8; row_bytes];
            for i in 0..row_bytes {
                let a = if i >= bpp { cur[i - bpp] } else { 0 };
                let c = if i >= bpp { prev[i - bpp] } else { 0 };
                let b = prev[i];
                let pred = match f[0] {
                    SUB => a,
                    UP => b,
                    AVG => ((u16::from(a) + u16::from(b)) / 2) as u8,
                    PAETH => paeth_spec(a, b, c),
                    _ => 0,
                };
                cur[i] = f[1 + i].wrapping_add(pred);
            }
            out.extend_from_slice(&cur);
            prev = cur;
        }
        out
    }

    #[test]
    fn joined_strips_inflate_to_the_filtered_rows() {
        assert!(usable());
        // Widths and strip heights so strips end on every padding (the stored block's header
        // in the padding or in a byte of its own) and the last strip is short, one row, or
        // the whole image.
        let mut paddings = [0usize; 8];
        for (width, height, ch, strip_rows) in [
            (1, 1, 3, 1),
            (1, 9, 3, 1),
            (17, 23, 3, 4),
            (64, 40, 4, 7),
            (33, 50, 6, 5),
            (29, 31, 8, 31),
            (300, 64, 3, 3),
            (5, 200, 3, 1),
        ] {
            for seed in 0..4 {
                let row_bytes = width * ch;
                let raw = picture(width, height, ch, seed);
                let stream = join(&raw, row_bytes, ch, strip_rows);
                let mut data = vec![0u8; height * (row_bytes + 1)];
                let n = libdeflater::Decompressor::new()
                    .zlib_decompress(&stream, &mut data)
                    .unwrap_or_else(|e| panic!("{width}×{height}×{ch}/{strip_rows}: {e}"));
                assert_eq!(n, data.len());
                assert_eq!(unfilter(&data, row_bytes, ch), raw);
                // The filter types are the png crate's adaptive choice, row by row.
                let mut prev = vec![0u8; row_bytes];
                let mut spare = vec![0u8; row_bytes];
                for (f, row) in data.chunks_exact(row_bytes + 1).zip(raw.chunks(row_bytes)) {
                    let mut out = vec![0u8; row_bytes];
                    assert_eq!(f[0], adaptive(ch, &prev, row, &mut out, &mut spare));
                    assert_eq!(&f[1..], &out[..]);
                    prev = row.to_vec();
                }
                // Where each non-final strip's block ended in its last byte.
                let strips = data.chunks(strip_rows * (row_bytes + 1));
                for part in strips.take(height.div_ceil(strip_rows) - 1) {
                    let mut c = fdeflate::Compressor::new(Vec::new()).expect("vec");
                    c.write_data(part).expect("vec");
                    let s = c.finish().expect("vec");
                    paddings[s[s.len() - 5].leading_zeros() as usize] += 1;
                }
            }
        }
        assert!(
            paddings.iter().all(|&k| k > 0),
            "every padding 0–7 exercised: {paddings:?}"
        );
    }

    #[test]
    fn strips_written_from_the_only_pool_thread_finish() {
        // A writer may run on a pool thread that the rest of the pool waits for (a sequence
        // maps frames on the pool; strips queued on the pool hung `hdrtm sequence` in the CLI's
        // tests): on a one-thread pool, strips that needed a pool thread could never run.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .expect("pool");
        let (width, height) = (40usize, 60usize);
        let raw = picture(width, height, 3, 5);
        let stream = pool.install(|| join(&raw, width * 3, 3, 4));
        let mut data = vec![0u8; height * (width * 3 + 1)];
        let n = libdeflater::Decompressor::new()
            .zlib_decompress(&stream, &mut data)
            .expect("a valid stream");
        assert_eq!(n, data.len());
        assert_eq!(unfilter(&data, width * 3, 3), raw);
    }

    #[test]
    fn a_png_of_strips_decodes_with_the_png_crate() {
        let (width, height) = (123usize, 77usize);
        let raw = picture(width, height, 3, 7);
        let stream = join(&raw, width * 3, 3, 10);
        let mut file = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut file, width as u32, height as u32);
            enc.set_color(png::ColorType::Rgb);
            let mut w = enc.write_header().expect("header");
            w.write_chunk(png::chunk::IDAT, &stream).expect("IDAT");
            w.finish().expect("IEND");
        }
        let mut r = png::Decoder::new(std::io::Cursor::new(file))
            .read_info()
            .expect("info");
        let mut buf = vec![0; r.output_buffer_size().expect("size")];
        r.next_frame(&mut buf).expect("frame");
        assert_eq!(buf, raw);
    }
}
