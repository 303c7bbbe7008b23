//! Radiance RGBE (`.hdr`, `.pic`): a streaming reader and a writer.
//!
//! A Radiance picture is a text header ending with an empty line, a resolution string
//! (`-Y 768 +X 512`) and one scanline after another, each flat (4 bytes a pixel), old-style
//! run-length encoded (a pixel `1,1,1,n` repeats the previous one) or new-style RLE (`2,2,hi,lo`
//! then four channel planes of runs and literals). The reader follows Radiance's
//! `getheader`, `str2resolu`, `freadcolrs` and `colr_color` (`src/common/header.c`,
//! `resolu.c`, `color.c`); the writer follows `setcolr` and `fwritecolrs`.

use crate::atomic::{self, AtomicFile};
use crate::{Error, ImageInfo, InputFormat, Limits, Result, Row, RowReader, RowWriter, SampleKind};
use std::fs::File;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

/// Headers longer than this are not Radiance files (real ones are a few hundred bytes).
const MAX_HEADER: u64 = 1 << 20;
/// Longest resolution string accepted (`-Y 4294967295 +X 4294967295` is 27 bytes).
const MAX_RESOLUTION_LINE: usize = 256;
/// Scanline lengths that new-style RLE can encode (Radiance's `MINELEN`, `MAXELEN`).
const MIN_RLE_LEN: usize = 8;
const MAX_RLE_LEN: usize = 0x7fff;
/// Shortest repeat the writer encodes as a run (Radiance's `MINRUN`).
const MIN_RUN: usize = 4;
/// Read buffer size.
const BUF_SIZE: usize = 1 << 18;

/// Converts one RGBE pixel to linear RGB as Radiance's `colr_color` does:
/// `(m + 0.5) · 2^(e − 136)` for each mantissa `m`, and 0 when `e = 0`. The `+ 0.5` puts the
/// value in the middle of the interval that `setcolr`'s truncation mapped to `m`.
///
/// This is the reference the table-driven decoder is tested against.
pub fn rgbe_to_rgb(px: [u8; 4]) -> [f32; 3] {
    if px[3] == 0 {
        return [0.0; 3];
    }
    let f = 2f64.powi(i32::from(px[3]) - 136);
    [
        ((f64::from(px[0]) + 0.5) * f) as f32,
        ((f64::from(px[1]) + 0.5) * f) as f32,
        ((f64::from(px[2]) + 0.5) * f) as f32,
    ]
}

/// Converts linear RGB to one RGBE pixel as Radiance's `setcolr` does: with
/// `max = m · 2^e` (`frexp`, `m ∈ [0.5, 1)`), each mantissa is `⌊c · 2^(8 − e)⌋` and the
/// exponent byte is `e + 128`. Negative and non-finite components are written as 0; a
/// maximum below 10⁻³² gives black; values of 2¹²⁷ and more saturate.
pub fn rgb_to_rgbe(rgb: [f32; 3]) -> [u8; 4] {
    let c = rgb.map(|v| {
        if v.is_finite() && v > 0.0 {
            f64::from(v)
        } else {
            0.0
        }
    });
    let d = c[0].max(c[1]).max(c[2]);
    if d <= 1e-32 {
        return [0; 4];
    }
    // frexp for a positive normal f64 (every f32 is normal as an f64): d = m·2^e, m ∈ [0.5, 1).
    let e = ((d.to_bits() >> 52) & 0x7ff) as i32 - 1022;
    // Beyond 2^127 the exponent byte would overflow; the mantissas saturate at 255 instead.
    let e = e.min(127);
    let scale = 2f64.powi(8 - e);
    [
        (c[0] * scale) as u8,
        (c[1] * scale) as u8,
        (c[2] * scale) as u8,
        (e + 128) as u8,
    ]
}

/// `2^(e − 136)` for each exponent byte, 0 for `e = 0` (so `(m + 0.5) · table[0]` is 0).
fn exponent_table() -> [f32; 256] {
    let mut t = [0.0f32; 256];
    for (e, v) in t.iter_mut().enumerate().skip(1) {
        *v = 2f64.powi(e as i32 - 136) as f32;
    }
    t
}

/// The pixel encoding named by the header's `FORMAT=` line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PixelFormat {
    Rgbe,
    Xyze,
}

/// Scan order from the resolution string, as Radiance's `YMAJOR`, `YDECR`, `XDECR` bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Orientation {
    /// Scanlines are rows (`±Y` first) rather than columns.
    y_major: bool,
    /// Y runs from the top down (`-Y`).
    y_decr: bool,
    /// X runs right to left (`-X`).
    x_decr: bool,
}

