//! `hdrtm completions` and `hdrtm man`: shell completion scripts and manual pages, both made
//! from the clap definition of the command line, so they cannot drift from it.

use crate::command::Cli;
use clap::{Args, CommandFactory};
use hdrtm_cli::say;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `hdrtm completions`.
#[derive(Debug, Args)]
pub struct CompletionsArgs {
    /// The shell to complete for.
    #[arg(value_enum, value_name = "SHELL")]
    pub shell: clap_complete::Shell,
}

/// Arguments of `hdrtm man`.
#[derive(Debug, Args)]
pub struct ManArgs {
    /// Write one page per command (hdrtm.1, hdrtm-sequence.1, ...) into this directory
    /// (created if missing) instead of printing hdrtm.1 on stdout.
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
}

/// The command line as clap sees it, named as installed.
fn command() -> clap::Command {
    Cli::command().bin_name("hdrtm")
}

pub fn completions(args: &CompletionsArgs) -> ExitCode {
    let mut script = Vec::new();
    clap_complete::generate(args.shell, &mut command(), "hdrtm", &mut script);
    print(&String::from_utf8_lossy(&script))
}

pub fn man(args: &ManArgs) -> ExitCode {
    let pages = match pages() {
        Ok(p) => p,
        Err(e) => {
            say!("hdrtm: error: cannot render the manual: {e}");
            return ExitCode::from(1);
        }
    };
    let Some(dir) = &args.dir else {
        // The first page is the top-level command's.
        return print(&String::from_utf8_lossy(&pages[0].1));
    };
    if let Err(e) = std::fs::create_dir_all(dir) {
        say!("hdrtm: error: {}: {e}", dir.display());
        return ExitCode::from(1);
    }
    for (name, roff) in &pages {
        if let Err(e) = write(&dir.join(name), roff) {
            say!("hdrtm: error: {e}");
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}

/// Every page as (file name, roff): `hdrtm.1` first, then one per subcommand at any depth
/// (`hdrtm-sequence.1`), as `clap_mangen::generate_to` names them; that function writes with
/// `File::create`, and ours go through the atomic writer, so the walk is repeated here.
fn pages() -> std::io::Result<Vec<(String, Vec<u8>)>> {
    fn walk(cmd: clap::Command, out: &mut Vec<(String, Vec<u8>)>) -> std::io::Result<()> {
        let man = clap_mangen::Man::new(cmd.clone());
        let mut roff = Vec::new();
        man.render(&mut roff)?;
        out.push((man.get_filename(), roff));
        for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
            walk(sub.clone(), out)?;
        }
        Ok(())
    }
    let mut cmd = command().disable_help_subcommand(true);
    cmd.build();
    let mut out = Vec::new();
    walk(cmd, &mut out)?;
    Ok(out)
}

fn write(path: &Path, bytes: &[u8]) -> hdrtm_io::Result<()> {
    let mut file = hdrtm_io::atomic::AtomicFile::create(path)?;
    file.write_all_named(bytes)?;
    file.commit()
}

fn print(text: &str) -> ExitCode {
    match hdrtm_cli::stdio::out(text) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say!("hdrtm: error: {e}");
            ExitCode::from(1)
        }
    }
}
