//! Portable float map (`.pfm`): a streaming reader and a writer.
//!
//! A PFM file is `PF` (RGB) or `Pf` (grey), the width and height, and a scale whose sign
//! gives the byte order (negative: little-endian), as whitespace-separated text, one
//! whitespace byte, then `f32` samples with the bottom row first.

use crate::atomic::{self, AtomicFile};
use crate::{Error, ImageInfo, InputFormat, Limits, Result, Row, RowReader, RowWriter, SampleKind};
use std::fs::File;
use std::io::{self, Cursor, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Headers longer than this are not PFM files (real ones are under 30 bytes).
const MAX_HEADER: usize = 1 << 12;
/// How many bytes of rows the reader reads at once.
const CHUNK_BYTES: usize = 1 << 20;

/// What the header says.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Header {
    width: usize,
    height: usize,
    /// Samples per pixel in the file: 3 (`PF`) or 1 (`Pf`).
    file_channels: usize,
    little_endian: bool,
    scale: f64,
    /// Offset of the first sample.
    data_offset: u64,
}

/// Parses the header from the file's first bytes (`head`, all of them when the file is
/// shorter than [`MAX_HEADER`]) and checks the file is long enough for its samples.
fn parse_header(head: &[u8], file_len: u64, path: &Path, limits: &Limits) -> Result<Header> {
    let file_channels = match head {
        [b'P', b'F', ws, ..] if ws.is_ascii_whitespace() => 3,
        [b'P', b'f', ws, ..] if ws.is_ascii_whitespace() => 1,
        _ if head.len() < 3
            && (head.is_empty() || b"PF".starts_with(head) || b"Pf".starts_with(head)) =>
        {
            return Err(Error::truncated(
                path,
                "the header",
                Some(head.len() as u64),
            ))
        }
        _ => {
            return Err(Error::format(
                path,
                "not a PFM file (expected 'PF' or 'Pf' and whitespace)",
                Some(0),
            ))
        }
    };
    let complete = (head.len() as u64) == file_len;
    let mut pos = 2;
    // Each token ends at a whitespace byte; `#` starts a comment to the end of the line, as
    // in the other Netpbm formats.
    let mut token = |what: &str| -> Result<(&[u8], usize)> {
        loop {
            match head.get(pos) {
                Some(b) if b.is_ascii_whitespace() => pos += 1,
                Some(b'#') => {
                    while head.get(pos).is_some_and(|&b| b != b'\n') {
                        pos += 1;
                    }
                }
                _ => break,
            }
        }
        let start = pos;
        while head.get(pos).is_some_and(|b| !b.is_ascii_whitespace()) {
            pos += 1;
        }
        if pos == head.len() {
            return Err(if complete {
                Error::truncated(path, "the header", Some(pos as u64))
            } else {
                Error::format(
                    path,
                    format!("not a PFM file: no {what} in the first {MAX_HEADER} bytes"),
                    Some(start as u64),
                )
            });
        }
        Ok((&head[start..pos], start))
    };
    let dim = |(t, at): (&[u8], usize), what: &str| -> Result<u64> {
        std::str::from_utf8(t)
            .ok()
            .filter(|s| s.bytes().all(|b| b.is_ascii_digit()))
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| {
                Error::format(
                    path,
                    format!("{what} '{}' is not a number", String::from_utf8_lossy(t)),
                    Some(at as u64),
                )
            })
    };
    let width = dim(token("width")?, "width")?;
    let height = dim(token("height")?, "height")?;
    let (t, at) = token("scale")?;
    let scale = std::str::from_utf8(t)
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s != 0.0)
        .ok_or_else(|| {
            Error::format(
                path,
                format!(
                    "scale '{}' must be a non-zero number (its sign gives the byte order)",
                    String::from_utf8_lossy(t)
                ),
                Some(at as u64),
            )
        })?;
    limits.check_dimensions(path, width, height)?;
    let too_big = || Error::format(path, "image dimensions overflow this platform", None);
    let w = usize::try_from(width).map_err(|_| too_big())?;
    let h = usize::try_from(height).map_err(|_| too_big())?;
    let data_len = width
        .saturating_mul(height)
        .saturating_mul(file_channels as u64 * 4);
    // One whitespace byte ends the header; a `\r\n` counts as one when that makes the file
    // exactly the right length (a sample's first byte may well be `\n`).
    let mut data_offset = pos as u64 + 1;
    if head[pos] == b'\r'
        && head.get(pos + 1) == Some(&b'\n')
        && file_len.checked_sub(data_offset + 1) == Some(data_len)
    {
        data_offset += 1;
    }
    let present = file_len.saturating_sub(data_offset);
    if present < data_len {
        return Err(Error::format(
            path,
            format!(
                "file is truncated: {width}×{height}×{file_channels} samples need {data_len} \
                 bytes, {present} follow the header"
            ),
            Some(file_len),
        ));
    }
    Ok(Header {
        width: w,
        height: h,
        file_channels,
        little_endian: scale < 0.0,
        scale,
        data_offset,
    })
}