impl Orientation {
    fn label(self) -> String {
        let y = if self.y_decr { "-Y" } else { "+Y" };
        let x = if self.x_decr { "-X" } else { "+X" };
        if self.y_major {
            format!("{y} {x}")
        } else {
            format!("{x} {y}")
        }
    }

    /// Rows can be decoded as they are read: scanlines are rows, top one first.
    fn streams(self) -> bool {
        self.y_major && self.y_decr
    }

    /// Where file scanline `s`, position `p` appears in the standard (top-down, left-to-right)
    /// image of `width × height`: Radiance's `pix2loc` with y counted down from the top.
    fn to_row_col(self, s: usize, p: usize, width: usize, height: usize) -> (usize, usize) {
        let (x, y) = if self.y_major { (p, s) } else { (s, p) };
        let col = if self.x_decr { width - 1 - x } else { x };
        let row = if self.y_decr { y } else { height - 1 - y };
        (row, col)
    }
}

/// A minimal buffered byte source that knows its offset, so that the per-byte path of the
/// RLE decoder is an inlined index rather than a `Read` call.
struct Src<R> {
    inner: R,
    buf: Box<[u8]>,
    pos: usize,
    end: usize,
    /// File offset of `buf[0]`.
    base: u64,
}

impl<R: Read> Src<R> {
    fn new(inner: R) -> Self {
        Src {
            inner,
            buf: vec![0; BUF_SIZE].into_boxed_slice(),
            pos: 0,
            end: 0,
            base: 0,
        }
    }

    fn offset(&self) -> u64 {
        self.base + self.pos as u64
    }

