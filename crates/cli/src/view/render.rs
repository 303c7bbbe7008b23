//! Rendering for the page: estimates (per frame, temporally filtered for a sequence),
//! previews and tiles as 8-bit sRGB, the false-colour luminance map, the histogram and the
//! curve, one pixel's values, and full-resolution exports.

use super::query::{BadRequest, Settings};
use super::state::{Image, OperatorCache, State};
use hdrtm_core::operators::{Operator, OperatorParams};
use hdrtm_core::{srgb, Estimate, Mapped, Mapper, Params, SampleKind};
use hdrtm_io::color::{GamutMapping, WorkingSpace};
use hdrtm_io::space::{encode_u8, SpaceConverter};
use hdrtm_io::OutputSpace;
use rayon::prelude::*;
use std::sync::Arc;

/// Tile size in pixels.
pub const TILE: usize = 256;

/// False-colour map of log10 world luminance: (log10 cd/m², sRGB colour) stops, from
/// deep blue at 10⁻² to white at 10⁵.
pub const FALSE_COLOUR: &[(f64, [u8; 3])] = &[
    (-2.0, [48, 18, 59]),
    (-1.0, [70, 107, 227]),
    (0.0, [40, 187, 236]),
    (1.0, [49, 241, 153]),
    (2.0, [164, 252, 60]),
    (3.0, [251, 185, 56]),
    (4.0, [228, 70, 10]),
    (5.0, [122, 4, 3]),
];

fn bad(e: impl std::fmt::Display) -> BadRequest {
    BadRequest(e.to_string())
}

/// The luminance scale `k` in use for `s`.
pub fn luminance_scale(state: &State, s: &Settings) -> f64 {
    s.params
        .luminance_scale
        .or(state.inputs[s.img].file_scale)
        .unwrap_or(hdrtm_core::DEFAULT_LUMINANCE_SCALE)
}

/// The settings' parameters for input `img`: in the wide working space the luminance weights
/// are carried over (`w · M`), as the file pipeline does, so that every colour keeps its
/// luminance.
pub fn params_for(state: &State, s: &Settings, img: usize) -> Params {
    let mut p = s.params.clone();
    let w = state.inputs[img].working;
    if w != WorkingSpace::Rec709 {
        p.luminance_weights = w.weights_from_rec709(p.luminance_weights);
    }
    p
}

/// `src` (in `working`) in linear Rec. 709, as the other operators and gain maps take it
/// (negative components kept, as a reader converting to Rec. 709 keeps them).
fn to_rec709(src: &Image, working: WorkingSpace) -> std::borrow::Cow<'_, Image> {
    if working == WorkingSpace::Rec709 {
        return std::borrow::Cow::Borrowed(src);
    }
    let mut data = src.data.clone();
    working.convert_to_rec709(&mut data, src.channels);
    std::borrow::Cow::Owned(Image { data, ..*src })
}

/// Per-frame estimates of a sequence before and after temporal filtering.
pub struct SequenceEstimates {
    pub key: String,
    pub raw: Vec<Estimate>,
    pub filtered: Vec<Estimate>,
}

/// The estimates of every frame, raw and filtered, for the settings' parameters.
pub fn sequence_estimates(
    state: &State,
    s: &Settings,
) -> Result<Arc<SequenceEstimates>, BadRequest> {
    let key = format!(
        "{:?}|{}|{}|{}",
        s.temporal.kind,
        s.temporal.fps,
        s.temporal.time_constant,
        Settings {
            img: 0,
            ..s.clone()
        }
        .key()
    );
    let mut cache = state.seq_cache.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(c) = cache.as_ref().filter(|c| c.key == key) {
        return Ok(Arc::clone(c));
    }
    let raw: Vec<Estimate> = state
        .inputs
        .par_iter()
        .enumerate()
        .map(|(k, i)| hdrtm_core::estimate(&i.full.view(), &params_for(state, s, k), i.file_scale))
        .collect::<Result<_, _>>()
        .map_err(bad)?;
    let filtered = s.temporal.apply(&raw, &s.params);
    let c = Arc::new(SequenceEstimates { key, raw, filtered });
    *cache = Some(Arc::clone(&c));
    Ok(c)
}

