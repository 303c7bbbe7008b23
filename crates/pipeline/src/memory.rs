//! Images held in memory: mapped with any operator, plain or supersampled, and written to a
//! file. What `hdrtm compare`, `hdrtm view` and Python's `tonemap`/`write` share with the
//! file runs: the same operators, the same supersampling rule ([`BlockMean`] for the other
//! operators, [`Mapper::map_row_supersampled`] for the default one), the same encodes and
//! the same writers.

use hdrtm_core::operators::{self, Operator, OperatorParams};
use hdrtm_core::srgb::{self, clean};
use hdrtm_core::{
    BlockMean, CoreError, Estimate, ImageView, Mapped, Mapper, OutputBuf, Params, RowStats,
    SampleKind,
};
use hdrtm_io::{OutputOptions, Row};
use rayon::prelude::*;
use std::path::Path;

/// How to map an image held in memory.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct Mapping<'a> {
    pub operator: Operator,
    pub params: &'a Params,
    /// Another operator's own settings.
    pub op_params: &'a OperatorParams,
    /// The default operator's estimate to map with (a sequence's filtered one, a preview's
    /// estimate of the full image); `None`: estimated from the image.
    pub estimate: Option<&'a Estimate>,
    /// The file's own luminance scale (`k`, cd/m² per unit) when it states one; the
    /// parameters' `luminance_scale` wins over it, and 179 is the default.
    pub file_scale: Option<f64>,
    /// Subpixels per output pixel along each axis (1: none).
    pub supersample: usize,
    /// The sample type of the result.
    pub kind: SampleKind,
    /// Keep a fourth (alpha) channel: clamped to [0, 1], not encoded, averaged over the
    /// subpixels like the colour.
    pub keep_alpha: bool,
    /// The default operator's display values left unclipped ([`Mapper::unclipped`]; `f32`
    /// results): for an image in a wide working space, whose colours a conversion to the
    /// output space brings into gamut afterwards.
    pub unclipped: bool,
}

impl<'a> Mapping<'a> {
    /// `operator` with `params` and `op_params`, estimated from the image, 8-bit, no
    /// supersampling, alpha dropped.
    pub fn new(operator: Operator, params: &'a Params, op_params: &'a OperatorParams) -> Self {
        Mapping {
            operator,
            params,
            op_params,
            estimate: None,
            file_scale: None,
            supersample: 1,
            kind: SampleKind::U8,
            keep_alpha: false,
            unclipped: false,
        }
    }
}

/// An image mapped in memory.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub struct MappedImage {
    /// `height × width × channels` samples.
    pub data: Mapped,
    pub width: usize,
    pub height: usize,
    /// 3, or 4 with alpha kept.
    pub channels: usize,
    /// The default operator's estimate (made for the other operators too, for reports).
    pub estimate: Estimate,
    /// Another operator's parameters as it used them (the default operator's estimate for
    /// the default one).
    pub operator_params: Vec<(&'static str, f64)>,
    /// What the mapping repaired (NaN and negative components; the default operator only).
    pub stats: RowStats,
}

/// Maps `image` as `m` says.
pub fn map_image(image: &ImageView<'_>, m: &Mapping<'_>) -> Result<MappedImage, CoreError> {
    let (w, h, sc) = (image.width(), image.height(), image.channels());
    let n = m.supersample.max(1);
    if w % n != 0 || h % n != 0 {
        return Err(CoreError::InvalidBuffer(format!(
            "supersample = {n}: the image ({w}×{h}) must hold whole {n}×{n} blocks of subpixels"
        )));
    }
    let dc = if m.keep_alpha && sc == 4 { 4 } else { 3 };
    let (ow, oh) = (w / n, h / n);
    let estimate = match m.estimate {
        Some(e) => e.clone(),
        None => hdrtm_core::estimate(image, m.params, m.file_scale)?,
    };
    let mut data = Mapped::zeroed(m.kind, ow * oh * dc);
    if m.operator == Operator::Barladian2005 {
        let mut mapper = Mapper::new(&estimate, m.params)?;
        if m.unclipped {
            mapper = mapper.unclipped();
        }
        let stats = map_default(&mapper, image, n, &mut data, dc)?;
        let operator_params = vec![
            ("adaptation", estimate.adaptation),
            ("white_initial", estimate.white_initial),
            ("reinhard_white", estimate.reinhard_white),
            ("luminance_scale", estimate.luminance_scale),
        ];
        return Ok(MappedImage {
            data,
            width: ow,
            height: oh,
            channels: dc,
            estimate,
            operator_params,
            stats,
        });
    }
    let out = operators::run_with(
        m.operator,
        image,
        estimate.luminance_scale,
        m.params,
        m.op_params,
    )?;
    encode_other(&out.linear, image, n, dc, &mut data);
    Ok(MappedImage {
        data,
        width: ow,
        height: oh,
        channels: dc,
        estimate,
        operator_params: out.params,
        stats: RowStats::default(),
    })
}

