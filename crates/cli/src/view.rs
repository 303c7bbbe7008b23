//! `hdrtm view`: a local web server that shows the tone-mapped inputs live in the browser,
//! with a control for every parameter, the estimate, the histogram with the curve, a split
//! view, a false-colour luminance overlay, export and the equivalent command line.
//!
//! Safe by default: it binds 127.0.0.1 (another address only with `--host`, with a warning),
//! every request must carry a random token (query `t=` or the cookie the page sets), only the
//! inputs named on the command line are reachable (by index, never by path), only `Host`
//! values naming this server are answered, request heads and bodies are bounded in size and
//! time, open connections are capped below the descriptor limit, and a fixed pool of workers
//! renders. Inputs are decoded under limits far below the main command's (`--limits`). The
//! page's assets are embedded in the binary.

mod api;
mod query;
mod render;
mod server;
mod state;

use crate::args::{Filter, ParamArgs};
use clap::Args;
use hdrtm_cli::say;
use hdrtm_core::operators::Operator;
use std::io::Write;
use std::net::IpAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

/// `view`'s decode limits unless `--limits` is given: the viewer holds every input whole,
/// so far less than the main command's 16 GiB.
pub fn default_limits() -> hdrtm_io::Limits {
    hdrtm_io::Limits {
        max_pixels: 1 << 28,
        max_alloc: 2 << 30,
        ..hdrtm_io::Limits::default()
    }
}

