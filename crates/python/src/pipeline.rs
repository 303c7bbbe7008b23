//! One file to one file, as the CLI's `hdrtm SRC -o DST` does it (crates/cli/src/pipeline.rs):
//! estimate with a [`Sampler`] over the rows it asks for, map rows with
//! [`Mapper::map_row`] in parallel blocks, write rows through an atomic writer. Images
//! that [`hdrtm_io::ImageInfo::prefers_streaming`] are streamed in two passes, as under the
//! CLI's `--streaming auto`; the output is the same either way.

use crate::errors::Failure;
use hdrtm_core::{Estimate, Mapper, OutputBuf, Params, RowStats, Sampler};
use hdrtm_io::{OpenOptions, OutputOptions, Row, RowWriter, SampleKind};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Target size of one block of rows mapped in parallel, in input values.
const BLOCK_VALUES: usize = 1 << 20;

pub struct FileJob {
    pub src: PathBuf,
    pub dst: PathBuf,
    pub params: Params,
    pub open: OpenOptions,
    pub out: OutputOptions,
    pub stream: Option<bool>,
    pub keep_alpha: bool,
    /// Map with exactly this estimate (e.g. a temporally filtered one) instead of estimating.
    pub estimate: Option<Estimate>,
}

enum Block {
    U8(Vec<u8>),
    U16(Vec<u16>),
    F32(Vec<f32>),
}

fn map_block(
    mapper: &Mapper,
    src: &[f32],
    sc: usize,
    out: &mut Block,
    dc: usize,
    width: usize,
    rows: usize,
) -> Result<RowStats, hdrtm_core::CoreError> {
    let (row_in, row_out) = (width * sc, width * dc);
    let src = &src[..rows * row_in];
    macro_rules! go {
        ($v:expr, $variant:ident) => {
            $v[..rows * row_out]
                .par_chunks_mut(row_out)
                .zip(src.par_chunks(row_in))
                .map(|(d, s)| mapper.map_row(s, sc, OutputBuf::$variant(d), dc))
                .try_reduce(RowStats::default, |mut a, b| {
                    a += b;
                    Ok(a)
                })
        };
    }
    match out {
        Block::U8(v) => go!(v, U8),
        Block::U16(v) => go!(v, U16),
        Block::F32(v) => go!(v, F32),
    }
}

fn write_block(
    w: &mut dyn RowWriter,
    out: &Block,
    row_out: usize,
    rows: usize,
) -> hdrtm_io::Result<()> {
    for r in 0..rows {
        let range = r * row_out..(r + 1) * row_out;
        match out {
            Block::U8(v) => w.write_row(Row::U8(&v[range]))?,
            Block::U16(v) => w.write_row(Row::U16(&v[range]))?,
            Block::F32(v) => w.write_row(Row::F32(&v[range]))?,
        }
    }
    Ok(())
}

