//! `hdrtm`'s entry point, [`run`]: the binary's `main` and the Python package's `hdrtm`
//! command both call it, so the two are one command line.

use crate::command::{Cli, Command};
use crate::setup::{finish, Setup};
use crate::{compare, manual, report, score, sequence, view};
use anyhow::Context;
use clap::Parser;
use hdrtm_cli::outputs;
use hdrtm_cli::say;
use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;

fn usage_error(msg: impl std::fmt::Display) -> ExitCode {
    say!("hdrtm: error: {msg}");
    ExitCode::from(2)
}

/// On SIGINT, SIGTERM and SIGHUP: remove every temporary output of this process and exit
/// with 128 + the signal (130, 143, 129), as a shell reports a process the signal killed.
/// The handler runs on its own thread, so it works whatever the other threads are doing
/// (a batch, a sequence, the view server).
fn handle_signals() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    match signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) {
        Ok(mut signals) => {
            let spawned = std::thread::Builder::new()
                .name("hdrtm-signals".into())
                .spawn(move || {
                    if let Some(sig) = signals.forever().next() {
                        hdrtm_pipeline::video::kill_children();
                        hdrtm_io::atomic::remove_temporaries_and_exit(128 + sig);
                    }
                });
            if let Err(e) = spawned {
                say!("hdrtm: warning: cannot watch for signals: {e}");
            }
        }
        Err(e) => say!("hdrtm: warning: cannot watch for signals: {e}"),
    }
}

/// Runs `hdrtm` on the command line `args` (the first is the program's name, as in
/// [`std::env::args_os`]) and returns its exit status; `--help`, `--version` and usage errors
/// exit the process at once, as clap does. It watches for signals and may set rayon's global
/// pool (`--threads`), so it is meant to run once per process.
pub fn run<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    handle_signals();
    let cli = Cli::parse_from(args);
    if cli.list_formats {
        return match hdrtm_cli::stdio::out(&hdrtm_io::formats_markdown()) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                say!("hdrtm: error: {e}");
                ExitCode::from(1)
            }
        };
    }
    let code = match &cli.command {
        Some(Command::Sequence(seq)) => match Setup::new(&seq.common) {
            Ok(setup) => sequence::run(seq, &setup),
            Err(e) => usage_error(e),
        },
        Some(Command::Score(args)) => score::run(args),
        Some(Command::Compare(args)) => compare::run(args),
        Some(Command::View(args)) => view::run(args),
        Some(Command::Completions(args)) => manual::completions(args),
        Some(Command::Man(args)) => manual::man(args),
        None => match Setup::new(&cli.common) {
            Ok(setup) => map_images(&cli, &setup),
            Err(e) => usage_error(e),
        },
    };
    // A signal arrived while the work failed because of it (its handler killed ffmpeg):
    // the handler's exit, 128 + the signal, is the status, not this failure's.
    if hdrtm_pipeline::video::stopping() {
        loop {
            std::thread::park();
        }
    }
    code
}

fn map_images(cli: &Cli, setup: &Setup) -> ExitCode {
    let outputs: Vec<Option<PathBuf>> = match &cli.output {
        Some(o) if o == "-" && cli.json => {
            return usage_error("--json writes to standard output: not with -o -")
        }
        Some(o) => match outputs::resolve_as(&cli.inputs, o, cli.common.format.as_deref()) {
            Ok(v) => v.into_iter().map(Some).collect(),
            Err(e) => return usage_error(e),
        },
        None if cli.print_params || cli.json => vec![None; cli.inputs.len()],
        None => {
            return usage_error(
                "no output: give -o OUTPUT (or --print-params / --json to only estimate)",
            )
        }
    };
    let files_bar = setup.items_bar(cli.inputs.len(), "files");
    let mut failed = Vec::new();
    for (input, output) in cli.inputs.iter().zip(outputs) {
        if let Some(b) = &files_bar {
            b.set_message(input.display().to_string());
        }
        let rows_bar = setup.rows_bar(input);
        let job = setup.job(input, output, setup.params.clone(), None);
        let advance = |p: hdrtm_pipeline::Progress| {
            rows_bar.set_length(p.total);
            rows_bar.set_position(p.done);
        };
        let result = hdrtm_pipeline::run_with_progress(job, &advance)
            .with_context(|| format!("{} failed", input.display()));
        rows_bar.finish_and_clear();
        setup.bars.remove(&rows_bar);
        match result {
            Ok(r) => {
                let mut shown = Ok(());
                if cli.print_params {
                    shown = setup
                        .bars
                        .suspend(|| hdrtm_cli::stdio::err(&report::table(&r)));
                }
                setup.verbose_report(input, &r);
                if cli.json && shown.is_ok() {
                    shown = hdrtm_cli::stdio::out(&format!("{}\n", report::json(&r)));
                }
                if let Err(e) = shown {
                    say!("hdrtm: error: {}: {e}", input.display());
                    failed.push(input.clone());
                }
            }
            Err(e) => {
                if hdrtm_cli::stdio::is_broken_pipe(&e) {
                    hdrtm_io::atomic::remove_temporaries_and_exit(
                        hdrtm_cli::stdio::BROKEN_PIPE_EXIT,
                    );
                }
                setup.error(&e);
                failed.push(input.clone());
            }
        }
        if let Some(b) = &files_bar {
            b.inc(1);
        }
    }
    if let Some(b) = files_bar {
        b.finish_and_clear();
    }
    finish(&failed, cli.inputs.len(), "inputs", setup.quiet)
}