/// `hdrtm view` arguments.
#[derive(Debug, Args)]
#[command(after_help = "\
Examples:
  hdrtm view memorial.hdr                      open http://127.0.0.1:PORT/?t=TOKEN in a browser
  hdrtm view a.hdr b.exr c.pfm                 several images: a strip of thumbnails
  hdrtm view --sequence frames/*.exr --fps 30  a sequence: frame slider, estimate curves
  hdrtm view scene.exr --lda 30 --port 8080    start from other parameters, on a fixed port

Only the inputs named here are served. Every URL carries a random token; without it the
server answers 403. Exports go to the current directory (or --export-dir) and never
overwrite an input.")]
pub struct ViewArgs {
    /// HDR inputs (.hdr, .exr, .pfm).
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,

    /// TCP port (0: any free port).
    #[arg(long, default_value_t = 0)]
    pub port: u16,

    /// Address to listen on. Anything but loopback exposes your images to the network
    /// (still behind the token).
    #[arg(long, default_value = "127.0.0.1", value_name = "ADDR")]
    pub host: IpAddr,

    /// The inputs are the frames of one sequence, in order: a frame slider and the
    /// per-frame estimates before and after temporal filtering.
    #[arg(long)]
    pub sequence: bool,

    /// Frames per second (with --sequence).
    #[arg(long, default_value_t = 24.0)]
    pub fps: f64,

    /// Time constant of the temporal filter in seconds (with --sequence).
    #[arg(long, default_value_t = 0.5, value_name = "SECONDS")]
    pub time_constant: f64,

    /// Temporal filter (with --sequence): zero-lag or causal.
    #[arg(long, value_enum, default_value_t = Filter::ZeroLag)]
    pub filter: Filter,

    /// The operator shown first.
    #[arg(long, value_name = "NAME", default_value = "barladian2005", value_parser = crate::args::parse_operator)]
    pub operator: Operator,

    /// Directory exports are written to (default: the current directory).
    #[arg(long, value_name = "DIR")]
    pub export_dir: Option<PathBuf>,

    /// Long side of the in-memory preview copy in pixels.
    #[arg(long, default_value_t = 1920, value_name = "PX", value_parser = clap::value_parser!(u32).range(64..=8192))]
    pub preview_size: u32,

    /// Decode limits: 'none', or comma-separated width=N, height=N, pixels=N, alloc=N
    /// (suffixes k, M, G). Defaults for view (it holds every input whole): 262144 × 262144,
    /// 2^28 pixels, 2 GiB.
    #[arg(long, value_name = "LIMITS")]
    pub limits: Option<String>,

    /// As for the main command: 'auto' maps an input whose primaries reach outside Rec. 709
    /// in linear Rec. 2020 (shown on a Display P3 canvas where the browser has one, and so
    /// exported); 'rec709' converts every input to Rec. 709 first.
    #[arg(long, value_enum, default_value_t = crate::args::WorkingArg::Auto)]
    pub working_space: crate::args::WorkingArg,

    #[command(flatten)]
    pub params: ParamArgs,
}

/// Runs `hdrtm view`; returns only when the server cannot start (then it serves until the
/// process is stopped).
pub fn run(args: &ViewArgs) -> ExitCode {
    let params = args.params.apply(hdrtm_core::Params::default());
    if let Err(e) = params.validate() {
        say!("hdrtm: error: {}", crate::args::param_error(&e));
        return ExitCode::from(2);
    }
    if args.sequence && !(args.fps > 0.0 && args.fps.is_finite()) {
        say!("hdrtm: error: --fps must be > 0");
        return ExitCode::from(2);
    }
    let export_dir = match &args.export_dir {
        Some(d) => d.clone(),
        None => PathBuf::from("."),
    };
    let export_dir = match export_dir.canonicalize() {
        Ok(d) if d.is_dir() => d,
        _ => {
            say!(
                "hdrtm: error: export directory {} does not exist",
                export_dir.display()
            );
            return ExitCode::from(2);
        }
    };
    let limits = match &args.limits {
        None => default_limits(),
        Some(l) => match crate::args::parse_limits_from(l, default_limits()) {
            Ok(l) => l,
            Err(e) => {
                say!("hdrtm: error: --limits: {e}");
                return ExitCode::from(2);
            }
        },
    };
    let state = match state::State::load(args, params, export_dir, limits) {
        Ok(s) => Arc::new(s),
        Err(e) => {
            say!("hdrtm: error: {e:#}");
            return ExitCode::from(1);
        }
    };
    if !args.host.is_loopback() {
        let _ = writeln!(
            std::io::stderr(),
            "hdrtm: warning: listening on {}, not loopback: anyone who can reach this address \
             and learns the URL can see these images",
            args.host
        );
    }
    let rt = match server::runtime() {
        Ok(rt) => rt,
        Err(e) => {
            say!("hdrtm: error: cannot start the server: {e}");
            return ExitCode::from(1);
        }
    };
    rt.block_on(async {
        let listener = match server::bind(args.host, args.port) {
            Ok(l) => l,
            Err(e) => {
                say!(
                    "hdrtm: error: cannot listen on {}:{}: {e}",
                    args.host,
                    args.port
                );
                return ExitCode::from(1);
            }
        };
        let addr = match listener.local_addr() {
            Ok(a) => a,
            Err(e) => {
                say!("hdrtm: error: cannot listen: {e}");
                return ExitCode::from(1);
            }
        };
        let host = match addr.ip() {
            IpAddr::V6(ip) => format!("[{ip}]"),
            IpAddr::V4(ip) => ip.to_string(),
        };
        let url = format!("http://{host}:{}/?t={}", addr.port(), state.token);
        if let Err(code) = print_url(&url) {
            return code;
        }
        note("open the URL above in a browser; Ctrl-C stops the server");
        server::serve(listener, state, args.host).await
    })
}

/// Prints the URL on stdout and flushes. A write error is exit 1 with a message, except a
/// closed pipe (the reader has gone), which ends quietly.
fn print_url(url: &str) -> Result<(), ExitCode> {
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{url}").and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(ExitCode::from(1)),
        Err(e) => {
            let _ = writeln!(
                std::io::stderr(),
                "hdrtm: error: cannot write to standard output: {e}"
            );
            Err(ExitCode::from(1))
        }
    }
}

/// A `hdrtm view:` line on stderr; never fails (nothing to do when stderr is gone).
fn note(msg: &str) {
    let _ = writeln!(std::io::stderr(), "hdrtm view: {msg}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_named_replace_only_their_own_view_default() {
        let d = default_limits();
        assert!(d.max_alloc < hdrtm_io::Limits::default().max_alloc);
        let l = crate::args::parse_limits_from("pixels=1G", d).unwrap();
        assert_eq!(l.max_pixels, 1 << 30);
        assert_eq!(l.max_alloc, 2 << 30);
        let l = crate::args::parse_limits_from("alloc=8G", d).unwrap();
        assert_eq!((l.max_pixels, l.max_alloc), (1 << 28, 8 << 30));
        assert_eq!(
            crate::args::parse_limits_from("none", d).unwrap(),
            hdrtm_io::Limits::none()
        );
    }
}