    /// Refills an exhausted buffer; `false` at end of file.
    #[cold]
    fn refill(&mut self) -> io::Result<bool> {
        self.base += self.end as u64;
        self.pos = 0;
        self.end = 0;
        loop {
            match self.inner.read(&mut self.buf) {
                Ok(n) => {
                    self.end = n;
                    return Ok(n > 0);
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
    }

    #[inline]
    fn byte(&mut self) -> io::Result<Option<u8>> {
        if self.pos == self.end && !self.refill()? {
            return Ok(None);
        }
        let b = self.buf[self.pos];
        self.pos += 1;
        Ok(Some(b))
    }

    /// Fills `dst`; `false` if the file ends first.
    #[inline]
    fn read_exact(&mut self, dst: &mut [u8]) -> io::Result<bool> {
        if self.end - self.pos >= dst.len() {
            dst.copy_from_slice(&self.buf[self.pos..self.pos + dst.len()]);
            self.pos += dst.len();
            return Ok(true);
        }
        let mut done = 0;
        while done < dst.len() {
            if self.pos == self.end && !self.refill()? {
                return Ok(false);
            }
            let n = (self.end - self.pos).min(dst.len() - done);
            dst[done..done + n].copy_from_slice(&self.buf[self.pos..self.pos + n]);
            self.pos += n;
            done += n;
        }
        Ok(true)
    }
}

/// Decodes file scanlines of one length into four planes (R, G, B, E), reporting errors
/// against a path and scanline number.
struct ScanDecoder<'a, R> {
    src: &'a mut Src<R>,
    path: &'a Path,
    scan: usize,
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

    /// Reads one scanline of `planes.len() / 4` pixels, in whichever encoding it uses
    /// (Radiance's `freadcolrs`).
    fn scanline(&mut self, planes: &mut [u8]) -> Result<()> {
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
            self.new_rle(planes, len)
        } else {
            self.old_rle(planes, len, first, start)
        }
    }

    /// New-style RLE: four planes, each a sequence of runs (`128 + n`, value) and literals
    /// (`n`, n values).
    fn new_rle(&mut self, planes: &mut [u8], len: usize) -> Result<()> {
        for plane in planes.chunks_exact_mut(len) {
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
                    plane[j..j + n].fill(val);
                    j += n;
                } else {
                    let n = usize::from(code);
                    if n == 0 {
                        return Err(self.bad("RLE literal of length 0", at));
                    }
                    if n > len - j {
                        return Err(self.bad("RLE literal overflows the scanline", at));
                    }
                    self.fill(&mut plane[j..j + n])?;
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
            at = self.src.offset();
            self.fill(&mut px)?;
        }
    }
}

/// What the header says.
struct Header {
    format: PixelFormat,
    exposure: Option<f64>,
    primaries: Option<[f64; 8]>,
    orientation: Orientation,
    width: u64,
    height: u64,
    notes: Vec<(String, String)>,
}

/// Whether a header byte can appear in text (tabs, CR, form feed, printable ASCII, UTF-8).
fn is_text(b: u8) -> bool {
    matches!(b, b'\t' | b'\r' | 0x0b | 0x0c | 0x20..=0x7e | 0x80..)
}

/// Reads one line, without its `\n`, into `line`. `Ok(false)` if the file ends first.
/// Fails on non-text bytes and on lines that would pass `max` bytes in all.
fn read_line<R: Read>(
    src: &mut Src<R>,
    path: &Path,
    line: &mut Vec<u8>,
    max: u64,
    what: &str,
) -> Result<bool> {
    line.clear();
    loop {
        let at = src.offset();
        let b = match src.byte().map_err(|e| Error::io(path, e))? {
            Some(b) => b,
            None => return Ok(false),
        };
        if b == b'\n' {
            return Ok(true);
        }
        if !is_text(b) {
            return Err(Error::format(
                path,
                format!("not a Radiance file: binary data (byte {b:#04x}) in the {what}"),
                Some(at),
            ));
        }
        if at >= max {
            return Err(Error::format(
                path,
                format!("not a Radiance file: the {what} is longer than {max} bytes"),
                Some(at),
            ));
        }
        line.push(b);
    }
}

fn parse_numbers<const N: usize>(s: &str) -> Option<[f64; N]> {
    let mut out = [0.0; N];
    let mut it = s.split_ascii_whitespace();
    for v in &mut out {
        *v = it.next()?.parse().ok().filter(|x: &f64| x.is_finite())?;
    }
    it.next().is_none().then_some(out)
}

fn parse_header<R: Read>(src: &mut Src<R>, path: &Path) -> Result<Header> {
    let mut format = PixelFormat::Rgbe;
    let mut exposure: Option<f64> = None;
    let mut primaries = None;
    let mut notes = Vec::new();
    let mut line = Vec::new();
    loop {
        let at = src.offset();
        if !read_line(src, path, &mut line, MAX_HEADER, "header")? {
            return Err(Error::format(
                path,
                "truncated, or not a Radiance file: the file ends inside the header",
                Some(src.offset()),
            ));
        }
        if line.last() == Some(&b'\r') {
            line.pop();
        }
        if line.is_empty() {
            break;
        }
        let text = String::from_utf8_lossy(&line);
        if let Some(sig) = text.strip_prefix("#?") {
            notes.push(("signature".into(), sig.trim().to_string()));
        } else if let Some(v) = text.strip_prefix("FORMAT=") {
            format = match v.trim() {
                "32-bit_rle_rgbe" => PixelFormat::Rgbe,
                "32-bit_rle_xyze" => PixelFormat::Xyze,
                other => {
                    return Err(Error::unsupported(
                        path,
                        format!(
                            "pixel format FORMAT={other} (only 32-bit_rle_rgbe and \
                             32-bit_rle_xyze are Radiance pictures)"
                        ),
                    ))
                }
            };
        } else if let Some(v) = text.strip_prefix("EXPOSURE=") {
            match v.trim().parse::<f64>() {
                Ok(x) if x.is_finite() && x > 0.0 => {
                    exposure = Some(exposure.unwrap_or(1.0) * x);
                }
                _ => {
                    return Err(Error::format(
                        path,
                        format!("EXPOSURE= must be a positive number, not '{}'", v.trim()),
                        Some(at),
                    ))
                }
            }
        } else if let Some(v) = text.strip_prefix("COLORCORR=") {
            notes.push(("COLORCORR".into(), format!("{} (ignored)", v.trim())));
        } else if let Some(v) = text.strip_prefix("PRIMARIES=") {
            primaries = parse_numbers::<8>(v);
            let note = if primaries.is_some() {
                v.trim().to_string()
            } else {
                format!("{} (unparsable)", v.trim())
            };
            notes.push(("PRIMARIES".into(), note));
        }
    }
    if format == PixelFormat::Xyze
        && primaries.is_none()
        && notes.iter().any(|n| n.0 == "PRIMARIES")
    {
        return Err(Error::format(
            path,
            "PRIMARIES= needs 8 numbers to convert XYZE to RGB",
            None,
        ));
    }

    let at = src.offset();
    let found = read_line(
        src,
        path,
        &mut line,
        at + MAX_RESOLUTION_LINE as u64,
        "resolution string",
    )?;
    if !found {
        return Err(Error::truncated(
            path,
            "the resolution string",
            Some(src.offset()),
        ));
    }
    let text = String::from_utf8_lossy(&line);
    let (orientation, width, height) = parse_resolution(text.trim()).ok_or_else(|| {
        Error::format(
            path,
            format!(
                "not a Radiance file: bad resolution string '{}' (expected e.g. '-Y 480 +X 640')",
                text.trim()
            ),
            Some(at),
        )
    })?;
    Ok(Header {
        format,
        exposure,
        primaries,
        orientation,
        width,
        height,
        notes,
    })
}

/// Parses `±A n ±B m` with {A, B} = {X, Y} into the orientation, width and height.
fn parse_resolution(s: &str) -> Option<(Orientation, u64, u64)> {
    let t: Vec<&str> = s.split_ascii_whitespace().collect();
    if t.len() != 4 {
        return None;
    }
    let axis = |a: &str| -> Option<(bool, u8)> {
        match a.as_bytes() {
            [sign @ (b'+' | b'-'), ax @ (b'X' | b'Y')] => Some((*sign == b'-', *ax)),
            _ => None,
        }
    };
    let num = |n: &str| -> Option<u64> {
        n.bytes()
            .all(|b| b.is_ascii_digit())
            .then(|| n.parse().ok())?
    };
    let (d1, a1) = axis(t[0])?;
    let (d2, a2) = axis(t[2])?;
    let (n1, n2) = (num(t[1])?, num(t[3])?);
    if a1 == a2 {
        return None;
    }
    let y_major = a1 == b'Y';
    let (y_decr, x_decr, height, width) = if y_major {
        (d1, d2, n1, n2)
    } else {
        (d2, d1, n2, n1)
    };
    Some((
        Orientation {
            y_major,
            y_decr,
            x_decr,
        },
        width,
        height,
    ))
}

type Mat3 = [[f64; 3]; 3];

fn invert3(m: &Mat3) -> Option<Mat3> {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if !det.is_finite() || det.abs() < 1e-12 {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            // Cofactor of m[j][i] (the adjugate is the transposed cofactor matrix).
            let (r0, r1) = ((j + 1) % 3, (j + 2) % 3);
            let (c0, c1) = ((i + 1) % 3, (i + 2) % 3);
            *v = (m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]) / det;
        }
    }
    Some(inv)
}

