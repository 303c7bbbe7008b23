//! OpenEXR's DWAA and DWAB decompression, written for speed.
//!
//! Why by hand: the `exr` crate's DWA decoder was two thirds of the CPU of a DWAA run of
//! `bench/matrix.py`'s photograph. It decodes the AC coefficients with the crate's PIZ
//! Huffman decoder (a quarter of the run; `piz` has a faster one), holds the DCT blocks of a
//! whole chunk (1.4 MB for a 32-line chunk of 3600 pixels, out of the caches) before
//! transforming them, converts every sample between half and float one call at a time, and
//! copies the result through per-channel vectors into lines. Here each 8 × 8 block is
//! decoded, transformed, converted (in slices, F16C where the CPU has it) and stored into the
//! chunk's lines while it is in the first-level cache, with buffers kept per thread and the
//! zlib sections inflated by libdeflate. The arithmetic is the crate's, operation for
//! operation (the same inverse DCT, colour conversion and transfer table), so the output is
//! the same bytes as the crate's `decompress_image_section_from_le` (tested on the corpus
//! and on random images the crate writes, `crates/io/tests/dwa.rs`), but little-endian.
//!
//! The format (OpenEXR's `internal_dwa_compressor.h`), in chunk order:
//! 1. eleven little-endian `u64` counters: the version, the sizes of the sections below, the
//!    number of AC and DC values, and how the AC values are compressed (0: PIZ's Huffman
//!    code, 1: zlib);
//! 2. from version 2 on, the channel rules: channel-name suffixes (case-sensitive or not)
//!    and sample types mapped to a scheme and, for R, G and B, a slot of a colour triplet;
//!    older files use a fixed legacy table;
//! 3. four sections: "unknown" channels (zlib of their raw bytes, channel after channel),
//!    the AC values, the DC values (zlib, then OpenEXR's ZIP predictor and byte interleaving)
//!    and RLE channels (zlib, then OpenEXR's RLE, byte planes per channel).
//!
//! Lossy channels are 8 × 8 blocks of a DCT of half values, in raster order; an R, G, B
//! triplet sharing a prefix is coded as Y′CbCr and its three blocks are interleaved in the AC
//! stream, while DC values are planar per component. The AC values of a block are its 63
//! zig-zag coefficients with runs of zeros (`0xff00 | n`, `0xff00` for the rest of the
//! block). Values are stored through a perceptual curve (x^(1/2.2) up to 1, logarithmic
//! above), undone by a table after the transform, except for `pLinear` channels outside a
//! triplet.
//!
//! Not handled, for the crate to take: subsampled channels. Stricter than the crate: an empty
//! chunk, and sections or counters that do not fit the chunk, are errors.

use super::piz::Huffman;
use super::take;
use exr::error::{Error, Result};
use exr::meta::attribute::{IntegerBounds, SampleType};
use exr::meta::header::Header;
use half::f16;
use half::slice::{HalfBitsSliceExt, HalfFloatSliceExt};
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

/// Decompresses the DWAA or DWAB chunk `compressed` (the block `bounds` of `header`, whose
/// channels [`handles`] must accept) into its uncompressed little-endian bytes: per line,
/// channel after channel. A chunk as long as the uncompressed data is raw (OpenEXR stores one
/// so when compressing does not pay) and is returned as it is.
pub fn decompress(header: &Header, compressed: &[u8], bounds: IntegerBounds) -> Result<Vec<u8>> {
    with_decompressed(header, compressed, bounds, |bytes| Ok(bytes.to_vec()))
}

/// [`decompress`] into a buffer kept per thread, passed to `f`.
pub(super) fn with_decompressed<T>(
    header: &Header,
    compressed: &[u8],
    bounds: IntegerBounds,
    f: impl FnOnce(&[u8]) -> Result<T>,
) -> Result<T> {
    thread_local! {
        static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::new());
    }
    SCRATCH.with_borrow_mut(|s| {
        if compressed.len() == bounds.size.area() * header.channels.bytes_per_pixel {
            return f(compressed);
        }
        decode(header, compressed, bounds, s)?;
        f(&s.out)
    })
}

/// Buffers and decoders reused from chunk to chunk.
struct Scratch {
    inflater: libdeflater::Decompressor,
    huffman: Huffman,
    inflated: Vec<u8>,
    unknown: Vec<u8>,
    ac: Vec<u16>,
    dc: Vec<u8>,
    rle: Vec<u8>,
    /// The result: per line, channel after channel, little-endian.
    out: Vec<u8>,
}

