//! OpenEXR's PIZ decompression, written for speed.
//!
//! Why by hand: the `exr` crate holds the only Rust PIZ decoder, and it builds its tables per
//! chunk over every possible symbol (a 65 537-entry code table made canonical in full, a
//! 2¹⁴-entry decoding table of enum values with a small vector for long codes) and allocates
//! its buffers per chunk; on small chunks (64 × 64 tiles) the tables cost more than the
//! decoding. Here the tables cover only the symbols a chunk declares (`min..=max`), long codes
//! are decoded canonically (no per-prefix lists), bits come from a 64-bit buffer refilled eight
//! bytes at a time, four codes of the lookup table are decoded per refill (one bit of an entry
//! tells whether the fast loop may take it, and neither the table nor the output is
//! bound-checked per code), the table has 2¹² entries (16 KiB, in the first-level cache)
//! instead of OpenEXR's 2¹⁴, a long stream is decoded in two interleaved lanes from its start
//! and its middle that meet where the code resynchronises (`decode_split`), and all buffers are
//! kept per thread. The output is the same bytes as the crate's
//! `decompress_image_section_from_le` (tested on the corpus and on random images the crate
//! writes, `crates/io/tests/piz.rs`), but little-endian.
//!
//! The format (OpenEXR's `ImfPizCompressor.cpp` and `ImfHuf.cpp`), in chunk order:
//! 1. a bitmap of the 16-bit values used (first and last non-zero byte, then those bytes),
//!    from which a table maps dense indices back to values;
//! 2. the dense indices, Huffman coded: a header (first and last symbol, table size, bit
//!    count), the code lengths packed 6 bits each with runs of zeros, canonical codes, and a
//!    run-length symbol (the last one) followed by 8 bits of repeat count;
//! 3. a 2D Haar wavelet per channel (32-bit samples as two interleaved 16-bit planes), in a
//!    14-bit variant when every index is below 2¹⁴ and a modular 16-bit one otherwise.
//!
//! Channel data is planar in the chunk (channel after channel, each line after line); the
//! output is per line, channel after channel, as the crate returns it. Subsampled channels
//! are not handled (the fast path never has them).

use super::fast::Need;
use exr::error::{Error, Result};
use exr::meta::attribute::IntegerBounds;
use exr::meta::header::Header;
use std::cell::RefCell;

fn invalid(message: &'static str) -> Error {
    Error::Invalid(message.into())
}

/// Decompresses the PIZ chunk `compressed` (the block `bounds` of `header`, whose channels
/// must not be subsampled) into its uncompressed little-endian bytes: per line, channel
/// after channel. `compressed` must not be a raw chunk (one as long as the uncompressed
/// data), which OpenEXR stores when compressing does not pay.
pub fn decompress(header: &Header, compressed: &[u8], bounds: IntegerBounds) -> Result<Vec<u8>> {
    decompress_lines(header, compressed, bounds, &|_| true)
}

/// [`decompress`] with the Huffman stage through the paired table that DWA uses
/// (`Huffman::decode_paired`), so that the tests of PIZ test that table too.
#[doc(hidden)]
pub fn decompress_paired(
    header: &Header,
    compressed: &[u8],
    bounds: IntegerBounds,
) -> Result<Vec<u8>> {
    let mut s = Scratch::default();
    decode(header, compressed, bounds, &mut s, true, &|_| true)?;
    Ok(s.out)
}

/// Decodes the Huffman section `input` (as it follows a PIZ chunk's bitmap) into `len`
/// symbols, with the second lane from bit `split` of the coded bits (none: one lane) and the
/// paired table if `paired`; returns the symbols and whether the lanes met. For the tests of
/// the two-lane decoding.
#[doc(hidden)]
pub fn huffman_lanes(
    input: &[u8],
    len: usize,
    split: Option<u64>,
    paired: bool,
) -> Result<(Vec<u16>, bool)> {
    let mut out = vec![0; len];
    let met = Huffman::default().decode_with(input, &mut out, paired, &|_| split)?;
    Ok((out, met))
}

/// [`decompress`] with only the lines `j` of the block for which `wanted(j)` decoded: the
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
        static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
    }
    SCRATCH.with_borrow_mut(|s| {
        decode(header, compressed, bounds, s, false, wanted)?;
        f(&s.out)
    })
}

/// Buffers reused from chunk to chunk.
#[derive(Default)]
struct Scratch {
    /// Dense indices, channel after channel (the wavelet works in place on them).
    data: Vec<u16>,
    /// Dense index → 16-bit value; 2¹⁶ entries, zero past the values used.
    lut: Vec<u16>,
    /// How many entries of `lut` may be non-zero (zeroed again when fewer are used).
    lut_used: usize,
    huffman: Huffman,
    /// The result: per line, channel after channel, little-endian.
    out: Vec<u8>,
}

/// One channel's 16-bit planes in `Scratch::data`.
struct Plane {
    start: usize,
    /// 16-bit values a sample (1 for half, 2 for float and uint).
    per_sample: usize,
}

const BITMAP_BYTES: usize = 1 << 13;