/// Radiance's standard primaries and equal-energy white, CIE (x, y): R, G, B, white.
pub const RADIANCE_PRIMARIES: [f64; 8] = [
    0.640,
    0.330,
    0.290,
    0.600,
    0.150,
    0.060,
    1.0 / 3.0,
    1.0 / 3.0,
];

/// The matrix taking linear RGB in `primaries` (CIE x, y of R, G, B, white) to XYZ, with
/// RGB (1, 1, 1) mapped to the white point at Y = 1 (Radiance's `comprgb2xyzmat`).
pub fn rgb_to_xyz_matrix(primaries: &[f64; 8]) -> Option<[[f64; 3]; 3]> {
    let xyz = |x: f64, y: f64| -> Option<[f64; 3]> {
        (y.abs() > 1e-9).then(|| [x / y, 1.0, (1.0 - x - y) / y])
    };
    let p = primaries;
    let (r, g, b, w) = (
        xyz(p[0], p[1])?,
        xyz(p[2], p[3])?,
        xyz(p[4], p[5])?,
        xyz(p[6], p[7])?,
    );
    let m = [[r[0], g[0], b[0]], [r[1], g[1], b[1]], [r[2], g[2], b[2]]];
    let inv = invert3(&m)?;
    let s: Vec<f64> = (0..3)
        .map(|i| inv[i][0] * w[0] + inv[i][1] * w[1] + inv[i][2] * w[2])
        .collect();
    let mut out = m;
    for row in &mut out {
        for (v, s) in row.iter_mut().zip(&s) {
            *v *= s;
        }
    }
    Some(out)
}

#[inline]
fn pixel(exp: &[f32; 256], r: u8, g: u8, b: u8, e: u8) -> [f32; 3] {
    let f = exp[usize::from(e)];
    [
        (f32::from(r) + 0.5) * f,
        (f32::from(g) + 0.5) * f,
        (f32::from(b) + 0.5) * f,
    ]
}

fn apply_matrix(m: &[[f32; 3]; 3], dst: &mut [f32]) {
    for px in dst.chunks_exact_mut(3) {
        let (x, y, z) = (px[0], px[1], px[2]);
        px[0] = m[0][0] * x + m[0][1] * y + m[0][2] * z;
        px[1] = m[1][0] * x + m[1][1] * y + m[1][2] * z;
        px[2] = m[2][0] * x + m[2][1] * y + m[2][2] * z;
    }
}

