//! HDR and LDR image formats for hdrtm.
//!
//! Readers decode Radiance RGBE, OpenEXR and PFM into interleaved linear `f32` RGB or RGBA
//! rows, top row first, through the [`RowReader`] trait, so that callers can stream an
//! image of any height in memory proportional to its width. Writers take rows of display
//! values through [`RowWriter`] and write to a temporary file that is renamed into place only
//! when the last row is written ([`atomic`]), so a failure never leaves a partial output.
//!
//! Every size read from a header is checked against [`Limits`] before anything is allocated.
#![forbid(unsafe_code)]

pub mod atomic;
pub mod color;
mod error;
pub mod exr;
mod format;
pub mod gainmap;
pub mod ldr;
mod limits;
pub mod pfm;
mod png_strips;
pub mod read_ahead;
pub mod rgbe;
pub mod space;

pub use error::{Error, Result};
pub use format::{
    create_writer, detect_format, formats_markdown, open, open_bytes, read_all_bounded, read_image,
    FormatSupport, InputFormat, OpenOptions, OutputFormat, OutputOptions, PngCompression, FORMATS,
};
pub use limits::Limits;
pub use space::OutputSpace;

use std::path::PathBuf;

/// What a reader knows about an image before any pixel is decoded.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageInfo {
    /// The file the image comes from.
    pub path: PathBuf,
    /// The container format.
    pub format: InputFormat,
    /// Width in pixels (of the data window, for OpenEXR).
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Channels per pixel in the decoded rows: 3 (RGB) or 4 (RGBA, alpha last).
    pub channels: usize,
    /// The luminance scale `k` (cd/m² per unit of the file) that the file itself implies:
    /// `179 / product(EXPOSURE)` for RGBE with `EXPOSURE=` lines, the `whiteLuminance`
    /// attribute for OpenEXR; `None` when the file says nothing (callers then use 179).
    pub luminance_scale: Option<f64>,
    /// Whether [`RowReader::read_row`] streams from the file (`true`) or serves rows from a
    /// buffer the reader had to decode whole (orientations that transpose or flip vertically,
    /// tiled EXR without a line order, ...).
    pub streaming: bool,
    /// Human-readable facts about the file worth showing with `--verbose` (compression,
    /// orientation, the part or layer chosen, ...), as `(key, value)` pairs.
    pub notes: Vec<(String, String)>,
    /// Whether decoding costs much more than holding the result: OpenEXR whose compression
    /// goes through a costly decoder (ZIP, ZIPS, PIZ, PXR24, B44, B44A, DWA: all but NONE
    /// and RLE) and whose every value is exactly a binary16 (half channels, no colour
    /// conversion).
    /// A two-pass tool then decodes once and holds the rows as `f16` (lossless, half the
    /// bytes of `f32`) when they fit its memory budget, instead of decoding twice
    /// ([`ImageInfo::half_bytes`]).
    pub decode_once: bool,
    /// Whether decoding costs much more than holding the result, whatever the sample type
    /// (OpenEXR through a costly decoder with a fast path, [`ImageInfo::decode_once`] without
    /// its half-only condition), and the reader, told which rows will be read
    /// ([`RowReader::announce_rows`]), skips chunks holding none of them without decoding
    /// them. A two-pass tool that streams such an image can then hold the first rows of
    /// pass 1 and decode only the rest again.
    pub costly_decode: bool,
    /// Lines of the file decoded together: an OpenEXR chunk's (1 to 256 for scanlines, the
    /// tile height for tiles); 1 for the formats read row by row.
    pub chunk_lines: usize,
    /// The primaries of the decoded rows: Rec. 709, or linear Rec. 2020 when the reader was
    /// asked for a wide working space and the file's primaries reach outside Rec. 709
    /// ([`OpenOptions::wide_working`]).
    pub working: color::WorkingSpace,
}

impl ImageInfo {
    /// Bytes of the whole image held as `f16`.
    pub fn half_bytes(&self) -> u64 {
        (self.row_len() as u64)
            .saturating_mul(self.height as u64)
            .saturating_mul(2)
    }