fn decode(
    header: &Header,
    compressed: &[u8],
    bounds: IntegerBounds,
    s: &mut Scratch,
    paired: bool,
    wanted: &(dyn Fn(usize) -> bool + Sync),
) -> Result<()> {
    let (width, height) = (bounds.size.x(), bounds.size.y());
    let mut planes = Vec::with_capacity(header.channels.list.len());
    let mut total = 0usize;
    for c in &header.channels.list {
        if c.sampling.x() != 1 || c.sampling.y() != 1 {
            return Err(Error::NotSupported(
                "subsampled channels in the PIZ fast path".into(),
            ));
        }
        let per_sample = c.sample_type.bytes_per_sample() / 2;
        planes.push(Plane {
            start: total,
            per_sample,
        });
        total = width
            .checked_mul(height)
            .and_then(|a| a.checked_mul(per_sample))
            .and_then(|n| total.checked_add(n))
            .ok_or_else(|| invalid("piz block size"))?;
    }
    if compressed.is_empty() {
        return Err(invalid("empty piz chunk"));
    }

    // 1. The bitmap of used values and the table back to them.
    let mut input = compressed;
    let min = usize::from(read_u16(&mut input)?);
    let max = usize::from(read_u16(&mut input)?);
    if min >= BITMAP_BYTES || max >= BITMAP_BYTES {
        return Err(invalid("piz bitmap range"));
    }
    let bitmap = if min <= max {
        take(&mut input, max - min + 1)?
    } else {
        &[][..]
    };
    let max_value = build_lut(min, bitmap, s);
    let _length = take(&mut input, 4)?;

    // 2. The Huffman-coded indices.
    s.data.clear();
    s.data.resize(total, 0);
    let decoded = if paired {
        s.huffman.decode_paired(input, &mut s.data)
    } else {
        s.huffman.decode(input, &mut s.data)
    };
    decoded.map_err(|e| in_section(e, "piz"))?;

    // 3. The wavelet, per channel and 16-bit plane (of the wanted lines).
    let need = Need::new(height, wanted);
    for p in &planes {
        let n = width * height * p.per_sample;
        let channel = &mut s.data[p.start..p.start + n];
        for offset in 0..p.per_sample {
            wavelet_decode(
                &mut channel[offset..],
                (width, height),
                (p.per_sample, width * p.per_sample),
                max_value,
                &need,
            );
        }
    }

    // 4. Back to values, and to lines of channels (the wanted ones).
    s.out.resize(total * 2, 0);
    let lut = &s.lut[..1 << 16];
    let mut at = 0;
    for y in 0..height {
        if !need.any(y..y + 1) {
            at += 2 * total / height;
            continue;
        }
        for p in &planes {
            let line = width * p.per_sample;
            let start = p.start + y * line;
            let dst = &mut s.out[at..at + 2 * line];
            for (d, &v) in dst.chunks_exact_mut(2).zip(&s.data[start..start + line]) {
                d.copy_from_slice(&lut[usize::from(v)].to_le_bytes());
            }
            at += 2 * line;
        }
    }
    Ok(())
}

/// Fills `s.lut` from the bitmap bytes `min..` (bit `i` of byte `b` marks value `8b + i`;
/// value 0 is always present) and returns the largest dense index.
fn build_lut(min: usize, bitmap: &[u8], s: &mut Scratch) -> u16 {
    s.lut.resize(1 << 16, 0);
    let mut n = 1; // lut[0] = 0
    s.lut[0] = 0;
    // Eight bytes at a time, as one little-endian word (bit `j` of word `k` marks value
    // `8 · min + 64k + j`), which skips the zero bytes eight at a time: the matrix photograph
    // as 64 × 64 PIZ tiles builds 1881 of these tables, and this function's samples went
    // from 185 to 100 over five runs (`perf`, 5000 Hz), about 2 % of the run's.
    let words = bitmap.chunks_exact(8);
    // The last bytes as one word, zero-padded.
    let mut last = [0u8; 8];
    last[..words.remainder().len()].copy_from_slice(words.remainder());
    for (k, word) in words.chain([&last[..]]).enumerate() {
        let mut bits = u64::from_le_bytes(word.try_into().expect("eight bytes"));
        while bits != 0 {
            let value = 8 * min + 64 * k + bits.trailing_zeros() as usize;
            bits &= bits - 1;
            if value != 0 {
                s.lut[n] = value as u16;
                n += 1;
            }
        }
    }
    // Indices past the values used map to 0, as in the crate (corrupt data only).
    if s.lut_used > n {
        s.lut[n..s.lut_used].fill(0);
    }
    s.lut_used = n;
    (n - 1) as u16
}

fn take<'a>(input: &mut &'a [u8], n: usize) -> Result<&'a [u8]> {
    super::take(input, n, "piz chunk truncated")
}

fn read_u16(input: &mut &[u8]) -> Result<u16> {
    let b = take(input, 2)?;
    Ok(u16::from_le_bytes([b[0], b[1]]))
}