impl Scratch {
    fn new() -> Self {
        Scratch {
            inflater: libdeflater::Decompressor::new(),
            huffman: Huffman::default(),
            inflated: Vec::new(),
            unknown: Vec::new(),
            ac: Vec::new(),
            dc: Vec::new(),
            rle: Vec::new(),
            out: Vec::new(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scheme {
    Unknown,
    Lossy,
    Rle,
}

/// A channel rule: channels whose name ends in `suffix` (after the last '.') and whose
/// samples are `sample_type` are coded with `scheme`, in colour slot `csc` if any.
struct Rule {
    suffix: String,
    case_insensitive: bool,
    sample_type: SampleType,
    scheme: Scheme,
    csc: Option<usize>,
}

impl Rule {
    fn matches(&self, suffix: &str, sample_type: SampleType) -> bool {
        self.sample_type == sample_type
            && if self.case_insensitive {
                suffix.eq_ignore_ascii_case(&self.suffix)
            } else {
                suffix == self.suffix
            }
    }
}

/// The rules of files before version 2, which do not store theirs.
fn legacy_rules() -> Vec<Rule> {
    let lossy = [
        ("r", Some(0)),
        ("red", Some(0)),
        ("g", Some(1)),
        ("grn", Some(1)),
        ("green", Some(1)),
        ("b", Some(2)),
        ("blu", Some(2)),
        ("blue", Some(2)),
        ("y", None),
        ("by", None),
        ("ry", None),
    ];
    let mut rules = Vec::new();
    for (suffix, csc) in lossy {
        for sample_type in [SampleType::F16, SampleType::F32] {
            rules.push(Rule {
                suffix: suffix.into(),
                case_insensitive: true,
                sample_type,
                scheme: Scheme::Lossy,
                csc,
            });
        }
    }
    for sample_type in [SampleType::U32, SampleType::F16, SampleType::F32] {
        rules.push(Rule {
            suffix: "a".into(),
            case_insensitive: true,
            sample_type,
            scheme: Scheme::Rle,
            csc: None,
        });
    }
    rules
}

/// Reads the stored rules: their total size in bytes (`u16`, itself included), then per
/// rule a NUL-terminated suffix, a flag byte (colour slot + 1 in the high nibble, the scheme
/// in bits 2–3, case-insensitivity in bit 0) and the sample type.
fn read_rules(input: &mut &[u8]) -> Result<Vec<Rule>> {
    let size = usize::from(u16::from_le_bytes(
        take(input, 2, "truncated dwa channel rules")?
            .try_into()
            .expect("two bytes"),
    ));
    let mut data = take(
        input,
        size.checked_sub(2)
            .ok_or_else(|| invalid("dwa channel rules size"))?,
        "truncated dwa channel rules",
    )?;
    let mut rules = Vec::new();
    while !data.is_empty() {
        let corrupt = || invalid("corrupt dwa channel rule");
        let end = data.iter().position(|&b| b == 0).ok_or_else(corrupt)?;
        if end > 128 || data.len() < end + 3 {
            return Err(corrupt());
        }
        let suffix = String::from_utf8_lossy(&data[..end]).into_owned();
        let (flags, kind) = (data[end + 1], data[end + 2]);
        data = &data[end + 3..];
        rules.push(Rule {
            suffix,
            case_insensitive: flags & 1 != 0,
            sample_type: match kind {
                0 => SampleType::U32,
                1 => SampleType::F16,
                2 => SampleType::F32,
                _ => return Err(corrupt()),
            },
            scheme: match (flags >> 2) & 3 {
                0 => Scheme::Unknown,
                1 => Scheme::Lossy,
                2 => Scheme::Rle,
                _ => return Err(corrupt()),
            },
            csc: match flags >> 4 {
                0 => None,
                n @ 1..=3 => Some(usize::from(n) - 1),
                _ => return Err(corrupt()),
            },
        });
    }
    Ok(rules)
}

/// Each channel's scheme, and the colour triplets (header indices of R, G, B) in the order
/// their prefixes first appear: the order in which their blocks are stored. The last rule
/// that matches a channel wins; a triplet needs all three slots filled by lossy channels.
fn classify(header: &Header, rules: &[Rule]) -> (Vec<Scheme>, Vec<[usize; 3]>) {
    let mut schemes = Vec::with_capacity(header.channels.list.len());
    let mut prefixes: Vec<(String, [Option<usize>; 3])> = Vec::new();
    for (index, channel) in header.channels.list.iter().enumerate() {
        let name = channel.name.to_string();
        let suffix = name.rfind('.').map_or(&name[..], |dot| &name[dot + 1..]);
        let prefix = &name[..name.len() - suffix.len()];
        let at = match prefixes.iter().position(|(p, _)| p == prefix) {
            Some(at) => at,
            None => {
                prefixes.push((prefix.to_owned(), [None; 3]));
                prefixes.len() - 1
            }
        };
        let mut scheme = Scheme::Unknown;
        for rule in rules
            .iter()
            .filter(|r| r.matches(suffix, channel.sample_type))
        {
            scheme = rule.scheme;
            if let Some(slot) = rule.csc {
                prefixes[at].1[slot] = Some(index);
            }
        }
        schemes.push(scheme);
    }
    let triplets = prefixes
        .into_iter()
        .filter_map(|(_, slots)| match slots {
            [Some(r), Some(g), Some(b)]
                if [r, g, b].iter().all(|&i| schemes[i] == Scheme::Lossy) =>
            {
                Some([r, g, b])
            }
            _ => None,
        })
        .collect();
    (schemes, triplets)
}

/// Inflates the zlib stream `compressed` into exactly `size` bytes of `out`.
fn inflate(
    inflater: &mut libdeflater::Decompressor,
    compressed: &[u8],
    size: usize,
    out: &mut Vec<u8>,
) -> Result<()> {
    super::fast::inflate_exact(
        inflater,
        compressed,
        size,
        out,
        ["dwa zlib data", "dwa zlib data size"],
    )
}

/// The chunk's counters, in stored order.
struct Counters {
    version: u64,
    unknown_size: usize,
    unknown_compressed: usize,
    ac_compressed: usize,
    dc_compressed: usize,
    rle_compressed: usize,
    rle_size: usize,
    rle_raw: usize,
    ac_count: usize,
    dc_count: usize,
    ac_deflated: bool,
}

fn read_counters(input: &mut &[u8]) -> Result<Counters> {
    let mut v = [0u64; 11];
    for x in &mut v {
        let bytes = take(input, 8, "truncated dwa header")?;
        *x = u64::from_le_bytes(bytes.try_into().expect("eight bytes"));
    }
    let size = |i: usize| usize::try_from(v[i]).map_err(|_| invalid("dwa counter out of range"));
    Ok(Counters {
        version: v[0],
        unknown_size: size(1)?,
        unknown_compressed: size(2)?,
        ac_compressed: size(3)?,
        dc_compressed: size(4)?,
        rle_compressed: size(5)?,
        rle_size: size(6)?,
        rle_raw: size(7)?,
        ac_count: size(8)?,
        dc_count: size(9)?,
        ac_deflated: match v[10] {
            0 => false,
            1 => true,
            _ => return Err(invalid("dwa ac compression")),
        },
    })
}

fn decode(
    header: &Header,
    compressed: &[u8],
    bounds: IntegerBounds,
    s: &mut Scratch,
) -> Result<()> {
    if !handles(header) {
        return Err(Error::NotSupported("DWA with subsampled channels".into()));
    }
    if compressed.is_empty() {
        return Err(invalid("empty dwa chunk"));
    }
    let (w, h) = (bounds.size.x(), bounds.size.y());
    let list = &header.channels.list;
    let line = w * header.channels.bytes_per_pixel;
    let expected = line * h;
    if expected == 0 {
        s.out.clear();
        return Ok(());
    }

    let mut input = compressed;
    let c = read_counters(&mut input)?;
    let rules = if c.version < 2 {
        legacy_rules()
    } else {
        read_rules(&mut input)?
    };
    let (schemes, triplets) = classify(header, &rules);
    if list
        .iter()
        .zip(&schemes)
        .any(|(ch, &sc)| sc == Scheme::Lossy && ch.sample_type == SampleType::U32)
    {
        return Err(Error::NotSupported("DWA lossy uint channels".into()));
    }

    // Bounds from the chunk's own size, before anything is allocated.
    let blocks = w.div_ceil(8) * h.div_ceil(8);
    let lossy = schemes.iter().filter(|&&sc| sc == Scheme::Lossy).count();
    if c.unknown_size > expected
        || c.rle_raw > expected
        || c.rle_size > 2 * c.rle_raw + 8
        || c.dc_count > lossy * blocks
        || c.ac_count > 63 * lossy * blocks
    {
        return Err(invalid("dwa counters beyond the chunk"));
    }
    let unknown_section = take(&mut input, c.unknown_compressed, "truncated dwa section")?;
    let ac_section = take(&mut input, c.ac_compressed, "truncated dwa section")?;
    let dc_section = take(&mut input, c.dc_compressed, "truncated dwa section")?;
    let rle_section = take(&mut input, c.rle_compressed, "truncated dwa section")?;

    if c.unknown_size > 0 {
        inflate(
            &mut s.inflater,
            unknown_section,
            c.unknown_size,
            &mut s.unknown,
        )?;
    } else {
        s.unknown.clear();
    }
    // Not zeroed again: the decoders below write every value or fail.
    s.ac.resize(c.ac_count, 0);
    if c.ac_count > 0 {
        if c.ac_deflated {
            inflate(&mut s.inflater, ac_section, 2 * c.ac_count, &mut s.inflated)?;
            for (v, b) in s.ac.iter_mut().zip(s.inflated.chunks_exact(2)) {
                *v = u16::from_le_bytes([b[0], b[1]]);
            }
        } else {
            s.huffman
                .decode_paired(ac_section, &mut s.ac)
                .map_err(|e| super::piz::in_section(e, "dwa ac"))?;
        }
    }
    if c.dc_count > 0 {
        inflate(&mut s.inflater, dc_section, 2 * c.dc_count, &mut s.inflated)?;
        s.dc.resize(2 * c.dc_count, 0);
        super::fast::unpredict(&s.inflated, &mut s.dc);
    } else {
        s.dc.clear();
    }
    if c.rle_raw > 0 {
        inflate(&mut s.inflater, rle_section, c.rle_size, &mut s.inflated)?;
        unrle(&s.inflated, c.rle_raw, &mut s.rle)?;
    } else {
        s.rle.clear();
    }

    // Where each channel starts in a line, in bytes.
    let mut starts = Vec::with_capacity(list.len());
    let mut at = 0;
    for ch in list {
        starts.push(at);
        at += w * ch.sample_type.bytes_per_sample();
    }
    // Not zeroed again either: every channel below writes all its bytes or fails.
    s.out.resize(expected, 0);
    let out = &mut s.out[..];

    // Unknown channels: raw little-endian bytes, channel after channel.
    let mut unknown = &s.unknown[..];
    // RLE channels: byte planes, channel after channel.
    let mut rle = &s.rle[..];
    for (index, ch) in list.iter().enumerate() {
        let size = ch.sample_type.bytes_per_sample();
        let n = w * h * size;
        match schemes[index] {
            Scheme::Unknown => {
                let data = take(&mut unknown, n, "truncated dwa channel data")?;
                for (y, row) in data.chunks_exact(w * size).enumerate() {
                    out[y * line + starts[index]..][..w * size].copy_from_slice(row);
                }
            }
            Scheme::Rle => {
                let data = take(&mut rle, n, "truncated dwa channel data")?;
                let samples = w * h;
                for y in 0..h {
                    let dst = &mut out[y * line + starts[index]..][..w * size];
                    for (k, plane) in data.chunks_exact(samples).enumerate() {
                        let src = &plane[y * w..(y + 1) * w];
                        for (d, &v) in dst[k..].iter_mut().step_by(size).zip(src) {
                            *d = v;
                        }
                    }
                }
            }
            Scheme::Lossy => {}
        }
    }

    // Lossy channels: the triplets, then the other lossy channels in header order.
    let target = |i: usize| Target {
        start: starts[i],
        float: list[i].sample_type == SampleType::F32,
    };
    let mut group = Group {
        w,
        h,
        line,
        ac: &s.ac,
        ac_at: 0,
        dc: &s.dc,
        dc_at: 0,
    };
    let mut grouped = vec![false; list.len()];
    for t in &triplets {
        t.iter().for_each(|&i| grouped[i] = true);
        let to = [target(t[0]), target(t[1]), target(t[2])];
        group.decode(Some(to_linear_table()), &to, out)?;
    }
    for (i, ch) in list.iter().enumerate() {
        if schemes[i] == Scheme::Lossy && !grouped[i] {
            let table = (!ch.quantize_linearly).then(to_linear_table);
            group.decode(table, &[target(i)], out)?;
        }
    }
    Ok(())
}

/// OpenEXR's RLE: a signed count byte, then `−count` literal bytes or one byte repeated
/// `count + 1` times; `tokens` must give exactly `size` bytes.
fn unrle(mut tokens: &[u8], size: usize, out: &mut Vec<u8>) -> Result<()> {
    out.clear();
    while out.len() < size {
        let count = take(&mut tokens, 1, "truncated dwa rle data")?[0] as i8;
        if count < 0 {
            let run = take(
                &mut tokens,
                usize::from(count.unsigned_abs()),
                "truncated dwa rle data",
            )?;
            out.extend_from_slice(run);
        } else {
            let value = take(&mut tokens, 1, "truncated dwa rle data")?[0];
            out.resize(out.len() + count as usize + 1, value);
        }
    }
    if out.len() != size {
        return Err(invalid("dwa rle data size"));
    }
    Ok(())
}

/// Where a lossy channel's samples go in a line: its first byte, and whether it is stored
/// as `f32` (else `f16`).
#[derive(Clone, Copy)]
struct Target {
    start: usize,
    float: bool,
}

/// The lossy channels' shared state: the block size, and the AC and DC streams with how
/// far the groups decoded so far have read them.
struct Group<'a> {
    w: usize,
    h: usize,
    /// Bytes of a line of the output.
    line: usize,
    ac: &'a [u16],
    ac_at: usize,
    /// Little-endian DC values.
    dc: &'a [u8],
    dc_at: usize,
}

impl Group<'_> {
    /// Decodes one group of lossy channels (a colour triplet, or one channel) into `out`:
    /// per block, each component's coefficients, its inverse DCT (a DC-only block is one
    /// value), the colour conversion for a triplet, the rounding to half and the transfer
    /// `table` if any.
    fn decode(&mut self, table: Option<&Table>, to: &[Target], out: &mut [u8]) -> Result<()> {
        let (w, h) = (self.w, self.h);
        let k = to.len();
        let across = w.div_ceil(8);
        let blocks = across * h.div_ceil(8);
        let dc = self
            .dc
            .get(2 * self.dc_at..2 * (self.dc_at + k * blocks))
            .ok_or_else(|| invalid("truncated dwa dc data"))?;
        let basis = Basis::new();
        let mut values = [[0f32; 64]; 3];
        let mut block = [0u16; 64];
        let mut halves = [f16::ZERO; 64];
        let corners = (0..h.div_ceil(8)).flat_map(|by| (0..across).map(move |bx| (8 * bx, 8 * by)));
        for (b, (x0, y0)) in corners.enumerate() {
            for (c, v) in values[..k].iter_mut().enumerate() {
                let d = 2 * (c * blocks + b);
                block.fill(0);
                block[0] = u16::from_le_bytes([dc[d], dc[d + 1]]);
                if self.ac_coefficients(&mut block)? {
                    block.reinterpret_cast::<f16>().convert_to_f32_slice(v);
                    basis.inverse(v);
                } else {
                    // The crate's (and OpenEXR's) DC-only transform, rounded as it rounds.
                    *v = [f16::from_bits(block[0]).to_f32() * 0.353_553_6 * 0.353_553_6; 64];
                }
            }
            if k == 3 {
                let [y, cb, cr] = &mut values;
                for ((y, cb), cr) in y.iter_mut().zip(cb.iter_mut()).zip(cr.iter_mut()) {
                    let (l, u, v) = (*y, *cb, *cr);
                    *y = l + 1.5747 * v;
                    *cb = l - 0.1873 * u - 0.4682 * v;
                    *cr = l + 1.8556 * u;
                }
            }
            let rows = (h - y0).min(8);
            let cols = (w - x0).min(8);
            for (v, t) in values[..k].iter().zip(to) {
                halves.convert_from_f32_slice(v);
                let linear = |x: f16| match table {
                    Some(table) => f16::from_bits(table[usize::from(x.to_bits())]),
                    None => x,
                };
                // A whole line of the block (every block but those at the right edge) goes
                // straight into its 16 or 32 bytes of `out`, checked once; the edge's lines
                // are made whole first, then their `cols` values copied (per value, the
                // copy's length checks cost more than the table). Building every line in
                // a stack array and copying it made the processor wait on each copy's load,
                // which reads what eight narrower stores had just written.
                for (j, row) in halves.chunks_exact(8).take(rows).enumerate() {
                    let at = (y0 + j) * self.line + t.start;
                    if t.float {
                        put_line(&mut out[at + 4 * x0..], 4 * cols, |d| {
                            line_f32(row, linear, d)
                        });
                    } else {
                        put_line(&mut out[at + 2 * x0..], 2 * cols, |d| {
                            line_f16(row, linear, d)
                        });
                    }
                }
            }
        }
        self.dc_at += k * blocks;
        Ok(())
    }

    /// Reads one block's AC coefficients, in zig-zag order, into their row-major places in
    /// `block` (zero-filled): values, `0xff00 | n` for `n` zeros, `0xff00` for zeros to the
    /// end. Returns whether any value was stored (a stored zero counts, as in the crate): if
    /// not, the block is DC only.
    fn ac_coefficients(&mut self, block: &mut [u16; 64]) -> Result<bool> {
        let mut stored = false;
        let mut zig = 1;
        let mut next = self.ac_at;
        // Branch-free but for the loop: a run writes a zero where it starts, which is
        // where a zero belongs.
        while zig < 64 {
            let v = *self
                .ac
                .get(next)
                .ok_or_else(|| invalid("truncated dwa ac data"))?;
            next += 1;
            let run = v >= 0xff00;
            let n = usize::from(v & 0xff);
            block[UNZIG[zig]] = if run { 0 } else { v };
            stored |= !run;
            zig += if !run {
                1
            } else if n == 0 {
                64
            } else {
                n
            };
        }
        self.ac_at = next;
        Ok(stored)
    }
}

/// Writes the first `n` of the `N` bytes `fill` makes to the start of `dst`: straight into
/// place when they are all of them (a whole line of a block), through a stack copy at the
/// right edge.
#[inline(always)]
fn put_line<const N: usize>(dst: &mut [u8], n: usize, fill: impl FnOnce(&mut [u8; N])) {
    if n == N {
        fill((&mut dst[..N]).try_into().expect("N bytes"));
    } else {
        let mut bytes = [0u8; N];
        fill(&mut bytes);
        dst[..n].copy_from_slice(&bytes[..n]);
    }
}

/// A line of a block's halves through `linear`, as little-endian halves.
#[inline(always)]
fn line_f16(row: &[f16], linear: impl Fn(f16) -> f16, dst: &mut [u8; 16]) {
    for (d, &x) in dst.chunks_exact_mut(2).zip(row) {
        d.copy_from_slice(&linear(x).to_bits().to_le_bytes());
    }
}

/// A line of a block's halves through `linear`, as little-endian floats.
#[inline(always)]
fn line_f32(row: &[f16], linear: impl Fn(f16) -> f16, dst: &mut [u8; 32]) {
    for (d, &x) in dst.chunks_exact_mut(4).zip(row) {
        d.copy_from_slice(&linear(x).to_f32().to_le_bytes());
    }
}

/// The row-major place of each zig-zag position (JPEG's order, as OpenEXR stores the AC
/// coefficients): position `i` of the stream is coefficient `UNZIG[i]` of the 8 × 8 block.
const UNZIG: [usize; 64] = [
    0, 1, 8, 16, 9, 2, 3, 10, 17, 24, 32, 25, 18, 11, 4, 5, 12, 19, 26, 33, 40, 48, 41, 34, 27, 20,
    13, 6, 7, 14, 21, 28, 35, 42, 49, 56, 57, 50, 43, 36, 29, 22, 15, 23, 30, 37, 44, 51, 58, 59,
    52, 45, 38, 31, 39, 46, 53, 60, 61, 54, 47, 55, 62, 63,
];

/// OpenEXR's scalar inverse DCT (`dctInverse8x8_scalar`, as the crate ports it): the same
/// one-dimensional transform on the rows, then on the columns. Here both passes run on eight
/// lanes at once (the rows pass on the transposed block) with the same operations in the
/// same order for each lane, so the results are the same to the bit, and the compiler can
/// vectorise them.
struct Basis {
    a: f32,
    b: f32,
    c: f32,
    d: f32,
    e: f32,
    f: f32,
    g: f32,
}

impl Basis {
    fn new() -> Self {
        // OpenEXR's constants, with π rounded as it rounds it (not `f32::consts::PI`).
        #[allow(clippy::approx_constant)]
        const PI: f32 = 3.14159;
        Basis {
            a: 0.5 * (PI / 4.0).cos(),
            b: 0.5 * (PI / 16.0).cos(),
            c: 0.5 * (PI / 8.0).cos(),
            d: 0.5 * ((3.0 * PI) / 16.0).cos(),
            e: 0.5 * ((5.0 * PI) / 16.0).cos(),
            f: 0.5 * ((3.0 * PI) / 8.0).cos(),
            g: 0.5 * ((7.0 * PI) / 16.0).cos(),
        }
    }

    fn inverse(&self, block: &mut [f32; 64]) {
        let mut rows = [[0f32; 8]; 8];
        for (i, r) in rows.iter_mut().enumerate() {
            r.copy_from_slice(&block[8 * i..8 * i + 8]);
        }
        let t = self.pass(&transpose(&rows));
        let out = self.pass(&transpose(&t));
        for (dst, r) in block.chunks_exact_mut(8).zip(&out) {
            dst.copy_from_slice(r);
        }
    }

    /// The one-dimensional transform of `x[0..8]`, lane by lane.
    #[inline(always)]
    fn pass(&self, x: &[[f32; 8]; 8]) -> [[f32; 8]; 8] {
        let Basis {
            a,
            b,
            c,
            d,
            e,
            f,
            g,
        } = *self;
        let mut y = [[0f32; 8]; 8];
        for l in 0..8 {
            let alpha = [c * x[2][l], f * x[2][l], c * x[6][l], f * x[6][l]];
            let beta = [
                b * x[1][l] + d * x[3][l] + e * x[5][l] + g * x[7][l],
                d * x[1][l] - g * x[3][l] - b * x[5][l] - e * x[7][l],
                e * x[1][l] - b * x[3][l] + g * x[5][l] + d * x[7][l],
                g * x[1][l] - e * x[3][l] + d * x[5][l] - b * x[7][l],
            ];
            let theta = [
                a * (x[0][l] + x[4][l]),
                alpha[0] + alpha[3],
                alpha[1] - alpha[2],
                a * (x[0][l] - x[4][l]),
            ];
            let gamma = [
                theta[0] + theta[1],
                theta[3] + theta[2],
                theta[3] - theta[2],
                theta[0] - theta[1],
            ];
            y[0][l] = gamma[0] + beta[0];
            y[1][l] = gamma[1] + beta[1];
            y[2][l] = gamma[2] + beta[2];
            y[3][l] = gamma[3] + beta[3];
            y[4][l] = gamma[3] - beta[3];
            y[5][l] = gamma[2] - beta[2];
            y[6][l] = gamma[1] - beta[1];
            y[7][l] = gamma[0] - beta[0];
        }
        y
    }
}

fn transpose(x: &[[f32; 8]; 8]) -> [[f32; 8]; 8] {
    std::array::from_fn(|i| std::array::from_fn(|j| x[j][i]))
}

/// The inverse of the perceptual curve lossy values are stored through, on every half:
/// `x^2.2` up to 1, `9.02501329156^(x − 1)` above, odd, and 0 for infinities and NaNs
/// (the crate's table, built by the same `f32` formula).
fn to_linear_table() -> &'static Table {
    static TABLE: std::sync::OnceLock<Box<Table>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let table: Vec<u16> = (0..=u16::MAX)
            .map(|bits| {
                let v = f16::from_bits(bits).to_f32();
                if !v.is_finite() {
                    return 0;
                }
                let sign = if v < 0.0 { -1.0 } else { 1.0 };
                let v = v.abs();
                let linear = if v <= 1.0 {
                    v.powf(2.2)
                } else {
                    9.025_013_f32.powf(v - 1.0)
                };
                f16::from_f32(sign * linear).to_bits()
            })
            .collect();
        table
            .into_boxed_slice()
            .try_into()
            .expect("one entry per half")
    })
}

/// A value for each half's bits: indexing it needs no bounds check.
type Table = [u16; 1 << 16];
