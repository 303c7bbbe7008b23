//! `hdrtm sequence`: flicker-free animations. Pass 1 estimates every frame (in parallel: ~1 %
//! of the pixels each), the estimates are filtered over time (`hdrtm_core::temporal`), pass 2
//! maps every frame with its filtered estimate (in parallel, each frame streamed as for one
//! image, so memory is bounded by the threads in use).

use crate::args::{Filter, SequenceArgs};
use crate::setup::{finish, Setup};
use anyhow::{Context, Result};
use hdrtm_cli::frames::{expand_inputs, outputs, Frame};
use hdrtm_cli::say;
use hdrtm_core::temporal::{FilterKind, TemporalFilter};
use hdrtm_core::Estimate;
use rayon::prelude::*;
use serde_json::json;
use std::path::Path;
use std::process::ExitCode;

/// Runs `hdrtm sequence`.
pub fn run(args: &SequenceArgs, setup: &Setup) -> ExitCode {
    let usage = |m: String| {
        say!("hdrtm: error: {m}");
        ExitCode::from(2)
    };
    if !(args.fps.is_finite() && args.fps > 0.0) {
        return usage(format!("--fps {} must be positive", args.fps));
    }
    if !(args.time_constant.is_finite() && args.time_constant >= 0.0) {
        return usage(format!(
            "--time-constant {} must be ≥ 0",
            args.time_constant
        ));
    }
    let frames = match expand_inputs(&args.inputs).and_then(|f| outputs(&f, &args.output)) {
        Ok(f) => f,
        Err(e) => return usage(e),
    };
    let filter = TemporalFilter {
        kind: match args.filter {
            Filter::ZeroLag => FilterKind::ZeroLag,
            Filter::Causal => FilterKind::Causal,
        },
        fps: args.fps,
        time_constant: if args.no_temporal {
            0.0
        } else {
            args.time_constant
        },
    };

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
    if let Some(path) = &args.plot {
        let title = format!(
            "{} frames, {} filter, τ = {} s at {} fps",
            own_ok.len(),
            if args.no_temporal {
                "no"
            } else if args.filter == Filter::Causal {
                "causal"
            } else {
                "zero-lag"
            },
            args.time_constant,
            args.fps
        );
        if let Err(e) = crate::plot::plot(path, &own_ok, &filtered, &title) {
            say!("hdrtm: error: {e:#}");
            return ExitCode::from(1);
        }
    }
    if let Some(path) = &args.params_out {
        if let Err(e) = write_params(path, &frames, &ok, &own_ok, &filtered) {
            say!("hdrtm: error: {e:#}");
            return ExitCode::from(1);
        }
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
