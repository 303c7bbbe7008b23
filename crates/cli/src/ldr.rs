//! The tone-mapped images `hdrtm score` reads: PNG (the `png` crate) and JPEG (`zune-jpeg`),
//! as Rec. 709 luminance of 8-bit code values. The header is read first, so that its size can
//! be checked (against the HDR's, against [`Limits`]) before any pixel is decoded.

use anyhow::{bail, Context};
use hdrtm_io::Limits;
use std::fs::File;
use std::io::{BufRead, BufReader, Cursor, Seek};
use std::path::{Path, PathBuf};

/// A PNG or JPEG whose header has been read, not yet its pixels. 16-bit PNG samples are
/// divided by 257 (onto 8-bit code values).
pub struct LdrFile<R: BufRead + Seek = BufReader<File>> {
    path: PathBuf,
    /// Width in pixels, from the header.
    pub width: usize,
    /// Height in pixels, from the header.
    pub height: usize,
    limits: Limits,
    decoder: LdrDecoder<R>,
}

enum LdrDecoder<R: BufRead + Seek> {
    Png(Box<png::Reader<R>>),
    Jpeg(Box<zune_jpeg::JpegDecoder<R>>),
}

impl LdrFile {
    /// Reads the header of `path` (PNG or JPEG, by its first bytes); `limits` bound what the
    /// decoders may allocate. The size is the caller's to check.
    pub fn open(path: &Path, limits: &Limits) -> anyhow::Result<Self> {
        let file = File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
        LdrFile::from_reader(BufReader::new(file), path, limits)
    }
}

/// Decodes PNG or JPEG `bytes` (the fuzz target's entry point): `(width, height,
/// luminance)`, the size checked against `limits` before the pixels are decoded.
pub fn decode_bytes(bytes: &[u8], limits: &Limits) -> anyhow::Result<(usize, usize, Vec<f64>)> {
    let path = Path::new("<bytes>");
    let ldr = LdrFile::from_reader(Cursor::new(bytes), path, limits)?;
    limits.check_dimensions(path, ldr.width as u64, ldr.height as u64)?;
    ldr.luminance()
}

impl<R: BufRead + Seek> LdrFile<R> {
    /// [`LdrFile::open`] on any reader; `path` names it in errors.
    pub fn from_reader(mut input: R, path: &Path, limits: &Limits) -> anyhow::Result<Self> {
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
    pub fn luminance(self) -> anyhow::Result<(usize, usize, Vec<f64>)> {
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
/// ignored), the same weights as [`hdrtm_core::tmqi::ldr_luminance`].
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