    /// Number of `f32` values in one decoded row.
    pub fn row_len(&self) -> usize {
        self.width * self.channels
    }

    /// Whether a two-pass tool should stream this image rather than decode it into memory:
    /// above 2 megapixels, in every format (decoding twice costs less than holding the image:
    /// pass 1 converts only the sampled rows, and pass 2's decoding overlaps with mapping and
    /// encoding). Never for readers that buffer the whole image anyway.
    pub fn prefers_streaming(&self) -> bool {
        self.streaming && self.width.saturating_mul(self.height) > STREAMING_PIXELS
    }
}

/// Above this many pixels, [`ImageInfo::prefers_streaming`].
pub const STREAMING_PIXELS: usize = 2 << 20;

/// Which rows (by index) a caller of [`RowReader::announce_rows`] will read.
pub type RowFilter = std::sync::Arc<dyn Fn(usize) -> bool + Send + Sync>;

/// A source of decoded rows, top row first.
pub trait RowReader: Send {
    /// The image's size, channels and metadata.
    fn info(&self) -> &ImageInfo;

    /// Decodes the next row into `dst`, which must hold exactly `info().row_len()` values,
    /// as linear `f32` RGB(A) interleaved. Calling it more than `height` times is an error.
    fn read_row(&mut self, dst: &mut [f32]) -> Result<()>;

    /// Decodes the next `dst.len() / row_len` rows into `dst`, which must hold whole rows, as
    /// [`RowReader::read_row`] would one after the other (the same values, the same errors
    /// for rows not announced). The OpenEXR reader decodes the whole chunks among them
    /// straight into `dst`, through a window of chunks in flight, with no band of rows
    /// between; the default reads row by row.
    fn read_rows(&mut self, dst: &mut [f32]) -> Result<()> {
        let row = self.info().row_len();
        if row == 0 || !dst.len().is_multiple_of(row) {
            return Err(Error::usage(
                &self.info().path,
                format!(
                    "the row buffer holds {} values, not rows of {row}",
                    dst.len()
                ),
            ));
        }
        dst.chunks_exact_mut(row).try_for_each(|r| self.read_row(r))
    }

    /// Announces which rows will be read: rows for which `wanted` is false will only be
    /// skipped ([`RowReader::skip_row`]), never read, so a reader that decodes blocks of rows
    /// may leave them unconverted (reading one is then an error). Call it before the first
    /// row; the default ignores it.
    fn announce_rows(&mut self, wanted: RowFilter) {
        let _ = wanted;
    }

    /// Skips the next row without converting it. Formats that must still decode it (RLE)
    /// do so; the default decodes into a scratch buffer.
    fn skip_row(&mut self) -> Result<()> {
        let mut scratch = vec![0.0; self.info().row_len()];
        self.read_row(&mut scratch)
    }

    /// Decodes every row not read yet into `dst`, which must hold exactly that many rows, as
    /// `f16` (the file's values for half data, rounded otherwise; a NaN stays a NaN, its
    /// payload the file's where the reader copies the bits), calling `progress` with the rows
    /// decoded so far now and then (not necessarily the last count). For a picture held
    /// compactly between two passes: the OpenEXR reader decodes half chunks straight into
    /// `dst`, with no `f32` rows between; the default converts the rows
    /// [`RowReader::read_row`] gives, so after [`RowReader::announce_rows`] it fails on the
    /// first row not announced. A `dst` of a wrong size is an error (the default, which does
    /// not know how many rows are left, checks whole rows only, before reading any).
    fn read_rest_half(
        &mut self,
        dst: &mut [half::f16],
        progress: &mut dyn FnMut(usize),
    ) -> Result<()> {
        read_rest_half_by_rows(self, dst, progress)
    }
}

