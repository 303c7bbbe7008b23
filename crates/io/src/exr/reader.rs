//! [`ExrReader::new`] in named steps, and serving rows ([`RowReader`]) through the fast
//! path's bands or the subsampled path's lines.

use super::chunk::{self, Counting, Part};
use super::select::{part_name, select, LayerChannels, Mode};
use super::{color, fast, map_exr_error, ExrReader, Primaries, BATCH_LINES};
use crate::{Error, ImageInfo, InputFormat, OpenOptions, Result, RowReader};
use exr::compression::Compression;
use exr::math::Vec2;
use exr::meta::attribute::{IntegerBounds, LineOrder, SampleType};
use exr::meta::header::Header;
use exr::meta::{BlockDescription, MetaData};
use std::collections::VecDeque;
use std::io::{Read, Seek};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard};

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

/// Reads and validates the headers; returns them and the offset where they end.
fn read_meta<R: Read>(path: &Path, src: &mut R) -> Result<(MetaData, u64)> {
    let mut counting = Counting { inner: src, pos: 0 };
    let meta = MetaData::read_from_buffered(&mut counting, false)
        .map_err(|e| map_exr_error(path, e, None))?;
    let headers_end = counting.pos;
    check_sampling(path, &meta.headers)?;
    // The crate's validation refuses any subsampling: let it validate everything else on a
    // copy with unit sampling.
    let mut unit = meta.headers.clone();
    for header in unit.iter_mut() {
        for c in header.channels.list.iter_mut() {
            c.sampling = Vec2(1, 1);
        }
    }
    MetaData::validate(&unit, false).map_err(|e| map_exr_error(path, e, None))?;
    Ok((meta, headers_end))
}