/// The estimate the view maps with: the image's own, or for a sequence the filtered one.
pub fn estimate(state: &State, s: &Settings) -> Result<Estimate, BadRequest> {
    if state.sequence {
        return Ok(sequence_estimates(state, s)?.filtered[s.img].clone());
    }
    let input = &state.inputs[s.img];
    hdrtm_core::estimate(
        &input.full.view(),
        &params_for(state, s, s.img),
        input.file_scale,
    )
    .map_err(bad)
}

/// An 8-bit RGB image, encoded in `space` (sRGB, or the Display P3 of a wide canvas).
pub struct Rgb8 {
    pub data: Vec<u8>,
    pub width: usize,
    pub height: usize,
    pub space: OutputSpace,
}

/// Maps `src` with the settings, encoded in `space`. In Rec. 709 to sRGB: through
/// [`hdrtm_pipeline::map_image`] (any operator, on `src` itself; the default one with the
/// full image's estimate `est`), the file run's pixels. Otherwise the default operator maps
/// in the input's working space (unclipped in a wide one, as the file pipeline does) and the
/// values are converted to `space`; the other operators map Rec. 709.
fn map(
    state: &State,
    s: &Settings,
    est: &Estimate,
    src: &Image,
    space: OutputSpace,
) -> Result<Rgb8, BadRequest> {
    let input = &state.inputs[s.img];
    let working = input.working;
    let op_params = OperatorParams::default();
    if working == WorkingSpace::Rec709 && space == OutputSpace::Srgb {
        let mut m = hdrtm_pipeline::Mapping::new(s.op, &s.params, &op_params);
        m.estimate = Some(est);
        m.file_scale = input.file_scale;
        let out = hdrtm_pipeline::map_image(&src.view(), &m).map_err(bad)?;
        let Mapped::U8(data) = out.data else {
            unreachable!("asked for 8-bit")
        };
        return Ok(Rgb8 {
            data,
            width: out.width,
            height: out.height,
            space,
        });
    }
    let default_op = s.op == Operator::Barladian2005;
    let (src, params, from) = if default_op {
        (
            std::borrow::Cow::Borrowed(src),
            params_for(state, s, s.img),
            working,
        )
    } else {
        (
            to_rec709(src, working),
            s.params.clone(),
            WorkingSpace::Rec709,
        )
    };
    let mut m = hdrtm_pipeline::Mapping::new(s.op, &params, &op_params);
    m.estimate = Some(est);
    m.file_scale = input.file_scale;
    m.kind = SampleKind::F32;
    m.unclipped = default_op && working != WorkingSpace::Rec709;
    let out = hdrtm_pipeline::map_image(&src.view(), &m).map_err(bad)?;
    let Mapped::F32(linear) = out.data else {
        unreachable!("asked for floats")
    };
    Ok(Rgb8 {
        data: encode_u8(&linear, from, space),
        width: src.width,
        height: src.height,
        space,
    })
}

/// The false-colour map of `src`'s world luminance.
fn false_colour(state: &State, s: &Settings, src: &Image) -> Rgb8 {
    let k = luminance_scale(state, s);
    let w = params_for(state, s, s.img)
        .luminance_weights
        .map(|x| x as f32);
    let mut data = vec![0u8; src.width * src.height * 3];
    data.par_chunks_mut(src.width * 3)
        .zip(src.data.par_chunks(src.width * src.channels))
        .for_each(|(o, row)| {
            for (o, p) in o.chunks_exact_mut(3).zip(row.chunks_exact(src.channels)) {
                let l = f64::from(w[0] * p[0] + w[1] * p[1] + w[2] * p[2]) * k;
                o.copy_from_slice(&colour_of(l));
            }
        });
    Rgb8 {
        data,
        width: src.width,
        height: src.height,
        space: OutputSpace::Srgb,
    }
}

/// The false colour of a world luminance in cd/m².
pub fn colour_of(l: f64) -> [u8; 3] {
    let x = if l > 0.0 && l.is_finite() {
        l.log10()
    } else {
        f64::NEG_INFINITY
    };
    let (first, last) = (FALSE_COLOUR[0], FALSE_COLOUR[FALSE_COLOUR.len() - 1]);
    if x <= first.0 {
        return first.1;
    }
    if x >= last.0 {
        return last.1;
    }
    for w in FALSE_COLOUR.windows(2) {
        let ((x0, c0), (x1, c1)) = (w[0], w[1]);
        if x <= x1 {
            let t = (x - x0) / (x1 - x0);
            return [0, 1, 2].map(|i| {
                (f64::from(c0[i]) + t * (f64::from(c1[i]) - f64::from(c0[i]))).round() as u8
            });
        }
    }
    last.1
}

