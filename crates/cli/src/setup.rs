//! What every command derives from the shared options (`Setup`), and how a batch ends.

use crate::args::{self, Common, PngLevel, Streaming};
use crate::report;
use hdrtm_cli::say;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Inputs larger than this (bytes) get a progress bar of their rows.
const PROGRESS_BYTES: u64 = 8 << 20;

/// What every command derives from the shared options.
pub struct Setup {
    pub params: hdrtm_core::Params,
    pub open: hdrtm_io::OpenOptions,
    pub out_options: hdrtm_io::OutputOptions,
    pub stream: Option<bool>,
    pub keep_alpha: bool,
    pub wide_working: bool,
    pub gain_map: Option<hdrtm_pipeline::GainMap>,
    pub hdr_headroom: Option<f64>,
    pub supersample: usize,
    pub operator: hdrtm_core::operators::Operator,
    pub op_params: hdrtm_core::operators::OperatorParams,
    pub verbose: bool,
    pub quiet: bool,
    pub bars: MultiProgress,
}

impl Setup {
    /// Validates the shared options; `Err` is a usage error message.
    pub fn new(c: &Common) -> Result<Self, String> {
        if let Some(n) = c.threads {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build_global()
                .map_err(|e| format!("cannot start {n} threads: {e}"))?;
        }
        // Parameters: defaults, then a --params file, then flags.
        let mut params = hdrtm_core::Params::default();
        if let Some(f) = &c.params_file {
            params = hdrtm_pipeline::read_params_file(f).map_err(|e| e.to_string())?;
        }
        let params = c.params.apply(params);
        params.validate().map_err(|e| args::param_error(&e))?;
        let op_params = args::parse_op_params(c.operator, &c.op_params)?;
        let limits = match c.limits.as_deref().map(args::parse_limits).transpose() {
            Ok(l) => l.unwrap_or_default(),
            Err(e) => return Err(format!("--limits: {e}")),
        };
        let hdr_space = c.output_space.space().hdr_peak().is_some();
        if c.hdr_headroom.is_some() && !c.gain_map && !hdr_space {
            return Err(
                "--hdr-headroom needs --gain-map or --output-space rec2100-pq|rec2100-hlg".into(),
            );
        }
        Ok(Setup {
            params,
            open: hdrtm_io::OpenOptions {
                limits,
                exr_part: c.exr_part.clone(),
                adaptation: match c.chromatic_adaptation {
                    args::AdaptArg::Bradford => hdrtm_io::color::Adaptation::Bradford,
                    args::AdaptArg::Cat02 => hdrtm_io::color::Adaptation::Cat02,
                    args::AdaptArg::None => hdrtm_io::color::Adaptation::None,
                },
                wide_working: false,
            },
            out_options: hdrtm_io::OutputOptions {
                bit_depth: c.bit_depth,
                jpeg_quality: c.quality,
                png_compression: match c.png_compression {
                    PngLevel::None => hdrtm_io::PngCompression::None,
                    PngLevel::Fast => hdrtm_io::PngCompression::Fast,
                    PngLevel::Balanced => hdrtm_io::PngCompression::Balanced,
                    PngLevel::High => hdrtm_io::PngCompression::High,
                },
                format: c
                    .format
                    .as_deref()
                    .and_then(hdrtm_io::OutputFormat::from_name),
                space: c.output_space.space(),
                working: hdrtm_io::color::WorkingSpace::Rec709,
                gamut: c.gamut_mapping.mapping(),
            },
            stream: match c.streaming {
                Streaming::Auto => None,
                Streaming::Always => Some(true),
                Streaming::Never => Some(false),
            },
            keep_alpha: c.keep_alpha,
            wide_working: c.working_space == args::WorkingArg::Auto,
            gain_map: c.gain_map.then_some(hdrtm_pipeline::GainMap {
                headroom: c.hdr_headroom,
            }),
            hdr_headroom: c.hdr_headroom.filter(|_| hdr_space),
            supersample: c.supersample as usize,
            operator: c.operator,
            op_params,
            verbose: c.verbose,
            quiet: c.quiet,
            bars: MultiProgress::with_draw_target(if c.quiet {
                ProgressDrawTarget::hidden()
            } else {
                ProgressDrawTarget::stderr()
            }),
        })
    }

    /// A job for one input.
    pub fn job(
        &self,
        input: &Path,
        output: Option<PathBuf>,
        params: hdrtm_core::Params,
        estimate: Option<hdrtm_core::Estimate>,
    ) -> hdrtm_pipeline::Job {
        let mut job = hdrtm_pipeline::Job::new(input, output);
        job.params = params;
        job.open = self.open.clone();
        job.out_options = self.out_options;
        job.stream = self.stream;
        job.keep_alpha = self.keep_alpha;
        job.wide_working = self.wide_working;
        job.gain_map = self.gain_map;
        job.hdr_headroom = self.hdr_headroom;
        job.supersample = self.supersample;
        job.operator = self.operator;
        job.op_params = self.op_params;
        job.estimate = estimate;
        job
    }

    /// A progress bar for the rows of `input`: hidden unless the file is big.
    pub fn rows_bar(&self, input: &Path) -> ProgressBar {
        let bar = self.bars.add(ProgressBar::new(0));
        bar.set_style(
            ProgressStyle::with_template("{bar:30} {percent:>3}% {msg} {elapsed_precise}").unwrap(),
        );
        bar.set_message(input.display().to_string());
        let big = std::fs::metadata(input)
            .map(|m| m.len() > PROGRESS_BYTES)
            .unwrap_or(false);
        if !big {
            bar.set_draw_target(ProgressDrawTarget::hidden());
        }
        bar
    }

    /// A progress bar over `n` items (files, frames), shown when there are several.
    pub fn items_bar(&self, n: usize, what: &str) -> Option<ProgressBar> {
        (n > 1).then(|| {
            let b = self.bars.add(ProgressBar::new(n as u64));
            b.set_style(
                ProgressStyle::with_template(&format!("{{bar:30}} {{pos}}/{{len}} {what} {{elapsed_precise}} eta {{eta}} {{wide_msg}}"))
                    .unwrap(),
            );
            b
        })
    }

    /// Prints an error above the bars.
    pub fn error(&self, e: &anyhow::Error) {
        self.bars
            .suspend(|| say!("hdrtm: error: {}", root_cause_chain(e)));
    }

    /// Prints what `-v` shows for one finished input.
    pub fn verbose_report(&self, input: &Path, r: &hdrtm_pipeline::Report) {
        if !self.verbose {
            return;
        }
        self.bars.suspend(|| {
            let how = report::reading(r);
            say!(
                "{}: {}, {how} in {:.3} s, total {:.3} s",
                input.display(),
                r.info.format.name(),
                r.seconds_estimate,
                r.seconds_total
            );
            for (k, v) in &r.info.notes {
                say!("  {k}: {v}");
            }
        });
    }
}

/// The exit status and the closing summary of a batch.
pub fn finish(failed: &[PathBuf], total: usize, what: &str, quiet: bool) -> ExitCode {
    if failed.is_empty() {
        return ExitCode::SUCCESS;
    }
    if total > 1 && !quiet {
        say!("hdrtm: {} of {total} {what} failed:", failed.len());
        for f in failed {
            say!("  {}", f.display());
        }
    }
    ExitCode::from(1)
}

/// The innermost messages, which already name the file (io and core errors do).
fn root_cause_chain(e: &anyhow::Error) -> String {
    let causes: Vec<String> = e.chain().skip(1).map(|c| c.to_string()).collect();
    if causes.is_empty() {
        e.to_string()
    } else {
        causes.join(": ")
    }
}