/// Checks what the crate's validation does not: that every sampling is non-zero, divides
/// the data window, and is only used in flat scanline parts.
fn check_sampling(path: &Path, headers: &[Header]) -> Result<()> {
    for header in headers {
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
    Ok(())
}

/// The `--verbose` notes every file gets: compression, part, layer, channels, windows,
/// line order and tiling.
fn base_notes(
    meta: &MetaData,
    part: usize,
    layer: &str,
    names: &[String],
) -> Vec<(String, String)> {
    let header = &meta.headers[part];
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
                layer.to_string()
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
    notes
}

/// The matrix to linear Rec.709 when the file's primaries differ (not for luminance only);
/// with `wide`, to linear Rec. 2020 when they reach outside Rec. 709
/// ([`crate::OpenOptions::wide_working`]), and the working space says which.
fn rec709_matrix(
    path: &Path,
    mode: Mode,
    primaries: Option<Primaries>,
    adaptation: color::Adaptation,
    wide: bool,
    notes: &mut Vec<(String, String)>,
) -> Result<(Option<[[f32; 3]; 3]>, color::WorkingSpace)> {
    Ok(match (mode, primaries) {
        (Mode::Luma(_), _) | (_, None) => (None, color::WorkingSpace::Rec709),
        (_, Some(p)) if p.is_rec709() => (None, color::WorkingSpace::Rec709),
        (_, Some(p)) => {
            let working = if wide && color::reaches_outside_rec709(&p, adaptation) {
                color::WorkingSpace::Rec2020
            } else {
                color::WorkingSpace::Rec709
            };
            let m = color::to_primaries(&p, &working.primaries(), adaptation).ok_or_else(|| {
                Error::format(path, "the chromaticities attribute is degenerate", None)
            })?;
            notes.push((
                "chromaticities".to_string(),
                format!(
                    "converted to linear {} from R {:?} G {:?} B {:?} W {:?} (through XYZ, white to D65 by {})",
                    match working {
                        color::WorkingSpace::Rec709 => "Rec.709",
                        color::WorkingSpace::Rec2020 =>
                            "Rec.2020, the wide working space (the colours reach outside Rec.709)",
                    },
                    p.red,
                    p.green,
                    p.blue,
                    p.white,
                    if p.is_xyz() { "none: XYZ" } else { adaptation.name() }
                ),
            ));
            (Some(m.map(|row| row.map(|v| v as f32))), working)
        }
    })
}

/// Pixel height of a chunk row and chunks per row (1 for scanlines), checked against the
/// chunk count.
fn chunk_grid(path: &Path, header: &Header, width: usize, height: usize) -> Result<(usize, usize)> {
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
    Ok((block_height, blocks_across))
}

/// The fast path's layout, when no channel is subsampled and the mode is RGB or Y.
fn fast_layout(
    header: &Header,
    chosen: &LayerChannels,
    mode: Mode,
    alpha: Option<usize>,
    channels: usize,
    matrix: Option<[[f32; 3]; 3]>,
) -> Option<fast::Layout> {
    if !chosen.sampling.iter().all(|&s| s == (1, 1)) {
        return None;
    }
    let header_channel = |slot: Option<usize>| slot.map(|s| chosen.slots[s]);
    let sources = match mode {
        Mode::Rgb([r, g, b]) => Some([r, g, b].map(header_channel)),
        Mode::Luma(l) => Some([Some(l); 3].map(header_channel)),
        Mode::LumaChroma { .. } => None,
    };
    sources.map(|[r, g, b]| {
        fast::Layout::new(header, &[r, g, b, header_channel(alpha)], channels, matrix)
    })
}

impl<R: Read + Seek> ExrReader<R> {
    /// Reads the headers and offset table of `src` and prepares to stream rows.
    pub fn new(path: &Path, mut src: R, options: &OpenOptions) -> Result<Self> {
        let (meta, headers_end) = read_meta(path, &mut src)?;
        let (part, layer) = select(path, &meta.headers, options.exr_part.as_deref())?;
        let header = &meta.headers[part];
        if header.deep {
            return Err(Error::unsupported(path, "deep OpenEXR data"));
        }
        let (width, height) = (header.layer_size.x(), header.layer_size.y());
        options
            .limits
            .check_dimensions(path, width as u64, height as u64)?;

        let chosen = LayerChannels::of(header, &layer);
        let mut notes = base_notes(&meta, part, &layer, &chosen.names);
        let primaries = primaries_of(header);
        let mode = chosen.mode(path, primaries, &meta.headers, &mut notes)?;
        let alpha = chosen.get("A");
        let channels: usize = if alpha.is_some() { 4 } else { 3 };
        let (matrix, working) = rec709_matrix(
            path,
            mode,
            primaries,
            options.adaptation,
            options.wide_working,
            &mut notes,
        )?;

        let luminance_scale = header
            .own_attributes
            .white_luminance
            .map(f64::from)
            .filter(|v| v.is_finite() && *v > 0.0);

        let (block_height, blocks_across) = chunk_grid(path, header, width, height)?;
        let max_y_sampling = chosen.sampling.iter().map(|s| s.1).max().unwrap_or(1);

        // What one chunk row costs: decompressed bytes plus decoded lines (with look-ahead).
        let lines_held = (block_height as u64)
            .saturating_mul(2)
            .saturating_add(max_y_sampling as u64);
        let row_bytes = (width as u64).saturating_mul(
            (header.channels.bytes_per_pixel as u64)
                .saturating_add(4 * chosen.slots.len() as u64 + 4 * channels as u64),
        );
        options
            .limits
            .check_alloc(path, lines_held.saturating_mul(row_bytes))?;
        let offsets =
            chunk::read_offsets(path, &mut src, &meta, part, headers_end, &options.limits)?;

        let fast = fast_layout(header, &chosen, mode, alpha, channels, matrix);
        let all_half = chosen
            .slots
            .iter()
            .all(|&c| header.channels.list[c].sample_type == SampleType::F16);
        // Uncompressed and RLE chunks cost little more to read than to copy: they stream.
        // Every other codec is held. ZIP and ZIPS: inflating every chunk twice cost 21 % and
        // 9 % more time on `bench/matrix.py`'s photograph once the held picture faults in
        // 2 MiB pages (`hdrtm_core::memory::zeroed_held`); before that, holding them did not
        // pay. B44 and B44A, whose decoder (`b44`) is cheap, streamed until the held pass 1
        // read through a window of chunks and pass 2 mapped blocks as pool jobs: then
        // decoding them twice cost 26 % more time than holding them (169 against 134 ms) for
        // 20 against 54 MiB, still under a quarter of luminance-hdr-cli's 227 MiB.
        // (Subsampled B44 has no fast path, so it is never decoded once either way.)
        let costly = !matches!(
            header.compression,
            Compression::Uncompressed | Compression::RLE
        );
        let info = ImageInfo {
            path: path.to_path_buf(),
            format: InputFormat::Exr,
            width,
            height,
            channels,
            luminance_scale,
            streaming: true,
            notes,
            decode_once: fast.is_some() && matrix.is_none() && all_half && costly,
            costly_decode: fast.is_some() && costly,
            chunk_lines: block_height,
            working,
        };
        let scratch = vec![vec![0.0f32; width]; chosen.slots.len()];
        let LayerChannels {
            slots, sampling, ..
        } = chosen;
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

    /// Chunks in flight when whole chunk rows are decoded straight into a caller's buffer
    /// ([`RowReader::read_rest_half`], [`RowReader::read_rows`]).
    fn window(&self) -> usize {
        // A chunk a thread, up to 512 lines in flight (DWAB's chunks are 256 lines: one at a
        // time left the second core idle, and each costs its decoder about 25 MB), each
        // decoded straight into its place. Scanline
        // chunks go through one window: the next chunk is read as soon as one is decoded, so
        // that no thread waits for a batch to end (the batches left about a tenth of the two
        // cores idle in pass 1). Tiles go through one window too, a few to each thread:
        // in batches of a row of tiles, each batch ended with a thread idle, and the tiles
        // were copied into place on the reading thread alone.
        let threads = rayon::current_num_threads();
        if self.blocks_across == 1 {
            // At least BATCH_LINES lines and a chunk a thread, at least two a thread when
            // they fit in HALF_LINES_IN_FLIGHT lines (unless one chunk is taller).
            let fewest = BATCH_LINES
                .div_ceil(self.block_height)
                .max(threads.min(HALF_LINES_IN_FLIGHT / self.block_height));
            let most = (HALF_LINES_IN_FLIGHT / self.block_height).max(fewest);
            fewest.max(2 * threads).min(most)
        } else {
            // A few tiles a thread, and no more rows of tiles than the scanline window's
            // lines (at least one row).
            let rows_of_tiles = (HALF_LINES_IN_FLIGHT / self.block_height).max(1);
            let most = self.blocks_across * rows_of_tiles;
            (TILES_IN_FLIGHT_PER_THREAD * threads).min(most)
        }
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

    /// The fast path: decodes chunk rows `k0..k0 + n` into `band` (replacing it).
    fn load_band(&mut self, layout: &fast::Layout, k0: usize, n: usize) -> Result<()> {
        let (block_height, row) = (self.block_height, self.info.row_len());
        let y_first = k0 * block_height;
        let y_end = self.info.height.min((k0 + n) * block_height);
        let mut band = std::mem::take(&mut self.band);
        band.resize((y_end - y_first) * row, 0.0);
        let decoded = self.decode_rows(layout, (k0, n), usize::MAX, &mut band, &mut |_| {});
        self.band = band;
        decoded?;
        self.band_start = y_first;
        self.loaded_end = y_end;
        Ok(())
    }

    /// Decodes chunk rows `k0..k0 + n` into `band` (their rows, from the first line of chunk
    /// row `k0`), each chunk straight into its rows. Chunks are decompressed in parallel
    /// (rayon) while the next ones are read, at most `window` of them read and not yet
    /// decoded (`usize::MAX`: no bound); `progress` hears how many of the lines are decoded as
    /// chunks finish (the same count may come twice; for tiles, the lines of whole rows of
    /// tiles' worth). Tiles are decoded into their own buffers, each then copied into its
    /// rows.
    fn decode_rows<T: fast::Sample>(
        &mut self,
        layout: &fast::Layout,
        (k0, n): (usize, usize),
        window: usize,
        band: &mut [T],
        progress: &mut dyn FnMut(usize),
    ) -> Result<()> {
        let (row, channels) = (self.info.row_len(), self.info.channels);
        let (block_height, blocks_across) = (self.block_height, self.blocks_across);
        let part = Part {
            path: &self.path,
            meta: &self.meta,
            part: self.part,
            offsets: &self.offsets,
            block_height: self.block_height,
        };
        let header = &self.meta.headers[self.part];
        let src = &mut self.src;
        let (wanted, height) = (&self.wanted, self.info.height);
        let pool = std::sync::Mutex::new(std::mem::take(&mut self.pool));
        // The first error by chunk index, so that the message does not depend on timing.
        let error = std::sync::Mutex::new(None::<(usize, Error)>);
        let fail = |index: usize, e: Error| {
            let mut slot = lock(&error);
            if slot.as_ref().is_none_or(|(i, _)| index < *i) {
                *slot = Some((index, e));
            }
        };
        // Chunks read and not yet decoded, and the lines decoded.
        let flight: Flight = (Mutex::new(0), Condvar::new());
        let done = AtomicUsize::new(0);
        let (flight, done) = (&flight, &done);
        // Tiles decode into buffers of their own, each then copied into its chunk row's
        // rows under that row's lock (the tiles of a row share its lines).
        let (mut rows, tile_rows): (_, Vec<Mutex<&mut [T]>>) = if blocks_across == 1 {
            (Some(band.chunks_mut(block_height * row)), Vec::new())
        } else {
            let rows = band.chunks_mut(block_height * row);
            (None, rows.map(Mutex::new).collect())
        };
        let tile_rows = &tile_rows;
        // Tile buffers come back for the next tiles, as the compressed buffers do.
        let tiles = Mutex::new(Vec::<Vec<T>>::new());
        let tiles = &tiles;
        rayon::in_place_scope(|scope| {
            for k in k0..k0 + n {
                let mut band_rows = rows.as_mut().and_then(|r| r.next());
                // A chunk row with no announced line is neither read nor decoded: with
                // one-line chunks (ZIPS, RLE, uncompressed) pass 1 reads a tenth of the file.
                // Its rows in the band keep stale values, which `fast_row` never serves.
                let mut lines = k * block_height..((k + 1) * block_height).min(height);
                if wanted.as_ref().is_some_and(|w| !lines.any(|y| w(y))) {
                    continue;
                }
                // Scanline chunks decode straight into their rows; tiles into their own.
                for tx in 0..blocks_across {
                    wait_below(flight, window);
                    progress(done.load(Ordering::Relaxed) / blocks_across);
                    // A failed chunk ends the reading: what is in flight still finishes.
                    if lock(&error).is_some() {
                        return;
                    }
                    let index = k * blocks_across + tx;
                    let buf = lock(&pool).pop().unwrap_or_default();
                    let chunk = part.read_chunk(src, index, (tx, k), buf);
                    let (mut data, bounds, at) = match chunk {
                        Ok(c) => c,
                        Err(e) => {
                            fail(index, e);
                            return;
                        }
                    };
                    let out = band_rows.take();
                    let (pool, fail) = (&pool, &fail);
                    let job = InFlight::start(flight);
                    scope.spawn(move |_| {
                        let _job = job;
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
                                // Every wanted line of the tile is written before it is
                                // copied, so a buffer from an earlier tile needs no zeroing.
                                let mut tile = lock(tiles).pop().unwrap_or_default();
                                tile.resize(bw * bh * channels, T::default());
                                let stride = bw * channels;
                                let decoded = decode(fast::Dest {
                                    out: &mut tile,
                                    stride,
                                    x0: 0,
                                });
                                if decoded.is_ok() {
                                    let bx = bounds.position.x() as usize;
                                    let mut rows = lock(&tile_rows[k - k0]);
                                    let lines = tile.chunks_exact(stride.max(1)).enumerate();
                                    for (j, src) in lines.filter(|&(j, _)| wanted(j)) {
                                        let at = j * row + bx * channels;
                                        rows[at..at + stride].copy_from_slice(src);
                                    }
                                }
                                lock(tiles).push(tile);
                                decoded
                            }
                        };
                        if let Err(e) = decoded {
                            fail(index, map_exr_error(part.path, e, Some(at)));
                        }
                        lock(pool).push(data);
                        // Lines for scanlines; for tiles, lines times tiles across.
                        done.fetch_add(bh, Ordering::Relaxed);
                    });
                }
            }
        });
        self.pool = pool.into_inner().unwrap_or_else(|p| p.into_inner());
        if let Some((_, e)) = error.into_inner().unwrap_or_else(|p| p.into_inner()) {
            return Err(e);
        }
        progress(done.load(Ordering::Relaxed) / blocks_across);
        Ok(())
    }
}

/// Tiles read and not yet decoded for each of the pool's threads, in
/// [`RowReader::read_rest_half`]: enough for the reading thread to keep ahead.
const TILES_IN_FLIGHT_PER_THREAD: usize = 32;

/// The most lines [`RowReader::read_rest_half`] decodes at once, whatever the thread count
/// (unless one row of chunks is taller): a bound on the decoders' memory beside the held
/// picture.
const HALF_LINES_IN_FLIGHT: usize = 512;

/// The value behind `m`, even if a thread panicked holding it (the decoders' state stays
/// consistent: every update is one assignment).
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Chunks read and not yet decoded: a count, and the signal that it went down.
type Flight = (Mutex<usize>, Condvar);

/// One chunk in flight, counted from [`InFlight::start`] until it is dropped, at the end of
/// its decoding job or when the job unwinds (a panic then reaches the scope, not a reader
/// waiting for the count to go down).
struct InFlight<'a>(&'a Flight);

