//! OpenEXR reading on the `exr` crate's block API, and [`ExrWriter`].
//!
//! The reader seeks to each chunk through the part's offset table, so it yields rows top
//! first in any line order, keeping a band of about 64 lines (whole rows of chunks: 1, 16, 32
//! or 256 scanlines, or a row of tiles) plus at most one chroma line of look-ahead: memory
//! does not depend on the height, and every image streams (`info.streaming` is always
//! `true`; there is no whole-image fallback). Tiled files are read at level 0 (mip and rip
//! maps too).
//!
//! Parts without subsampled channels (nearly all files) take the fast path of [`fast`]:
//! chunks are read into recycled buffers and decompressed in parallel while the next ones are
//! read, each straight into its final interleaved rows (ZIP by libdeflate); rows announced
//! as skipped ([`RowReader::announce_rows`], the sampler's pass 1) are not converted.
//! Subsampled channels (luminance/chroma files store RY and BY at ½×½) are decompressed
//! here rather than by the crate's image API, which refuses them; see [`decode_block`].

mod color;
mod fast;
mod writer;

pub use color::Primaries;
pub use writer::ExrWriter;

use crate::{atomic, Error, ImageInfo, InputFormat, OpenOptions, Result, RowReader};
use exr::block::chunk::{
    CompressedBlock, CompressedScanLineBlock, CompressedTileBlock, TileCoordinates,
};
use exr::compression::Compression;
use exr::math::Vec2;
use exr::meta::attribute::{ChannelDescription, ChannelList, IntegerBounds, LineOrder, SampleType};
use exr::meta::header::Header;
use exr::meta::{BlockDescription, MetaData};
use rayon::prelude::*;
use std::collections::VecDeque;
use std::io::{BufReader, Cursor, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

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

/// Counts the bytes the header parser consumes, to find the offset tables after it.
struct Counting<'a, R> {
    inner: &'a mut R,
    pos: u64,
}

impl<R: Read> Read for Counting<'_, R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.pos += n as u64;
        Ok(n)
    }
}

/// How the selected channels become RGB.
#[derive(Debug, Clone, Copy)]
enum Mode {
    /// R, G, B slots; a missing one reads as 0 (as OpenEXR's `RgbaInputFile` does).
    Rgb([Option<usize>; 3]),
    /// Luminance only, replicated to RGB.
    Luma(usize),
    /// Luminance and chroma, converted with OpenEXR's `YCAtoRGB` and weights `yw`.
    LumaChroma {
        y: usize,
        ry: Option<usize>,
        by: Option<usize>,
        yw: [f32; 3],
    },
}