fn read_u32(input: &mut &[u8]) -> Result<u32> {
    let b = take(input, 4)?;
    Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// `e`, a Huffman decoder's error, with the name of the data it was decoding in front.
pub(super) fn in_section(e: Error, what: &str) -> Error {
    match e {
        Error::Invalid(m) => Error::Invalid(format!("{what} {m}").into()),
        e => e,
    }
}

/// Symbols of the Huffman code: the 2¹⁶ values and the run-length symbol.
const SYMBOLS: usize = (1 << 16) + 1;
/// Bits of the direct lookup table; longer codes are decoded canonically. OpenEXR's
/// `HUF_DECBITS` is 14, but a table of 2¹⁴ four-byte entries (64 KiB) spills out of the
/// first-level cache, and each code's lookup waits for the one before: at 12 bits the matrix
/// photograph's PIZ pass took 18 % less CPU (11 bits: no better than 12).
const TABLE_BITS: u32 = 12;
/// The longest code decoded; longer ones are rejected as corrupt. OpenEXR's format allows 58
/// bits, but a Huffman code that long needs some 10¹¹ values in one chunk (its weights grow
/// like Fibonacci numbers), and the 64-bit buffer holds 56 bits after a refill.
const MAX_CODE: usize = 56;
/// A table entry: `symbol << 8 | length`, `length << 8 | LONG` for a prefix of longer codes
/// (the shortest of them), `LONG` alone for none (no code of any length has that prefix, so
/// the search for a long code fails), and `symbol << 8 | SLOW | length` for the run symbol.
/// So one bit, [`SLOW`], tells the fast loop every code it leaves to the general step.
const LONG: u32 = 0x80;
/// The bit of an entry that the fast loop stops at: a long code, none, or the run symbol.
const SLOW: u32 = 0x80;

/// An entry of a decoding table: one code (`u32`, as above), or up to two (`u64`, the
/// paired table: the low byte as above for all the bits the entry consumes, then the first
/// code's length, how many symbols it decodes, and the symbols from bit 24 and bit 44).
trait Entry: Copy {
    /// Whether an entry may decode two symbols.
    const PAIRS: bool;
    /// The low byte: the bits consumed (`0x7f`), or `LONG`.
    fn low(self) -> u32;
    /// The first symbol and its code's length.
    fn first(self) -> (u32, u64);
    /// The second symbol (meaningless for one) and how many there are.
    fn second(self) -> (u16, usize);
}

impl Entry for u32 {
    const PAIRS: bool = false;
    fn low(self) -> u32 {
        self & 0xff
    }
    fn first(self) -> (u32, u64) {
        (self >> 8, u64::from(self & 0x7f))
    }
    fn second(self) -> (u16, usize) {
        (0, 1)
    }
}

impl Entry for u64 {
    const PAIRS: bool = true;
    fn low(self) -> u32 {
        self as u32 & 0xff
    }
    fn first(self) -> (u32, u64) {
        ((self >> 24) as u32 & 0xf_ffff, (self >> 8) & 0xff)
    }
    fn second(self) -> (u16, usize) {
        ((self >> 44) as u16, (self >> 16) as usize & 0xff)
    }
}

/// The Huffman decoder's tables, kept between chunks.
#[derive(Default)]
pub(super) struct Huffman {
    /// The symbols with a code and their code lengths, in ascending order (a chunk's range
    /// `min..=max` is mostly zeros: wavelet differences wrap around 2¹⁶, so it spans nearly
    /// every symbol, and a pass over it cost more than decoding a small tile).
    codes: Vec<(u32, u8)>,
    /// How many codes have each length (0..=58).
    count: Vec<u64>,
    /// Direct lookup on the next `bits` bits.
    table: Vec<u32>,
    /// The same with two codes an entry where they fit, for [`Huffman::decode_paired`].
    paired: Vec<u64>,
    /// Symbols of codes longer than the table, by length then symbol (canonical order).
    long: Vec<u32>,
    /// The second lane's symbols ([`decode_split`]).
    second: Vec<u16>,
}

/// Canonical code ranges per length: codes `first[l] .. first[l] + count[l]` are the
/// symbols of length `l` in ascending order, from `long[offset[l]..]` for long ones.
struct Canonical {
    first: [u64; MAX_CODE + 1],
    count: [u64; MAX_CODE + 1],
    offset: [usize; MAX_CODE + 1],
}

impl Huffman {
    /// Decodes the Huffman section `input` into exactly `out.len()` symbols.
    pub(super) fn decode(&mut self, input: &[u8], out: &mut [u16]) -> Result<()> {
        self.decode_with(input, out, false, &halves).map(|_| ())
    }

    /// [`Huffman::decode`] through a table whose entries decode two codes where they fit in
    /// its bits. It pays for DWA's AC values (the matrix photograph as DWAA, file to PNG on
    /// one thread, median of 11, interleaved: 348 → 326 ms of CPU) but not for PIZ's wavelet
    /// coefficients, whose codes rarely fit two to a lookup: with it, the doubled table
    /// (32 KiB, the whole first-level cache) made the half PIZ photograph 299 → 316 ms.
    pub(super) fn decode_paired(&mut self, input: &[u8], out: &mut [u16]) -> Result<()> {
        self.decode_with(input, out, true, &halves).map(|_| ())
    }

    /// [`Huffman::decode`] or [`Huffman::decode_paired`], with the second lane from the bit
    /// `split` gives for the stream's bit count (none: one lane); returns whether the lanes
    /// met ([`decode_split`]).
    fn decode_with(
        &mut self,
        mut input: &[u8],
        out: &mut [u16],
        paired: bool,
        split: &dyn Fn(u64) -> Option<u64>,
    ) -> Result<bool> {
        let min = read_u32(&mut input)? as usize;
        let max = read_u32(&mut input)? as usize;
        let _table_size = read_u32(&mut input)?;
        let bit_count = u64::from(read_u32(&mut input)?);
        let _reserved = read_u32(&mut input)?;
        if min >= SYMBOLS || max >= SYMBOLS || min > max {
            return Err(invalid("huffman table range"));
        }
        if bit_count.div_ceil(8) > input.len() as u64 {
            return Err(invalid("huffman data truncated"));
        }
        let consumed = self.read_lengths(input, min, max)?;
        input = &input[consumed..];
        if bit_count > 8 * input.len() as u64 {
            return Err(invalid("huffman bit count beyond the data"));
        }
        let run = max as u32;
        let canonical = self.build(run)?;
        let data = &input[..bit_count.div_ceil(8) as usize];
        let (split, mut second) = (split(bit_count), std::mem::take(&mut self.second));
        let decoded = if paired {
            self.pair(run);
            let code = Code::new(self, &self.paired, &canonical, run);
            decode_split(&code, data, bit_count, out, split, &mut second)
        } else {
            let code = Code::new(self, &self.table, &canonical, run);
            decode_split(&code, data, bit_count, out, split, &mut second)
        };
        self.second = second;
        decoded
    }

    /// Builds `paired` from `table`: where the bits after a short code hold a second whole
    /// one (neither being the run symbol `run`, whose count follows it), one entry decodes
    /// both.
    fn pair(&mut self, run: u32) {
        let mask = (1usize << TABLE_BITS) - 1;
        let table = &self.table;
        self.paired.clear();
        self.paired.extend(table.iter().enumerate().map(|(i, &e)| {
            let (s1, l1) = e.first();
            let one = u64::from(e & 0xff) | l1 << 8 | 1 << 16 | u64::from(s1) << 24;
            if l1 == 0 || s1 == run || l1 >= u64::from(TABLE_BITS) {
                return one;
            }
            let (s2, l2) = table[(i << l1) & mask].first();
            if l2 == 0 || l1 + l2 > u64::from(TABLE_BITS) || s2 == run {
                return one;
            }
            (l1 + l2) | l1 << 8 | 2 << 16 | u64::from(s1) << 24 | u64::from(s2) << 44
        }));
    }

    /// Reads the packed code lengths of symbols `min..=max` from the start of `input`
    /// (6 bits each, 59..=62 for runs of 2..=5 zeros, 63 then 8 bits for 6..=261 zeros)
    /// and returns the bytes read.
    fn read_lengths(&mut self, input: &[u8], min: usize, max: usize) -> Result<usize> {
        let n = max - min + 1;
        self.codes.clear();
        self.count.clear();
        self.count.resize(59, 0);
        let (mut bits, mut count, mut pos) = (0u64, 0u32, 0usize);
        let mut read = |width: u32| -> Result<u64> {
            while count < width {
                let &b = input
                    .get(pos)
                    .ok_or_else(|| invalid("huffman table truncated"))?;
                bits = (bits << 8) | u64::from(b);
                count += 8;
                pos += 1;
            }
            count -= width;
            Ok((bits >> count) & ((1 << width) - 1))
        };
        let mut i = 0;
        while i < n {
            let length = read(6)?;
            let zeros = match length {
                63 => read(8)? as usize + 6,
                59..=62 => length as usize - 59 + 2,
                0 => 1,
                _ => {
                    self.codes.push(((min + i) as u32, length as u8));
                    self.count[length as usize] += 1;
                    i += 1;
                    continue;
                }
            };
            if i + zeros > n {
                return Err(invalid("huffman table too long"));
            }
            i += zeros;
        }
        Ok(pos)
    }

    /// Assigns canonical codes (OpenEXR's: the longest codes are the smallest numbers) and
    /// builds the lookup table.
    fn build(&mut self, run: u32) -> Result<Canonical> {
        let mut count = [0u64; 59];
        count.copy_from_slice(&self.count);
        if count[MAX_CODE + 1..].iter().any(|&c| c != 0) {
            return Err(invalid("huffman code too long"));
        }
        let mut first = [0u64; MAX_CODE + 1];
        let mut code = 0u64;
        for (f, &n) in first.iter_mut().zip(&count).skip(1).rev() {
            *f = code;
            code = (code + n) >> 1;
        }
        let mut canonical = Canonical {
            first,
            count: [0; MAX_CODE + 1],
            offset: [0; MAX_CODE + 1],
        };
        canonical.count.copy_from_slice(&count[..=MAX_CODE]);
        let bits = TABLE_BITS;
        let mut long_total = 0;
        let long_lengths = bits as usize + 1..=MAX_CODE;
        for (offset, &n) in canonical.offset[long_lengths.clone()]
            .iter_mut()
            .zip(&count[long_lengths])
        {
            *offset = long_total;
            long_total += n as usize;
        }
        // Every code of a length must fit in it (a corrupt table can oversubscribe).
        for (l, (&f, &n)) in first.iter().zip(&count).enumerate().skip(1) {
            if f + n > 1 << l {
                return Err(invalid("huffman table entry"));
            }
        }

        self.table.clear();
        self.table.resize(1 << bits, LONG);
        self.long.clear();
        self.long.resize(long_total, 0);
        let mut next = first;
        let mut placed = canonical.offset;
        for &(symbol, l) in &self.codes {
            let l = usize::from(l);
            let code = next[l];
            next[l] += 1;
            if l <= bits as usize {
                let shift = bits as usize - l;
                let start = (code as usize) << shift;
                let slow = if symbol == run { SLOW } else { 0 };
                self.table[start..start + (1 << shift)].fill((symbol << 8) | slow | l as u32);
            } else {
                self.long[placed[l]] = symbol;
                placed[l] += 1;
                // The prefix's entry: `LONG` and the shortest length of its codes, where
                // the canonical search starts.
                let slot = &mut self.table[(code >> (l - bits as usize)) as usize];
                if *slot == LONG || *slot >> 8 > l as u32 {
                    *slot = LONG | (l as u32) << 8;
                }
            }
        }
        Ok(canonical)
    }

    /// The symbol and length of the code longer than the table at the reader's position,
    /// none of whose codes is shorter than `shortest`.
    fn long_code(
        &self,
        reader: &BitReader<'_>,
        canonical: &Canonical,
        left: u64,
        shortest: usize,
    ) -> Result<(u32, u64)> {
        let most = (reader.count as usize).min(MAX_CODE);
        for l in shortest.max(TABLE_BITS as usize + 1)..=most {
            let v = reader.peek(l as u32);
            let k = v.wrapping_sub(canonical.first[l]);
            if k < canonical.count[l] {
                if l as u64 > left {
                    break;
                }
                return Ok((self.long[canonical.offset[l] + k as usize], l as u64));
            }
        }
        Err(invalid("huffman code"))
    }
}

/// Streams of at least this many bits are decoded in two lanes. Each code's lookup waits for
/// the one before (its length places the next), so one lane leaves the core mostly idle; two
/// independent lanes overlap. Below this, the second lane's start costs more than it saves.
const TWO_LANES_BITS: u64 = 1 << 15;

/// How many of its first steps the second lane records, for the first lane to meet it.
const MARKS: usize = 256;

/// Where [`Huffman::decode`] starts the second lane: in the middle of a stream long enough.
fn halves(bit_count: u64) -> Option<u64> {
    (bit_count >= TWO_LANES_BITS).then_some(bit_count / 2)
}

/// What the lanes of one stream share.
struct Code<'t, E> {
    huffman: &'t Huffman,
    /// The lookup table, as an array: an index of [`TABLE_BITS`] bits needs no bound check.
    table: &'t [E; 1 << TABLE_BITS],
    canonical: &'t Canonical,
    /// The run-length symbol (its 8-bit count repeats the previous symbol).
    run: u32,
}