impl<'a> InFlight<'a> {
    fn start(flight: &'a Flight) -> Self {
        *lock(&flight.0) += 1;
        InFlight(flight)
    }
}

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        *lock(&self.0 .0) -= 1;
        self.0 .1.notify_one();
    }
}

/// Returns once fewer than `most` chunks are in flight. On a pool thread it runs pool jobs
/// meanwhile: one thread alone would otherwise wait for the jobs in its own queue.
fn wait_below(flight: &Flight, most: usize) {
    loop {
        if *lock(&flight.0) < most {
            return;
        }
        if rayon::yield_now() == Some(rayon::Yield::Executed) {
            continue;
        }
        // Not a pool thread, or nothing to run here: the jobs in flight run elsewhere.
        let n = lock(&flight.0);
        drop(flight.1.wait_while(n, |n| *n >= most));
        return;
    }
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

    fn read_rest_half(
        &mut self,
        dst: &mut [half::f16],
        progress: &mut dyn FnMut(usize),
    ) -> Result<()> {
        let (height, row) = (self.info.height, self.info.row_len());
        let first = self.next_row;
        if dst.len() != (height - first) * row {
            return Err(Error::usage(
                &self.path,
                format!(
                    "the half buffer holds {} values, expected {} rows of {row}",
                    dst.len(),
                    height - first
                ),
            ));
        }
        let at_chunk_row =
            first == self.loaded_end && first == self.next_block_row * self.block_height;
        if self.wanted.is_some() || !at_chunk_row {
            return crate::read_rest_half_by_rows(self, dst, progress);
        }
        let Some(layout) = self.fast.take() else {
            return crate::read_rest_half_by_rows(self, dst, progress);
        };
        // The `f32` band is not used again.
        self.band = Vec::new();
        self.band_start = self.loaded_end;
        let window = self.window();
        // The rest of the picture in one pass through the window; the lines reported only
        // grow.
        let k = self.next_block_row;
        let chunk_rows = height.div_ceil(self.block_height);
        let mut reported = 0;
        let result = self.decode_rows(&layout, (k, chunk_rows - k), window, dst, &mut |lines| {
            if lines > reported {
                progress(lines);
                reported = lines;
            }
        });
        if result.is_ok() {
            self.next_block_row = chunk_rows;
            self.loaded_end = height;
            self.next_row = height;
            if reported < height - first {
                progress(height - first);
            }
        }
        self.fast = Some(layout);
        result
    }

    fn read_rows(&mut self, dst: &mut [f32]) -> Result<()> {
        let (row, height, bh) = (self.info.row_len(), self.info.height, self.block_height);
        if row == 0 || !dst.len().is_multiple_of(row) || self.next_row + dst.len() / row > height {
            // The row-by-row reading reports these.
            return dst
                .chunks_mut(row.max(1))
                .try_for_each(|r| self.read_row(r));
        }
        let (rows, first) = (dst.len() / row, self.next_row);
        let mut done = 0;
        // Rows left in the band first.
        while done < rows && self.next_row < self.loaded_end {
            self.read_row(&mut dst[done * row..(done + 1) * row])?;
            done += 1;
        }
        // Then the whole chunk rows among them straight into `dst` (the picture's last one
        // may be short), when every row of them is announced.
        let (y, end) = (self.next_row, first + rows);
        let whole_end = if end == height { end } else { end / bh * bh };
        let aligned = y == self.loaded_end && y == self.next_block_row * bh;
        let announced = |w: &crate::RowFilter| (y..whole_end).all(|y| w(y));
        if aligned && whole_end > y && self.wanted.as_ref().is_none_or(announced) {
            if let Some(layout) = self.fast.take() {
                let (window, k, n) = (
                    self.window(),
                    self.next_block_row,
                    (whole_end - y).div_ceil(bh),
                );
                let out = &mut dst[done * row..(done + whole_end - y) * row];
                let result = self.decode_rows(&layout, (k, n), window, out, &mut |_| {});
                self.fast = Some(layout);
                result?;
                // The band is empty: the next row loads the chunk row after these.
                self.next_block_row = k + n;
                self.band_start = whole_end;
                self.loaded_end = whole_end;
                self.next_row = whole_end;
                done += whole_end - y;
            }
        }
        // The rest row by row.
        dst[done * row..]
            .chunks_exact_mut(row)
            .try_for_each(|r| self.read_row(r))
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
        self.subsampled_row(y, dst)?;
        self.next_row += 1;
        Ok(())
    }
}