/// One decoded scanline: per slot, the channel's samples on this line (empty where the
/// channel is subsampled and has no samples on it).
#[derive(Debug)]
struct Line {
    samples: Vec<Vec<f32>>,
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
    /// final rows `band_start..loaded_end`.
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

/// Splits `layer.name` into its layer (or view) prefix and base name.
fn split_name(name: &str) -> (&str, &str) {
    name.rsplit_once('.').unwrap_or(("", name))
}

/// The layers of a part in order of first appearance, with their base channel names.
fn layers_of(header: &Header) -> Vec<(String, Vec<String>)> {
    let mut layers: Vec<(String, Vec<String>)> = Vec::new();
    for channel in &header.channels.list {
        let name = channel.name.to_string();
        let (prefix, base) = split_name(&name);
        match layers.iter_mut().find(|(p, _)| p == prefix) {
            Some((_, bases)) => bases.push(base.to_string()),
            None => layers.push((prefix.to_string(), vec![base.to_string()])),
        }
    }
    layers
}

fn is_usable(bases: &[String]) -> bool {
    bases
        .iter()
        .any(|b| matches!(b.as_str(), "R" | "G" | "B" | "Y"))
}

/// The default layer of a part: the un-prefixed one if it has colour, else the first that does.
fn default_layer(header: &Header) -> Option<String> {
    let layers = layers_of(header);
    layers
        .iter()
        .find(|(p, b)| p.is_empty() && is_usable(b))
        .or_else(|| layers.iter().find(|(_, b)| is_usable(b)))
        .map(|(p, _)| p.clone())
}

fn part_name(header: &Header) -> Option<String> {
    header
        .own_attributes
        .layer_name
        .as_ref()
        .map(|t| t.to_string())
}

/// A description of every part and its layers, for error messages.
fn describe_parts(headers: &[Header]) -> String {
    headers
        .iter()
        .enumerate()
        .map(|(i, h)| {
            let layers: Vec<String> = layers_of(h)
                .iter()
                .map(|(p, b)| {
                    let p = if p.is_empty() {
                        "(default)"
                    } else {
                        p.as_str()
                    };
                    format!("{p} [{}]", b.join(","))
                })
                .collect();
            let name = part_name(h).map(|n| format!(" '{n}'")).unwrap_or_default();
            format!("part {i}{name}: layers {}", layers.join(", "))
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Chooses the part and layer: `selection` is a part index, a part name or a layer/view
/// prefix (the first view of a `multiView` file also names the un-prefixed channels).
fn select(path: &Path, headers: &[Header], selection: Option<&str>) -> Result<(usize, String)> {
    let no_colour = |i: usize| {
        Error::unsupported(
            path,
            format!(
                "part {i} has no R, G, B or Y channels (available: {})",
                describe_parts(headers)
            ),
        )
    };
    let Some(sel) = selection else {
        return headers
            .iter()
            .enumerate()
            .find_map(|(i, h)| default_layer(h).map(|l| (i, l)))
            .ok_or_else(|| no_colour(0));
    };
    let whole_part = |i: usize| {
        default_layer(&headers[i])
            .map(|l| (i, l))
            .ok_or_else(|| no_colour(i))
    };
    if let Ok(i) = sel.parse::<usize>() {
        if i < headers.len() {
            return whole_part(i);
        }
    }
    if let Some(i) = headers
        .iter()
        .position(|h| part_name(h).as_deref() == Some(sel))
    {
        return whole_part(i);
    }
    for (i, h) in headers.iter().enumerate() {
        let layers = layers_of(h);
        if layers.iter().any(|(p, _)| p == sel) {
            return Ok((i, sel.to_string()));
        }
        let first_view = h.shared_attributes.other.iter().find_map(|(k, v)| {
            use exr::meta::attribute::AttributeValue;
            match (k.to_string().as_str(), v) {
                ("multiView", AttributeValue::TextVector(views)) => {
                    views.first().map(|t| t.to_string())
                }
                _ => None,
            }
        });
        let first_view = first_view.or_else(|| {
            h.own_attributes
                .multi_view_names
                .as_ref()
                .and_then(|v| v.first().map(|t| t.to_string()))
        });
        if first_view.as_deref() == Some(sel) && layers.iter().any(|(p, _)| p.is_empty()) {
            return Ok((i, String::new()));
        }
    }
    Err(Error::usage(
        path,
        format!(
            "no OpenEXR part, view or layer '{sel}' (select by part index, part name or layer prefix; available: {})",
            describe_parts(headers)
        ),
    ))
}

/// Number of `i` in `start..start + len` with `i % step == 0` (`start ≥ 0`).
fn sample_count(start: usize, len: usize, step: usize) -> usize {
    (start + len).div_ceil(step) - start.div_ceil(step)
}

fn bounds_text(b: IntegerBounds) -> String {
    let end = b.max();
    format!(
        "({}, {}) – ({}, {})",
        b.position.x(),
        b.position.y(),
        end.x(),
        end.y()
    )
}

fn primaries_of(header: &Header) -> Option<Primaries> {
    header.shared_attributes.chromaticities.map(|c| Primaries {
        red: [f64::from(c.red.x()), f64::from(c.red.y())],
        green: [f64::from(c.green.x()), f64::from(c.green.y())],
        blue: [f64::from(c.blue.x()), f64::from(c.blue.y())],
        white: [f64::from(c.white.x()), f64::from(c.white.y())],
    })
}

impl<R: Read + Seek> ExrReader<R> {
    /// Reads the headers and offset table of `src` and prepares to stream rows.
    pub fn new(path: &Path, mut src: R, options: &OpenOptions) -> Result<Self> {
        let mut counting = Counting {
            inner: &mut src,
            pos: 0,
        };
        let meta = MetaData::read_from_buffered(&mut counting, false)
            .map_err(|e| map_exr_error(path, e, None))?;
        let headers_end = counting.pos;

        // The crate's validation refuses any subsampling; check sampling here, then let it
        // validate everything else on a copy with unit sampling.
        for header in &meta.headers {
            let window = header.data_window();
            for c in &header.channels.list {
                let (sx, sy) = (c.sampling.x(), c.sampling.y());
                if sx == 0 || sy == 0 {
                    return Err(Error::format(
                        path,
                        format!("channel {} has zero sampling", c.name),
                        None,
                    ));
                }
                if (sx, sy) != (1, 1) {
                    let aligned = window.position.x().rem_euclid(sx as i32) == 0
                        && window.position.y().rem_euclid(sy as i32) == 0
                        && window.size.x() % sx == 0
                        && window.size.y() % sy == 0;
                    if !aligned {
                        return Err(Error::format(
                            path,
                            format!(
                                "channel {}'s sampling {sx}×{sy} does not divide the data window",
                                c.name
                            ),
                            None,
                        ));
                    }
                    if header.blocks.has_tiles() || header.deep {
                        return Err(Error::format(
                            path,
                            format!("channel {} is subsampled in a tiled or deep part", c.name),
                            None,
                        ));
                    }
                }
            }
        }
        let mut unit = meta.headers.clone();
        for header in unit.iter_mut() {
            for c in header.channels.list.iter_mut() {
                c.sampling = Vec2(1, 1);
            }
        }
        MetaData::validate(&unit, false).map_err(|e| map_exr_error(path, e, None))?;
        drop(unit);

        let (part, layer) = select(path, &meta.headers, options.exr_part.as_deref())?;
        let header = &meta.headers[part];
        if header.deep {
            return Err(Error::unsupported(path, "deep OpenEXR data"));
        }
        let (width, height) = (header.layer_size.x(), header.layer_size.y());
        options
            .limits
            .check_dimensions(path, width as u64, height as u64)?;

        // Channels of the chosen layer, by base name.
        let mut slots = Vec::new();
        let mut sampling = Vec::new();
        let mut by_name = std::collections::HashMap::new();
        let mut names = Vec::new();
        for (index, c) in header.channels.list.iter().enumerate() {
            let full = c.name.to_string();
            let (prefix, base) = split_name(&full);
            if prefix != layer {
                continue;
            }
            if matches!(base, "R" | "G" | "B" | "A" | "Y" | "RY" | "BY") {
                by_name.insert(base.to_string(), slots.len());
                slots.push(index);
                sampling.push((c.sampling.x(), c.sampling.y()));
            }
            let kind = match c.sample_type {
                SampleType::F16 => "half",
                SampleType::F32 => "float",
                SampleType::U32 => "uint",
            };
            let sub = if (c.sampling.x(), c.sampling.y()) != (1, 1) {
                format!(" {}×{}", c.sampling.x(), c.sampling.y())
            } else {
                String::new()
            };
            names.push(format!("{full} ({kind}{sub})"));
        }
        let get = |n: &str| by_name.get(n).copied();
        let mut notes = vec![
            ("compression".to_string(), header.compression.to_string()),
            (
                "part".to_string(),
                match part_name(header) {
                    Some(n) => format!("{part} '{n}' of {}", meta.headers.len()),
                    None => format!("{part} of {}", meta.headers.len()),
                },
            ),
            (
                "layer".to_string(),
                if layer.is_empty() {
                    "(default)".to_string()
                } else {
                    layer.clone()
                },
            ),
            ("channels".to_string(), names.join(", ")),
            ("data window".to_string(), bounds_text(header.data_window())),
            (
                "display window".to_string(),
                bounds_text(header.shared_attributes.display_window),
            ),
            (
                "line order".to_string(),
                match header.line_order {
                    LineOrder::Increasing => "increasing y",
                    LineOrder::Decreasing => "decreasing y (rows reordered top first)",
                    LineOrder::Unspecified => "unspecified (rows read top first)",
                }
                .to_string(),
            ),
        ];
        if let BlockDescription::Tiles(t) = header.blocks {
            notes.push((
                "tiles".to_string(),
                format!(
                    "{}×{}, {:?} (level 0 read)",
                    t.tile_size.x(),
                    t.tile_size.y(),
                    t.level_mode
                ),
            ));
        }

        let primaries = primaries_of(header);
        let file_primaries = primaries.unwrap_or(color::REC709);
        let has_rgb = ["R", "G", "B"].iter().any(|n| get(n).is_some());
        let mode = if has_rgb {
            let rgb = [get("R"), get("G"), get("B")];
            let missing: Vec<&str> = ["R", "G", "B"]
                .iter()
                .zip(rgb)
                .filter(|(_, s)| s.is_none())
                .map(|(n, _)| *n)
                .collect();
            if !missing.is_empty() {
                notes.push((
                    "missing channels".to_string(),
                    format!("{} read as 0", missing.join(", ")),
                ));
            }
            Mode::Rgb(rgb)
        } else if let Some(y) = get("Y") {
            let (ry, by) = (get("RY"), get("BY"));
            if ry.is_none() && by.is_none() {
                Mode::Luma(y)
            } else {
                let yw = color::luminance_weights(&file_primaries).ok_or_else(|| {
                    Error::format(path, "the chromaticities attribute is degenerate", None)
                })?;
                notes.push((
                    "luminance/chroma".to_string(),
                    format!(
                        "Y, RY, BY → RGB (OpenEXR YCAtoRGB, Yw = {:.4}, {:.4}, {:.4}); subsampled chroma upsampled bilinearly",
                        yw[0], yw[1], yw[2]
                    ),
                ));
                Mode::LumaChroma {
                    y,
                    ry,
                    by,
                    yw: yw.map(|v| v as f32),
                }
            }
        } else {
            return Err(Error::unsupported(
                path,
                format!(
                    "layer has no R, G, B or Y channels (available: {})",
                    describe_parts(&meta.headers)
                ),
            ));
        };
        let alpha = get("A");
        let channels = if alpha.is_some() { 4 } else { 3 };

        let matrix = match (mode, primaries) {
            (Mode::Luma(_), _) | (_, None) => None,
            (_, Some(p)) if p.is_rec709() => None,
            (_, Some(p)) => {
                let m = color::to_rec709(&p).ok_or_else(|| {
                    Error::format(path, "the chromaticities attribute is degenerate", None)
                })?;
                notes.push((
                    "chromaticities".to_string(),
                    format!(
                        "converted to linear Rec.709 from R {:?} G {:?} B {:?} W {:?} (through XYZ, no chromatic adaptation)",
                        p.red, p.green, p.blue, p.white
                    ),
                ));
                Some(m.map(|row| row.map(|v| v as f32)))
            }
        };

        let luminance_scale = header
            .own_attributes
            .white_luminance
            .map(f64::from)
            .filter(|v| v.is_finite() && *v > 0.0);

        let (block_height, blocks_across) = match header.blocks {
            BlockDescription::ScanLines => (header.compression.scan_lines_per_block(), 1),
            BlockDescription::Tiles(t) => {
                if t.tile_size.x() == 0 || t.tile_size.y() == 0 {
                    return Err(Error::format(path, "tile size is zero", None));
                }
                (t.tile_size.y(), width.div_ceil(t.tile_size.x()))
            }
        };
        let block_rows = height.div_ceil(block_height);
        if block_rows.saturating_mul(blocks_across) > header.chunk_count {
            return Err(Error::format(
                path,
                "the chunk count does not cover the image",
                None,
            ));
        }
        let max_y_sampling = sampling.iter().map(|s| s.1).max().unwrap_or(1);

        // What one chunk row costs: decompressed bytes plus decoded lines (with look-ahead).
        let lines_held = (block_height as u64)
            .saturating_mul(2)
            .saturating_add(max_y_sampling as u64);
        let row_bytes = (width as u64).saturating_mul(
            (header.channels.bytes_per_pixel as u64)
                .saturating_add(4 * slots.len() as u64 + 4 * channels),
        );
        options
            .limits
            .check_alloc(path, lines_held.saturating_mul(row_bytes))?;
        let table_bytes = (header.chunk_count as u64).saturating_mul(8);
        options.limits.check_alloc(path, table_bytes)?;

        // Offset tables follow the headers, one per part, in part order.
        let before: u64 = meta.headers[..part]
            .iter()
            .map(|h| h.chunk_count as u64 * 8)
            .sum();
        let table_at = headers_end + before;
        src.seek(SeekFrom::Start(table_at))
            .map_err(|e| Error::io(path, e))?;
        let mut raw = vec![0u8; table_bytes as usize];
        src.read_exact(&mut raw).map_err(|e| {
            if e.kind() == std::io::ErrorKind::UnexpectedEof {
                Error::truncated(path, "the chunk offset table", Some(table_at))
            } else {
                Error::io(path, e)
            }
        })?;
        let offsets: Vec<u64> = raw
            .chunks_exact(8)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8-byte chunk")))
            .collect();

        let info = ImageInfo {
            path: path.to_path_buf(),
            format: InputFormat::Exr,
            width,
            height,
            channels: channels as usize,
            luminance_scale,
            streaming: true,
            notes,
        };
        let scratch = vec![vec![0.0f32; width]; slots.len()];
        let fast = if sampling.iter().all(|&s| s == (1, 1)) {
            let header_channel = |slot: Option<usize>| slot.map(|s| slots[s]);
            let sources = match mode {
                Mode::Rgb([r, g, b]) => Some([r, g, b].map(header_channel)),
                Mode::Luma(l) => Some([Some(l); 3].map(header_channel)),
                Mode::LumaChroma { .. } => None,
            };
            sources.map(|[r, g, b]| {
                fast::Layout::new(
                    header,
                    &[r, g, b, header_channel(alpha)],
                    channels as usize,
                    matrix,
                )
            })
        } else {
            None
        };
        Ok(ExrReader {
            info,
            path: path.to_path_buf(),
            src,
            meta,
            part,
            offsets,
            slots,
            sampling,
            mode,
            alpha,
            matrix,
            block_height,
            blocks_across,
            max_y_sampling,
            lines: VecDeque::new(),
            lines_start: 0,
            loaded_end: 0,
            next_block_row: 0,
            next_row: 0,
            scratch,
            fast,
            band: Vec::new(),
            band_start: 0,
            pool: Vec::new(),
            wanted: None,
        })
    }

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
}

impl<R: Read + Seek + Send> ExrReader<R> {
    /// Row `y` through the fast path: from the band, loading the next one when it runs out.
    fn fast_row(&mut self, layout: &fast::Layout, y: usize, dst: &mut [f32]) -> Result<()> {
        if self.wanted.as_ref().is_some_and(|w| !w(y)) {
            return Err(Error::usage(
                &self.path,
                format!("row {y} was announced as skipped"),
            ));
        }
        self.ensure_band(layout, y)?;
        let row = self.info.row_len();
        let at = (y - self.band_start) * row;
        dst.copy_from_slice(&self.band[at..at + row]);
        Ok(())
    }

    /// Loads the next band if row `y` is past the current one.
    fn ensure_band(&mut self, layout: &fast::Layout, y: usize) -> Result<()> {
        if y >= self.loaded_end {
            let k = self.next_block_row;
            let rows_left = self.info.height.div_ceil(self.block_height) - k;
            let n = BATCH_LINES
                .div_ceil(self.block_height)
                .clamp(1, rows_left.max(1));
            self.load_band(layout, k, n)?;
            self.next_block_row += n;
        }
        Ok(())
    }

    /// The fast path: decodes chunk rows `k0..k0 + n` into `band` (replacing it), each chunk
    /// straight into its rows. Chunks are decompressed in parallel (rayon) while the next
    /// ones are read; tiles are decoded into their own buffers first, then copied.
    fn load_band(&mut self, layout: &fast::Layout, k0: usize, n: usize) -> Result<()> {
        let height = self.info.height;
        let (row, channels) = (self.info.row_len(), self.info.channels);
        let (block_height, blocks_across) = (self.block_height, self.blocks_across);
        let y_first = k0 * block_height;
        let y_end = height.min((k0 + n) * block_height);
        let mut band = std::mem::take(&mut self.band);
        band.resize((y_end - y_first) * row, 0.0);
        let part = Part {
            path: &self.path,
            meta: &self.meta,
            part: self.part,
            offsets: &self.offsets,
            block_height: self.block_height,
        };
        let header = &self.meta.headers[self.part];
        let src = &mut self.src;
        let wanted = &self.wanted;
        let pool = std::sync::Mutex::new(std::mem::take(&mut self.pool));
        let tiles = std::sync::Mutex::new(Vec::new());
        // The first error by chunk index, so that the message does not depend on timing.
        let error = std::sync::Mutex::new(None::<(usize, Error)>);
        let fail = |index: usize, e: Error| {
            let mut slot = error.lock().unwrap_or_else(|p| p.into_inner());
            if slot.as_ref().is_none_or(|(i, _)| index < *i) {
                *slot = Some((index, e));
            }
        };
        rayon::scope(|scope| {
            let mut rows = band.chunks_mut(block_height * row);
            for k in k0..k0 + n {
                let band_rows = rows.next().expect("the band holds every chunk row");
                // Scanline chunks decode straight into their rows; tiles into their own.
                let mut band_rows = Some(band_rows).filter(|_| blocks_across == 1);
                for tx in 0..blocks_across {
                    let index = k * blocks_across + tx;
                    let buf = pool
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .pop()
                        .unwrap_or_default();
                    let chunk = part.read_chunk(src, index, (tx, k), buf);
                    let (mut data, bounds, at) = match chunk {
                        Ok(c) => c,
                        Err(e) => {
                            fail(index, e);
                            return;
                        }
                    };
                    let out = band_rows.take();
                    let (pool, tiles, fail) = (&pool, &tiles, &fail);
                    scope.spawn(move |_| {
                        let (bw, bh) = (bounds.size.x(), bounds.size.y());
                        let y0 = bounds.position.y() as usize;
                        let wanted = |j: usize| wanted.as_ref().is_none_or(|w| w(y0 + j));
                        let mut decode =
                            |dest| layout.decode_into(header, &mut data, bounds, dest, &wanted);
                        let decoded = match out {
                            Some(rows) => decode(fast::Dest {
                                out: rows,
                                stride: row,
                                x0: bounds.position.x() as usize,
                            }),
                            None => {
                                let mut tile = vec![0f32; bw * bh * channels];
                                let stride = bw * channels;
                                decode(fast::Dest {
                                    out: &mut tile,
                                    stride,
                                    x0: 0,
                                })
                                .map(|()| {
                                    let mut t = tiles.lock().unwrap_or_else(|p| p.into_inner());
                                    t.push((tile, bounds));
                                })
                            }
                        };
                        if let Err(e) = decoded {
                            fail(index, map_exr_error(part.path, e, Some(at)));
                        }
                        pool.lock().unwrap_or_else(|p| p.into_inner()).push(data);
                    });
                }
            }
        });
        self.pool = pool.into_inner().unwrap_or_else(|p| p.into_inner());
        if let Some((_, e)) = error.into_inner().unwrap_or_else(|p| p.into_inner()) {
            return Err(e);
        }
        for (tile, bounds) in tiles.into_inner().unwrap_or_else(|p| p.into_inner()) {
            let bx = bounds.position.x() as usize;
            let by = bounds.position.y() as usize - y_first;
            let len = bounds.size.x() * channels;
            for (j, src) in tile.chunks_exact(len.max(1)).enumerate() {
                let at = (by + j) * row + bx * channels;
                band[at..at + len].copy_from_slice(src);
            }
        }
        self.band = band;
        self.band_start = y_first;
        self.loaded_end = y_end;
        Ok(())
    }
}

/// What reading a chunk needs of the reader, borrowed apart from its source.
struct Part<'a> {
    path: &'a Path,
    meta: &'a MetaData,
    part: usize,
    offsets: &'a [u64],
    /// Lines in a row of chunks.
    block_height: usize,
}

impl Part<'_> {
    /// Reads chunk `index` of the part into `buf` (recycled: fresh buffers for every chunk
    /// cost page faults) and checks that it is the block expected there.
    fn read_chunk<R: Read + Seek>(
        &self,
        src: &mut R,
        index: usize,
        expect: (usize, usize),
        mut buf: Vec<u8>,
    ) -> Result<(Vec<u8>, IntegerBounds, u64)> {
        let at = *self.offsets.get(index).ok_or_else(|| {
            Error::format(
                self.path,
                format!("chunk {index} is missing from the offset table"),
                None,
            )
        })?;
        let failed = |e| map_exr_error(self.path, e, Some(at));
        src.seek(SeekFrom::Start(at))
            .map_err(|e| Error::io(self.path, e))?;
        let header = &self.meta.headers[self.part];
        let wrong = || {
            Error::format(
                self.path,
                format!("chunk {index} is not the block its offset table entry names"),
                Some(at),
            )
        };
        // The chunk's leading integers as the crate's `Chunk::read` reads them, the pixels
        // into `buf`.
        let mut int = || -> Result<i32> {
            let mut b = [0u8; 4];
            src.read_exact(&mut b).map_err(|e| {
                if e.kind() == std::io::ErrorKind::UnexpectedEof {
                    Error::truncated(self.path, "OpenEXR data", Some(at))
                } else {
                    Error::io(self.path, e)
                }
            })?;
            Ok(i32::from_le_bytes(b))
        };
        if self.meta.requirements.is_multilayer() && int()? != self.part as i32 {
            return Err(wrong());
        }
        let block = match header.blocks {
            BlockDescription::ScanLines => CompressedBlock::ScanLine(CompressedScanLineBlock {
                y_coordinate: int()?,
                compressed_pixels_le: Vec::new(),
            }),
            BlockDescription::Tiles(_) => {
                let [x, y, lx, ly] = [int()?, int()?, int()?, int()?];
                if x < 0 || y < 0 || lx < 0 || ly < 0 {
                    return Err(wrong());
                }
                CompressedBlock::Tile(CompressedTileBlock {
                    coordinates: TileCoordinates {
                        tile_index: Vec2(x as usize, y as usize),
                        level_index: Vec2(lx as usize, ly as usize),
                    },
                    compressed_pixels_le: Vec::new(),
                })
            }
        };
        let size = int()?;
        let size = usize::try_from(size)
            .ok()
            .filter(|&n| n <= header.max_block_byte_size())
            .ok_or_else(|| {
                Error::format(
                    self.path,
                    format!("chunk {index} claims {size} bytes"),
                    Some(at),
                )
            })?;
        buf.clear();
        let got = (&mut *src)
            .take(size as u64)
            .read_to_end(&mut buf)
            .map_err(|e| Error::io(self.path, e))?;
        if got != size {
            return Err(Error::truncated(self.path, "OpenEXR data", Some(at)));
        }
        let coordinates = header.get_block_data_indices(&block).map_err(failed)?;
        let (tx, ty) = expect;
        if coordinates.tile_index != Vec2(tx, ty) || coordinates.level_index != Vec2(0, 0) {
            return Err(wrong());
        }
        let bounds = header
            .get_absolute_block_pixel_coordinates(coordinates)
            .map_err(failed)?;
        bounds.validate(Some(header.layer_size)).map_err(failed)?;
        // Whole rows of chunks, inside the part: what both decoding paths index by.
        let (x, y) = (bounds.position.x() as usize, bounds.position.y() as usize);
        let y0 = ty * self.block_height;
        let in_place = y == y0
            && y + bounds.size.y() == header.layer_size.y().min(y0 + self.block_height)
            && x + bounds.size.x() <= header.layer_size.x();
        if !in_place {
            return Err(Error::format(
                self.path,
                format!("chunk {index} has the wrong size"),
                Some(at),
            ));
        }
        Ok((buf, bounds, at))
    }
}

/// A decompressed chunk: its planes (one per slot) and bounds.
type DecodedChunk = (Vec<Vec<f32>>, IntegerBounds);

/// Lines decoded per batch: enough chunks to decompress in parallel, few enough that memory
/// stays a small multiple of one chunk row.
const BATCH_LINES: usize = 64;

/// `a + (b − a) t`, exactly `a` at `t = 0` (so a non-finite `b` does not leak).
#[inline]
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    if t == 0.0 {
        a
    } else {
        a * (1.0 - t) + b * t
    }
}

fn invalid(message: &'static str) -> exr::error::Error {
    exr::error::Error::Invalid(message.into())
}

fn unsupported(message: impl Into<String>) -> exr::error::Error {
    exr::error::Error::NotSupported(message.into().into())
}

/// Converts one stored sample to `f32`.
// Always inlined: the fast path calls it per sample in a loop over one sample type.
#[inline(always)]
fn sample_to_f32(kind: SampleType, bytes: &[u8], little_endian: bool) -> f32 {
    match kind {
        SampleType::F16 => {
            let b = [bytes[0], bytes[1]];
            half::f16::from_bits(if little_endian {
                u16::from_le_bytes(b)
            } else {
                u16::from_ne_bytes(b)
            })
            .to_f32()
        }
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
fn decode_block(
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

impl<R: Read + Seek + Send> RowReader for ExrReader<R> {
    fn info(&self) -> &ImageInfo {
        &self.info
    }

    fn announce_rows(&mut self, wanted: crate::RowFilter) {
        self.wanted = Some(wanted);
    }

    fn skip_row(&mut self) -> Result<()> {
        if self.fast.is_none() || self.wanted.is_none() {
            let mut scratch = vec![0.0; self.info.row_len()];
            return self.read_row(&mut scratch);
        }
        if self.next_row >= self.info.height {
            return Err(Error::usage(
                &self.path,
                format!("all {} rows have been read", self.info.height),
            ));
        }
        // The fast path decodes what it must (the chunk) and converts only announced rows.
        if let Some(layout) = self.fast.take() {
            let loaded = self.ensure_band(&layout, self.next_row);
            self.fast = Some(layout);
            loaded?;
        }
        self.next_row += 1;
        Ok(())
    }

    fn read_row(&mut self, dst: &mut [f32]) -> Result<()> {
        let y = self.next_row;
        if y >= self.info.height {
            return Err(Error::usage(
                &self.path,
                format!("all {} rows have been read", self.info.height),
            ));
        }
        if dst.len() != self.info.row_len() {
            return Err(Error::usage(
                &self.path,
                format!(
                    "row buffer holds {} values, expected {}",
                    dst.len(),
                    self.info.row_len()
                ),
            ));
        }
        if let Some(layout) = self.fast.take() {
            let loaded = self.fast_row(&layout, y, dst);
            self.fast = Some(layout);
            loaded?;
            self.next_row += 1;
            return Ok(());
        }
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
        self.next_row += 1;
        Ok(())
    }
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
    fn names_split_at_the_last_dot() {
        assert_eq!(split_name("right.Y"), ("right", "Y"));
        assert_eq!(split_name("a.b.R"), ("a.b", "R"));
        assert_eq!(split_name("G"), ("", "G"));
    }

    #[test]
    fn lerp_keeps_the_first_sample_exactly_at_zero() {
        assert_eq!(lerp(2.0, f32::INFINITY, 0.0), 2.0);
        assert_eq!(lerp(2.0, 4.0, 0.5), 3.0);
    }

    #[test]
    fn garbage_is_a_format_error() {
        let r = decode_bytes(b"not an exr file at all", &OpenOptions::default());
        assert!(matches!(r, Err(Error::Format { .. })), "{r:?}");
    }
}