impl<'t, E> Code<'t, E> {
    fn new(huffman: &'t Huffman, table: &'t [E], canonical: &'t Canonical, run: u32) -> Self {
        Code {
            huffman,
            table: table.try_into().expect("a table of TABLE_BITS"),
            canonical,
            run,
        }
    }
}

/// Decodes `bit_count` bits of `data` into exactly `out.len()` symbols, in two lanes where
/// `split` is a bit inside the stream: the first from bit 0, the second from bit `split`
/// into `second` at once, as if a code began there. Returns whether the lanes met (below).
///
/// Why this gives the serial decoding's result: a Huffman code resynchronises. The second
/// lane most likely began inside a code, so its first symbols are wrong, but after a few it
/// steps on the code boundaries the first lane steps on. It records where its first [`MARKS`]
/// steps began and how many symbols it had written by then; when the first lane, stepping
/// past `split` one code at a time, stands at a recorded bit, both decoders are in the same
/// state there (the bit, the bits left, and the bits after), so every symbol the second lane
/// wrote from that step on is the serial decoding's. The one exception is a run: it repeats
/// the symbol before it, which the second lane may have got wrong, so a mark where the second
/// lane read the run symbol is not used. The second lane's symbols from the mark are copied
/// after the first lane's.
///
/// Where that does not happen (no recorded bit is met, or the second lane failed, or the
/// counts disagree, as in corrupt data), the first lane goes on alone to the end: the result,
/// or the error, is always the serial decoding's.
fn decode_split<E: Entry>(
    code: &Code<'_, E>,
    data: &[u8],
    bit_count: u64,
    out: &mut [u16],
    split: Option<u64>,
    second: &mut Vec<u16>,
) -> Result<bool> {
    let mut a = Lane::at(data, 0, bit_count, out, 0);
    if let Some(split) = split.filter(|&s| s > 0 && s < bit_count) {
        // The second lane writes after a zero, which a run at its start repeats. The rest is
        // not zeroed again: only the symbols it writes are read back.
        second.resize(a.out.len() + 1, 0);
        second[0] = 0;
        let mut b = Lane::at(data, split, bit_count, second, 1);
        let mut marks = [(0u64, 0usize); MARKS];
        let mut recorded = 0;
        let mut b_ok = true;
        while recorded < MARKS && b.left > 0 {
            let (at, n) = (bit_count - b.left, b.n);
            match b.step(code) {
                // `usize::MAX`: a run, where the lanes may not meet.
                Ok(is_run) => marks[recorded] = (at, if is_run { usize::MAX } else { n }),
                Err(_) => {
                    b_ok = false;
                    break;
                }
            }
            recorded += 1;
        }
        // Both lanes together, the first up to a little before `split` (an advance reads at
        // most three codes of the table, then a code of up to 56 bits and a run's 8-bit
        // count: 100 bits).
        let before_split = |lane: &Lane<'_, '_>| bit_count - lane.left + 128 <= split;
        while b_ok && b.left > 0 && before_split(&a) {
            a.advance(code)?;
            b_ok = b.advance(code).is_ok();
        }
        while before_split(&a) {
            a.advance(code)?;
        }
        while b_ok && b.left > 0 {
            b_ok = b.advance(code).is_ok();
        }
        if b_ok {
            // The first lane steps one code at a time until it stands on a mark.
            let mut i = 0;
            loop {
                let at = bit_count - a.left;
                while i < recorded && marks[i].0 < at {
                    i += 1;
                }
                if i == recorded || a.left == 0 {
                    break;
                }
                let (mark, n) = marks[i];
                if mark == at && n != usize::MAX {
                    let tail = &b.out[n..b.n];
                    if a.n + tail.len() == a.out.len() {
                        a.out[a.n..].copy_from_slice(tail);
                        return Ok(true);
                    }
                    break;
                }
                a.step(code)?;
            }
        }
    }
    while a.left > 0 {
        a.advance(code)?;
    }
    if a.n != a.out.len() {
        return Err(invalid("huffman data too short"));
    }
    Ok(false)
}

