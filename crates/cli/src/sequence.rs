//! `hdrtm sequence`: flicker-free animations. Pass 1 estimates every frame (in parallel: ~1 %
//! of the pixels each), the estimates are filtered over time (`hdrtm_core::temporal`), pass 2
//! maps every frame with its filtered estimate (in parallel, each frame streamed as for one
//! image, so memory is bounded by the threads in use). A video output (`-o out.mp4`) gets the
//! mapped frames in order through ffmpeg; a video input is decoded by ffmpeg twice, one frame
//! at a time (`hdrtm_pipeline::video`).

use crate::args::{Filter, SequenceArgs};
use crate::setup::{finish, Setup};
use anyhow::{Context, Result};
use hdrtm_cli::frames::{expand_inputs, outputs, printf_field, Frame};
use hdrtm_cli::say;
use hdrtm_core::temporal::{FilterKind, TemporalFilter};
use hdrtm_core::Estimate;
use hdrtm_pipeline::video;
use rayon::prelude::*;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Runs `hdrtm sequence`.
pub fn run(args: &SequenceArgs, setup: &Setup) -> ExitCode {
    let usage = |m: String| {
        say!("hdrtm: error: {m}");
        ExitCode::from(2)
    };
    if let Some(fps) = args.fps {
        if !(fps.is_finite() && fps > 0.0) {
            return usage(format!("--fps {fps} must be positive"));
        }
    }
    if !(args.time_constant.is_finite() && args.time_constant >= 0.0) {
        return usage(format!(
            "--time-constant {} must be ≥ 0",
            args.time_constant
        ));
    }
    if !(args.hlg_peak.is_finite() && args.hlg_peak > 0.0) {
        return usage(format!("--hlg-peak {} must be positive", args.hlg_peak));
    }
    let video_out = video::is_video_output(Path::new(&args.output));
    if !video_out && (args.codec.is_some() || args.crf.is_some() || args.preset.is_some()) {
        return usage(
            "--codec, --crf and --preset need a video output (-o out.mp4, .mkv, .mov or .webm)"
                .into(),
        );
    }
    if let [one] = args.inputs.as_slice() {
        if printf_field(one).is_none() && video::is_video_input(Path::new(one)) {
            return run_video_input(args, setup, Path::new(one), video_out);
        }
    }
    let fps = args.fps.unwrap_or(DEFAULT_FPS);
    let frames = match expand_inputs(&args.inputs).and_then(|f| {
        if video_out {
            Ok(f.into_iter()
                .map(|(input, number)| Frame {
                    input,
                    number,
                    output: PathBuf::from(&args.output),
                })
                .collect())
        } else {
            outputs(&f, &args.output)
        }
    }) {
        Ok(f) => f,
        Err(e) => return usage(e),
    };
    let filter = temporal_filter(args, fps);

    // Pass 1: every frame's own estimate.
    let bar = setup.items_bar(frames.len(), "frames estimated");
    let own: Vec<Result<Estimate>> = frames
        .par_iter()
        .map(|f| {
            let job = setup.job(&f.input, None, setup.params.clone(), None);
            let r = hdrtm_pipeline::run(job)
                .map(|r| r.estimate)
                .with_context(|| format!("{} failed", f.input.display()));
            if let Some(b) = &bar {
                b.inc(1);
            }
            r
        })
        .collect();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let mut failed = Vec::new();
    let ok: Vec<usize> = (0..frames.len()).filter(|&i| own[i].is_ok()).collect();
    for (f, r) in frames.iter().zip(&own) {
        if let Err(e) = r {
            setup.error(e);
            failed.push(f.input.clone());
        }
    }

    // The filter runs over the frames that could be read, in order.
    let own_ok: Vec<Estimate> = ok
        .iter()
        .map(|&i| own[i].as_ref().unwrap().clone())
        .collect();
    let filtered = filter.apply(&own_ok, &setup.params);
    if let Err(code) = report_estimates(args, &frames, &ok, &own_ok, &filtered, fps) {
        return code;
    }
    if video_out {
        if !failed.is_empty() {
            say!(
                "hdrtm: error: {}: not written: {} of {} frames could not be read",
                args.output,
                failed.len(),
                frames.len()
            );
            return ExitCode::from(1);
        }
        return match encode_frames(args, setup, &frames, &filtered, fps) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                setup.error(&e);
                ExitCode::from(1)
            }
        };
    }

    // Pass 2: map every frame not yet written.
    let todo: Vec<(usize, Estimate)> = ok
        .iter()
        .zip(filtered)
        .filter(|(&i, _)| args.force || !frames[i].output.exists())
        .map(|(&i, e)| (i, e))
        .collect();
    let skipped = ok.len() - todo.len();
    if skipped > 0 && !setup.quiet {
        say!("hdrtm: {skipped} frames already written (--force rewrites them)");
    }
    let bar = setup.items_bar(todo.len(), "frames mapped");
    let mapped: Vec<(usize, Result<hdrtm_pipeline::Report>)> = todo
        .into_par_iter()
        .map(|(i, est)| {
            let f = &frames[i];
            let job = setup.job(
                &f.input,
                Some(f.output.clone()),
                setup.params.clone(),
                Some(est),
            );
            let r =
                hdrtm_pipeline::run(job).with_context(|| format!("{} failed", f.input.display()));
            if let Some(b) = &bar {
                b.inc(1);
            }
            (i, r)
        })
        .collect();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    for (i, r) in mapped {
        match r {
            Ok(r) => setup.verbose_report(&frames[i].input, &r),
            Err(e) => {
                setup.error(&e);
                failed.push(frames[i].input.clone());
            }
        }
    }
    finish(&failed, frames.len(), "frames", setup.quiet)
}