/// Runs one job; returns the estimate.
pub fn run(job: &FileJob) -> Result<Estimate, Failure> {
    let in_file = |e| Failure::CoreIn(job.src.clone(), e);
    let mut reader = hdrtm_io::open(&job.src, &job.open)?;
    let info = reader.info().clone();
    let (width, height, sc) = (info.width, info.height, info.channels);
    let streamed = job
        .stream
        .map_or(info.prefers_streaming(), |s| s && info.streaming);
    let mut sampler =
        Sampler::new(width, height, &job.params, info.luminance_scale).map_err(in_file)?;
    let row_len = info.row_len();

    let mut image: Vec<f32> = Vec::new();
    if streamed && job.estimate.is_some() {
        // Nothing to estimate: pass 1 is not needed.
    } else if streamed {
        let mut row = vec![0f32; row_len];
        let last = sampler.grid().row_indices().last().unwrap_or(0);
        // Block decoders (OpenEXR) then convert the sampled rows only.
        reader.announce_rows(std::sync::Arc::new(sampler.row_filter()));
        for y in 0..=last.min(height.saturating_sub(1)) {
            if sampler.wants_row(y) {
                reader.read_row(&mut row)?;
                sampler.push_row(y, &row, sc).map_err(in_file)?;
            } else {
                reader.skip_row()?;
            }
        }
    } else {
        job.open.limits.check_alloc(
            &job.src,
            (row_len as u64)
                .saturating_mul(height as u64)
                .saturating_mul(4),
        )?;
        image = vec![0f32; row_len * height];
        if row_len > 0 {
            for (y, row) in image.chunks_exact_mut(row_len).enumerate() {
                reader.read_row(row)?;
                if sampler.wants_row(y) {
                    sampler.push_row(y, row, sc).map_err(in_file)?;
                }
            }
        }
    }
    drop(reader);
    let estimate = match &job.estimate {
        Some(e) => e.clone(),
        None => sampler.finish(),
    };

    let mapper = Mapper::new(&estimate, &job.params).map_err(in_file)?;
    let dc = if job.keep_alpha && sc == 4 { 4 } else { 3 };
    let mut writer = hdrtm_io::create_writer(&job.dst, width, height, dc, &job.out)?;
    let block_rows = (BLOCK_VALUES / row_len.max(1)).clamp(1, height.max(1));
    let n = block_rows * width * dc;
    let mut out = match writer.sample_kind() {
        SampleKind::U8 => Block::U8(vec![0; n]),
        SampleKind::U16 => Block::U16(vec![0; n]),
        SampleKind::F32 => Block::F32(vec![0.0; n]),
    };
    let mut y = 0;
    if streamed {
        let mut reader = hdrtm_io::open(&job.src, &job.open)?;
        let again = reader.info();
        if (again.width, again.height, again.channels) != (width, height, sc) {
            return Err(Failure::Value(format!(
                "{}: the file changed between the two passes",
                job.src.display()
            )));
        }
        let mut src = vec![0f32; block_rows * row_len];
        while y < height {
            let rows = block_rows.min(height - y);
            for r in 0..rows {
                reader.read_row(&mut src[r * row_len..(r + 1) * row_len])?;
            }
            map_block(&mapper, &src, sc, &mut out, dc, width, rows).map_err(in_file)?;
            write_block(writer.as_mut(), &out, width * dc, rows)?;
            y += rows;
        }
    } else {
        while y < height {
            let rows = block_rows.min(height - y);
            let src = &image[y * row_len..(y + rows) * row_len];
            map_block(&mapper, src, sc, &mut out, dc, width, rows).map_err(in_file)?;
            write_block(writer.as_mut(), &out, width * dc, rows)?;
            y += rows;
        }
    }
    writer.finish()?;
    Ok(estimate)
}

/// Writes a whole image held in memory (rows of the writer's own sample type).
pub fn write_image(
    path: &Path,
    data: ImageData<'_>,
    width: usize,
    height: usize,
    channels: usize,
    options: &OutputOptions,
) -> Result<(), Failure> {
    let mut writer = hdrtm_io::create_writer(path, width, height, channels, options)?;
    let wanted = writer.sample_kind();
    let have = data.kind();
    if wanted != have {
        let name = |k| match k {
            SampleKind::U8 => "uint8",
            SampleKind::U16 => "uint16",
            SampleKind::F32 => "floating-point (linear display values)",
        };
        return Err(Failure::Value(format!(
            "{}: this format takes {} arrays, got {} (float arrays go to .exr/.pfm/.hdr, \
             uint8 to .png/.jpg, uint16 to .png)",
            path.display(),
            name(wanted),
            name(have)
        )));
    }
    let row = width * channels;
    for y in 0..height {
        let r = y * row..(y + 1) * row;
        match &data {
            ImageData::U8(d) => writer.write_row(Row::U8(&d[r]))?,
            ImageData::U16(d) => writer.write_row(Row::U16(&d[r]))?,
            ImageData::F32(d) => writer.write_row(Row::F32(&d[r]))?,
        }
    }
    writer.finish()?;
    Ok(())
}

/// Packed samples of an image to write.
pub enum ImageData<'a> {
    U8(&'a [u8]),
    U16(&'a [u16]),
    F32(&'a [f32]),
}

impl ImageData<'_> {
    fn kind(&self) -> SampleKind {
        match self {
            ImageData::U8(_) => SampleKind::U8,
            ImageData::U16(_) => SampleKind::U16,
            ImageData::F32(_) => SampleKind::F32,
        }
    }
}
