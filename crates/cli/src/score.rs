//! `hdrtm score`: TMQI (Yeganeh & Wang 2013) of a tone-mapped image against its HDR source.

use anyhow::{bail, Context};
use clap::Args;
use hdrtm_cli::say;
use hdrtm_core::tmqi::{self, Tmqi};
use hdrtm_core::ImageView;
use std::path::{Path, PathBuf};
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
    let (info, data) = hdrtm_io::read_image(&args.hdr, &hdrtm_io::OpenOptions::default())
        .with_context(|| format!("cannot read {}", args.hdr.display()))?;
    let view = ImageView::new(&data, info.width, info.height, info.channels)
        .with_context(|| args.hdr.display().to_string())?;
    let hdr = tmqi::hdr_luminance(&view);
    let (w, h, ldr) = read_ldr_luminance(&args.ldr)?;
    if (w, h) != (info.width, info.height) {
        return Err(tmqi::TmqiError::SizeMismatch {
            hdr_width: info.width,
            hdr_height: info.height,
            ldr_width: w,
            ldr_height: h,
        }
        .into());
    }
    Ok(tmqi::tmqi(&hdr, &ldr, w, h)?)
}

/// Decodes a PNG or JPEG into Rec. 709 luminance of its 8-bit code values:
/// `(width, height, luminance)`. 16-bit PNG samples are divided by 257 (onto 0..255).
pub fn read_ldr_luminance(path: &Path) -> anyhow::Result<(usize, usize, Vec<f64>)> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let ctx = || format!("cannot decode {}", path.display());
    if bytes.starts_with(b"\x89PNG") {
        let mut dec = png::Decoder::new(std::io::Cursor::new(&bytes[..]));
        dec.set_transformations(png::Transformations::EXPAND);
        let mut reader = dec.read_info().with_context(ctx)?;
        let size = reader.output_buffer_size().context("PNG too large")?;
        let mut buf = vec![0u8; size];
        let frame = reader.next_frame(&mut buf).with_context(ctx)?;
        let (w, h) = (frame.width as usize, frame.height as usize);
        let channels = frame.color_type.samples();
        let buf = &buf[..frame.buffer_size()];
        let codes: Vec<f64> = match frame.bit_depth {
            png::BitDepth::Sixteen => buf
                .chunks_exact(2)
                .map(|b| f64::from(u16::from_be_bytes([b[0], b[1]])) / 257.0)
                .collect(),
            png::BitDepth::Eight => buf.iter().map(|&b| f64::from(b)).collect(),
            d => bail!("{}: unexpected PNG bit depth {d:?}", path.display()),
        };
        Ok((w, h, luminance(&codes, channels)))
    } else if bytes.starts_with(&[0xff, 0xd8]) {
        let mut dec = jpeg_decoder::Decoder::new(std::io::Cursor::new(&bytes[..]));
        let pixels = dec.decode().with_context(ctx)?;
        let info = dec.info().context("JPEG without a header")?;
        let channels = match info.pixel_format {
            jpeg_decoder::PixelFormat::L8 => 1,
            jpeg_decoder::PixelFormat::RGB24 => 3,
            f => bail!("{}: unsupported JPEG pixel format {f:?}", path.display()),
        };
        let codes: Vec<f64> = pixels.iter().map(|&b| f64::from(b)).collect();
        Ok((
            usize::from(info.width),
            usize::from(info.height),
            luminance(&codes, channels),
        ))
    } else {
        bail!(
            "{}: not a PNG or JPEG file (by its first bytes)",
            path.display()
        )
    }
}

/// Rec. 709 luminance of code values with `channels` per pixel (grey taken as is; alpha
/// ignored), the same weights as [`tmqi::ldr_luminance`].
fn luminance(codes: &[f64], channels: usize) -> Vec<f64> {
    codes
        .chunks_exact(channels)
        .map(|p| {
            if channels < 3 {
                p[0]
            } else {
                0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]
            }
        })
        .collect()
}
