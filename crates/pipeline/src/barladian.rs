//! The default operator (Barladian et al. 2005) from a file to a file: open, estimate
//! (pass 1), map and write (pass 2, decoding, mapping and encoding overlapped).

use crate::{Error, Job, Progress, Report, Result};
use half::f16;
use half::slice::HalfFloatSliceExt;
use half::vec::HalfBitsVecExt;
use hdrtm_core::{ImageView, Mapped, Mapper, OutputBuf, RowStats, Sampler};
use hdrtm_io::{ImageInfo, Row, RowReader, RowWriter};
use rayon::prelude::*;
use std::panic::{self, AssertUnwindSafe};
use std::sync::mpsc;
use std::time::Instant;

/// Target size of one block of rows mapped in parallel, in input values (1 MiB of `f32`).
/// Every block in flight is memory the run touches fresh, and a fresh page costs a fault
/// (about 4 µs on the 2-core test machine): blocks of 2¹⁸ instead of 2²⁰ values took a
/// streamed RGBE run of the matrix photograph from 5437 page faults to 2656 and from 28 to
/// 16 MiB of peak memory, 5–10 % of its time, and the blocks are still 24 rows of 3600
/// pixels, enough for the mapping's row-parallel split.
const BLOCK_VALUES: usize = 1 << 18;

/// Input rows as the mapping kernel takes them: `f32` as they are, `f16` (a picture held
/// compactly) widened by the kernel as it loads them ([`Mapper::map_row_half`]) or converted a
/// row group at a time on the mapping thread that maps it.
trait InputRows: Copy + Send + Sync {
    /// `src` as `f32`, in `scratch` when it needs converting.
    fn as_f32<'a>(src: &'a [Self], scratch: &'a mut Vec<f32>) -> &'a [f32];
    /// [`Mapper::map_row`] on the row `src` (`channels`: its and `dst`'s); `scratch` for a
    /// conversion.
    fn map_row(
        mapper: &Mapper,
        src: &[Self],
        channels: (usize, usize),
        dst: OutputBuf<'_>,
        scratch: &mut Vec<f32>,
    ) -> Result<RowStats, hdrtm_core::CoreError>;
}

impl InputRows for f32 {
    fn as_f32<'a>(src: &'a [f32], _: &'a mut Vec<f32>) -> &'a [f32] {
        src
    }
    fn map_row(
        mapper: &Mapper,
        src: &[f32],
        (sc, dc): (usize, usize),
        dst: OutputBuf<'_>,
        _: &mut Vec<f32>,
    ) -> Result<RowStats, hdrtm_core::CoreError> {
        mapper.map_row(src, sc, dst, dc)
    }
}

impl InputRows for f16 {
    fn as_f32<'a>(src: &'a [f16], scratch: &'a mut Vec<f32>) -> &'a [f32] {
        scratch.resize(src.len(), 0.0);
        src.convert_to_f32_slice(scratch);
        scratch
    }
    fn map_row(
        mapper: &Mapper,
        src: &[f16],
        (sc, dc): (usize, usize),
        dst: OutputBuf<'_>,
        scratch: &mut Vec<f32>,
    ) -> Result<RowStats, hdrtm_core::CoreError> {
        mapper.map_row_half(src, sc, dst, dc, scratch)
    }
}

/// Maps `rows` input rows of `src` into `out`, output rows in parallel. `width` and `rows`
/// count input (sub)pixels; with supersampling by `n` each output row takes `n` input rows and
/// each output pixel `n × n` subpixels.
#[allow(clippy::too_many_arguments)]
fn map_block<T: InputRows>(
    mapper: &Mapper,
    src: &[T],
    sc: usize,
    out: &mut Mapped,
    dc: usize,
    width: usize,
    rows: usize,
    n: usize,
) -> Result<RowStats, hdrtm_core::CoreError> {
    let row_in = width * sc;
    let row_out = width / n * dc;
    let src = &src[..rows * row_in];
    out.par_chunks_mut(rows / n * row_out, row_out)
        .zip(src.par_chunks(row_in * n))
        .map_init(Vec::new, |scratch, (d, s)| {
            if n == 1 {
                T::map_row(mapper, s, (sc, dc), d, scratch)
            } else {
                mapper.map_row_supersampled(T::as_f32(s, scratch), sc, n, d, dc)
            }
        })
        .try_reduce(RowStats::default, |mut a, b| {
            a += b;
            Ok(a)
        })
}