/// Converts one row of file samples to interleaved RGB.
fn convert_row(src: &[u8], dst: &mut [f32], file_channels: usize, little_endian: bool) {
    let sample = |b: &[u8]| {
        let b = [b[0], b[1], b[2], b[3]];
        if little_endian {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        }
    };
    if file_channels == 3 {
        for (d, s) in dst.iter_mut().zip(src.chunks_exact(4)) {
            *d = sample(s);
        }
    } else {
        for (d, s) in dst.chunks_exact_mut(3).zip(src.chunks_exact(4)) {
            d.fill(sample(s));
        }
    }
}

/// Streaming PFM reader, over a file or any other seekable byte source.
///
/// Rows come top row first: the reader reads the file's bottom-up rows in chunks of about
/// 1 MiB from the end backwards, so memory stays constant. Samples are returned as stored
/// (the header's |scale| is not applied, and non-finite values pass through).
pub struct PfmReader<R = File> {
    info: ImageInfo,
    src: R,
    header: Header,
    /// File rows `chunk_first .. chunk_first + chunk_rows` (file order, bottom row = 0).
    chunk: Vec<u8>,
    chunk_first: usize,
    chunk_rows: usize,
    rows_per_chunk: usize,
    next_row: usize,
}

impl PfmReader<File> {
    /// Opens `path`, parses the header and checks `limits`.
    pub fn open(path: &Path, limits: &Limits) -> Result<Self> {
        let file = atomic::open_file(path)?;
        PfmReader::from_reader(file, path.to_path_buf(), limits)
    }
}

impl<R: Read + Seek + Send> PfmReader<R> {
    /// Reads a PFM image from `reader`; `path` names it in `info` and in errors.
    pub fn from_reader(mut reader: R, path: PathBuf, limits: &Limits) -> Result<Self> {
        let io_err = |e: io::Error| Error::io(&path, e);
        let file_len = reader.seek(SeekFrom::End(0)).map_err(io_err)?;
        reader.seek(SeekFrom::Start(0)).map_err(io_err)?;
        let mut head = Vec::with_capacity(MAX_HEADER);
        (&mut reader)
            .take(MAX_HEADER as u64)
            .read_to_end(&mut head)
            .map_err(io_err)?;
        let header = parse_header(&head, file_len, &path, limits)?;
        let row_bytes = header.width * header.file_channels * 4;
        let rows_per_chunk = (CHUNK_BYTES / row_bytes).clamp(1, header.height);
        limits.check_alloc(&path, (rows_per_chunk * row_bytes) as u64)?;
        let mut notes = vec![
            (
                "channels".to_string(),
                if header.file_channels == 3 {
                    "RGB (PF)".to_string()
                } else {
                    "grey (Pf), replicated to RGB".to_string()
                },
            ),
            (
                "byte order".to_string(),
                if header.little_endian {
                    "little-endian (negative scale)".to_string()
                } else {
                    "big-endian (positive scale)".to_string()
                },
            ),
        ];
        notes.push((
            "scale".into(),
            format!(
                "{} (only its sign is used; |scale| is not applied to the samples)",
                header.scale
            ),
        ));
        Ok(PfmReader {
            info: ImageInfo {
                path,
                format: InputFormat::Pfm,
                width: header.width,
                height: header.height,
                channels: 3,
                luminance_scale: None,
                streaming: true,
                notes,
                decode_once: false,
                costly_decode: false,
                chunk_lines: 1,
                working: crate::color::WorkingSpace::Rec709,
            },
            src: reader,
            header,
            chunk: Vec::new(),
            chunk_first: 0,
            chunk_rows: 0,
            rows_per_chunk,
            next_row: 0,
        })
    }

    fn start_row(&self, dst_len: Option<usize>) -> Result<()> {
        if let Some(n) = dst_len {
            if n != self.info.row_len() {
                return Err(Error::usage(
                    &self.info.path,
                    format!(
                        "row buffer holds {n} values, a row has {}",
                        self.info.row_len()
                    ),
                ));
            }
        }
        if self.next_row >= self.info.height {
            return Err(Error::usage(
                &self.info.path,
                format!("all {} rows have been read", self.info.height),
            ));
        }
        Ok(())
    }