/// `--fps` when not given (a video input keeps its own rate).
const DEFAULT_FPS: f64 = 24.0;

fn temporal_filter(args: &SequenceArgs, fps: f64) -> TemporalFilter {
    TemporalFilter {
        kind: match args.filter {
            Filter::ZeroLag => FilterKind::ZeroLag,
            Filter::Causal => FilterKind::Causal,
        },
        fps,
        time_constant: if args.no_temporal {
            0.0
        } else {
            args.time_constant
        },
    }
}

/// `--plot` and `--params-out`: `Err` is the exit status after the message.
fn report_estimates(
    args: &SequenceArgs,
    frames: &[Frame],
    ok: &[usize],
    own: &[Estimate],
    filtered: &[Estimate],
    fps: f64,
) -> Result<(), ExitCode> {
    if let Some(path) = &args.plot {
        let title = format!(
            "{} frames, {} filter, τ = {} s at {} fps",
            own.len(),
            if args.no_temporal {
                "no"
            } else if args.filter == Filter::Causal {
                "causal"
            } else {
                "zero-lag"
            },
            args.time_constant,
            fps
        );
        if let Err(e) = crate::plot::plot(path, own, filtered, &title) {
            say!("hdrtm: error: {e:#}");
            return Err(ExitCode::from(1));
        }
    }
    if let Some(path) = &args.params_out {
        if let Err(e) = write_params(path, frames, ok, own, filtered) {
            say!("hdrtm: error: {e:#}");
            return Err(ExitCode::from(1));
        }
    }
    Ok(())
}

/// A bar over `n` frames, or a counter when `n` is unknown (`None`).
fn frames_bar(setup: &Setup, n: Option<usize>, what: &str) -> Option<indicatif::ProgressBar> {
    match n {
        Some(n) => setup.items_bar(n, what),
        None if setup.quiet => None,
        None => {
            let b = setup.bars.add(indicatif::ProgressBar::new_spinner());
            b.set_style(
                indicatif::ProgressStyle::with_template(&format!(
                    "{{spinner}} {{pos}} {what} {{elapsed_precise}} {{per_sec}}"
                ))
                .unwrap(),
            );
            Some(b)
        }
    }
}