pub(crate) fn write_block(
    writer: &mut dyn RowWriter,
    out: &Mapped,
    row_out: usize,
    rows: usize,
) -> hdrtm_io::Result<()> {
    for r in 0..rows {
        let range = r * row_out..(r + 1) * row_out;
        writer.write_row(Row::of(out, range))?;
    }
    Ok(())
}

/// Runs one job with the default operator.
/// `memory`: with a gain map, where its bytes go instead of the output file.
pub(crate) fn run(
    job: Job,
    progress: &dyn Fn(Progress),
    memory: Option<&mut Vec<u8>>,
) -> Result<Report> {
    let start = Instant::now();
    // The wide working space (linear Rec. 2020 for inputs whose primaries reach outside
    // Rec. 709) where the output can take it: PNG, JPEG and OpenEXR convert from it to their
    // space; a gain map, PFM and Radiance outputs stay in Rec. 709. An estimate-only run
    // estimates as the default outputs do.
    let wide = job.wide_working
        && job.gain_map.is_none()
        && job.supersample <= 1
        && job.output.as_deref().is_none_or(|o| {
            matches!(
                job.out_options
                    .format
                    .or_else(|| hdrtm_io::OutputFormat::from_path(o)),
                Some(
                    hdrtm_io::OutputFormat::Png
                        | hdrtm_io::OutputFormat::Jpeg
                        | hdrtm_io::OutputFormat::Exr
                )
            )
        });
    let open = hdrtm_io::OpenOptions {
        wide_working: wide,
        ..job.open.clone()
    };
    let mut reader = crate::input::open(&job.input, &open)?;
    let info = reader.info().clone();
    let (width, height, sc) = (info.width, info.height, info.channels);
    // In the wide working space the luminance weights are carried over (the same luminance
    // for every colour), and the writer converts from it.
    let mut job = job;
    if info.working != hdrtm_io::color::WorkingSpace::Rec709 {
        job.params.luminance_weights = info
            .working
            .weights_from_rec709(job.params.luminance_weights);
        job.out_options.working = info.working;
    }
    // Without an output only the sampled rows matter: always the streaming pass 1.
    if let Some(out) = job.output.as_deref().filter(|_| job.gain_map.is_some()) {
        check_gain_map(&job, out)?;
    }
    let hdr_space = job.out_options.space.hdr_peak().is_some();
    if let Some(out) = job.output.as_deref().filter(|_| hdr_space) {
        if job.supersample > 1 {
            return Err(Error::usage(
                out,
                format!(
                    "--output-space {} does not take --supersample",
                    job.out_options.space.name()
                ),
            ));
        }
    }
    // A gain map or an HDR output is made from the whole image in memory (its rendition is
    // fitted to the brightest pixel; JPEG is buffered whole anyway).
    let streamed = job.output.is_none()
        || job.gain_map.is_none()
            && !hdr_space
            && job
                .stream
                .map_or(info.prefers_streaming(), |s| s && info.streaming);
    // Costly decoders (OpenEXR ZIP, PIZ, PXR24, DWA, ...) decode once: pass 1 reads every row and
    // holds the image as f16, exact for their half data, when it fits the budget. Not when
    // streaming is asked for: memory then stays independent of the image size.
    let held_half = streamed
        && job.stream.is_none()
        && job.output.is_some()
        && job.estimate.is_none()
        && info.decode_once
        && info.half_bytes() <= HALF_BUDGET;
    let ctx = |e| Error::core(&job.input, e);
    let n = check_blocks(&job, width, height)?;
    // A costly decoder's image that streams anyway (too large for the f16 budget, or not
    // half) keeps its first rows from pass 1, within a budget, and pass 2 decodes only the
    // rest. Not when streaming is asked for, as above.
    let hold_rows = streamed
        && !held_half
        && job.stream.is_none()
        && job.output.is_some()
        && job.estimate.is_none()
        && info.costly_decode;
    let mut sampler =
        Sampler::new(width, height, &job.params, info.luminance_scale).map_err(ctx)?;
    let held_rows = if hold_rows {
        rows_to_hold(&info, n, &sampler)
    } else {
        0
    };
    let passes = u64::from(job.output.is_some()) + u64::from(!(streamed && job.estimate.is_some()));
    let total = height as u64 * passes;
    let at = |done: u64| progress(Progress { done, total });
    at(0);

    // Pass 1 (or the only read, in memory).
    let row_len = info.row_len();
    let mut image: Vec<f32> = Vec::new();
    let mut half: Vec<f16> = Vec::new();
    let mut held: Vec<f32> = Vec::new();
    if streamed && job.estimate.is_some() {
        // Nothing to estimate: pass 1 is not needed.
    } else if held_half {
        job.open.limits.check_alloc(&job.input, info.half_bytes())?;
        // Fresh zero pages (not `vec![f16::ZERO; n]`, which writes every value on this
        // thread), faulting in 2 MiB at a time where the system allows it.
        half = hdrtm_core::memory::zeroed_held(row_len * height).reinterpret_into();
        // Decoded straight into the held picture (no `f32` rows in between), then the
        // sampled rows, a tenth or less, converted for the estimate.
        reader.read_rest_half(&mut half, &mut |rows| at(rows as u64))?;
        let mut row = vec![0f32; row_len];
        for (y, src) in half.chunks_exact(row_len.max(1)).enumerate() {
            if sampler.wants_row(y) {
                src.convert_to_f32_slice(&mut row);
                sampler.push_row(y, &row, sc).map_err(ctx)?;
            }
        }
        at(height as u64);
    } else if streamed {
        let mut row = vec![0f32; row_len];
        let last = sampler.grid().row_indices().last().unwrap_or(0);
        if held_rows > 0 {
            let bytes = (held_rows as u64 * row_len as u64).saturating_mul(4);
            job.open.limits.check_alloc(&job.input, bytes)?;
            // Fresh zero pages, faulting in 2 MiB at a time where the system allows it.
            held = vec![0f32; held_rows * row_len];
            hdrtm_core::memory::advise_huge_pages(&mut held);
        }
        // Mapped decoders (OpenEXR) then convert the sampled rows (and the held ones) only.
        let sampled = sampler.row_filter();
        reader.announce_rows(std::sync::Arc::new(move |y| y < held_rows || sampled(y)));
        if held_rows > 0 {
            // The held rows straight into their place (OpenEXR: whole chunks through a
            // window, with no band between: pass 1 of the matrix photograph as float ZIP
            // 91–96 → 84–87 ms, the run 216.3 → 206.1 ms, median of 21, interleaved).
            reader.read_rows(&mut held)?;
            for (y, src) in held.chunks_exact(row_len.max(1)).enumerate() {
                if sampler.wants_row(y) {
                    sampler.push_row(y, src, sc).map_err(ctx)?;
                }
            }
            at(held_rows as u64);
        }
        for y in held_rows..height {
            // Rows below the last sampled one need not be read at all.
            if y > last {
                break;
            }
            if sampler.wants_row(y) {
                reader.read_row(&mut row)?;
                sampler.push_row(y, &row, sc).map_err(ctx)?;
            } else {
                reader.skip_row()?;
            }
            if y % 64 == 0 {
                at(y as u64);
            }
        }
        at(height as u64);
    } else {
        job.open.limits.check_alloc(
            &job.input,
            (row_len as u64)
                .saturating_mul(height as u64)
                .saturating_mul(4),
        )?;
        image = vec![0f32; row_len * height];
        hdrtm_core::memory::advise_huge_pages(&mut image);
        for (y, row) in image.chunks_exact_mut(row_len).enumerate() {
            reader.read_row(row)?;
            if sampler.wants_row(y) {
                sampler.push_row(y, row, sc).map_err(ctx)?;
            }
            if y % 64 == 0 {
                at(y as u64);
            }
        }
        at(height as u64);
    }
    drop(reader);
    if held_half || held_rows > 0 {
        // The decoders' threads leave freed buffers in their arenas; pass 2's threads would
        // not reuse them, and the held picture makes this run's peak.
        hdrtm_core::memory::trim_heap();
    }
    let estimate = match job.estimate {
        Some(e) => e,
        None => sampler.finish(),
    };
    let seconds_estimate = start.elapsed().as_secs_f64();

    let mut stats = None;
    let mut gain_map = None;
    if let (Some(out_path), Some(settings)) = (&job.output, job.gain_map) {
        let mapper = Mapper::new(&estimate, &job.params).map_err(ctx)?;
        let (bytes, report, s) = crate::gainmap::encode(
            out_path,
            &mapper,
            &job.params,
            &image,
            (width, height, sc),
            job.out_options.jpeg_quality,
            settings,
        )?;
        match memory {
            Some(m) => *m = bytes,
            None => hdrtm_io::gainmap::write(out_path, &bytes)?,
        }
        at(total);
        stats = Some(s);
        gain_map = Some(report);
    } else if let (Some(out_path), true) = (&job.output, hdr_space) {
        let mapper = Mapper::new(&estimate, &job.params).map_err(ctx)?;
        let dc = if job.keep_alpha && sc == 4 { 4 } else { 3 };
        let writer = hdrtm_io::create_writer(out_path, width, height, dc, &job.out_options)?;
        stats = Some(crate::gainmap::write_hdr(
            &mapper,
            &job.params,
            &image,
            (width, height, sc),
            dc,
            job.out_options.space,
            job.hdr_headroom,
            writer,
        )?);
        at(total);
    } else if let Some(out_path) = &job.output {
        let mut mapper = Mapper::new(&estimate, &job.params).map_err(ctx)?;
        if info.working != hdrtm_io::color::WorkingSpace::Rec709 {
            // Clipped at white in the output space, after the conversion: a colour inside
            // it then comes out as if it had been mapped there.
            mapper = mapper.unclipped();
        }
        let dc = if job.keep_alpha && sc == 4 { 4 } else { 3 };
        let writer =
            hdrtm_io::create_writer(out_path, width / n, height / n, dc, &job.out_options)?;
        let source = if held_half {
            Source::Half(&mut half)
        } else if streamed {
            let reader = crate::input::open(&job.input, &open)?;
            check_same(&info, reader.info())?;
            Source::Stream(reader, &mut held)
        } else {
            ImageView::new(&image, width, height, sc).map_err(ctx)?;
            Source::Memory(&image)
        };
        let done = if streamed { total - height as u64 } else { 0 };
        stats = Some(map_and_write(
            &mapper,
            source,
            writer,
            &info,
            dc,
            n,
            &|rows| at(done + rows),
        )?);
    }
    Ok(Report {
        info,
        operator: job.operator,
        operator_params: Vec::new(),
        op_settings: job.op_params,
        output: job.output,
        streamed: streamed && !held_half,
        passes: if streamed && !held_half {
            passes as usize
        } else {
            1
        },
        held_half,
        held_rows,
        params: job.params,
        estimate,
        pixels: stats,
        gain_map,
        seconds_estimate,
        seconds_total: start.elapsed().as_secs_f64(),
    })
}

