//! The other papers' operators (`hdrtm_core::operators`, `--operator NAME`) from a file to a
//! file. Those that stream
//! (`hdrtm_core::operators::streaming`: tumblin1999, reinhard2002, drago2003, ward1997,
//! reinhard2002-local, barladian2005-local, durand2002, agx, khronos-pbr-neutral) do so when
//! the image is large or `--streaming always` says so (as the default operator does): the file
//! is read once per pass, and memory is what the operator keeps between rows. fattal2002 (and
//! any file that cannot stream) is decoded into
//! memory, mapped by `hdrtm_core::operators` and encoded row by row. Both paths run the same
//! passes, so their outputs are the same bytes. `--supersample N` maps every subpixel so,
//! then averages each N×N block in linear display values as the default operator does
//! ([`hdrtm_core::BlockMean`]), a block row as soon as its N rows are out, and encodes.

use crate::barladian::{check_blocks, write_block};
use crate::{Error, Job, Report, Result};
use hdrtm_core::{operators, srgb, BlockMean, ImageView, Mapped, Sampler};
use hdrtm_io::SampleKind;
use std::time::Instant;

/// Runs `job` with its operator (not the default one).
pub fn run(job: Job) -> Result<Report> {
    let start = Instant::now();
    if job.output.is_some() {
        let reader = crate::input::open(&job.input, &job.open)?;
        let info = reader.info().clone();
        check_blocks(&job, info.width, info.height)?;
        let k = job
            .params
            .luminance_scale
            .or(info.luminance_scale)
            .unwrap_or(hdrtm_core::DEFAULT_LUMINANCE_SCALE);
        let stream = job
            .stream
            .map_or(info.prefers_streaming(), |s| s && info.streaming);
        if stream {
            let (w, h, c) = (info.width, info.height, info.channels);
            let first = operators::streaming(job.operator, w, h, c, k, &job.params, &job.op_params)
                .map_err(|e| Error::core(&job.input, e))?;
            if let Some(first) = first {
                return run_streaming(job, reader, first, start);
            }
        }
    }
    let (info, data) = crate::input::read_image(&job.input, &job.open)?;
    let (w, h, c) = (info.width, info.height, info.channels);
    let n = check_blocks(&job, w, h)?;
    let ctx = |e| Error::core(&job.input, e);
    let view = ImageView::new(&data, w, h, c).map_err(ctx)?;
    // Our own estimate too, for reports (and `hdrtm compare`'s histogram marks).
    let mut sampler = Sampler::new(w, h, &job.params, info.luminance_scale).map_err(ctx)?;
    for y in 0..h {
        if sampler.wants_row(y) {
            sampler.push_row(y, view.row(y), c).map_err(ctx)?;
        }
    }
    let estimate = sampler.finish();
    let seconds_estimate = start.elapsed().as_secs_f64();
    let out = operators::run_with(
        job.operator,
        &view,
        estimate.luminance_scale,
        &job.params,
        &job.op_params,
    )
    .map_err(ctx)?;
    drop(data);
    let mut stats = None;
    if let Some(path) = &job.output {
        let mut writer = hdrtm_io::create_writer(path, w / n, h / n, 3, &job.out_options)?;
        let mut rows = OutRows::new(writer.sample_kind(), w / n, n);
        for lin in out.linear.chunks_exact(w * 3) {
            rows.push(lin, writer.as_mut())?;
        }
        writer.finish()?;
        stats = Some(hdrtm_core::RowStats::default());
    }
    Ok(Report {
        info,
        operator: job.operator,
        operator_params: out.params,
        op_settings: job.op_params,
        output: job.output,
        streamed: false,
        passes: 1,
        held_half: false,
        held_rows: 0,
        params: job.params,
        estimate,
        pixels: stats,
        gain_map: None,
        seconds_estimate,
        seconds_total: start.elapsed().as_secs_f64(),
    })
}