/// One decoder's place in a Huffman stream: the bits, how many of the stream's are left, and
/// the symbols written to `out`.
struct Lane<'a, 'o> {
    reader: BitReader<'a>,
    /// The stream's bits not yet decoded.
    left: u64,
    /// The symbols written.
    n: usize,
    out: &'o mut [u16],
}

impl<'a, 'o> Lane<'a, 'o> {
    /// A lane from bit `bit` of the `bit_count` bits of `data` (`bit < bit_count <= 8 ×
    /// data.len()`), writing from `out[n]`.
    fn at(data: &'a [u8], bit: u64, bit_count: u64, out: &'o mut [u16], n: usize) -> Self {
        Lane {
            reader: BitReader::at(data, bit),
            left: bit_count - bit,
            n,
            out,
        }
    }

    /// Decodes on (`left > 0`): up to `BURST` codes of the table, and where those stop short,
    /// one code of any kind.
    #[inline(always)]
    fn advance<E: Entry>(&mut self, code: &Code<'_, E>) -> Result<()> {
        let bits = TABLE_BITS;
        // Codes of the table fit `BURST` at a time in one refill of 56 bits or more.
        const BURST: usize = (56 / TABLE_BITS) as usize;
        const SLOTS: usize = 2 * BURST;
        let burst_bits = BURST as u64 * u64::from(bits);
        let reader = &mut self.reader;
        reader.refill_if_below(56);
        // The common case, far from every end: `BURST` codes of the table in a row that are
        // neither the run symbol nor long, with no refill and no bound checked per code (the
        // refill holds them all, `left` and `out` have room for them). The first code that
        // is not one falls through to the general step, unread.
        if u64::from(reader.count) >= burst_bits
            && self.left >= burst_bits
            && self.n + SLOTS <= self.out.len()
        {
            let mut left = self.left;
            // The burst's slots as an array (two a code with the paired table), so that no
            // store checks its bound.
            let out: &mut [u16; SLOTS] = (&mut self.out[self.n..self.n + SLOTS])
                .try_into()
                .expect("SLOTS");
            let (mut k, mut j) = (0, 0);
            while k < BURST {
                let entry = code.table[reader.peek(bits) as usize];
                if entry.low() & SLOW != 0 {
                    break;
                }
                let length = entry.low();
                reader.consume(length);
                left -= u64::from(length);
                let (symbol, _) = entry.first();
                if E::PAIRS {
                    // Both slots are written; a single code's second is overwritten next.
                    // (`j + 1 <= 2k + 1 < SLOTS`: the `% SLOTS` only tells the compiler so.)
                    let (second, count) = entry.second();
                    out[j % SLOTS] = symbol as u16;
                    out[(j + 1) % SLOTS] = second;
                    j += count;
                } else {
                    out[k] = symbol as u16;
                    j += 1;
                }
                k += 1;
            }
            self.n += j;
            self.left = left;
            if k == BURST {
                return Ok(());
            }
        }
        self.step(code).map(|_| ())
    }