/// [`RowReader::read_rest_half`] through [`RowReader::read_row`], row by row.
pub(crate) fn read_rest_half_by_rows<R: RowReader + ?Sized>(
    reader: &mut R,
    dst: &mut [half::f16],
    progress: &mut dyn FnMut(usize),
) -> Result<()> {
    use half::slice::HalfFloatSliceExt;
    let row_len = reader.info().row_len();
    if row_len == 0 {
        return Ok(());
    }
    if !dst.len().is_multiple_of(row_len) {
        return Err(Error::usage(
            &reader.info().path,
            "the half buffer does not hold whole rows",
        ));
    }
    let mut row = vec![0.0; row_len];
    for (i, d) in dst.chunks_exact_mut(row_len).enumerate() {
        reader.read_row(&mut row)?;
        d.convert_from_f32_slice(&row);
        if i % 64 == 63 {
            progress(i + 1);
        }
    }
    Ok(())
}

/// The sample type a writer wants its rows in: core's, so that a mapped row and a written
/// row are one vocabulary.
pub use hdrtm_core::SampleKind;

/// One row of output samples, interleaved, `width * channels` long.
#[derive(Debug, Clone, Copy)]
pub enum Row<'a> {
    /// 8-bit samples.
    U8(&'a [u8]),
    /// 16-bit samples.
    U16(&'a [u16]),
    /// Linear float samples.
    F32(&'a [f32]),
}

impl<'a> Row<'a> {
    /// The samples of `m` in `range` (a row or rows of a mapped buffer).
    pub fn of(m: &'a hdrtm_core::Mapped, range: std::ops::Range<usize>) -> Row<'a> {
        use hdrtm_core::Mapped;
        match m {
            Mapped::U8(v) => Row::U8(&v[range]),
            Mapped::U16(v) => Row::U16(&v[range]),
            Mapped::F32(v) => Row::F32(&v[range]),
        }
    }

    /// The sample type.
    pub fn kind(&self) -> SampleKind {
        match self {
            Row::U8(_) => SampleKind::U8,
            Row::U16(_) => SampleKind::U16,
            Row::F32(_) => SampleKind::F32,
        }
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        match self {
            Row::U8(v) => v.len(),
            Row::U16(v) => v.len(),
            Row::F32(v) => v.len(),
        }
    }

    /// Whether no samples are held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The samples in `range`.
    pub fn slice(&self, range: std::ops::Range<usize>) -> Row<'a> {
        match *self {
            Row::U8(v) => Row::U8(&v[range]),
            Row::U16(v) => Row::U16(&v[range]),
            Row::F32(v) => Row::F32(&v[range]),
        }
    }
}

/// A sink of rows, top row first, that becomes a file only when [`RowWriter::finish`]
/// succeeds. Dropping a writer without finishing removes its temporary file.
pub trait RowWriter: Send {
    /// The sample type [`RowWriter::write_row`] expects.
    fn sample_kind(&self) -> SampleKind;
    /// Appends one row.
    fn write_row(&mut self, row: Row<'_>) -> Result<()>;
    /// Writes what is buffered, flushes, and renames the temporary file onto the target.
    fn finish(self: Box<Self>) -> Result<()>;
}

/// The writers' shared check of what they are asked to create: a non-empty image of 3 or 4
/// channels.
pub(crate) fn check_output_shape(
    path: &std::path::Path,
    width: usize,
    height: usize,
    channels: usize,
) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(Error::usage(path, "cannot write an empty image"));
    }
    if channels != 3 && channels != 4 {
        return Err(Error::usage(
            path,
            format!("{channels} channels: expected 3 or 4"),
        ));
    }
    Ok(())
}

/// The samples of `row` for a writer of linear floats (`format` names it in errors), after
/// checking that it holds `width × channels` values and that row `rows` still fits in
/// `height`: the shared checks of the PFM and RGBE writers.
pub(crate) fn float_row<'a>(
    path: &std::path::Path,
    format: &str,
    row: Row<'a>,
    (width, channels): (usize, usize),
    (rows, height): (usize, usize),
) -> Result<&'a [f32]> {
    let Row::F32(data) = row else {
        return Err(Error::usage(
            path,
            format!("the {format} writer takes f32 rows"),
        ));
    };
    if data.len() != width * channels {
        return Err(Error::usage(
            path,
            format!(
                "row has {} values, expected {} ({width} × {channels})",
                data.len(),
                width * channels
            ),
        ));
    }
    if rows >= height {
        return Err(Error::usage(
            path,
            format!("more than the {height} rows of the image"),
        ));
    }
    Ok(data)
}