/// The default operator over every output row, in parallel.
fn map_default(
    mapper: &Mapper,
    image: &ImageView<'_>,
    n: usize,
    data: &mut Mapped,
    dc: usize,
) -> Result<RowStats, CoreError> {
    let sc = image.channels();
    if n == 1 {
        let len = data.len();
        return mapper.map_image(image, data.buf_mut(0..len), dc);
    }
    let row_out = image.width() / n * dc;
    let rows = image.height() / n;
    debug_assert_eq!(data.len(), rows * row_out);
    data.par_chunks_mut(rows * row_out, row_out)
        .enumerate()
        .map(|(y, d)| {
            let copy: Vec<f32>;
            let src = match image.packed_rows(y * n, (y + 1) * n) {
                Some(rows) => rows,
                None => {
                    copy = (y * n..(y + 1) * n)
                        .flat_map(|r| image.row(r))
                        .copied()
                        .collect();
                    &copy
                }
            };
            mapper.map_row_supersampled(src, sc, n, d, dc)
        })
        .try_reduce(RowStats::default, |mut a, b| {
            a += b;
            Ok(a)
        })
}

/// Another operator's linear display RGB (`w × h × 3`) into `data`: alpha (clamped) added
/// from `image` when `dc` is 4, `n × n` blocks averaged, then encoded.
fn encode_other(linear: &[f32], image: &ImageView<'_>, n: usize, dc: usize, data: &mut Mapped) {
    let (w, sc) = (image.width(), image.channels());
    let ow = w / n;
    let row_out = ow * dc;
    let out_rows = data.len() / row_out.max(1);
    // Per output row: the n subpixel rows (with alpha when kept), averaged, then encoded.
    let one_row = |y: usize, mut dst: OutputBuf<'_>| {
        let mut mean = BlockMean::new(ow, n, dc);
        let mut sub = vec![0f32; w * dc];
        let mut avg = vec![0f32; row_out];
        for r in y * n..(y + 1) * n {
            let lin = &linear[r * w * 3..(r + 1) * w * 3];
            if dc == 3 {
                sub.copy_from_slice(lin);
            } else {
                let src = image.row(r);
                for (x, px) in sub.chunks_exact_mut(4).enumerate() {
                    px[..3].copy_from_slice(&lin[x * 3..x * 3 + 3]);
                    px[3] = clean(src[x * sc + 3]) as f32;
                }
            }
            if n == 1 {
                avg.copy_from_slice(&sub);
            } else {
                mean.push_row(&sub);
            }
        }
        if n > 1 {
            mean.take(&mut avg);
        }
        encode_pixels(&avg, dc, &mut dst);
    };
    debug_assert!(out_rows * n <= image.height());
    data.par_chunks_mut(out_rows * row_out, row_out)
        .enumerate()
        .for_each(|(y, d)| one_row(y, d));
}

/// Encodes linear display pixels of `dc` values: colour by [`srgb::encode_row`], a fourth
/// (alpha) value clamped and scaled, not encoded.
fn encode_pixels(lin: &[f32], dc: usize, dst: &mut OutputBuf<'_>) {
    if dc == 3 {
        let d = match dst {
            OutputBuf::U8(d) => OutputBuf::U8(d),
            OutputBuf::U16(d) => OutputBuf::U16(d),
            OutputBuf::F32(d) => OutputBuf::F32(d),
        };
        srgb::encode_row(lin, d);
        return;
    }
    for (i, px) in lin.chunks_exact(dc).enumerate() {
        let (rgb, a) = (&px[..3], clean(px[3]));
        let range = i * dc..i * dc + 3;
        match dst {
            OutputBuf::U8(d) => {
                srgb::encode_row_u8(rgb, &mut d[range]);
                d[i * dc + 3] = (a * 255.0).round() as u8;
            }
            OutputBuf::U16(d) => {
                srgb::encode_row(rgb, OutputBuf::U16(&mut d[range]));
                d[i * dc + 3] = (a * 65535.0).round() as u16;
            }
            OutputBuf::F32(d) => {
                srgb::encode_row(rgb, OutputBuf::F32(&mut d[range]));
                d[i * dc + 3] = a as f32;
            }
        }
    }
}

/// Writes a whole image held in memory (`height` rows of `width × channels` samples of the
/// format's own sample type: 8- or 16-bit for PNG/JPEG, linear floats for OpenEXR, PFM and
/// RGBE) to `path`, atomically.
pub fn write_image(
    path: &Path,
    data: Row<'_>,
    width: usize,
    height: usize,
    channels: usize,
    options: &OutputOptions,
) -> crate::Result<()> {
    let row = width * channels;
    if data.len() != row * height {
        return Err(crate::Error::usage(
            path,
            format!(
                "{} samples for a {width}×{height} image of {channels} channels",
                data.len()
            ),
        ));
    }
    let mut writer = hdrtm_io::create_writer(path, width, height, channels, options)?;
    let (wanted, have) = (writer.sample_kind(), data.kind());
    if wanted != have {
        let name = |k| match k {
            SampleKind::U8 => "uint8",
            SampleKind::U16 => "uint16",
            SampleKind::F32 => "floating-point (linear display values)",
        };
        return Err(crate::Error::usage(
            path,
            format!(
                "this format takes {} samples, got {} (floating-point samples go to \
                 .exr/.pfm/.hdr, uint8 to .png/.jpg, uint16 to .png)",
                name(wanted),
                name(have)
            ),
        ));
    }
    for y in 0..height {
        writer.write_row(data.slice(y * row..(y + 1) * row))?;
    }
    writer.finish()?;
    Ok(())
}
