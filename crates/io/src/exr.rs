//! OpenEXR reading on the `exr` crate's block API, and [`ExrWriter`].
//!
//! The reader seeks to each chunk through the part's offset table, so it yields rows top
//! first in any line order, keeping a band of about 64 lines (whole rows of chunks: 1, 16, 32
//! or 256 scanlines, or a row of tiles) plus at most one chroma line of look-ahead: memory
//! does not depend on the height, and every image streams (`info.streaming` is always
//! `true`; there is no whole-image fallback). Tiled files are read at level 0 (mip and rip
//! maps too).
//!
//! Parts without subsampled channels (nearly all files) take the fast path of `fast`:
//! chunks are read into recycled buffers and decompressed in parallel while the next ones are
//! read, each straight into its final interleaved rows (ZIP by libdeflate, PIZ by `piz`, B44
//! by `b44`, DWAA and DWAB by `dwa`); rows announced as skipped
//! ([`RowReader::announce_rows`], the sampler's pass 1) are not converted.
//! Subsampled channels (luminance/chroma files store RY and BY at ½×½) are decompressed
//! in `subsampled` rather than by the crate's image API, which refuses them.
//!
//! Modules: `select` chooses the part, layer and channels, `reader` opens a file in named
//! steps and serves rows, `chunk` finds and reads chunks, `fast` and `subsampled` decode
//! them.

mod chunk;
use crate::color;
pub mod b44;
pub mod dwa;
mod fast;
pub mod piz;
mod reader;
mod select;
mod subsampled;
mod writer;

pub use color::Primaries;
pub use writer::ExrWriter;

use crate::{atomic, Error, ImageInfo, OpenOptions, Result, RowReader};
use exr::meta::attribute::SampleType;
use exr::meta::MetaData;
use select::Mode;
use std::collections::VecDeque;
use std::io::{BufReader, Cursor};
use std::path::{Path, PathBuf};
use subsampled::Line;

/// Opens an OpenEXR file for streaming.
pub fn open(path: &Path, options: &OpenOptions) -> Result<Box<dyn RowReader>> {
    let file = atomic::open_file(path)?;
    Ok(Box::new(ExrReader::new(
        path,
        BufReader::new(file),
        options,
    )?))
}

/// Decodes a whole in-memory OpenEXR file (for fuzzing), through the same code as [`open`].
pub fn decode_bytes(bytes: &[u8], options: &OpenOptions) -> Result<(ImageInfo, Vec<f32>)> {
    let path = Path::new("<memory>");
    let mut reader = ExrReader::new(path, Cursor::new(bytes), options)?;
    let info = reader.info.clone();
    let len = info.row_len().saturating_mul(info.height);
    options
        .limits
        .check_alloc(path, (len as u64).saturating_mul(4))?;
    let mut data = vec![0.0f32; len];
    for row in data.chunks_exact_mut(info.row_len()) {
        reader.read_row(row)?;
    }
    Ok((info, data))
}

/// Maps the `exr` crate's errors onto this crate's, naming the file and, when known, the
/// byte offset of the chunk being read.
fn map_exr_error(path: &Path, error: exr::error::Error, at: Option<u64>) -> Error {
    use exr::error::Error as E;
    match error {
        E::NotSupported(m) => Error::unsupported(path, m.into_owned()),
        E::Invalid(m) => Error::format(path, format!("invalid OpenEXR data: {m}"), at),
        E::Io(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
            Error::truncated(path, "OpenEXR data", at)
        }
        E::Io(e) => Error::io(path, e),
        E::Aborted => Error::format(path, "decoding was aborted", at),
    }
}

/// A streaming OpenEXR row reader over any `Read + Seek` source.
pub struct ExrReader<R> {
    info: ImageInfo,
    path: PathBuf,
    src: R,
    meta: MetaData,
    part: usize,
    offsets: Vec<u64>,
    /// Header channel index of each slot.
    slots: Vec<usize>,
    /// Sampling `(x, y)` of each slot.
    sampling: Vec<(usize, usize)>,
    mode: Mode,
    alpha: Option<usize>,
    matrix: Option<[[f32; 3]; 3]>,
    /// Pixel height of a chunk row, and chunks per row (1 for scanlines).
    block_height: usize,
    blocks_across: usize,
    max_y_sampling: usize,
    lines: VecDeque<Line>,
    lines_start: usize,
    loaded_end: usize,
    next_block_row: usize,
    next_row: usize,
    scratch: Vec<Vec<f32>>,
    /// The fast path (no subsampling, RGB(A) or Y): chunks decoded straight into `band`,
    /// final rows `band_start..loaded_end` (empty once `read_rest_half` has decoded the rest
    /// into its caller's buffer).
    fast: Option<fast::Layout>,
    band: Vec<f32>,
    band_start: usize,
    /// Chunk buffers for reuse.
    pool: Vec<Vec<u8>>,
    /// The rows that will be read rather than skipped, when announced.
    wanted: Option<crate::RowFilter>,
}

impl<R> std::fmt::Debug for ExrReader<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExrReader")
            .field("info", &self.info)
            .field("part", &self.part)
            .field("next_row", &self.next_row)
            .finish_non_exhaustive()
    }
}

/// Lines decoded per batch: enough chunks to decompress in parallel, few enough that memory
/// stays a small multiple of one chunk row.
const BATCH_LINES: usize = 64;

fn invalid(message: &'static str) -> exr::error::Error {
    exr::error::Error::Invalid(message.into())
}

/// The first `n` bytes of `input`, which moves past them; `what` is the error's message when
/// fewer are left.
fn take<'a>(input: &mut &'a [u8], n: usize, what: &'static str) -> exr::error::Result<&'a [u8]> {
    if input.len() < n {
        return Err(invalid(what));
    }
    let (head, rest) = input.split_at(n);
    *input = rest;
    Ok(head)
}

/// The bits of the stored half sample at the start of `bytes`.
#[inline(always)]
fn half_bits(bytes: &[u8], little_endian: bool) -> u16 {
    let b = [bytes[0], bytes[1]];
    if little_endian {
        u16::from_le_bytes(b)
    } else {
        u16::from_ne_bytes(b)
    }
}

/// Converts one stored sample to `f32`.
// Always inlined: the fast path calls it per sample in a loop over one sample type.
#[inline(always)]
fn sample_to_f32(kind: SampleType, bytes: &[u8], little_endian: bool) -> f32 {
    match kind {
        SampleType::F16 => half::f16::from_bits(half_bits(bytes, little_endian)).to_f32(),
        SampleType::F32 | SampleType::U32 => {
            let b = [bytes[0], bytes[1], bytes[2], bytes[3]];
            let bits = if little_endian {
                u32::from_le_bytes(b)
            } else {
                u32::from_ne_bytes(b)
            };
            if kind == SampleType::F32 {
                f32::from_bits(bits)
            } else {
                bits as f32
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn garbage_is_a_format_error() {
        let r = decode_bytes(b"not an exr file at all", &OpenOptions::default());
        assert!(matches!(r, Err(Error::Format { .. })), "{r:?}");
    }
}
