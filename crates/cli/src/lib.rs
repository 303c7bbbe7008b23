//! The `hdrtm` command line as a library: [`run`] is the whole command (the binary's `main`
//! and the Python package's `hdrtm` command call it), and its testable pieces are public:
//! output naming for batches and sequences, the LDR reader of `hdrtm score` (both fuzzed, see
//! `fuzz/`), inputs with `-` as standard input, and the use of standard output.
#![forbid(unsafe_code)]

// The command's modules name this crate `hdrtm_cli::...`, as they did when they were the
// binary's; the alias keeps those paths valid inside the library.
extern crate self as hdrtm_cli;

mod app;
mod args;
mod command;
mod compare;
mod manual;
mod plot;
mod report;
mod score;
mod sequence;
mod setup;
mod view;

pub mod frames;
/// Inputs with `-` as standard input (moved to `hdrtm_pipeline`, which opens every input
/// through it).
pub use hdrtm_pipeline::input;
pub mod ldr;
pub mod outputs;
pub mod stdio;

pub use app::run;

/// `hdrtm --version`: the package version, and the git commit it was built from when built
/// in a checkout (`0.1.0 (3f9c86b1a2c4)`; see `build.rs`).
pub const VERSION: &str = env!("HDRTM_VERSION");

/// The exit status that `code` stands for (0 to 255): what a caller that is not `main`, such
/// as the Python package's `hdrtm` command, hands to its own exit.
///
/// ```
/// use std::process::ExitCode;
/// assert_eq!(hdrtm_cli::exit_status(ExitCode::from(2)), 2);
/// assert_eq!(hdrtm_cli::exit_status(ExitCode::SUCCESS), 0);
/// ```
pub fn exit_status(code: std::process::ExitCode) -> u8 {
    // `ExitCode` is opaque (no accessor in stable std) but comparable, and every status this
    // crate returns was made by `ExitCode::from(u8)`.
    (0..=u8::MAX)
        .find(|&n| std::process::ExitCode::from(n) == code)
        .unwrap_or(1)
}