    /// Reads the chunk of file rows that ends with file row `last` (the next top-down row).
    fn load_chunk(&mut self, last: usize) -> Result<()> {
        let h = &self.header;
        let row_bytes = h.width * h.file_channels * 4;
        let rows = self.rows_per_chunk.min(last + 1);
        let first = last + 1 - rows;
        let offset = h.data_offset + (first as u64) * row_bytes as u64;
        self.chunk.resize(rows * row_bytes, 0);
        let path = &self.info.path;
        self.src
            .seek(SeekFrom::Start(offset))
            .map_err(|e| Error::io(path, e))?;
        self.src.read_exact(&mut self.chunk).map_err(|e| {
            if e.kind() == io::ErrorKind::UnexpectedEof {
                Error::truncated(path, "the pixel data (the file shrank)", Some(offset))
            } else {
                Error::io(path, e)
            }
        })?;
        self.chunk_first = first;
        self.chunk_rows = rows;
        Ok(())
    }
}

impl<R: Read + Seek + Send> RowReader for PfmReader<R> {
    fn info(&self) -> &ImageInfo {
        &self.info
    }

    fn read_row(&mut self, dst: &mut [f32]) -> Result<()> {
        self.start_row(Some(dst.len()))?;
        let file_row = self.info.height - 1 - self.next_row;
        if !(self.chunk_first..self.chunk_first + self.chunk_rows).contains(&file_row) {
            self.load_chunk(file_row)?;
        }
        let h = &self.header;
        let row_bytes = h.width * h.file_channels * 4;
        let src = &self.chunk[(file_row - self.chunk_first) * row_bytes..][..row_bytes];
        convert_row(src, dst, h.file_channels, h.little_endian);
        self.next_row += 1;
        Ok(())
    }

    fn skip_row(&mut self) -> Result<()> {
        self.start_row(None)?;
        self.next_row += 1;
        Ok(())
    }
}

/// Decodes a whole PFM image held in memory (the path reads `<memory>`), through the same
/// code as [`PfmReader`]: the entry point for fuzzing.
pub fn decode_bytes(bytes: &[u8], limits: &Limits) -> Result<(ImageInfo, Vec<f32>)> {
    let mut reader = PfmReader::from_reader(Cursor::new(bytes), PathBuf::from("<memory>"), limits)?;
    let info = reader.info().clone();
    let len = info.row_len() * info.height;
    limits.check_alloc(&info.path, (len as u64).saturating_mul(4))?;
    let mut data = vec![0.0f32; len];
    for row in data.chunks_exact_mut(info.row_len()) {
        reader.read_row(row)?;
    }
    Ok((info, data))
}

/// Writer of linear float rows as little-endian `PF` (alpha, when given, is dropped). Rows
/// arrive top first and are written in place, bottom-up, by seeking.
pub struct PfmWriter {
    out: AtomicFile,
    width: usize,
    height: usize,
    channels: usize,
    header_len: u64,
    rows: usize,
    buf: Vec<u8>,
}

impl PfmWriter {
    /// Creates the writer for `width × height` pixels of `channels` (3 or 4) values.
    pub fn create(path: &Path, width: usize, height: usize, channels: usize) -> Result<Self> {
        crate::check_output_shape(path, width, height, channels)?;
        let mut out = AtomicFile::create(path)?;
        let header = format!("PF\n{width} {height}\n-1.0\n");
        out.write_all_named(header.as_bytes())?;
        Ok(PfmWriter {
            out,
            width,
            height,
            channels,
            header_len: header.len() as u64,
            rows: 0,
            buf: Vec::with_capacity(width * 12),
        })
    }
}

impl RowWriter for PfmWriter {
    fn sample_kind(&self) -> SampleKind {
        SampleKind::F32
    }