/// Where pass 2 gets its rows.
enum Source<'a> {
    /// The image decoded in pass 1.
    Memory(&'a [f32]),
    /// A second reader over the file, and the first rows held from pass 1 (whole blocks, or
    /// the whole image), which the reader skips; once mapped, a held block is the reader's
    /// buffer for a later one.
    Stream(Box<dyn RowReader>, &'a mut [f32]),
    /// The image decoded in pass 1, held as `f16` (exact: the file's own half values), its
    /// memory given back as pass 2 maps it.
    Half(&'a mut [f16]),
}

/// The most a costly decoder's image is held as `f16` instead of being decoded twice: a
/// 3600 × 2060 RGB picture takes 44 MB; larger ones stream.
pub const HALF_BUDGET: u64 = 64 << 20;

/// The most of a streamed image's first rows that pass 1 of a costly decoder
/// ([`ImageInfo::costly_decode`]) holds as `f32` for pass 2, which then decodes only the rest:
/// 32 MiB, 38 % of a 3600 × 2060 RGB float picture, which keeps its run under a quarter of
/// luminance-hdr-cli's peak memory (227 MiB), as the f16 budget does.
pub const ROWS_BUDGET: u64 = 32 << 20;

/// Rows pass 2 maps as one block: whole groups of `n` subpixel rows, about
/// [`BLOCK_VALUES`] values.
fn block_rows(row_in: usize, height: usize, n: usize) -> usize {
    ((BLOCK_VALUES / row_in.max(1)).clamp(1, height.max(1)) / n).max(1) * n
}

/// How many of a streamed image's first rows pass 1 holds: whole blocks of pass 2 within
/// [`ROWS_BUDGET`], or every row when they all fit; none unless pass 1 decodes most of their
/// chunks anyway, for a sampled line. With one-line chunks (ZIPS) it decodes one in ten, and
/// holding would only move the decoding from pass 2 to pass 1 (the matrix photograph as float
/// ZIPS: 222.6 and 220.1 ms, median of 11, for 32 MiB more).
fn rows_to_hold(info: &ImageInfo, n: usize, sampler: &Sampler) -> usize {
    let (row_in, height) = (info.row_len(), info.height);
    let block = block_rows(row_in, height, n);
    let block_bytes = (block as u64 * row_in as u64).saturating_mul(4).max(1);
    let blocks = usize::try_from(ROWS_BUDGET / block_bytes).unwrap_or(usize::MAX);
    let rows = blocks.saturating_mul(block).min(height);
    let lines = info.chunk_lines.max(1);
    let sampled = (0..rows)
        .step_by(lines)
        .filter(|&y| (y..(y + lines).min(height)).any(|y| sampler.wants_row(y)))
        .count();
    if 2 * sampled >= rows.div_ceil(lines) {
        rows
    } else {
        0
    }
}

/// Blocks of rows in flight between the stages (pass 2 over a picture in memory maps up to
/// this many at once).
const IN_FLIGHT: usize = 3;

/// What pass 2's mapping thread hears: a block mapped by a pool job (its index, its output
/// and the job's result), or an output buffer the writer is done with.
enum Event {
    Mapped(
        usize,
        Mapped,
        std::result::Result<RowStats, hdrtm_core::CoreError>,
    ),
    Free(Mapped),
    /// The writer thread is done (it ended, failed or panicked): no buffer comes back.
    WriterGone,
    /// A block's job panicked (a bug): its panic is passed on once the jobs in flight end.
    Panicked,
}

/// Sends [`Event::WriterGone`] when the writer thread's closure ends, however it ends.
struct WriterGone(mpsc::Sender<Event>);

impl Drop for WriterGone {
    fn drop(&mut self) {
        let _ = self.0.send(Event::WriterGone);
    }
}

/// The mapping of one block of a picture in memory, as a pool job: it maps into the buffer
/// it is given (and gives a held picture's pages back).
type BlockJob<'a> = Box<
    dyn FnOnce(&mut Mapped) -> std::result::Result<RowStats, hdrtm_core::CoreError> + Send + 'a,
>;

/// Pass 2 as a pipeline of stages on their own threads, so that decoding, mapping (itself
/// parallel over rows) and encoding overlap: a reader thread (streaming only) fills blocks of
/// rows, this thread maps them (a picture in memory: as pool jobs, several blocks at once), a
/// writer thread encodes them. Bounded channels and recycled buffers keep memory at a few
/// blocks whatever the height.
fn map_and_write(
    mapper: &Mapper,
    source: Source<'_>,
    writer: Box<dyn RowWriter>,
    info: &ImageInfo,
    dc: usize,
    n: usize,
    progress: &dyn Fn(u64),
) -> Result<RowStats> {
    let (width, height, sc) = (info.width, info.height, info.channels);
    let (row_in, row_out) = (width * sc, width / n * dc);
    let block_rows = block_rows(row_in, height, n);
    let kind = writer.sample_kind();
    let blocks: Vec<(usize, usize)> = (0..height)
        .step_by(block_rows)
        .map(|y| (y, block_rows.min(height - y)))
        .collect();

    std::thread::scope(|scope| {
        let (to_writer, from_mapper) = mpsc::sync_channel::<(Mapped, usize)>(IN_FLIGHT);
        let (events, events_rx) = mpsc::channel::<Event>();
        let mut free: Vec<Mapped> = (0..IN_FLIGHT)
            .map(|_| Mapped::zeroed(kind, block_rows / n * row_out))
            .collect();
        let free_out = events.clone();
        let writer_thread = scope.spawn(move || -> hdrtm_io::Result<()> {
            let _gone = WriterGone(free_out.clone());
            let mut writer = writer;
            let mut written = 0;
            for (block, rows) in from_mapper {
                write_block(writer.as_mut(), &block, row_out, rows / n)?;
                written += rows;
                let _ = free_out.send(Event::Free(block));
            }
            if written == height {
                writer.finish()
            } else {
                // The mapper stopped early: dropping the writer removes its temporary file.
                Ok(())
            }
        });

        let block_values = block_rows * row_in;
        let map =
            |src: &[_], out: &mut Mapped, rows| map_block(mapper, src, sc, out, dc, width, rows, n);
        let order = Order {
            blocks: &blocks,
            path: &info.path,
            progress,
        };
        let result = match source {
            Source::Memory(image) => {
                let jobs = image.chunks(block_values.max(1)).zip(&blocks).map(
                    |(src, &(_, rows))| -> BlockJob<'_> {
                        Box::new(move |out| map(src, out, rows))
                    },
                );
                order.map(jobs.collect(), &mut free, &events, &events_rx, &to_writer)
            }
            Source::Half(h) => {
                let jobs = h.chunks_mut(block_values.max(1)).zip(&blocks).map(
                    |(src, &(_, rows))| -> BlockJob<'_> {
                        Box::new(move |out| {
                            let m = map_block(mapper, src, sc, out, dc, width, rows, n);
                            // Mapped: its pages (all but those shared with the next block) go
                            // back.
                            hdrtm_core::memory::release_pages(src.reinterpret_cast_mut());
                            m
                        })
                    },
                );
                order.map(jobs.collect(), &mut free, &events, &events_rx, &to_writer)
            }
            Source::Stream(mut reader, held) => {
                // Unbounded: the buffers bound what is in flight.
                let (to_mapper, from_reader) =
                    mpsc::channel::<hdrtm_io::Result<(InBuf<'_>, usize)>>();
                let (free_in, free_in_rx) = mpsc::channel::<InBuf<'_>>();
                // The blocks held from pass 1 come first; the reader skips their rows.
                let held_rows = held.len() / row_in.max(1);
                let first_read = blocks.partition_point(|&(y, rows)| y + rows <= held_rows);
                let mut held_blocks = held.chunks_mut(block_values.max(1));
                let blocks = &blocks;
                scope.spawn(move || {
                    if held_rows > 0 {
                        // Chunks holding only held rows are then neither read nor decoded.
                        reader.announce_rows(std::sync::Arc::new(move |y| y >= held_rows));
                        if let Err(e) = (0..held_rows).try_for_each(|_| reader.skip_row()) {
                            let _ = to_mapper.send(Err(e));
                            return;
                        }
                    }
                    // A held block, once mapped, comes back as a buffer: the reader decodes
                    // further ahead while pass 2 maps the held rows, in the same memory.
                    let mut spare = IN_FLIGHT;
                    for &(_, rows) in &blocks[first_read..] {
                        let mut buf = match free_in_rx.try_recv() {
                            Ok(b) => b,
                            Err(_) if spare > 0 => {
                                spare -= 1;
                                InBuf::Own(vec![0f32; block_rows * row_in])
                            }
                            Err(_) => match free_in_rx.recv() {
                                Ok(b) => b,
                                Err(_) => return,
                            },
                        };
                        let read = buf.values()[..rows * row_in]
                            .chunks_exact_mut(row_in)
                            .try_for_each(|r| reader.read_row(r));
                        let failed = read.is_err();
                        if to_mapper.send(read.map(|()| (buf, rows))).is_err() || failed {
                            return;
                        }
                    }
                });
                let mut total = RowStats::default();
                let mut done = 0;
                let mut result: Result<()> = Ok(());
                for (i, &(_, rows)) in blocks.iter().enumerate() {
                    // A closed channel means the writer failed: its error is reported below.
                    let Some(mut out) = free.pop().or_else(|| next_free(&events_rx)) else {
                        break;
                    };
                    let held = held_blocks.next().filter(|_| i < first_read);
                    let mapped = if let Some(src) = held {
                        let m = map(src, &mut out, rows).map_err(|e| Error::core(&info.path, e));
                        let _ = free_in.send(InBuf::Held(src));
                        m
                    } else {
                        match from_reader.recv() {
                            Ok(Ok((mut buf, got))) => {
                                debug_assert_eq!(got, rows);
                                let m = map(buf.values(), &mut out, rows)
                                    .map_err(|e| Error::core(&info.path, e));
                                let _ = free_in.send(buf);
                                m
                            }
                            Ok(Err(e)) => Err(e.into()),
                            Err(_) => Err(Error::Internal {
                                path: info.path.clone(),
                                message: "the reader stopped unexpectedly".into(),
                            }),
                        }
                    };
                    match mapped {
                        Ok(stats) => total += stats,
                        Err(e) => {
                            result = Err(e);
                            break;
                        }
                    }
                    if to_writer.send((out, rows)).is_err() {
                        break;
                    }
                    done += rows as u64;
                    progress(done);
                }
                drop(from_reader);
                drop(free_in);
                result.map(|()| total)
            }
        };
        drop(to_writer);
        drop(events);
        let written = writer_thread
            .join()
            .unwrap_or_else(|p| std::panic::resume_unwind(p));
        let total = result?;
        written?;
        Ok(total)
    })
}

/// A block of rows pass 2's reader decodes into: its own, or a block of the rows held from
/// pass 1, already mapped.
enum InBuf<'a> {
    Own(Vec<f32>),
    Held(&'a mut [f32]),
}

impl InBuf<'_> {
    fn values(&mut self) -> &mut [f32] {
        match self {
            InBuf::Own(v) => v,
            InBuf::Held(s) => s,
        }
    }
}