/// A streaming operator's passes, each reading the file from the top: the gathering passes
/// (the first also feeds the sampler, for the report's estimate), then the mapping pass,
/// which writes output rows as the operator releases them.
fn run_streaming(
    job: Job,
    mut reader: Box<dyn hdrtm_io::RowReader>,
    first: Box<dyn operators::Gather>,
    start: Instant,
) -> Result<Report> {
    let info = reader.info().clone();
    let (w, h, c) = (info.width, info.height, info.channels);
    let ctx = |e| Error::core(&job.input, e);
    let mut sampler = Sampler::new(w, h, &job.params, info.luminance_scale).map_err(ctx)?;
    let mut row = vec![0f32; info.row_len()];
    let mut gather = first;
    let mut pass = 0;
    let mut emit = loop {
        if pass > 0 {
            reader = reopen(&job, &info)?;
        }
        for y in 0..h {
            reader.read_row(&mut row)?;
            gather.push_row(&row);
            if pass == 0 && sampler.wants_row(y) {
                sampler.push_row(y, &row, c).map_err(ctx)?;
            }
        }
        pass += 1;
        match gather.finish() {
            operators::Pass::Gather(g) => gather = g,
            operators::Pass::Emit(e) => break e,
        }
    };
    drop(reader);
    let estimate = sampler.finish();
    let seconds_estimate = start.elapsed().as_secs_f64();
    let Some(path) = job.output.as_ref() else {
        unreachable!("run streams only with an output")
    };
    let n = job.supersample.max(1);
    let mut writer = hdrtm_io::create_writer(path, w / n, h / n, 3, &job.out_options)?;
    let mut reader = reopen(&job, &info)?;
    let mut lin = vec![0f32; w * 3];
    let mut rows = OutRows::new(writer.sample_kind(), w / n, n);
    let mut written = 0;
    for _ in 0..h {
        reader.read_row(&mut row)?;
        emit.push_row(&row);
        while emit.pop_row(&mut lin) {
            rows.push(&lin, writer.as_mut())?;
            written += 1;
        }
    }
    if written != h && w != 0 {
        return Err(Error::Internal {
            path: job.input.clone(),
            message: format!("the operator emitted {written} of {h} rows"),
        });
    }
    writer.finish()?;
    Ok(Report {
        info,
        operator: job.operator,
        operator_params: emit.params(),
        op_settings: job.op_params,
        output: job.output,
        streamed: true,
        passes: pass + 1,
        held_half: false,
        held_rows: 0,
        params: job.params,
        estimate,
        pixels: Some(hdrtm_core::RowStats::default()),
        gain_map: None,
        seconds_estimate,
        seconds_total: start.elapsed().as_secs_f64(),
    })
}

/// The input opened again for the next pass, checked to be the same image.
fn reopen(job: &Job, info: &hdrtm_io::ImageInfo) -> Result<Box<dyn hdrtm_io::RowReader>> {
    let reader = crate::input::open(&job.input, &job.open)?;
    let b = reader.info();
    if (info.width, info.height, info.channels) != (b.width, b.height, b.channels) {
        return Err(Error::Changed {
            path: job.input.clone(),
            passes: "two",
            was: (info.width, info.height),
            now: (b.width, b.height),
        });
    }
    Ok(reader)
}

/// The output rows from the operator's rows of linear display RGB: each row as it comes, or
/// with `n` > 1 each `n × n` block row's means once its `n` rows are in.
struct OutRows {
    block: Mapped,
    mean: BlockMean,
    avg: Vec<f32>,
    n: usize,
}

impl OutRows {
    /// For `width` output pixels of `n × n` subpixels.
    fn new(kind: SampleKind, width: usize, n: usize) -> Self {
        OutRows {
            block: Mapped::zeroed(kind, width * 3),
            mean: BlockMean::new(width, n, 3),
            avg: vec![0.0; width * 3],
            n,
        }
    }

    /// Takes one operator row (`width · n` pixels) and writes what is complete.
    fn push(&mut self, lin: &[f32], writer: &mut dyn hdrtm_io::RowWriter) -> Result<()> {
        if self.n == 1 {
            srgb::encode_row(lin, self.block.buf_mut(0..lin.len()));
        } else {
            self.mean.push_row(lin);
            if !self.mean.is_full() {
                return Ok(());
            }
            self.mean.take(&mut self.avg);
            srgb::encode_row(&self.avg, self.block.buf_mut(0..self.avg.len()));
        }
        write_block(writer, &self.block, self.avg.len(), 1)?;
        Ok(())
    }
}