    fn write_row(&mut self, row: Row<'_>) -> Result<()> {
        let path = self.out.target();
        let data = crate::float_row(
            path,
            "PFM",
            row,
            (self.width, self.channels),
            (self.rows, self.height),
        )?;
        self.buf.clear();
        for px in data.chunks_exact(self.channels) {
            for v in &px[..3] {
                self.buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        let row_bytes = (self.width * 12) as u64;
        let file_row = (self.height - 1 - self.rows) as u64;
        self.out
            .seek(SeekFrom::Start(self.header_len + file_row * row_bytes))?;
        self.out.write_all_named(&self.buf)?;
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

    fn pfm(header: &str, samples: &[f32], le: bool) -> Vec<u8> {
        let mut v = header.as_bytes().to_vec();
        for s in samples {
            v.extend(if le { s.to_le_bytes() } else { s.to_be_bytes() });
        }
        v
    }

    #[test]
    fn rows_come_top_first_in_both_byte_orders() {
        // File order is bottom row first: [1 2 3][4 5 6] is the bottom row of a 1×2 image.
        let s = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let le = decode(&pfm("PF\n1 2\n-1.0\n", &s, true)).unwrap();
        let be = decode(&pfm("PF\n1 2\n1.0\n", &s, false)).unwrap();
        assert_eq!(le.1, [4.0, 5.0, 6.0, 1.0, 2.0, 3.0]);
        assert_eq!(be.1, le.1);
        assert_eq!((le.0.width, le.0.height, le.0.channels), (1, 2, 3));
        assert_eq!(le.0.luminance_scale, None);
    }

    #[test]
    fn greyscale_is_replicated() {
        let (_, d) = decode(&pfm("Pf\n2 1\n-1\n", &[0.25, 8.0], true)).unwrap();
        assert_eq!(d, [0.25, 0.25, 0.25, 8.0, 8.0, 8.0]);
    }

    #[test]
    fn odd_whitespace_comments_and_crlf() {
        let s = [1.5, -2.0, f32::INFINITY];
        let (_, d) = decode(&pfm("PF\r\n  1 \t 1\r\n# c\n-2.5\r\n", &s, true)).unwrap();
        assert_eq!(d, s);
        // A first sample byte of '\n' after a single '\r' is data, not whitespace.
        let mut v = b"PF 1 1 -1\r".to_vec();
        v.extend([b'\n', 0, 0, 0]);
        v.extend(1.0f32.to_le_bytes());
        v.extend(2.0f32.to_le_bytes());
        let (_, d) = decode(&v).unwrap();
        assert_eq!(d[0], f32::from_le_bytes([b'\n', 0, 0, 0]));
        assert_eq!(&d[1..], [1.0, 2.0]);
    }

    #[test]
    fn malformed_headers_are_errors() {
        let one = [0.0f32; 3];
        for (bytes, needle) in [
            (pfm("PF\n1 1\n0\n", &one, true), "non-zero"),
            (pfm("PF\n1 1\nabc\n", &one, true), "non-zero"),
            (pfm("PF\n1 1\nnan\n", &one, true), "non-zero"),
            (pfm("PF\n-1 1\n-1\n", &one, true), "not a number"),
            (pfm("PF\n0 1\n-1\n", &one, true), "empty"),
            (pfm("PF\n2 1\n-1\n", &one, true), "truncated"),
            (b"PF\n1 1".to_vec(), "truncated"),
            (b"PF".to_vec(), "truncated"),
            (b"P6\n1 1\n255\n".to_vec(), "not a PFM"),
            (
                [b"PF ".to_vec(), vec![b' '; MAX_HEADER]].concat(),
                "no width",
            ),
        ] {
            match decode(&bytes) {
                Err(Error::Format { message, .. }) => {
                    assert!(message.contains(needle), "{message:?} lacks {needle:?}")
                }
                other => panic!("expected an error with {needle:?}, got {other:?}"),
            }
        }
    }

    #[test]
    fn huge_dimensions_hit_the_limit() {
        let r = decode(b"PF\n1000000000 1000000000\n-1\n");
        assert!(matches!(r, Err(Error::Limit { .. })), "{r:?}");
        // Within the limits but far larger than the file: truncated, before allocating.
        let r = decode(b"PF\n20000 20000\n-1\n");
        assert!(matches!(r, Err(Error::Format { .. })), "{r:?}");
    }

    #[test]
    fn chunked_reading_crosses_chunk_boundaries() {
        // 30000 × 40 RGB rows are 360 000 bytes: 2 rows a chunk, 20 chunks.
        let (w, h) = (30000, 40);
        let samples: Vec<f32> = (0..w * h * 3).map(|i| i as f32).collect();
        let bytes = pfm(&format!("PF\n{w} {h}\n-1.0\n"), &samples, true);
        let (_, d) = decode(&bytes).unwrap();
        for top in 0..h {
            let file_row = h - 1 - top;
            assert_eq!(d[top * w * 3], (file_row * w * 3) as f32, "row {top}");
        }
    }
}