/// What to draw: the mapped image or the false-colour luminance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Mapped,
    FalseColour,
}

/// The preview: the in-memory downscaled copy, mapped, encoded in `space`.
pub fn preview(
    state: &State,
    s: &Settings,
    mode: Mode,
    space: OutputSpace,
) -> Result<Rgb8, BadRequest> {
    let input = &state.inputs[s.img];
    match mode {
        Mode::FalseColour => Ok(false_colour(state, s, &input.preview)),
        Mode::Mapped => {
            let est = estimate(state, s)?;
            map(state, s, &est, &input.preview, space)
        }
    }
}

/// The number of tile levels of an input: level `z` is the image reduced by `2^z`; the last
/// level fits one tile.
pub fn levels(width: usize, height: usize) -> u32 {
    let mut z = 0;
    while (width.max(height) >> z) > TILE {
        z += 1;
    }
    z + 1
}

/// Tile `(x, y)` of level `z`: at most [`TILE`]² pixels, smaller at the right and bottom.
#[allow(clippy::too_many_arguments)]
pub fn tile(
    state: &State,
    s: &Settings,
    mode: Mode,
    space: OutputSpace,
    z: usize,
    x: usize,
    y: usize,
) -> Result<Rgb8, BadRequest> {
    let input = &state.inputs[s.img];
    let full = &input.full;
    if z >= levels(full.width, full.height) as usize {
        return Err(BadRequest(format!(
            "invalid parameter z: {z} (levels 0 to {})",
            levels(full.width, full.height) - 1
        )));
    }
    let f = 1usize << z;
    let span = TILE * f;
    let (x0, y0) = (x.saturating_mul(span), y.saturating_mul(span));
    if x0 >= full.width {
        return Err(BadRequest(format!(
            "invalid parameter x: {x} is outside level {z}"
        )));
    }
    if y0 >= full.height {
        return Err(BadRequest(format!(
            "invalid parameter y: {y} is outside level {z}"
        )));
    }
    let (w, h) = ((full.width - x0).min(span), (full.height - y0).min(span));
    if mode == Mode::Mapped && s.op != Operator::Barladian2005 {
        // A reference operator may be local: map the whole image once, then cut the tile.
        let linear = operator_full(state, s)?;
        let region = crop(&linear, full.width, 3, x0, y0, w, h).reduced(f);
        return Ok(Rgb8 {
            data: encode_u8(&region.data, WorkingSpace::Rec709, space),
            width: region.width,
            height: region.height,
            space,
        });
    }
    let src = crop(&full.data, full.width, full.channels, x0, y0, w, h).reduced(f);
    match mode {
        Mode::FalseColour => Ok(false_colour(state, s, &src)),
        Mode::Mapped => {
            let est = estimate(state, s)?;
            map(state, s, &est, &src, space)
        }
    }
}

/// A copy of a region, RGB.
fn crop(data: &[f32], width: usize, c: usize, x0: usize, y0: usize, w: usize, h: usize) -> Image {
    let mut out = Vec::with_capacity(w * h * 3);
    for y in y0..y0 + h {
        let row = &data[(y * width + x0) * c..(y * width + x0 + w) * c];
        for p in row.chunks_exact(c) {
            out.extend_from_slice(&p[..3]);
        }
    }
    Image {
        data: out,
        width: w,
        height: h,
        channels: 3,
    }
}

/// A reference operator's output on the full image, cached for the current settings.
pub fn operator_full(state: &State, s: &Settings) -> Result<Arc<Vec<f32>>, BadRequest> {
    let key = s.key();
    let mut cache = state.cache.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(c) = cache.as_ref().filter(|c| c.key == key) {
        return Ok(Arc::clone(&c.linear));
    }
    let input = &state.inputs[s.img];
    let op_params = OperatorParams::default();
    let mut m = hdrtm_pipeline::Mapping::new(s.op, &s.params, &op_params);
    m.file_scale = input.file_scale;
    m.kind = SampleKind::F32;
    let full = to_rec709(&input.full, input.working);
    let out = hdrtm_pipeline::map_image(&full.view(), &m).map_err(bad)?;
    let Mapped::F32(linear) = out.data else {
        unreachable!("asked for floats")
    };
    let linear = Arc::new(linear);
    *cache = Some(OperatorCache {
        key,
        linear: Arc::clone(&linear),
    });
    Ok(linear)
}