    /// Decodes one code of any kind (`left > 0`): a code of the table, a longer one, or the
    /// run symbol and its count; returns whether it was the run symbol.
    #[inline(always)]
    fn step<E: Entry>(&mut self, code: &Code<'_, E>) -> Result<bool> {
        let reader = &mut self.reader;
        // At least one code's worth, unless the data ends first.
        reader.refill_if_below(32);
        let entry = code.table[reader.peek(TABLE_BITS) as usize];
        let (symbol, length) = if entry.low() & 0x7f != 0 {
            entry.first()
        } else if entry.low() == LONG {
            reader.refill_if_below(MAX_CODE as u32);
            let shortest = entry.first().0 as usize;
            code.huffman
                .long_code(reader, code.canonical, self.left, shortest)?
        } else {
            // No table holds such an entry (a prefix without a code is `LONG`); were one to,
            // it is corrupt data's error, not a code of no length.
            return Err(invalid("huffman code"));
        };
        if length > self.left {
            return Err(invalid("huffman code beyond the bit count"));
        }
        reader.consume(length as u32);
        self.left -= length;
        let n = self.n;
        if symbol == code.run {
            if self.left < 8 {
                return Err(invalid("huffman run beyond the bit count"));
            }
            reader.refill_if_below(8);
            let repeat = reader.peek(8) as usize;
            reader.consume(8);
            self.left -= 8;
            if n == 0 {
                return Err(invalid("huffman run at the start"));
            }
            let end = n + repeat;
            if end > self.out.len() {
                return Err(invalid("huffman data too long"));
            }
            let previous = self.out[n - 1];
            self.out[n..end].fill(previous);
            self.n = end;
            Ok(true)
        } else {
            if n >= self.out.len() {
                return Err(invalid("huffman data too long"));
            }
            // `symbol < run <= 65536` here.
            self.out[n] = symbol as u16;
            self.n = n + 1;
            Ok(false)
        }
    }
}

/// Most-significant-bit-first reader: the next bit is bit 63 of `buf`, `count` bits of it are
/// valid, and the bits below them are either the stream's next bits or zeros.
struct BitReader<'a> {
    data: &'a [u8],
    pos: usize,
    buf: u64,
    count: u32,
}

impl<'a> BitReader<'a> {
    /// A reader from bit `bit` of `data` (`bit < 8 × data.len()`).
    fn at(data: &'a [u8], bit: u64) -> Self {
        let mut reader = BitReader {
            data,
            pos: (bit / 8) as usize,
            buf: 0,
            count: 0,
        };
        reader.refill_if_below(56);
        reader.consume((bit % 8) as u32);
        reader
    }

    /// Tops the buffer up to at least 56 bits (or the end of the data) when it holds fewer
    /// than `below`.
    #[inline(always)]
    fn refill_if_below(&mut self, below: u32) {
        if self.count >= below {
            return;
        }
        if let Some(word) = self.data.get(self.pos..self.pos + 8) {
            let word = u64::from_be_bytes(word.try_into().expect("8 bytes"));
            // The bits below the new count are the stream's own next bits: OR-ing them again
            // at the next refill changes nothing.
            self.buf |= word >> self.count;
            let bytes = (63 - self.count) / 8;
            self.pos += bytes as usize;
            self.count += bytes * 8;
        } else {
            while self.count <= 56 && self.pos < self.data.len() {
                self.buf |= u64::from(self.data[self.pos]) << (56 - self.count);
                self.pos += 1;
                self.count += 8;
            }
        }
    }

    /// The next `n` bits (1..=56; past the end of the data, zeros).
    #[inline(always)]
    fn peek(&self, n: u32) -> u64 {
        self.buf >> (64 - n)
    }

    /// Drops `n <= count` bits.
    #[inline(always)]
    fn consume(&mut self, n: u32) {
        self.buf <<= n;
        self.count -= n;
    }
}

/// Undoes the 2D Haar wavelet in place on the `count = (x, y)` samples of `buffer` at
/// strides `step = (x, y)`; `max_value` (the largest index) chooses the 14-bit variant. Only
/// the groups that the lines `need` depend on are undone.
fn wavelet_decode(
    buffer: &mut [u16],
    count: (usize, usize),
    step: (usize, usize),
    max_value: u16,
    need: &Need,
) {
    if max_value < 1 << 14 {
        wavelet::<true>(buffer, count, step, need);
    } else {
        wavelet::<false>(buffer, count, step, need);
    }
}

/// OpenEXR's `wav2Decode`: levels from the coarsest (`p` the largest power of two ≤ the
/// shorter side) down to 1; at each, every 2×2 group at distance `p` is undone along y
/// then x, with a 1D step for a last odd column and row. A group's four samples depend only
/// on the coarser groups that hold them, so a line `y` needs, at each level, only the pair
/// of lines starting at `y` rounded down to a multiple of `2p`: the others are skipped.
fn wavelet<const W14: bool>(
    buffer: &mut [u16],
    (nx, ny): (usize, usize),
    (ox, oy): (usize, usize),
    need: &Need,
) {
    let n = nx.min(ny);
    if n == 0 {
        return;
    }
    let dec = dec::<W14>;
    let mut p2 = 1usize << n.ilog2();
    let mut p = p2 >> 1;
    while p >= 1 {
        let mut by = 0;
        while by + p2 <= ny {
            if need.any(by..by + p2) {
                let (low, high) = buffer.split_at_mut((by + p) * oy);
                let rows = [&mut low[by * oy..], high];
                match (ox, p) {
                    // Contiguous samples at the finest levels (3/4 and 3/16 of the work):
                    // loops the compiler vectorises.
                    (1, 1) => finest::<W14>(rows, nx),
                    (1, 2) => pairs::<W14, 2>(rows, nx),
                    _ => pairs_strided::<W14>(rows, nx, ox, p),
                }
            }
            by += p2;
        }
        if ny & p != 0 && need.any(by..ny) {
            let row = &mut buffer[by * oy..];
            let mut px = 0;
            while px <= ox * (nx - p2) {
                let right = px + ox * p;
                let (a, r) = dec(row[px], row[right]);
                row[px] = a;
                row[right] = r;
                px += ox * p2;
            }
        }
        p2 = p;
        p >>= 1;
    }
}