/// Streaming reader of Radiance pictures, over a file or any other byte source.
///
/// Rows come top row first, left to right, whatever the file's orientation; files that are
/// not stored `-Y … +X …` or `-Y … -X …` are decoded whole at open ([`ImageInfo::streaming`]
/// is then `false`). `FORMAT=32-bit_rle_xyze` pixels are converted to linear RGB in the
/// header's `PRIMARIES=` (Radiance's standard primaries when absent); out-of-gamut colours
/// come out with negative components.
pub struct RgbeReader<R = File> {
    info: ImageInfo,
    src: Src<R>,
    orientation: Orientation,
    /// Planar R, G, B, E of the current file scanline (streaming only).
    planes: Vec<u8>,
    /// The whole image, standard orientation, interleaved RGBE (non-streaming only).
    image: Option<Vec<u8>>,
    exp: [f32; 256],
    xyz_to_rgb: Option<[[f32; 3]; 3]>,
    next_row: usize,
    failed: bool,
}

impl RgbeReader<File> {
    /// Opens `path`, parses the header and checks `limits`.
    pub fn open(path: &Path, limits: &Limits) -> Result<Self> {
        let file = atomic::open_file(path)?;
        RgbeReader::from_reader(file, path.to_path_buf(), limits)
    }
}

impl<R: Read + Send> RgbeReader<R> {
    /// Reads a Radiance picture from `reader`; `path` names it in `info` and in errors.
    pub fn from_reader(reader: R, path: PathBuf, limits: &Limits) -> Result<Self> {
        let mut src = Src::new(reader);
        let header = parse_header(&mut src, &path)?;
        limits.check_dimensions(&path, header.width, header.height)?;
        let too_big = || Error::format(&path, "image dimensions overflow this platform", None);
        let width = usize::try_from(header.width).map_err(|_| too_big())?;
        let height = usize::try_from(header.height).map_err(|_| too_big())?;
        let o = header.orientation;
        let scan_len = if o.y_major { width } else { height };
        let scans = if o.y_major { height } else { width };

        let mut notes = header.notes;
        notes.push((
            "format".into(),
            match header.format {
                PixelFormat::Rgbe => "32-bit_rle_rgbe".into(),
                PixelFormat::Xyze => "32-bit_rle_xyze, converted to linear RGB".to_string(),
            },
        ));
        if let Some(e) = header.exposure {
            notes.push(("EXPOSURE (product)".into(), format!("{e}")));
        }
        let xyz_to_rgb = match header.format {
            PixelFormat::Rgbe => None,
            PixelFormat::Xyze => {
                let prims = header.primaries.unwrap_or(RADIANCE_PRIMARIES);
                let m = rgb_to_xyz_matrix(&prims)
                    .and_then(|m| invert3(&m))
                    .ok_or_else(|| {
                        Error::format(&path, "PRIMARIES= are degenerate (no XYZ→RGB matrix)", None)
                    })?;
                notes.push((
                    "XYZ to RGB".into(),
                    if header.primaries.is_some() {
                        "with the header's PRIMARIES".into()
                    } else {
                        "with Radiance's standard primaries, equal-energy white".to_string()
                    },
                ));
                Some(m.map(|row| row.map(|v| v as f32)))
            }
        };
        notes.push((
            "orientation".into(),
            match (o.streams(), o.x_decr) {
                (true, false) => format!("{} (standard)", o.label()),
                (true, true) => format!("{} (rows mirrored while streaming)", o.label()),
                _ => format!("{} (decoded whole at open)", o.label()),
            },
        ));

        // Scratch for one scanline: dimensions are checked, so this is bounded by the limits.
        limits.check_alloc(&path, (scan_len as u64).saturating_mul(4))?;
        let mut planes = vec![0u8; scan_len.checked_mul(4).ok_or_else(too_big)?];
        let image = if o.streams() {
            None
        } else {
            let bytes = (width as u64)
                .saturating_mul(height as u64)
                .saturating_mul(4);
            limits.check_alloc(&path, bytes.saturating_add(scan_len as u64 * 4))?;
            let len = width.checked_mul(height).and_then(|n| n.checked_mul(4));
            let mut image = vec![0u8; len.ok_or_else(too_big)?];
            for s in 0..scans {
                ScanDecoder {
                    src: &mut src,
                    path: &path,
                    scan: s,
                }
                .scanline(&mut planes)?;
                for p in 0..scan_len {
                    let (row, col) = o.to_row_col(s, p, width, height);
                    let i = (row * width + col) * 4;
                    for c in 0..4 {
                        image[i + c] = planes[c * scan_len + p];
                    }
                }
            }
            planes = Vec::new();
            Some(image)
        };
        Ok(RgbeReader {
            info: ImageInfo {
                path,
                format: InputFormat::Rgbe,
                width,
                height,
                channels: 3,
                luminance_scale: header.exposure.map(|e| 179.0 / e),
                streaming: image.is_none(),
                notes,
            },
            src,
            orientation: o,
            planes,
            image,
            exp: exponent_table(),
            xyz_to_rgb,
            next_row: 0,
            failed: false,
        })
    }