/// The next buffer the writer gives back; `None` once it is gone (it failed). Only the
/// streaming path waits so: no block jobs are in flight there.
fn next_free(events: &mpsc::Receiver<Event>) -> Option<Mapped> {
    loop {
        match events.recv() {
            Ok(Event::Free(out)) => return Some(out),
            Ok(Event::Mapped(..)) => continue,
            Ok(Event::WriterGone) | Ok(Event::Panicked) | Err(_) => return None,
        }
    }
}

/// Pass 2 over a picture in memory: blocks handed to the writer in order, with their rows'
/// progress.
struct Order<'a> {
    blocks: &'a [(usize, usize)],
    /// The input, for the errors.
    path: &'a std::path::Path,
    progress: &'a dyn Fn(u64),
}

impl Order<'_> {
    /// Runs `jobs` (one a block) as pool jobs, as many at once as there are free output
    /// buffers, and sends their blocks to the writer in order. Before, one block was mapped
    /// at a time, its rows split over the pool: every block ended with a thread waiting for
    /// the other, and the pool's threads spun and slept between blocks (a scheduler trace of
    /// half PIZ showed a fifth of pass 2 with a core idle).
    ///
    /// The first failing block (by index) gives the error; the writer's failure ends the
    /// loop, and its error is reported by the caller. Called on a pool thread, it maps the
    /// blocks inline, one at a time.
    fn map(
        &self,
        jobs: Vec<BlockJob<'_>>,
        free: &mut Vec<Mapped>,
        events: &mpsc::Sender<Event>,
        events_rx: &mpsc::Receiver<Event>,
        to_writer: &mpsc::SyncSender<(Mapped, usize)>,
    ) -> Result<RowStats> {
        let mut jobs = jobs.into_iter().enumerate();
        let mut ready = std::collections::BTreeMap::new();
        let (mut running, mut next, mut done) = (0, 0, 0u64);
        let mut total = RowStats::default();
        let mut failed: Option<(usize, hdrtm_core::CoreError)> = None;
        let mut stopped = false;
        // On a pool thread (a sequence maps its frames on the pool, a frame a thread) the
        // blocks are mapped here, one at a time, each split over the pool as before: jobs of
        // its own would wait behind other frames' (the 24-frame sequence took 10 % longer).
        let inline = rayon::current_thread_index().is_some();
        rayon::in_place_scope(|scope| {
            while next < self.blocks.len() && !(stopped && running == 0) {
                let event = if !stopped && !free.is_empty() && jobs.len() > 0 {
                    let (b, job) = jobs.next().expect("a job left");
                    let mut out = free.pop().expect("a free buffer");
                    if inline {
                        let r = job(&mut out);
                        Event::Mapped(b, out, r)
                    } else {
                        let events = events.clone();
                        running += 1;
                        scope.spawn(move |_| {
                            let r = panic::catch_unwind(AssertUnwindSafe(|| job(&mut out)));
                            match r {
                                Ok(r) => drop(events.send(Event::Mapped(b, out, r))),
                                Err(p) => {
                                    // Heard, so that the loop stops instead of waiting for
                                    // this block; the scope then passes the panic on.
                                    let _ = events.send(Event::Panicked);
                                    panic::resume_unwind(p);
                                }
                            }
                        });
                        continue;
                    }
                } else {
                    // Blocking here cannot starve the jobs: the caller is not a pool thread
                    // when they are in flight.
                    match events_rx.recv() {
                        Ok(e @ (Event::Mapped(..) | Event::Panicked)) => {
                            running -= 1;
                            e
                        }
                        Ok(e) => e,
                        Err(_) => break,
                    }
                };
                match event {
                    Event::Free(out) => free.push(out),
                    // Before the last block: the writer failed (the caller reports why).
                    Event::WriterGone => stopped = true,
                    Event::Panicked => stopped = true,
                    Event::Mapped(b, out, Ok(stats)) => {
                        ready.insert(b, (out, stats));
                    }
                    Event::Mapped(b, out, Err(e)) => {
                        free.push(out);
                        if failed.as_ref().is_none_or(|(i, _)| b < *i) {
                            failed = Some((b, e));
                        }
                        stopped = true;
                    }
                }
                while let Some((out, stats)) = ready.remove(&next).filter(|_| !stopped) {
                    let rows = self.blocks[next].1;
                    if to_writer.send((out, rows)).is_err() {
                        stopped = true;
                        break;
                    }
                    total += stats;
                    next += 1;
                    done += rows as u64;
                    (self.progress)(done);
                }
            }
        });
        match failed {
            Some((_, e)) => Err(Error::core(self.path, e)),
            None => Ok(total),
        }
    }
}