fn encode_options(args: &SequenceArgs, rate: (u64, u64)) -> video::EncodeOptions {
    let mut opts = video::EncodeOptions::new(rate);
    opts.codec = args.codec.map(|c| c.codec());
    opts.crf = args.crf;
    opts.preset = args.preset.clone();
    opts
}

/// Pass 2 into a video: the frames read and mapped a few at a time in parallel (memory
/// bounded by the threads in use, not the length), sent to ffmpeg in order.
fn encode_frames(
    args: &SequenceArgs,
    setup: &Setup,
    frames: &[Frame],
    estimates: &[Estimate],
    fps: f64,
) -> Result<()> {
    let out = Path::new(&args.output);
    let opts = encode_options(args, video::rate_of(fps));
    let mut encoder: Option<video::Encoder> = None;
    let mut size = (0, 0);
    let bar = setup.items_bar(frames.len(), "frames encoded");
    let batch = rayon::current_num_threads().max(1);
    let indices: Vec<usize> = (0..frames.len()).collect();
    for chunk in indices.chunks(batch) {
        let kind = encoder
            .as_ref()
            .map_or(hdrtm_core::SampleKind::U8, |e| e.sample_kind());
        let kind_known = encoder.is_some();
        let mapped: Vec<Result<hdrtm_pipeline::MappedImage>> = chunk
            .par_iter()
            .map(|&i| map_frame(setup, &frames[i].input, &estimates[i], kind))
            .collect();
        for (&i, m) in chunk.iter().zip(mapped) {
            let mut m = m?;
            if encoder.is_none() {
                size = (m.width, m.height);
                let e = video::Encoder::create(out, m.width, m.height, &opts)?;
                if !kind_known && e.sample_kind() != kind {
                    // A 10-bit codec: map again at 16 bits.
                    m = map_frame(setup, &frames[i].input, &estimates[i], e.sample_kind())?;
                }
                encoder = Some(e);
            }
            let enc = encoder.as_mut().expect("created above");
            if (m.width, m.height) != size {
                anyhow::bail!(
                    "{}: {}×{}, but the first frame is {}×{}: a video's frames have one size",
                    frames[i].input.display(),
                    m.width,
                    m.height,
                    size.0,
                    size.1
                );
            }
            if m.data.kind() != enc.sample_kind() {
                m = map_frame(setup, &frames[i].input, &estimates[i], enc.sample_kind())?;
            }
            enc.write_frame(&m.data)?;
            if let Some(b) = &bar {
                b.inc(1);
            }
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let Some(e) = encoder {
        let n = e.finish()?;
        if setup.verbose {
            say!("{}: {n} frames written", out.display());
        }
    }
    Ok(())
}

/// One frame file mapped in memory with its (filtered) estimate.
fn map_frame(
    setup: &Setup,
    input: &Path,
    estimate: &Estimate,
    kind: hdrtm_core::SampleKind,
) -> Result<hdrtm_pipeline::MappedImage> {
    let (info, data) = hdrtm_pipeline::input::read_image(input, &setup.open)?;
    let view = hdrtm_core::ImageView::new(&data, info.width, info.height, info.channels)
        .with_context(|| format!("{}", input.display()))?;
    let mut m = hdrtm_pipeline::Mapping::new(setup.operator, &setup.params, &setup.op_params);
    m.estimate = Some(estimate);
    m.file_scale = info.luminance_scale;
    m.supersample = setup.supersample;
    m.kind = kind;
    hdrtm_pipeline::map_image(&view, &m).with_context(|| format!("{}", input.display()))
}

/// `hdrtm sequence in.mkv -o out.mp4|'png/%04d.png'`: probe, pass 1 (every frame's estimate),
/// the filter at the video's frame rate, pass 2 (decoded again, mapped, encoded or written).
fn run_video_input(args: &SequenceArgs, setup: &Setup, input: &Path, video_out: bool) -> ExitCode {
    let fail = |e: anyhow::Error| {
        setup.error(&e);
        ExitCode::from(1)
    };
    if args.fps.is_some() {
        say!("hdrtm: error: --fps: a video input keeps its own frame rate");
        return ExitCode::from(2);
    }
    if setup.supersample > 1 || setup.gain_map.is_some() {
        say!("hdrtm: error: --supersample and --gain-map do not apply to a video input");
        return ExitCode::from(2);
    }
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if video_out && same(input, Path::new(&args.output)) {
        say!(
            "hdrtm: error: {}: refusing to overwrite the input",
            args.output
        );
        return ExitCode::from(2);
    }
    let _encoders = video_out.then(video::look_up_encoders);
    let info = match video::probe(input).and_then(|i| i.transfer(input).map(|_| i)) {
        Ok(i) => i,
        Err(e) => return fail(e.into()),
    };
    if setup.verbose {
        say!(
            "{}: {}×{} at {:.3} frames/s, {}",
            input.display(),
            info.width,
            info.height,
            info.fps(),
            info.decoding()
        );
    }
    let mut m = video::VideoMapping::new(setup.params.clone());
    m.operator = setup.operator;
    m.op_params = setup.op_params;
    m.hlg_peak = args.hlg_peak;
    m.limits = setup.open.limits;

    let filter = temporal_filter(args, info.fps());
    if video_out && filter.is_causal() {
        return run_video_one_pass(args, setup, input, &info, &m, &filter);
    }
    let bar = frames_bar(setup, None, "frames estimated");
    let own = video::estimate_video(input, &info, &m, &|n| {
        if let Some(b) = &bar {
            b.set_position(n);
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let own = match own {
        Ok(o) => o,
        Err(e) => return fail(e.into()),
    };
    let n = own.len();
    let fps = info.fps();
    let filtered = filter.apply(&own, &setup.params);
    let numbered: Vec<(PathBuf, Option<u64>)> = (0..n as u64)
        .map(|i| (input.to_path_buf(), Some(i)))
        .collect();
    let frames: Vec<Frame> = if video_out {
        numbered
            .into_iter()
            .map(|(input, number)| Frame {
                input,
                number,
                output: PathBuf::from(&args.output),
            })
            .collect()
    } else {
        match outputs(&numbered, &args.output) {
            Ok(f) => f,
            Err(e) => {
                say!("hdrtm: error: {e}");
                return ExitCode::from(2);
            }
        }
    };
    let ok: Vec<usize> = (0..n).collect();
    if let Err(code) = report_estimates(args, &frames, &ok, &own, &filtered, fps) {
        return code;
    }

    let bar = frames_bar(setup, Some(n), "frames mapped");
    let progress = |i: u64| {
        if let Some(b) = &bar {
            b.set_position(i);
        }
    };
    let result = if video_out {
        let out = Path::new(&args.output);
        let mut opts = encode_options(args, info.rate);
        opts.audio_from = (info.audio && !args.no_audio).then(|| input.to_path_buf());
        video::Encoder::create(out, info.width, info.height, &opts).and_then(|mut enc| {
            let kind = enc.sample_kind();
            video::map_video(
                input,
                &info,
                &m,
                &filtered,
                kind,
                &mut |_, f| enc.write_frame(&f),
                &progress,
            )?;
            enc.finish()
        })
    } else {
        write_video_frames(setup, input, &info, &m, &frames, &filtered, &progress)
    };
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    match result {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => fail(e.into()),
    }
}

/// A video to a video with a causal filter (`--filter causal` or `--no-temporal`): one
/// decoding pass, each frame estimated, filtered from the frames before it and mapped
/// ([`video::map_video_causal`]: the same frames as the two passes); `--params-out` and
/// `--plot` after the video is written.
fn run_video_one_pass(
    args: &SequenceArgs,
    setup: &Setup,
    input: &Path,
    info: &video::VideoInfo,
    m: &video::VideoMapping,
    filter: &TemporalFilter,
) -> ExitCode {
    let out = Path::new(&args.output);
    let mut opts = encode_options(args, info.rate);
    opts.audio_from = (info.audio && !args.no_audio).then(|| input.to_path_buf());
    let bar = frames_bar(setup, None, "frames mapped");
    let progress = |i: u64| {
        if let Some(b) = &bar {
            b.set_position(i);
        }
    };
    let result = video::Encoder::create(out, info.width, info.height, &opts).and_then(|mut enc| {
        let kind = enc.sample_kind();
        let est = video::map_video_causal(
            input,
            info,
            m,
            filter,
            kind,
            &mut |_, f| enc.write_frame(&f),
            &progress,
        )?;
        enc.finish()?;
        Ok(est)
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let (own, filtered) = match result {
        Ok(e) => e,
        Err(e) => {
            setup.error(&e.into());
            return ExitCode::from(1);
        }
    };
    if setup.verbose {
        say!(
            "{}: {} frames written in one pass",
            out.display(),
            own.len()
        );
    }
    let frames: Vec<Frame> = (0..own.len() as u64)
        .map(|i| Frame {
            input: input.to_path_buf(),
            number: Some(i),
            output: out.to_path_buf(),
        })
        .collect();
    let ok: Vec<usize> = (0..own.len()).collect();
    match report_estimates(args, &frames, &ok, &own, &filtered, info.fps()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(code) => code,
    }
}

/// Pass 2 of a video input into numbered pictures (each written atomically).
fn write_video_frames(
    setup: &Setup,
    input: &Path,
    info: &video::VideoInfo,
    m: &video::VideoMapping,
    frames: &[Frame],
    estimates: &[Estimate],
    progress: &dyn Fn(u64),
) -> hdrtm_pipeline::Result<u64> {
    let (w, h) = (info.width, info.height);
    // The sample type the output format takes, from a writer that is dropped unfinished
    // (which removes its temporary).
    let kind =
        hdrtm_io::create_writer(&frames[0].output, w, h, 3, &setup.out_options)?.sample_kind();
    video::map_video(
        input,
        info,
        m,
        estimates,
        kind,
        &mut |i, data| {
            let len = data.len();
            hdrtm_pipeline::write_image(
                &frames[i as usize].output,
                hdrtm_io::Row::of(&data, 0..len),
                w,
                h,
                3,
                &setup.out_options,
            )
        },
        progress,
    )
}

/// `--params-out`: per-frame estimates before and after filtering, as CSV or JSON.
fn write_params(
    path: &Path,
    frames: &[Frame],
    ok: &[usize],
    own: &[Estimate],
    filtered: &[Estimate],
) -> Result<()> {
    let json_out = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"));
    let mut text = String::new();
    let mut rows = Vec::new();
    if !json_out {
        text.push_str("index,number,input,output,adaptation,adaptation_filtered,white_physical,white_physical_filtered,reinhard_white,reinhard_white_filtered,white_initial\n");
    }
    let num = |v: f64| {
        if v.is_finite() {
            format!("{v}")
        } else {
            "inf".into()
        }
    };
    for ((&i, e), f) in ok.iter().zip(own).zip(filtered) {
        let fr = &frames[i];
        if json_out {
            rows.push(json!({
                "index": i, "number": fr.number, "input": fr.input, "output": fr.output,
                "estimate": e, "filtered": f,
            }));
        } else {
            let q = |p: &Path| format!("\"{}\"", p.display().to_string().replace('"', "\"\""));
            text.push_str(&format!(
                "{i},{},{},{},{},{},{},{},{},{},{}\n",
                fr.number.map(|n| n.to_string()).unwrap_or_default(),
                q(&fr.input),
                q(&fr.output),
                num(e.adaptation),
                num(f.adaptation),
                num(e.white_physical),
                num(f.white_physical),
                num(e.reinhard_white),
                num(f.reinhard_white),
                num(e.white_initial),
            ));
        }
    }
    if json_out {
        text = serde_json::to_string_pretty(&rows)? + "\n";
    }
    let mut file = hdrtm_io::atomic::AtomicFile::create(path)?;
    file.write_all_named(text.as_bytes())?;
    file.commit()?;
    Ok(())
}
