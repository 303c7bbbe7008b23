//! `hdrtm`: the command-line tone mapper (the command itself is the library's `run`).
#![forbid(unsafe_code)]

fn main() -> std::process::ExitCode {
    hdrtm_cli::run(std::env::args_os())
}