/// The finest level's groups along a pair of lines of contiguous samples: every column along
/// y (a last odd column has no partner along x), then every pair along x. Each group's steps
/// keep their order; the groups are independent.
#[inline(always)]
fn finest<const W14: bool>([r0, r1]: [&mut [u16]; 2], nx: usize) {
    let dec = dec::<W14>;
    let (r0, r1) = (&mut r0[..nx], &mut r1[..nx]);
    for (a, b) in r0.iter_mut().zip(r1.iter_mut()) {
        (*a, *b) = dec(*a, *b);
    }
    for row in [r0, r1] {
        for g in row[..nx & !1].chunks_exact_mut(2) {
            (g[0], g[1]) = dec(g[0], g[1]);
        }
    }
}

/// One level's groups along a pair of lines of contiguous samples (`ox` = 1) at distance
/// `P`, and the 1D step for a last odd column.
#[inline(always)]
fn pairs<const W14: bool, const P: usize>([r0, r1]: [&mut [u16]; 2], nx: usize) {
    let dec = dec::<W14>;
    let (r0, r1) = (&mut r0[..nx], &mut r1[..nx]);
    for (g0, g1) in r0.chunks_exact_mut(2 * P).zip(r1.chunks_exact_mut(2 * P)) {
        group::<W14>([g0, g1], 0, P);
    }
    if nx & P != 0 {
        let x = nx / (2 * P) * 2 * P;
        let (a, t) = dec(r0[x], r1[x]);
        r0[x] = a;
        r1[x] = t;
    }
}

/// [`pairs`] for any sample stride `ox` and distance `p`.
fn pairs_strided<const W14: bool>([r0, r1]: [&mut [u16]; 2], nx: usize, ox: usize, p: usize) {
    let dec = dec::<W14>;
    let (q, q2) = (ox * p, 2 * ox * p);
    let mut px = 0;
    for _ in 0..nx / (2 * p) {
        group::<W14>([&mut *r0, &mut *r1], px, q);
        px += q2;
    }
    if nx & p != 0 {
        let (a, t) = dec(r0[px], r1[px]);
        r0[px] = a;
        r1[px] = t;
    }
}

/// One 2×2 group: samples `x` and `x + q` of both lines, undone along y then x.
#[inline(always)]
fn group<const W14: bool>([r0, r1]: [&mut [u16]; 2], x: usize, q: usize) {
    let dec = dec::<W14>;
    let (a, t) = dec(r0[x], r1[x]);
    let (r, tr) = dec(r0[x + q], r1[x + q]);
    (r0[x], r0[x + q]) = dec(a, r);
    (r1[x], r1[x + q]) = dec(t, tr);
}

/// [`decode14`] or [`decode16`].
#[inline(always)]
fn dec<const W14: bool>(a: u16, b: u16) -> (u16, u16) {
    if W14 {
        decode14(a, b)
    } else {
        decode16(a, b)
    }
}

/// OpenEXR's `wdec14`: from the mean `l` and difference `h` (16-bit signed) back to `a, b`.
#[inline(always)]
fn decode14(l: u16, h: u16) -> (u16, u16) {
    let h = i32::from(h as i16);
    let a = i32::from(l as i16) + (h & 1) + (h >> 1);
    (a as u16, (a - h) as u16)
}