/// Encodes an 8-bit RGB image as PNG (fast settings: this is for the screen), tagged with
/// its space: the sRGB chunk, or the ICC profile and cICP of Display P3.
pub fn png(img: &Rgb8) -> Vec<u8> {
    let mut out = Vec::with_capacity(img.data.len() / 2 + 1024);
    {
        let mut enc = png::Encoder::new(&mut out, img.width as u32, img.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        enc.set_filter(png::Filter::Up);
        if img.space == OutputSpace::Srgb {
            enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        }
        let mut w = enc.write_header().expect("writing to memory");
        if img.space != OutputSpace::Srgb {
            let path = std::path::Path::new("preview");
            // The profile compresses in memory; without it the preview would only be untagged.
            if let Ok(iccp) = hdrtm_io::ldr::iccp_payload(path, img.space) {
                w.write_chunk(png::chunk::ChunkType(*b"iCCP"), &iccp)
                    .expect("writing to memory");
            }
            w.write_chunk(png::chunk::ChunkType(*b"cICP"), &img.space.cicp())
                .expect("writing to memory");
        }
        w.write_image_data(&img.data).expect("writing to memory");
    }
    out
}

/// The HDR preview: a gain-map JPEG of the in-memory preview with the view's estimate and
/// parameters (the default operator only), as `--gain-map` writes for the full image. A
/// browser that shows gain maps (Chrome and Edge 116 or later, Safari 18) shows its HDR
/// rendition on a display with headroom, and its SDR picture elsewhere. `headroom`: stops
/// (`None`: from the scene).
pub fn gain_map_preview(
    state: &State,
    s: &Settings,
    headroom: Option<f64>,
) -> Result<(Vec<u8>, hdrtm_pipeline::GainMapReport), BadRequest> {
    if s.op != Operator::Barladian2005 {
        return Err(BadRequest(format!(
            "a gain map is made by the default operator (barladian2005), not {}",
            s.op.name()
        )));
    }
    if let Some(h) = headroom {
        let (lo, hi) = crate::args::HEADROOM_RANGE;
        if !(lo..=hi).contains(&h) {
            return Err(BadRequest(format!(
                "invalid parameter headroom: {h} (stops, {lo} to {hi})"
            )));
        }
    }
    let input = &state.inputs[s.img];
    let est = estimate(state, s)?;
    let settings = hdrtm_pipeline::GainMap { headroom };
    // Gain maps are made in Rec. 709, as the file pipeline makes them.
    let preview = to_rec709(&input.preview, input.working);
    let g =
        hdrtm_pipeline::gain_map_images(&preview.view(), &est, &s.params, settings).map_err(bad)?;
    let dims = (
        u16::try_from(g.width).map_err(bad)?,
        u16::try_from(g.height).map_err(bad)?,
    );
    let bytes = hdrtm_io::gainmap::encode(
        &input.path,
        &g.sdr,
        &g.map,
        dims,
        90,
        hdrtm_io::OutputSpace::Srgb,
        &g.report.metadata,
    )
    .map_err(bad)?;
    Ok((bytes, g.report))
}

/// A thumbnail of an input (long side 160 pixels), with its own default settings.
pub fn thumbnail(state: &State, s: &Settings) -> Result<Rgb8, BadRequest> {
    let input = &state.inputs[s.img];
    let small = input.preview.downscaled(160);
    let est = hdrtm_core::estimate(
        &input.full.view(),
        &params_for(state, s, s.img),
        input.file_scale,
    )
    .map_err(bad)?;
    let s = Settings {
        op: Operator::Barladian2005,
        ..s.clone()
    };
    map(state, &s, &est, &small, OutputSpace::Srgb)
}

/// The log10 world-luminance histogram of the preview, with the estimate and the curve.
pub fn analysis(state: &State, s: &Settings) -> Result<serde_json::Value, BadRequest> {
    const BINS: usize = 128;
    let input = &state.inputs[s.img];
    let est = estimate(state, s)?;
    let k = luminance_scale(state, s);
    let params = params_for(state, s, s.img);
    let w = params.luminance_weights;
    let src = &input.preview;
    let logs: Vec<f64> = src
        .data
        .par_chunks_exact(src.channels)
        .filter_map(|p| {
            let l = (w[0] * f64::from(p[0]) + w[1] * f64::from(p[1]) + w[2] * f64::from(p[2])) * k;
            (l > 0.0 && l.is_finite()).then(|| l.log10())
        })
        .collect();
    let (mut lo, mut hi) = logs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        (lo, hi) = (-2.0, 5.0);
    }
    // Keep the marks in view.
    for v in [est.adaptation, est.white_initial, est.dark_threshold] {
        if v > 0.0 && v.is_finite() {
            lo = lo.min(v.log10());
            hi = hi.max(v.log10());
        }
    }
    lo = lo.floor();
    hi = hi.ceil().max(lo + 1.0);
    let mut bins = vec![0u64; BINS];
    for &x in &logs {
        let i = (((x - lo) / (hi - lo)) * BINS as f64) as usize;
        bins[i.min(BINS - 1)] += 1;
    }
    let curve: Vec<f64> = if s.op == Operator::Barladian2005 {
        let m = Mapper::new(&est, &params).map_err(bad)?;
        (0..=BINS)
            .map(|i| {
                let l = 10f64.powf(lo + (hi - lo) * i as f64 / BINS as f64);
                m.display_luminance(l).clamp(0.0, 1.0)
            })
            .collect()
    } else {
        Vec::new()
    };
    let finite = |v: f64| if v.is_finite() { Some(v) } else { None };
    Ok(serde_json::json!({
        "estimate": est,
        "luminance_scale": k,
        "histogram": { "log10_min": lo, "log10_max": hi, "bins": bins },
        "curve": curve,
        "marks": {
            "adaptation": est.adaptation,
            "white_initial": est.white_initial,
            "dark_threshold": finite(est.dark_threshold),
        },
    }))
}

