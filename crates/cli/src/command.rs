//! The command line: the top-level parser and its subcommands. Only `app` uses it, so the
//! subcommands' modules depend on `args` (shared leaf types) and never back on this.

use crate::args::{Common, SequenceArgs};
use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// Tone map high dynamic range images with the operator of Barladian, Voloboi, Galaktionov
/// and Kopylov (2005): the revised Tumblin–Rushmeier curve with Reinhard's compression of
/// high luminances, with the scene adaptation and white point estimated automatically from
/// about 1 % of the pixels. No tuning is needed; every constant can still be overridden.
#[derive(Debug, Parser)]
#[command(
    name = "hdrtm",
    version = crate::VERSION,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true,
    after_help = "\
Examples:
  hdrtm memorial.hdr -o memorial.png             automatic parameters, 8-bit PNG
  hdrtm scene.exr -o scene.jpg --quality 95       JPEG
  hdrtm *.hdr -o out/                             many inputs into a directory
  hdrtm *.exr -o 'png/{stem}-tm.png'              many inputs by pattern
  hdrtm in.hdr --print-params                     show the estimate, write nothing
  hdrtm in.hdr -o a.png --json > est.json         save the estimate ...
  hdrtm in2.hdr -o b.png --params est.json        ... and re-apply it to another image
  hdrtm render.exr -o aa.png --supersample 4      a 4×4-supersampled render
  hdrtm sequence 'f_%04d.exr' -o 'f_%04d.png'     an animation, flicker-free (see 'hdrtm help sequence')

Inputs: Radiance RGBE (.hdr/.pic), OpenEXR (.exr), PFM (.pfm).
Outputs by extension: .png (8/16-bit sRGB), .jpg, and linear display values in .exr/.pfm/.hdr.
Exit status: 0 all inputs done, 1 some input failed (the others are still written), 2 bad usage."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,

    /// HDR input files ('-': standard input, read once into memory).
    #[arg(required_unless_present = "list_formats", value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,

    /// Output file ('-': standard output, with --format); for several inputs a directory
    /// (existing, or ending in '/') or a pattern with {stem} (the input's name without
    /// extension), {name} or {index}.
    #[arg(short, long, value_name = "OUTPUT")]
    pub output: Option<String>,

    /// Print the estimated parameters as a table on stderr (without -o: write nothing).
    #[arg(long)]
    pub print_params: bool,

    /// Print one JSON object per input on stdout (estimate, parameters, pixel counts).
    #[arg(long)]
    pub json: bool,

    /// Print the table of supported formats (Markdown) and exit.
    #[arg(long)]
    pub list_formats: bool,

    #[command(flatten)]
    pub common: Common,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Tone map an animation without flicker: estimate every frame, filter the estimates
    /// over time, then map every frame (paper section 1).
    #[command(after_help = "\
Examples:
  hdrtm sequence 'render/frame_%04d.exr' -o 'png/frame_%04d.png'
  hdrtm sequence shots/*.hdr -o 'out/{stem}.png' --fps 30 --time-constant 1
  hdrtm sequence live/*.exr -o 'out/{stem}.jpg' --filter causal --params-out est.csv

Frames already written are skipped (so a long job can resume) unless --force.
Exit status: 0 all frames done, 1 some frame failed (the others are still written), 2 bad usage.")]
    Sequence(Box<SequenceArgs>),

    /// Score a tone-mapped image against its HDR source with TMQI (Yeganeh & Wang 2013).
    Score(crate::score::ScoreArgs),

    /// One sheet with every operator's result side by side, a false-colour luminance map and
    /// the histogram with the estimate marked.
    Compare(crate::compare::CompareArgs),

    /// Look at images live in the browser: a local web server with sliders for every
    /// parameter, the estimate, the histogram and a split view.
    View(crate::view::ViewArgs),

    /// Print a shell completion script for bash, zsh, fish or PowerShell on stdout.
    #[command(after_help = "\
Examples:
  source <(hdrtm completions bash)                          this bash session
  hdrtm completions bash > ~/.local/share/bash-completion/completions/hdrtm
  hdrtm completions zsh > ~/.zfunc/_hdrtm                   with fpath+=(~/.zfunc) in .zshrc
  hdrtm completions fish > ~/.config/fish/completions/hdrtm.fish")]
    Completions(crate::manual::CompletionsArgs),

    /// Print the manual page (roff) on stdout, or write one page per command into a directory.
    #[command(after_help = "\
Examples:
  hdrtm man | man -l -                                      read it now
  hdrtm man --dir ~/.local/share/man/man1                   hdrtm.1, hdrtm-sequence.1, ...")]
    Man(crate::manual::ManArgs),
}

#[cfg(test)]
mod tests {
    #[test]
    fn clap_definition_is_consistent() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