/// OpenEXR's `wdec16`: the modular variant for indices of 14 bits or more.
#[inline(always)]
fn decode16(m: u16, d: u16) -> (u16, u16) {
    let (m, d) = (i32::from(m), i32::from(d));
    let b = (m - (d >> 1)) & 0xffff;
    let a = (d + b - 0x8000) & 0xffff;
    (a as u16, b as u16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wavelet_pairs_by_hand() {
        // 14-bit: a = l + (h & 1) + (h >> 1), b = a − h. l = 5, h = 3: a = 5 + 1 + 1 = 7,
        // b = 4 (the pair 7, 4 has mean ⌊11/2⌋ = 5 and difference 3).
        assert_eq!(decode14(5, 3), (7, 4));
        // h = −3 (0xfffd): a = 5 + 1 − 2 = 4, b = 7.
        assert_eq!(decode14(5, 0xfffd), (4, 7));
        // 16-bit: b = (m − ⌊d/2⌋) mod 2¹⁶, a = (d + b − 2¹⁵) mod 2¹⁶. m = 0x8000, d = 0x8000:
        // b = 0x4000, a = 0x4000.
        assert_eq!(decode16(0x8000, 0x8000), (0x4000, 0x4000));
        // m = 10, d = 4: b = 8, a = (4 + 8 − 32768) mod 65536 = 32780.
        assert_eq!(decode16(10, 4), (32780, 8));
    }

    #[test]
    fn lengths_runs_and_canonical_codes_by_hand() {
        // Symbols 0..=3 with lengths 1, 0 (a run of 2 zeros would need 2), 2, 2:
        // packed 6-bit fields 000001 000000 000010 000010 = 0x04 0x00 0x82 (24 bits).
        let mut h = Huffman::default();
        let used = h.read_lengths(&[0x04, 0x00, 0x82], 0, 3).unwrap();
        assert_eq!(
            (used, h.codes.as_slice()),
            (3, &[(0, 1), (2, 2), (3, 2)][..])
        );
        // OpenEXR's canonical order: length 2 codes first from 0 (00, 01), then length 1
        // from (0 + 2) >> 1 = 1 ("1").
        let c = h.build(1 << 16).unwrap();
        assert_eq!((c.first[2], c.first[1]), (0, 1));
        // Symbol 0 is "1": the table's upper half; symbol 2 is "00", its first quarter, and
        // symbol 3 "01", its second (each end of each range checked).
        let top = TABLE_BITS - 1;
        assert_eq!(h.table[1 << top], 1);
        assert_eq!(h.table[(1 << TABLE_BITS) - 1], 1);
        assert_eq!(h.table[0], (2 << 8) | 2);
        assert_eq!(h.table[(1 << (top - 1)) - 1], (2 << 8) | 2);
        assert_eq!(h.table[1 << (top - 1)], (3 << 8) | 2);
        assert_eq!(h.table[(1 << top) - 1], (3 << 8) | 2);
        // With symbol 3 the run symbol, its entries carry `SLOW` and the others do not.
        h.build(3).unwrap();
        assert_eq!(h.table[1 << (top - 1)], (3 << 8) | SLOW | 2);
        assert_eq!(h.table[(1 << top) - 1], (3 << 8) | SLOW | 2);
        assert_eq!((h.table[0], h.table[1 << top]), ((2 << 8) | 2, 1));
        // An incomplete code (one code, "0"): the prefixes no code has are `LONG` with no
        // length, which the fast loop leaves to the general step and the search rejects.
        (h.codes, h.count) = (vec![(5, 1)], vec![0; 59]);
        h.count[1] = 1;
        h.build(1 << 16).unwrap();
        assert_eq!(
            (h.table[0], h.table[(1 << top) - 1]),
            ((5 << 8) | 1, (5 << 8) | 1)
        );
        assert_eq!(
            (h.table[1 << top], h.table[(1 << TABLE_BITS) - 1]),
            (LONG, LONG)
        );
        // A run of 3 zeros (field 60) then length 1 for symbols 0..=4: 111100 000001 then
        // a final length 1 … 000001: 0xf0 0x10 0x40 (18 bits, padded).
        let used = h.read_lengths(&[0xf0, 0x10, 0x40], 0, 4).unwrap();
        assert_eq!((used, h.codes.as_slice()), (3, &[(3, 1), (4, 1)][..]));
        // A run past the last symbol is an error.
        assert!(h.read_lengths(&[0xf0, 0x10], 0, 1).is_err());
    }

    #[test]
    fn a_code_longer_than_the_table_by_hand() {
        // Symbols 0..=12 with lengths 1..=13 and symbol 13 with 13: a complete code. Canonical:
        // the two 13-bit codes are 0 (symbol 12) and 1 (symbol 13), every shorter length
        // has the one code 1 (symbol 11 is 0000 0000 0001).
        let lengths = [1u64, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 13];
        let packed = lengths
            .iter()
            .fold(0u128, |acc, &l| acc << 6 | u128::from(l))
            << 4;
        let bytes = &packed.to_be_bytes()[5..];
        let mut h = Huffman::default();
        assert_eq!(h.read_lengths(bytes, 0, 13).unwrap(), 11);
        let c = h.build(1 << 16).unwrap();
        // The all-zero prefix holds only 13-bit codes: `LONG`, searched from length 13.
        assert_eq!(h.table[0], LONG | 13 << 8);
        assert_eq!(h.table[1], (11 << 8) | 12);
        assert_eq!(h.table[1 << (TABLE_BITS - 1)], 1);
        // 0000000000001 (13), 1 (0), 0000000000000 (12): 27 bits.
        let mut out = [0u16; 3];
        let code = Code::new(&h, &h.table, &c, 1 << 16);
        let data = [0x00, 0x0c, 0x00, 0x00];
        decode_split(&code, &data, 27, &mut out, None, &mut Vec::new()).unwrap();
        assert_eq!(out, [13, 0, 12]);
    }

    #[test]
    fn a_run_where_the_lanes_meet_repeats_the_first_lanes_symbol() {
        // Symbols 0..=3 with lengths 1, 2, 3, 3 (packed: 000001 000010 000011 000011), 3 the
        // run symbol. Canonical: 2 = 000, 3 = 001, 1 = 01, 0 = 1.
        let mut section = Vec::new();
        // The header: first and last symbol, table size, bit count, reserved.
        for field in [0u32, 3, 0, 18, 0] {
            section.extend(field.to_le_bytes());
        }
        section.extend([0x04, 0x20, 0xc3]);
        // 1 (01), the run (001) with count 3 (00000011), five 0s (1): 18 bits.
        section.extend([0b0100_1000, 0b0001_1111, 0b1100_0000]);
        let serial = [1, 1, 1, 1, 0, 0, 0, 0, 0];
        let decode = |split: Option<u64>| {
            let mut out = [0u16; 9];
            let met = Huffman::default()
                .decode_with(&section, &mut out, false, &|_| split)
                .unwrap();
            (out, met)
        };
        assert_eq!(decode(None), (serial, false));
        // From bit 1 the second lane reads 0 (1) where the first read 1 (01), so both stand on
        // bit 2, the run, but the second repeats its wrong 0 there: the lanes may meet only
        // after the run, at bit 13.
        assert_eq!(decode(Some(1)), (serial, true));
        // From every bit, the serial result.
        for split in 1..18 {
            assert_eq!(decode(Some(split)).0, serial, "split at bit {split}");
        }
    }

    #[test]
    fn an_oversubscribed_table_is_an_error() {
        // Three symbols of length 1.
        let mut h = Huffman::default();
        h.read_lengths(&[0x04, 0x10, 0x40], 0, 2).unwrap();
        assert_eq!(h.codes, [(0, 1), (1, 1), (2, 1)]);
        assert!(h.build(1 << 16).is_err());
    }
}