/// The values of pixel `(x, y)` of the full image: world RGB and luminance in cd/m², and
/// the display values under the settings.
pub fn pixel(
    state: &State,
    s: &Settings,
    x: usize,
    y: usize,
) -> Result<serde_json::Value, BadRequest> {
    let input = &state.inputs[s.img];
    let full = &input.full;
    if x >= full.width || y >= full.height {
        return Err(BadRequest(format!(
            "invalid parameter x/y: ({x}, {y}) is outside the {}×{} image",
            full.width, full.height
        )));
    }
    let i = (y * full.width + x) * full.channels;
    let rgb = [full.data[i], full.data[i + 1], full.data[i + 2]];
    let k = luminance_scale(state, s);
    let params = params_for(state, s, s.img);
    let w = params.luminance_weights;
    let lw = (w[0] * f64::from(rgb[0]) + w[1] * f64::from(rgb[1]) + w[2] * f64::from(rgb[2])) * k;
    let working = input.working;
    let (display, display_luminance, from) = if s.op == Operator::Barladian2005 {
        let est = estimate(state, s)?;
        let mut m = Mapper::new(&est, &params).map_err(bad)?;
        if working != WorkingSpace::Rec709 {
            m = m.unclipped();
        }
        (
            m.reference_pixel(rgb),
            Some(m.display_luminance(lw.max(0.0))),
            working,
        )
    } else {
        let linear = operator_full(state, s)?;
        let j = (y * full.width + x) * 3;
        (
            [0, 1, 2].map(|c| f64::from(linear[j + c])),
            None,
            WorkingSpace::Rec709,
        )
    };
    let srgb8 = if from == WorkingSpace::Rec709 {
        display.map(srgb::encode_u8)
    } else {
        let c = SpaceConverter::new(OutputSpace::Srgb, from, GamutMapping::TowardGrey);
        c.pixel(&display.map(|v| v as f32))
            .map(|v| (v * 255.0).round() as u8)
    };
    Ok(serde_json::json!({
        "x": x, "y": y,
        "world_rgb": rgb.map(|v| f64::from(v) * k),
        "working_space": working.name(),
        "world_luminance": lw,
        "display": display,
        "display_luminance": display_luminance,
        "srgb8": srgb8,
    }))
}

