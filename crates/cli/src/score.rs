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

type Input = std::io::BufReader<std::fs::File>;

/// A PNG or JPEG whose header has been read, not yet its pixels. 16-bit PNG samples are
/// divided by 257 (onto 8-bit code values).
struct LdrFile {
    path: PathBuf,
    width: usize,
    height: usize,
    limits: hdrtm_io::Limits,
    decoder: LdrDecoder,
}

enum LdrDecoder {
    Png(Box<png::Reader<Input>>),
    Jpeg(Box<zune_jpeg::JpegDecoder<Input>>),
}

impl LdrFile {
    /// Reads the header of `path` (PNG or JPEG, by its first bytes); `limits` bound what the
    /// decoders may allocate. The size is the caller's to check.
    fn open(path: &Path, limits: &hdrtm_io::Limits) -> anyhow::Result<Self> {
        use std::io::{BufRead, BufReader};
        let file =
            std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
        let mut input = BufReader::new(file);
        let magic = input
            .fill_buf()
            .with_context(|| format!("cannot read {}", path.display()))?;
        let ctx = || format!("cannot decode {}", path.display());
        let (width, height, decoder) = if magic.starts_with(b"\x89PNG") {
            let mut dec = png::Decoder::new_with_limits(
                input,
                png::Limits {
                    bytes: usize::try_from(limits.max_alloc).unwrap_or(usize::MAX),
                },
            );
            let header = dec.read_header_info().with_context(ctx)?;
            let (w, h) = (header.width, header.height);
            // EXPAND: palette to RGB, grey below 8 bits to 8 bits, tRNS to alpha.
            dec.set_transformations(png::Transformations::EXPAND);
            let reader = dec.read_info().with_context(ctx)?;
            (w as usize, h as usize, LdrDecoder::Png(Box::new(reader)))
        } else if magic.starts_with(&[0xff, 0xd8]) {
            // The decoder's own size limits (16384 by default) are lifted to JPEG's 65535:
            // ours are checked once the header is read.
            let options = zune_jpeg::zune_core::options::DecoderOptions::default()
                .set_max_width(usize::from(u16::MAX))
                .set_max_height(usize::from(u16::MAX));
            let mut dec = zune_jpeg::JpegDecoder::new_with_options(input, options);
            dec.decode_headers().with_context(ctx)?;
            let info = dec.info().context("JPEG without a header")?;
            let (w, h) = (usize::from(info.width), usize::from(info.height));
            (w, h, LdrDecoder::Jpeg(Box::new(dec)))
        } else {
            bail!(
                "{}: not a PNG or JPEG file (by its first bytes)",
                path.display()
            )
        };
        Ok(LdrFile {
            path: path.to_path_buf(),
            width,
            height,
            limits: *limits,
            decoder,
        })
    }

    /// Decodes the pixels: `(width, height, luminance)`.
    fn luminance(self) -> anyhow::Result<(usize, usize, Vec<f64>)> {
        let path = &self.path;
        let ctx = || format!("cannot decode {}", path.display());
        let pixels = self.width * self.height;
        self.limits
            .check_alloc(path, (pixels as u64).saturating_mul(8))?;
        let lum = match self.decoder {
            LdrDecoder::Png(mut reader) => {
                let size = reader.output_buffer_size().context("PNG too large")?;
                self.limits.check_alloc(path, size as u64)?;
                let mut buf = vec![0u8; size];
                let frame = reader.next_frame(&mut buf).with_context(ctx)?;
                let channels = frame.color_type.samples();
                let buf = &buf[..frame.buffer_size()];
                match frame.bit_depth {
                    png::BitDepth::Sixteen => luminance(
                        buf.chunks_exact(2)
                            .map(|b| f64::from(u16::from_be_bytes([b[0], b[1]])) / 257.0),
                        channels,
                    ),
                    png::BitDepth::Eight => luminance(buf.iter().map(|&b| f64::from(b)), channels),
                    d => bail!("{}: unexpected PNG bit depth {d:?}", path.display()),
                }
            }
            LdrDecoder::Jpeg(mut dec) => {
                use zune_jpeg::zune_core::colorspace::ColorSpace;
                // Grey stays grey (its code value is its luminance); anything else to RGB.
                let out = if dec.input_colorspace() == Some(ColorSpace::Luma) {
                    ColorSpace::Luma
                } else {
                    ColorSpace::RGB
                };
                dec.set_options(dec.options().jpeg_set_out_colorspace(out));
                let size = dec.output_buffer_size().context("JPEG too large")?;
                self.limits.check_alloc(path, size as u64)?;
                let mut buf = vec![0u8; size];
                dec.decode_into(&mut buf).with_context(ctx)?;
                luminance(buf.iter().map(|&b| f64::from(b)), out.num_components())
            }
        };
        if lum.len() != pixels {
            bail!(
                "{}: decoded {} pixels, the header says {}×{}",
                path.display(),
                lum.len(),
                self.width,
                self.height
            );
        }
        Ok((self.width, self.height, lum))
    }
}

/// Rec. 709 luminance of code values with `channels` per pixel (grey taken as is; alpha
/// ignored), the same weights as [`tmqi::ldr_luminance`].
fn luminance(codes: impl ExactSizeIterator<Item = f64>, channels: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(codes.len() / channels);
    let mut px = [0f64; 4];
    for (i, v) in codes.enumerate() {
        px[i % channels] = v;
        if i % channels == channels - 1 {
            out.push(if channels < 3 {
                px[0]
            } else {
                0.2126 * px[0] + 0.7152 * px[1] + 0.0722 * px[2]
            });
        }
    }
    out
}
