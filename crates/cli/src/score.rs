//! `hdrtm score`: TMQI (Yeganeh & Wang 2013) of a tone-mapped image against its HDR source.

use anyhow::Context;
use clap::Args;
use hdrtm_cli::ldr::LdrFile;
use hdrtm_cli::say;
use hdrtm_core::tmqi::{self, Tmqi};
use hdrtm_core::ImageView;
use std::path::PathBuf;
use std::process::ExitCode;

/// `hdrtm score` arguments.
#[derive(Debug, Args)]
#[command(after_help = "\
Q is the Tone Mapped image Quality Index (Yeganeh & Wang, IEEE TIP 22(2), 2013), in [0, 1],
higher is better: Q = 0.8012·S^0.3046 + 0.1988·N^0.7088, where S is the structural fidelity
(multi-scale local structure of the LDR against the HDR) and N the statistical naturalness
(mean brightness and contrast of the LDR against natural images). The LDR is read as 8-bit
code values (16-bit PNG samples are divided by 257); both images need the same size, at
least 161×161 pixels (five scales of 11×11 windows).

Exit status: 0 scored, 1 an input could not be read or scored, 2 bad usage.")]
pub struct ScoreArgs {
    /// The HDR source (.hdr, .exr, .pfm).
    #[arg(value_name = "HDR")]
    pub hdr: PathBuf,

    /// The tone-mapped image (.png or .jpg), the same size as the HDR.
    #[arg(value_name = "LDR")]
    pub ldr: PathBuf,

    /// Print a JSON object (q, s, n, the per-scale fidelities, the LDR statistics) instead.
    #[arg(long)]
    pub json: bool,

    /// Decode limits of both inputs, as for the main command: 'none', or comma-separated
    /// width=N, height=N, pixels=N, alloc=N (suffixes k, M, G).
    #[arg(long, value_name = "LIMITS", value_parser = crate::args::parse_limits)]
    pub limits: Option<hdrtm_io::Limits>,
}

/// Runs `hdrtm score`.
pub fn run(args: &ScoreArgs) -> ExitCode {
    match score(args) {
        Ok(t) => {
            let text = if args.json {
                let v = serde_json::json!({
                    "hdr": args.hdr,
                    "ldr": args.ldr,
                    "q": t.q,
                    "s": t.s,
                    "n": t.n,
                    "s_scales": t.s_scales,
                    "ldr_mean": t.ldr_mean,
                    "ldr_block_sd": t.ldr_block_sd,
                });
                format!("{v}\n")
            } else {
                format!(
                    "Q  {:.6}  TMQI\nS  {:.6}  structural fidelity\nN  {:.6}  statistical naturalness\n",
                    t.q, t.s, t.n
                )
            };
            if let Err(e) = hdrtm_cli::stdio::out(&text) {
                say!("hdrtm: error: {e}");
                return ExitCode::from(1);
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            say!("hdrtm: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn score(args: &ScoreArgs) -> anyhow::Result<Tmqi> {
    let options = hdrtm_io::OpenOptions {
        limits: args.limits.unwrap_or_default(),
        ..Default::default()
    };
    let limits = options.limits;
    let mut reader = hdrtm_io::open(&args.hdr, &options)
        .with_context(|| format!("cannot read {}", args.hdr.display()))?;
    let info = reader.info().clone();
    // The LDR's header is checked against the HDR's size before either is decoded, so a
    // small file that claims a huge size costs nothing.
    let ldr = LdrFile::open(&args.ldr, &limits)?;
    if (ldr.width, ldr.height) != (info.width, info.height) {
        return Err(tmqi::TmqiError::SizeMismatch {
            hdr_width: info.width,
            hdr_height: info.height,
            ldr_width: ldr.width,
            ldr_height: ldr.height,
        }
        .into());
    }
    limits.check_dimensions(&args.ldr, ldr.width as u64, ldr.height as u64)?;
    let len = info.row_len() * info.height;
    limits.check_alloc(&args.hdr, (len as u64).saturating_mul(4))?;
    let mut data = vec![0.0f32; len];
    for row in data.chunks_exact_mut(info.row_len().max(1)) {
        reader
            .read_row(row)
            .with_context(|| format!("cannot read {}", args.hdr.display()))?;
    }
    drop(reader);
    let view = ImageView::new(&data, info.width, info.height, info.channels)
        .with_context(|| args.hdr.display().to_string())?;
    let hdr = tmqi::hdr_luminance(&view);
    drop(data);
    let (w, h, ldr) = ldr.luminance()?;
    Ok(tmqi::tmqi(&hdr, &ldr, w, h)?)
}