/// Why an export failed: the request (400), or writing the file (a full disk: 507; other
/// I/O: 500), which is the server's problem, not the client's.
pub enum ExportError {
    Bad(BadRequest),
    Write(hdrtm_io::Error),
}

impl From<BadRequest> for ExportError {
    fn from(b: BadRequest) -> Self {
        ExportError::Bad(b)
    }
}

/// What an export writes besides the settings' picture: its colour space and whether it is
/// a gain-map JPEG.
#[derive(Debug, Clone, Copy, Default)]
pub struct ExportKind {
    pub space: hdrtm_io::OutputSpace,
    pub gain_map: bool,
}

/// Writes the full-resolution image for the settings to `path` (PNG or JPEG, atomically),
/// through [`hdrtm_pipeline::write_image`]; another output space or a gain map goes through
/// the file pipeline with the view's estimate, as the command line the view shows does.
pub fn export(
    state: &State,
    s: &Settings,
    path: &std::path::Path,
    kind: ExportKind,
) -> Result<(), ExportError> {
    let wide = state.inputs[s.img].working != WorkingSpace::Rec709;
    if kind.gain_map
        || kind.space != hdrtm_io::OutputSpace::Srgb
        || (wide && s.op == Operator::Barladian2005)
    {
        return export_tagged(state, s, path, kind);
    }
    let input = &state.inputs[s.img];
    let full = &input.full;
    let data = if s.op == Operator::Barladian2005 {
        let est = estimate(state, s)?;
        map(state, s, &est, full, OutputSpace::Srgb)?.data
    } else {
        let linear = operator_full(state, s)?;
        encode_u8(&linear, WorkingSpace::Rec709, OutputSpace::Srgb)
    };
    let opts = hdrtm_io::OutputOptions::default();
    let row = hdrtm_io::Row::U8(&data);
    match hdrtm_pipeline::write_image(path, row, full.width, full.height, 3, &opts) {
        Ok(()) => Ok(()),
        Err(hdrtm_pipeline::Error::Io(e)) => Err(ExportError::Write(e)),
        Err(e) => Err(BadRequest(format!("export writes 8-bit PNG or JPEG only: {e}")).into()),
    }
}

/// An export in another colour space, a gain-map JPEG, or any export of the default operator
/// from a wide input: the default operator's file run of the input with the view's estimate
/// (a sequence's filtered one) and parameters, in the view's working space (the wide one
/// with `--working-space auto`, as the command line it shows).
fn export_tagged(
    state: &State,
    s: &Settings,
    path: &std::path::Path,
    kind: ExportKind,
) -> Result<(), ExportError> {
    if s.op != Operator::Barladian2005 {
        return Err(BadRequest(format!(
            "a gain map or another output space is made by the default operator (barladian2005), not {}",
            s.op.name()
        ))
        .into());
    }
    let est = estimate(state, s)?;
    let input = &state.inputs[s.img];
    let mut job = hdrtm_pipeline::Job::new(&input.path, Some(path.to_path_buf()));
    job.params = s.params.clone();
    job.estimate = Some(est);
    job.open.limits = state.limits;
    job.out_options.space = kind.space;
    job.gain_map = kind.gain_map.then(hdrtm_pipeline::GainMap::default);
    job.wide_working = state.wide_working;
    match hdrtm_pipeline::run(job) {
        Ok(_) => Ok(()),
        Err(hdrtm_pipeline::Error::Io(e)) => Err(ExportError::Write(e)),
        Err(e) => Err(BadRequest(format!("not exported: {e}")).into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_end_at_one_tile() {
        assert_eq!(levels(256, 100), 1);
        assert_eq!(levels(257, 100), 2);
        // 3840 / 2^4 = 240 ≤ 256.
        assert_eq!(levels(3840, 2160), 5);
    }

    #[test]
    fn false_colour_ends_and_middle() {
        assert_eq!(colour_of(0.0), FALSE_COLOUR[0].1);
        assert_eq!(colour_of(1e9), FALSE_COLOUR[7].1);
        // 10^0.5: halfway between the stops at 0 and 1.
        assert_eq!(colour_of(10f64.powf(0.5)), [45, 214, 195]);
    }
}