    fn start_row(&self, dst_len: Option<usize>) -> Result<()> {
        let path = &self.info.path;
        if let Some(n) = dst_len {
            if n != self.info.row_len() {
                return Err(Error::usage(
                    path,
                    format!(
                        "row buffer holds {n} values, a row has {}",
                        self.info.row_len()
                    ),
                ));
            }
        }
        if self.failed {
            return Err(Error::usage(path, "the reader failed on an earlier row"));
        }
        if self.next_row >= self.info.height {
            return Err(Error::usage(
                path,
                format!("all {} rows have been read", self.info.height),
            ));
        }
        Ok(())
    }

    fn decode_scanline(&mut self) -> Result<()> {
        let res = ScanDecoder {
            src: &mut self.src,
            path: &self.info.path,
            scan: self.next_row,
        }
        .scanline(&mut self.planes);
        self.failed = res.is_err();
        res
    }
}

impl<R: Read + Send> RowReader for RgbeReader<R> {
    fn info(&self) -> &ImageInfo {
        &self.info
    }

    fn read_row(&mut self, dst: &mut [f32]) -> Result<()> {
        self.start_row(Some(dst.len()))?;
        let w = self.info.width;
        let exp = &self.exp;
        if let Some(image) = &self.image {
            let src = &image[self.next_row * w * 4..][..w * 4];
            for (d, s) in dst.chunks_exact_mut(3).zip(src.chunks_exact(4)) {
                d.copy_from_slice(&pixel(exp, s[0], s[1], s[2], s[3]));
            }
        } else {
            self.decode_scanline()?;
            let exp = &self.exp;
            let (r, rest) = self.planes.split_at(w);
            let (g, rest) = rest.split_at(w);
            let (b, e) = rest.split_at(w);
            let src = r.iter().zip(g).zip(b.iter().zip(e));
            // `-X` files store each row right to left.
            if self.orientation.x_decr {
                for (d, ((r, g), (b, e))) in dst.chunks_exact_mut(3).zip(src.rev()) {
                    d.copy_from_slice(&pixel(exp, *r, *g, *b, *e));
                }
            } else {
                for (d, ((r, g), (b, e))) in dst.chunks_exact_mut(3).zip(src) {
                    d.copy_from_slice(&pixel(exp, *r, *g, *b, *e));
                }
            }
        }
        if let Some(m) = &self.xyz_to_rgb {
            apply_matrix(m, dst);
        }
        self.next_row += 1;
        Ok(())
    }

    fn skip_row(&mut self) -> Result<()> {
        self.start_row(None)?;
        if self.image.is_none() {
            self.decode_scanline()?;
        }
        self.next_row += 1;
        Ok(())
    }
}

