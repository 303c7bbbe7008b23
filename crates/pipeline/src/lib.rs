//! hdrtm's run from a file to a file, shared by the command line, the Python package and the
//! fuzz targets: a [`Job`] in, a [`Report`] out. The input is decoded into memory or
//! streamed in two passes (pass 1 estimates from the sampled rows, pass 2 maps and writes
//! with decoding, mapping and encoding overlapped), with the default operator (plain or
//! supersampled) or any other paper's ([`other_operators`]), to every output format of
//! [`hdrtm_io`]. Also: estimating a file (pass 1 only), re-applying an estimate
//! ([`Job::estimate`]) and reading a parameter file ([`read_params_file`]).
//!
//! No terminal code: progress goes to a callback ([`run_with_progress`]).
#![forbid(unsafe_code)]

mod barladian;
pub use barladian::{HALF_BUDGET, ROWS_BUDGET};
mod error;
mod gainmap;
pub mod input;
pub mod memory;
pub mod other_operators;
mod params_file;
pub mod video;

pub use error::{Error, Result};
pub use gainmap::{
    gain_map_images, reconstruct, GainMap, GainMapImages, GainMapReport, DEFAULT_HEADROOM,
    SDR_WHITE_CD_M2,
};
pub use memory::{map_image, write_image, MappedImage, Mapping};
pub use params_file::{parse_params, read_bounded, read_params_file, MAX_PARAMS_FILE};

use hdrtm_core::operators::{Operator, OperatorParams};
use hdrtm_core::{Estimate, Params, RowStats};
use hdrtm_io::{ImageInfo, OpenOptions, OutputOptions};
use std::path::{Path, PathBuf};

/// What to do with one input.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct Job {
    /// The input (`-`: standard input, see [`input`]).
    pub input: PathBuf,
    /// The output, its format by [`OutputOptions::format`] or its extension; `None` only
    /// estimates (pass 1, reading the sampled rows).
    pub output: Option<PathBuf>,
    pub params: Params,
    pub open: OpenOptions,
    pub out_options: OutputOptions,
    /// `Some(true)`: stream if the format can; `Some(false)`: decode into memory; `None`:
    /// as [`ImageInfo::prefers_streaming`] says. The output bytes are the same either way.
    pub stream: Option<bool>,
    /// Keep an input alpha channel (default operator only).
    pub keep_alpha: bool,
    /// Write a gain-map JPEG (default operator, JPEG output, sRGB, no supersampling); the
    /// input is then decoded into memory.
    pub gain_map: Option<GainMap>,
    /// With an HDR output space (`rec2100-pq`, `rec2100-hlg`): the HDR rendition's headroom
    /// in stops above SDR white (`None`: from the scene, as for a gain map). Such outputs
    /// are made from the whole image in memory.
    pub hdr_headroom: Option<f64>,
    /// Subpixels per output pixel along each axis (1: none; default operator only).
    pub supersample: usize,
    /// The operator: anything but the default goes through [`other_operators`].
    pub operator: Operator,
    /// Another operator's own parameters.
    pub op_params: OperatorParams,
    /// A ready estimate (e.g. a sequence's temporally filtered one): pass 1 then only
    /// decodes, and a streamed run reads the file once.
    pub estimate: Option<Estimate>,
    /// Map an input whose primaries reach outside Rec. 709 in linear Rec. 2020 (default
    /// operator, PNG, JPEG and OpenEXR outputs or none, without a gain map or supersampling;
    /// `--working-space auto`),
    /// its luminance weights carried over, instead of clipping it to Rec. 709 first.
    /// [`ImageInfo::working`](hdrtm_io::ImageInfo::working) in the report says which was used.
    pub wide_working: bool,
}

impl Job {
    /// A job with the default parameters, options and operator.
    pub fn new(input: impl Into<PathBuf>, output: Option<PathBuf>) -> Self {
        Job {
            input: input.into(),
            output,
            params: Params::default(),
            open: OpenOptions::default(),
            out_options: OutputOptions::default(),
            stream: None,
            keep_alpha: false,
            gain_map: None,
            hdr_headroom: None,
            supersample: 1,
            operator: Operator::Barladian2005,
            op_params: OperatorParams::default(),
            estimate: None,
            wide_working: true,
        }
    }
}

/// What was done.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct Report {
    pub info: ImageInfo,
    pub operator: Operator,
    /// Another operator's parameters as it used them (empty for the default operator).
    pub operator_params: Vec<(&'static str, f64)>,
    /// Another operator's own settings (its defaults unless the job set some).
    pub op_settings: OperatorParams,
    pub output: Option<PathBuf>,
    pub streamed: bool,
    /// Passes over the file (1 in memory; 2 streamed, or 1 with a given estimate; more for
    /// some other operators).
    pub passes: usize,
    /// Whether pass 1 decoded the whole file once and pass 2 mapped the image held as `f16`
    /// ([`hdrtm_io::ImageInfo::decode_once`]).
    pub held_half: bool,
    /// The first rows pass 1 held as `f32` for pass 2, which decoded only the rest (0 unless
    /// a costly decoder's image streamed: [`hdrtm_io::ImageInfo::costly_decode`]).
    pub held_rows: usize,
    pub params: Params,
    /// The default operator's estimate (made for reports with the other operators too).
    pub estimate: Estimate,
    /// What the mapping saw (NaN and negative components); `None` without an output.
    pub pixels: Option<RowStats>,
    /// The gain map written, with `--gain-map`.
    pub gain_map: Option<GainMapReport>,
    pub seconds_estimate: f64,
    pub seconds_total: f64,
}

/// Where a run is: `done` of `total` rows (a streamed run counts every pass's rows).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    pub done: u64,
    pub total: u64,
}

/// Runs one job.
pub fn run(job: Job) -> Result<Report> {
    run_with_progress(job, &|_| {})
}

/// Runs one job, calling `progress` (on the calling thread) as rows are done.
pub fn run_with_progress(job: Job, progress: &dyn Fn(Progress)) -> Result<Report> {
    if job.operator == Operator::Barladian2005 {
        barladian::run(job, progress, None)
    } else if job.gain_map.is_some() {
        Err(Error::usage(
            &job.input,
            "--gain-map needs the default operator (barladian2005)",
        ))
    } else if job.out_options.space.hdr_peak().is_some() && job.output.is_some() {
        Err(Error::usage(
            &job.input,
            format!(
                "--output-space {} needs the default operator (barladian2005)",
                job.out_options.space.name()
            ),
        ))
    } else {
        other_operators::run(job)
    }
}

/// Runs a gain-map job (its output is ignored; [`Job::gain_map`] defaults when unset) and
/// returns the gain-map JPEG's bytes instead of writing them.
pub fn gain_map_jpeg(mut job: Job) -> Result<(Report, Vec<u8>)> {
    if job.operator != Operator::Barladian2005 {
        return Err(Error::usage(
            &job.input,
            "a gain map needs the default operator (barladian2005)",
        ));
    }
    job.gain_map.get_or_insert_with(GainMap::default);
    job.output = Some(PathBuf::from("gain-map.jpg"));
    let mut bytes = Vec::new();
    let report = barladian::run(job, &|_| {}, Some(&mut bytes))?;
    Ok((report, bytes))
}

/// Estimates the default operator's parameters for the file `path` (pass 1 only: reads the
/// rows the sparse grid samples, and stops after the last).
pub fn estimate_file(path: &Path, params: &Params, open: &OpenOptions) -> Result<Estimate> {
    let mut job = Job::new(path, None);
    job.params = params.clone();
    job.open = open.clone();
    Ok(run(job)?.estimate)
}