fn check_same(a: &ImageInfo, b: &ImageInfo) -> Result<()> {
    if (a.width, a.height, a.channels) != (b.width, b.height, b.channels) {
        return Err(Error::Changed {
            path: a.path.clone(),
            passes: "the two",
            was: (a.width, a.height),
            now: (b.width, b.height),
        });
    }
    Ok(())
}

/// A gain map is written as JPEG, in sRGB, one pixel per input pixel.
fn check_gain_map(job: &Job, out: &std::path::Path) -> Result<()> {
    let format = job
        .out_options
        .format
        .or_else(|| hdrtm_io::OutputFormat::from_path(out));
    if format != Some(hdrtm_io::OutputFormat::Jpeg) {
        return Err(Error::usage(
            out,
            "--gain-map writes JPEG: name the output .jpg (or --format jpg)",
        ));
    }
    if job.out_options.space != hdrtm_io::OutputSpace::Srgb {
        return Err(Error::usage(
            out,
            "--gain-map is written in sRGB (--output-space srgb)",
        ));
    }
    if job.supersample > 1 {
        return Err(Error::usage(out, "--gain-map does not take --supersample"));
    }
    Ok(())
}

/// `--supersample N` (at least 1) when the input holds whole N×N blocks, else the error
/// every operator gives.
pub(crate) fn check_blocks(job: &Job, width: usize, height: usize) -> Result<usize> {
    let n = job.supersample.max(1);
    if !width.is_multiple_of(n) || !height.is_multiple_of(n) {
        return Err(Error::usage(
            &job.input,
            format!("{width}×{height} is not divisible by --supersample {n} (the input must hold whole {n}×{n} blocks of subpixels)"),
        ));
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `Order::map` over `n` blocks of one row, whose job `bad` panics, called on a thread
    /// of a pool of `threads` (`Some`: the blocks are mapped inline) or from outside any pool
    /// (`None`: as pool jobs), with a writer that gives every buffer back: whether it
    /// panicked, or `None` if it had not returned within a minute.
    fn map_with_a_panic(n: usize, bad: usize, threads: Option<usize>) -> Option<bool> {
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let run = move || {
                let blocks: Vec<(usize, usize)> = (0..n).map(|y| (y, 1)).collect();
                let (events, events_rx) = mpsc::channel();
                let (to_writer, from_mapper) = mpsc::sync_channel::<(Mapped, usize)>(IN_FLIGHT);
                let back = events.clone();
                let writer = std::thread::spawn(move || {
                    for (out, _) in from_mapper {
                        let _ = back.send(Event::Free(out));
                    }
                });
                let mut free: Vec<Mapped> = (0..IN_FLIGHT)
                    .map(|_| Mapped::zeroed(hdrtm_core::SampleKind::U8, 3))
                    .collect();
                let jobs: Vec<BlockJob<'_>> = (0..n)
                    .map(|b| -> BlockJob<'_> {
                        Box::new(move |_| {
                            assert!(b != bad, "block {b} panics");
                            Ok(RowStats::default())
                        })
                    })
                    .collect();
                let order = Order {
                    blocks: &blocks,
                    path: "<test>".as_ref(),
                    progress: &|_| {},
                };
                let run = panic::catch_unwind(AssertUnwindSafe(|| {
                    order.map(jobs, &mut free, &events, &events_rx, &to_writer)
                }));
                drop(to_writer);
                let _ = writer.join();
                run.is_err()
            };
            let panicked = match threads {
                // On the pool's thread, as a sequence's frame is mapped.
                Some(t) => rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .unwrap()
                    .install(run),
                None => run(),
            };
            let _ = tx.send(panicked);
        });
        rx.recv_timeout(std::time::Duration::from_secs(60)).ok()
    }

    #[test]
    fn a_block_job_that_panics_is_a_panic_not_a_hang() {
        for threads in [None, Some(1), Some(2)] {
            for bad in [0, 3, 9] {
                let got = map_with_a_panic(10, bad, threads);
                assert_eq!(got, Some(true), "block {bad} of 10, pool {threads:?}");
            }
            // And without a panic, it returns.
            assert_eq!(map_with_a_panic(10, 99, threads), Some(false));
        }
    }
}