/// Decodes a whole Radiance picture held in memory (the path reads `<memory>`), through the
/// same code as [`RgbeReader`]: the entry point for fuzzing.
pub fn decode_bytes(bytes: &[u8], limits: &Limits) -> Result<(ImageInfo, Vec<f32>)> {
    let mut reader = RgbeReader::from_reader(bytes, PathBuf::from("<memory>"), limits)?;
    let info = reader.info().clone();
    let len = info.row_len() * info.height;
    limits.check_alloc(&info.path, (len as u64).saturating_mul(4))?;
    let mut data = vec![0.0f32; len];
    for row in data.chunks_exact_mut(info.row_len()) {
        reader.read_row(row)?;
    }
    Ok((info, data))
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

/// Writer of linear float rows as a Radiance picture (`FORMAT=32-bit_rle_rgbe`, standard
/// orientation, new-style RLE). Alpha, when given, is dropped.
pub struct RgbeWriter {
    out: AtomicFile,
    width: usize,
    height: usize,
    channels: usize,
    rows: usize,
    pixels: Vec<[u8; 4]>,
    planes: Vec<u8>,
    encoded: Vec<u8>,
}

impl RgbeWriter {
    /// Creates the writer for `width × height` pixels of `channels` (3 or 4) values.
    pub fn create(path: &Path, width: usize, height: usize, channels: usize) -> Result<Self> {
        crate::check_output_shape(path, width, height, channels)?;
        let mut out = AtomicFile::create(path)?;
        let header = format!(
            "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nSOFTWARE=hdrtm {}\n\n-Y {height} +X {width}\n",
            env!("CARGO_PKG_VERSION")
        );
        out.write_all_named(header.as_bytes())?;
        Ok(RgbeWriter {
            out,
            width,
            height,
            channels,
            rows: 0,
            pixels: Vec::with_capacity(width),
            planes: Vec::with_capacity(width * 4),
            encoded: Vec::with_capacity(width * 5 + 4),
        })
    }
}

impl RowWriter for RgbeWriter {
    fn sample_kind(&self) -> SampleKind {
        SampleKind::F32
    }

    fn write_row(&mut self, row: Row<'_>) -> Result<()> {
        let path = self.out.target();
        let data = crate::float_row(
            path,
            "RGBE",
            row,
            (self.width, self.channels),
            (self.rows, self.height),
        )?;
        self.pixels.clear();
        self.pixels.extend(
            data.chunks_exact(self.channels)
                .map(|p| rgb_to_rgbe([p[0], p[1], p[2]])),
        );
        self.encoded.clear();
        encode_scanline(&self.pixels, &mut self.planes, &mut self.encoded);
        self.out.write_all_named(&self.encoded)?;
        self.rows += 1;
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<()> {
        self.out.commit_rows(self.rows, self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(bytes: &[u8]) -> Result<(ImageInfo, Vec<f32>)> {
        decode_bytes(bytes, &Limits::default())
    }

    fn file(res: &str, data: &[u8]) -> Vec<u8> {
        let mut v = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n{res}\n").into_bytes();
        v.extend_from_slice(data);
        v
    }

    #[test]
    fn colr_color_hand_values() {
        // f = 2^(129-136) = 1/128: R = 128.5/128, G = 64.5/128, B = 32.5/128.
        assert_eq!(
            rgbe_to_rgb([128, 64, 32, 129]),
            [128.5 / 128.0, 64.5 / 128.0, 32.5 / 128.0]
        );
        // The same as decimals: 1.00390625, 0.50390625, 0.25390625.
        assert_eq!(rgbe_to_rgb([128, 64, 32, 129])[1], 0.503_906_25);
        // e = 128: f = 1/256, R = 128.5/256 = 0.501953125.
        assert_eq!(rgbe_to_rgb([128, 0, 255, 128])[0], 128.5 / 256.0);
        // m = 0 still gives half a step: 0.5/256.
        assert_eq!(rgbe_to_rgb([128, 0, 255, 128])[1], 0.001953125);
        // 255.5/256.
        assert_eq!(rgbe_to_rgb([128, 0, 255, 128])[2], 255.5 / 256.0);
        // e = 0 is black whatever the mantissas.
        assert_eq!(rgbe_to_rgb([200, 100, 50, 0]), [0.0; 3]);
    }

    #[test]
    fn table_matches_reference_for_every_byte() {
        let t = exponent_table();
        for e in 0..=255u8 {
            for m in [0u8, 1, 127, 128, 200, 255] {
                let want = rgbe_to_rgb([m, m, m, e]);
                assert_eq!(pixel(&t, m, m, m, e), want, "m={m} e={e}");
            }
        }
    }

    #[test]
    fn setcolr_hand_values() {
        // 1.0 = 0.5·2^1: e = 1, scale 2^7: R = 128; 0.5·128 = 64; 0.25·128 = 32; byte 129.
        assert_eq!(rgb_to_rgbe([1.0, 0.5, 0.25]), [128, 64, 32, 129]);
        // 3.0 = 0.75·2^2: scale 2^6: 192, and 1.0·64 = 64, byte 130.
        assert_eq!(rgb_to_rgbe([3.0, 1.0, 0.0]), [192, 64, 0, 130]);
        assert_eq!(rgb_to_rgbe([0.0, 0.0, 0.0]), [0; 4]);
        assert_eq!(rgb_to_rgbe([1e-33, 0.0, 0.0]), [0; 4]);
        assert_eq!(rgb_to_rgbe([-1.0, f32::NAN, f32::INFINITY]), [0; 4]);
        assert_eq!(rgb_to_rgbe([-1.0, 1.0, f32::NAN]), [0, 128, 0, 129]);
        assert_eq!(rgb_to_rgbe([f32::MAX, 0.0, 0.0]), [255, 0, 0, 255]);
    }

    #[test]
    fn setcolr_round_trip_within_half_a_mantissa_step() {
        let mut x = 1e-30f32;
        while x < 1e30 {
            for rgb in [[x, x * 0.3, x * 0.01], [x * 0.9, x, x * 0.5], [0.0, 0.0, x]] {
                let back = rgbe_to_rgb(rgb_to_rgbe(rgb));
                let max = rgb[0].max(rgb[1]).max(rgb[2]);
                for c in 0..3 {
                    let err = (back[c] - rgb[c]).abs();
                    assert!(err <= max / 256.0 * 1.0001, "{rgb:?} -> {back:?}");
                }
            }
            x *= 1.37;
        }
    }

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

    fn expect_format_error(bytes: &[u8], needle: &str) {
        match decode(bytes) {
            Err(Error::Format { message, .. }) => {
                assert!(message.contains(needle), "{message:?} lacks {needle:?}")
            }
            other => panic!("expected a format error with {needle:?}, got {other:?}"),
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
    fn malformed_headers_are_errors() {
        expect_format_error(b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR", "not a Radiance file");
        expect_format_error(
            b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n",
            "ends inside the header",
        );
        expect_format_error(b"#?RADIANCE\n\n-Y 10 +Y 10\n", "bad resolution");
        expect_format_error(b"#?RADIANCE\n\n-Y 10 +X -10\n", "bad resolution");
        expect_format_error(b"#?RADIANCE\n\n-Y 10 +X 10", "truncated");
        expect_format_error(b"#?RADIANCE\nEXPOSURE=0\n\n-Y 1 +X 1\n", "EXPOSURE");
        expect_format_error(b"#?RADIANCE\nEXPOSURE=abc\n\n-Y 1 +X 1\n", "EXPOSURE");
        expect_format_error(b"#?RADIANCE\n\n-Y 0 +X 1\n", "empty");
        let long = vec![b'a'; (MAX_HEADER + 10) as usize];
        expect_format_error(&long, "longer than");
        assert!(matches!(
            decode(b"#?RADIANCE\nFORMAT=32-bit_rle_foo\n\n-Y 1 +X 1\n\0\0\0\0"),
            Err(Error::Unsupported { message, .. }) if message.contains("32-bit_rle_foo")
        ));
    }

    #[test]
    fn huge_dimensions_hit_the_limit() {
        let r = decode(b"#?RADIANCE\n\n-Y 1000000000 +X 1000000000\n");
        assert!(matches!(r, Err(Error::Limit { .. })), "{r:?}");
        let r = decode(b"#?RADIANCE\n\n+X 99999999999999999999 -Y 1\n");
        assert!(matches!(r, Err(Error::Format { .. })), "{r:?}");
    }

    #[test]
    fn exposure_and_notes() {
        let mut v =
            b"oconv x\nEXPOSURE=2\nEXPOSURE= 0.5e1\nCOLORCORR=1 1 1\n\n-Y 1 +X 1\n".to_vec();
        v.extend([128, 128, 128, 129]);
        let (info, _) = decode(&v).unwrap();
        assert_eq!(info.luminance_scale, Some(179.0 / 10.0));
        assert!(info.notes.iter().any(|(k, _)| k == "COLORCORR"));
    }

    #[test]
    fn standard_primaries_give_radiance_luminance_weights() {
        // Radiance's CIE_rf, CIE_gf, CIE_bf (color.h): .265074126, .670114631, .064811243,
        // which differ from the exact 1/3 white's weights in the fifth decimal.
        let m = rgb_to_xyz_matrix(&RADIANCE_PRIMARIES).unwrap();
        for (got, want) in m[1].iter().zip([0.265074126, 0.670114631, 0.064811243]) {
            assert!((got - want).abs() < 1e-4, "{:?}", m[1]);
        }
        // White (1, 1, 1) maps to equal-energy X = Y = Z = 1.
        for row in m {
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn xyze_is_converted_to_rgb() {
        // XYZ of RGB (1, 0, 0) in the standard primaries, encoded as XYZE.
        let m = rgb_to_xyz_matrix(&RADIANCE_PRIMARIES).unwrap();
        let xyz = [m[0][0] as f32, m[1][0] as f32, m[2][0] as f32];
        let mut v = b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 1\n".to_vec();
        let px = rgb_to_rgbe(xyz);
        v.extend(px);
        let (info, data) = decode(&v).unwrap();
        let exact = rgbe_to_rgb(px);
        let inv = invert3(&m).unwrap();
        for c in 0..3 {
            let want: f64 = (0..3).map(|k| inv[c][k] * f64::from(exact[k])).sum();
            assert!((f64::from(data[c]) - want).abs() < 1e-5, "{data:?}");
        }
        // Roughly red: within RGBE precision of (1, 0, 0).
        assert!((data[0] - 1.0).abs() < 0.02 && data[1].abs() < 0.02 && data[2].abs() < 0.02);
        assert!(info.notes.iter().any(|(k, _)| k == "XYZ to RGB"));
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
        dec.new_rle(&mut back, 300).unwrap();
        for c in 0..4 {
            assert_eq!(&back[c * 300..(c + 1) * 300], &plane[..]);
        }
    }
}
