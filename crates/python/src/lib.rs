//! `hdrtm._hdrtm`: the Python extension of hdrtm, the tone mapping operator of Barladian,
//! Voloboi, Galaktionov and Kopylov, "An Effective Tone Mapping Operator for High Dynamic
//! Range Images", *Programming and Computer Software* 31(1), 2005.
//!
//! numpy arrays in and out; every computation runs with the GIL released and maps rows in
//! parallel through rayon. The Python package `hdrtm` (python/hdrtm) re-exports it.
#![deny(unsafe_code)]

mod array;
mod errors;
mod params;

use crate::array::{as_untyped, image_shape, Held, Rows};
use crate::errors::Failure;
use crate::params::{PyEstimate, PyParams};
use hdrtm_core::{ImageView, Mapped, Mapper, OutputBuf, RowStats, SampleKind};
use hdrtm_pipeline::write_image;
use numpy::ndarray::Array3;
use numpy::prelude::*;
use numpy::PyArray3;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use rayon::prelude::*;
use std::path::PathBuf;

fn output_kind(output: &str) -> PyResult<SampleKind> {
    match output {
        "uint8" => Ok(SampleKind::U8),
        "uint16" => Ok(SampleKind::U16),
        "float32" => Ok(SampleKind::F32),
        other => Err(PyValueError::new_err(format!(
            "output must be 'uint8', 'uint16' or 'float32', got {other:?}"
        ))),
    }
}

fn to_numpy<'py>(
    py: Python<'py>,
    mapped: Mapped,
    dims: (usize, usize, usize),
) -> PyResult<Bound<'py, PyAny>> {
    let shape_err = |e: numpy::ndarray::ShapeError| PyValueError::new_err(e.to_string());
    Ok(match mapped {
        Mapped::U8(v) => {
            PyArray3::from_owned_array(py, Array3::from_shape_vec(dims, v).map_err(shape_err)?)
                .into_any()
        }
        Mapped::U16(v) => {
            PyArray3::from_owned_array(py, Array3::from_shape_vec(dims, v).map_err(shape_err)?)
                .into_any()
        }
        Mapped::F32(v) => {
            PyArray3::from_owned_array(py, Array3::from_shape_vec(dims, v).map_err(shape_err)?)
                .into_any()
        }
    })
}

/// Maps rows held one slice each (row-strided views), in parallel.
fn map_split(
    mapper: &Mapper,
    rows: &[&[f32]],
    width: usize,
    sc: usize,
    output: SampleKind,
    dc: usize,
) -> Result<Mapped, hdrtm_core::CoreError> {
    map_each(rows, width * dc, output, |s, d| {
        mapper.map_row(s, sc, d, dc)
    })
}

/// One output row of `row_out` values per source row, mapped by `f` in parallel, into a
/// fresh buffer of the output type.
fn map_each(
    rows: &[&[f32]],
    row_out: usize,
    output: SampleKind,
    f: impl Fn(&[f32], OutputBuf<'_>) -> Result<RowStats, hdrtm_core::CoreError> + Sync,
) -> Result<Mapped, hdrtm_core::CoreError> {
    let n = rows.len() * row_out;
    macro_rules! go {
        ($t:ty, $zero:expr, $variant:ident) => {{
            let mut v: Vec<$t> = vec![$zero; n];
            v.par_chunks_mut(row_out)
                .zip(rows.par_iter())
                .try_for_each(|(d, s)| f(s, OutputBuf::$variant(d)).map(drop))?;
            Mapped::$variant(v)
        }};
    }
    Ok(match output {
        SampleKind::U8 => go!(u8, 0, U8),
        SampleKind::U16 => go!(u16, 0, U16),
        SampleKind::F32 => go!(f32, 0.0, F32),
    })
}

/// The operator named `name` (`hdrtm.operators`); `ValueError` lists the names.
fn operator_arg(name: &str) -> PyResult<hdrtm_core::operators::Operator> {
    use hdrtm_core::operators::Operator;
    name.parse::<Operator>().map_err(|_| {
        let names: Vec<&str> = Operator::ALL.iter().map(|o| o.name()).collect();
        PyValueError::new_err(format!(
            "operator = {name:?}: expected one of {}",
            names.join(", ")
        ))
    })
}

/// Tone maps an HDR image held in memory (Barladian et al. 2005).
///
/// `rgb` is an (H, W, 3) or (H, W, 4) array of linear RGB(A), float16, float32 or float64,
/// in any memory layout; float32 with contiguous rows (C order, or a crop of a bigger
/// array) is read in place, anything else is converted first. NaN, infinite and negative
/// components count as 0; alpha, if any, passes through (clamped to [0, 1], not encoded).
///
/// The parameters are estimated from a sparse grid of about 1 % of the pixels (section 3:
/// scene adaptation `Lwa` by eq. 2 with dark exclusion, initial white `Lwhite0` by
/// percentile, Reinhard white `W` fine-tuned so that `R(T(Lwhite0); W) = white_display`),
/// then every pixel is mapped by eq. 1 (the Tumblin–Rushmeier curve `T` with the Stevens
/// exponents of eq. 3 and the multiplier of eq. 4) and compressed by eq. 6, colour by ratio
/// (`C_out = Ldf · (C / Lw)^s`, `Lw` by eq. 5), and clipped to [0, 1].
///
/// `params` is a `Params`, an `Estimate` (whose adaptation, initial white and luminance
/// scale are then fixed), a dict, or None; `**overrides` set single fields by name;
/// `luminance_scale` is `k` in cd/m² per unit (default 179). `output` picks the result:
/// 'uint8' or 'uint16' sRGB, or 'float32' linear display values in [0, 1]. Returns a new
/// (H, W, C) array, C = the input's channels. The GIL is released while it works; do not
/// modify `rgb` from another thread meanwhile.
///
/// `supersample=N` reads `rgb` as N×N subpixels per output pixel (an anti-aliased render):
/// every subpixel is mapped, then each block is averaged in linear display values (paper
/// section 1); the result is (H/N, W/N, C), and H and W must be multiples of N.
///
/// `operator` picks a reference operator to compare against (`hdrtm.operators`:
/// 'tumblin1999', 'reinhard2002', 'reinhard2002-local', 'ward1997', 'drago2003',
/// 'durand2002', 'fattal2002', each with its paper's defaults; 'barladian2005-local', the
/// paper's curve on an edge-aware base layer; the view transforms 'agx',
/// 'khronos-pbr-neutral' and 'aces2' (the ACES 2.0 Output Transform, SDR Rec. 709) after an
/// exposure of the paper's Lwa to 18 % grey); the default is this
/// package's 'barladian2005'. `operator_params` sets a reference operator's own parameters
/// by name (the fields of its settings; the README lists them with defaults and meaning): a
/// number, None for `auto`, or a pair of numbers, e.g. `{"key": 0.3}`. An unknown name or a
/// value out of range is a `ValueError` that lists the valid names.
#[pyfunction]
#[pyo3(signature = (rgb, *, params=None, output="uint8", luminance_scale=None, supersample=1,
    operator="barladian2005", operator_params=None, **overrides))]
#[allow(clippy::too_many_arguments)]
fn tonemap<'py>(
    py: Python<'py>,
    rgb: &Bound<'py, PyAny>,
    params: Option<&Bound<'py, PyAny>>,
    output: &str,
    luminance_scale: Option<f64>,
    supersample: usize,
    operator: &str,
    operator_params: Option<&Bound<'py, PyDict>>,
    overrides: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    use hdrtm_core::operators::Operator;
    let output = output_kind(output)?;
    let p = params::resolve(params, luminance_scale, overrides)?;
    let op = operator_arg(operator)?;
    let op_params = params::operator_params(op, operator_params)?;
    let arr = as_untyped(rgb)?;
    array::check_float(&arr, "rgb")?;
    let (h, w, c) = image_shape(&arr, "rgb")?;
    let held = Held::new(&arr, "rgb")?;
    let input = held.input();
    if op != Operator::Barladian2005 || supersample != 1 {
        let n = supersample;
        if n == 0 || h % n != 0 || w % n != 0 {
            return Err(PyValueError::new_err(format!(
                "supersample = {n}: the image ({h}×{w}) must hold whole {n}×{n} blocks of subpixels"
            )));
        }
        let mapped = py
            .detach(|| -> Result<Mapped, Failure> {
                let packed: Vec<f32> = match input.rows() {
                    Rows::Packed(data) => data.into_owned(),
                    Rows::Split(rows) => rows.concat(),
                };
                let view = ImageView::new(&packed, w, h, c)?;
                let mut m = hdrtm_pipeline::Mapping::new(op, &p, &op_params);
                m.supersample = n;
                m.kind = output;
                m.keep_alpha = true;
                Ok(hdrtm_pipeline::map_image(&view, &m)?.data)
            })
            .map_err(|e| e.into_py(py))?;
        drop(held);
        return to_numpy(py, mapped, (h / n, w / n, c));
    }
    let mapped = py
        .detach(|| -> Result<Mapped, Failure> {
            match input.rows() {
                Rows::Packed(data) => {
                    let view = ImageView::new(&data, w, h, c)?;
                    let (_, _, mapped) = hdrtm_core::tonemap(&view, &p, None, output, c)?;
                    Ok(mapped)
                }
                Rows::Split(rows) => {
                    let est = array::Input::Rows(rows.clone()).estimate(w, h, c, &p)?;
                    let mapper = Mapper::new(&est, &p)?;
                    Ok(map_split(&mapper, &rows, w, c, output, c)?)
                }
            }
        })
        .map_err(|e| e.into_py(py))?;
    drop(held);
    to_numpy(py, mapped, (h, w, c))
}

/// Estimates the operator's parameters for an image held in memory (section 3 of the
/// paper) without mapping it. `rgb`, `params`, `luminance_scale` and `**overrides` are as
/// for `tonemap`. The result can be passed back as `params=`.
#[pyfunction]
#[pyo3(signature = (rgb, *, params=None, luminance_scale=None, **overrides))]
fn estimate(
    py: Python<'_>,
    rgb: &Bound<'_, PyAny>,
    params: Option<&Bound<'_, PyAny>>,
    luminance_scale: Option<f64>,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<PyEstimate> {
    let p = params::resolve(params, luminance_scale, overrides)?;
    let arr = as_untyped(rgb)?;
    array::check_float(&arr, "rgb")?;
    let (h, w, c) = image_shape(&arr, "rgb")?;
    let held = Held::new(&arr, "rgb")?;
    let input = held.input();
    let est = py
        .detach(|| input.estimate(w, h, c, &p))
        .map_err(|e| e.into_py(py))?;
    Ok(PyEstimate {
        inner: est,
        params: p,
    })
}

fn format_id(f: hdrtm_io::InputFormat) -> &'static str {
    match f {
        hdrtm_io::InputFormat::Rgbe => "rgbe",
        hdrtm_io::InputFormat::Exr => "exr",
        hdrtm_io::InputFormat::Pfm => "pfm",
    }
}

/// Reads an HDR file (Radiance RGBE .hdr/.pic, OpenEXR .exr, PFM .pfm; detected by its
/// first bytes) into a float32 array of shape (H, W, 3) or (H, W, 4), top row first, and
/// a metadata dict: format ('rgbe', 'exr' or 'pfm'), width, height, channels,
/// luminance_scale (the `k` the file implies, cd/m² per unit, or None), notes (a dict of
/// facts about the file), path. `exr_part` picks an OpenEXR part, view or layer.
#[pyfunction]
#[pyo3(signature = (path, *, exr_part=None))]
fn read<'py>(
    py: Python<'py>,
    path: PathBuf,
    exr_part: Option<String>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
    let options = hdrtm_io::OpenOptions {
        exr_part,
        ..Default::default()
    };
    let (info, data) = py
        .detach(|| hdrtm_io::read_image(&path, &options))
        .map_err(|e| errors::io_error(py, e))?;
    let arr = to_numpy(
        py,
        Mapped::F32(data),
        (info.height, info.width, info.channels),
    )?;
    let meta = PyDict::new(py);
    meta.set_item("format", format_id(info.format))?;
    meta.set_item("width", info.width)?;
    meta.set_item("height", info.height)?;
    meta.set_item("channels", info.channels)?;
    meta.set_item("luminance_scale", info.luminance_scale)?;
    let notes = PyDict::new(py);
    for (k, v) in &info.notes {
        notes.set_item(k, v)?;
    }
    meta.set_item("notes", notes)?;
    meta.set_item("path", info.path.to_string_lossy().as_ref())?;
    Ok((arr, meta))
}

fn png_compression(name: &str) -> PyResult<hdrtm_io::PngCompression> {
    use hdrtm_io::PngCompression as C;
    Ok(match name {
        "none" => C::None,
        "fast" => C::Fast,
        "balanced" => C::Balanced,
        "high" => C::High,
        other => {
            return Err(PyValueError::new_err(format!(
                "png_compression must be 'none', 'fast', 'balanced' or 'high', got {other:?}"
            )))
        }
    })
}

fn out_options(bit_depth: u8, quality: u8, compression: &str) -> PyResult<hdrtm_io::OutputOptions> {
    if bit_depth != 8 && bit_depth != 16 {
        return Err(PyValueError::new_err(format!(
            "bit_depth must be 8 or 16, got {bit_depth}"
        )));
    }
    if !(1..=100).contains(&quality) {
        return Err(PyValueError::new_err(format!(
            "quality must be in 1..=100, got {quality}"
        )));
    }
    Ok(hdrtm_io::OutputOptions {
        bit_depth,
        jpeg_quality: quality,
        png_compression: png_compression(compression)?,
        format: None,
        space: hdrtm_io::OutputSpace::Srgb,
        working: hdrtm_io::color::WorkingSpace::Rec709,
        gamut: hdrtm_io::color::GamutMapping::TowardGrey,
    })
}

/// Writes an (H, W, 3) or (H, W, 4) array to `path`, in the format its extension names:
/// uint8 to .png or .jpg, uint16 to 16-bit .png (sRGB-encoded values, as `tonemap`
/// returns them), floating point to .exr, .pfm or .hdr (linear values). The file appears
/// only once completely written (written to a temporary file, then renamed).
#[pyfunction]
#[pyo3(signature = (path, array, *, quality=92, png_compression="fast"))]
fn write(
    py: Python<'_>,
    path: PathBuf,
    array: &Bound<'_, PyAny>,
    quality: u8,
    png_compression: &str,
) -> PyResult<()> {
    let arr = as_untyped(array)?;
    let (h, w, c) = image_shape(&arr, "array")?;
    let np = py.import("numpy")?;
    let kind = arr.dtype().kind();
    let itemsize = arr.dtype().itemsize();
    let kw = PyDict::new(py);
    let bit_depth = match (kind, itemsize) {
        (b'u', 1) => 8,
        (b'u', 2) => 16,
        (b'f', _) => {
            kw.set_item("dtype", "float32")?;
            8
        }
        _ => {
            return Err(PyTypeError::new_err(format!(
                "array must be uint8, uint16 or floating point, got dtype {}",
                arr.dtype().str()?
            )))
        }
    };
    let options = out_options(bit_depth, quality, png_compression)?;
    // Copies only what is not already C-contiguous in the native type.
    let packed = np.call_method("ascontiguousarray", (&arr,), Some(&kw))?;
    let result = if let Ok(a) = packed.cast::<PyArray3<u8>>() {
        let ro = a.readonly();
        let s = ro
            .as_slice()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        py.detach(|| write_image(&path, hdrtm_io::Row::U8(s), w, h, c, &options))
    } else if let Ok(a) = packed.cast::<PyArray3<u16>>() {
        let ro = a.readonly();
        let s = ro
            .as_slice()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        py.detach(|| write_image(&path, hdrtm_io::Row::U16(s), w, h, c, &options))
    } else if let Ok(a) = packed.cast::<PyArray3<f32>>() {
        let ro = a.readonly();
        let s = ro
            .as_slice()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        py.detach(|| write_image(&path, hdrtm_io::Row::F32(s), w, h, c, &options))
    } else {
        // Byte-swapped integers.
        let kw = PyDict::new(py);
        kw.set_item("dtype", if bit_depth == 16 { "uint16" } else { "uint8" })?;
        let native = np.call_method("ascontiguousarray", (&arr,), Some(&kw))?;
        return write(py, path, &native, quality, png_compression);
    };
    result.map_err(|e| Failure::from(e).into_py(py))
}

/// Tone maps the file `src` into the file `dst`, exactly as the command line
/// `hdrtm SRC -o DST` does with the same parameters and options (section 3 estimation,
/// eq. 1–6 mapping; see `tonemap`), and returns the estimate. The same code runs both
/// (`hdrtm_pipeline`), so the files are the same bytes.
///
/// The luminance scale is the file's own unless given (`179 / EXPOSURE` for RGBE, the
/// OpenEXR `whiteLuminance`, else 179). `keep_alpha` keeps an input alpha channel in
/// outputs that hold one; `bit_depth` (8 or 16), `quality` (JPEG) and `png_compression`
/// are the CLI's options; `streaming` None streams as the CLI does (over 2 MP) in two
/// passes. `estimate` maps with exactly that estimate (e.g. from `filter_estimates`).
///
/// `output_space` ('srgb', 'display-p3', 'rec2020') converts and tags PNG and JPEG outputs
/// (the CLI's `--output-space`); 'rec2100-pq' and 'rec2100-hlg' write the HDR rendition as
/// 16-bit PNG; `gain_map=True` writes an Ultra HDR gain-map JPEG (`--gain-map`);
/// `hdr_headroom` (stops, default from the scene) sets the HDR rendition of either;
/// `chromatic_adaptation` ('bradford', 'cat02', 'none') adapts an OpenEXR file's white to D65;
/// `working_space` ('auto', 'rec709') is the CLI's `--working-space`: 'auto' maps a file whose
/// primaries reach outside Rec. 709 in linear Rec. 2020 instead of clipping it first;
/// `gamut_mapping` ('toward-grey', 'compress', 'clip') is the CLI's `--gamut-mapping`: how
/// such a file's colours outside the output space are brought into it.
///
/// `supersample=N` reads `src` as N×N subpixels per output pixel, as `tonemap` does (the
/// CLI's `--supersample N`, with any operator). `operator` and `operator_params`
/// are as for `tonemap` (the CLI's `--operator` and `--op-param`); the returned estimate is
/// then the default operator's, for reference. Errors the CLI reports are `ValueError`s
/// with its message (or the `OSError`, `FormatError` or `LimitError` of the file).
#[pyfunction]
#[pyo3(signature = (src, dst, *, params=None, keep_alpha=false, bit_depth=8, quality=92,
    png_compression="fast", exr_part=None, streaming=None, luminance_scale=None, estimate=None,
    supersample=1, operator="barladian2005", operator_params=None, output_space="srgb",
    gain_map=false, hdr_headroom=None, chromatic_adaptation="bradford", working_space="auto",
    gamut_mapping="toward-grey", **overrides))]
#[allow(clippy::too_many_arguments)]
fn tonemap_file(
    py: Python<'_>,
    src: PathBuf,
    dst: PathBuf,
    params: Option<&Bound<'_, PyAny>>,
    keep_alpha: bool,
    bit_depth: u8,
    quality: u8,
    png_compression: &str,
    exr_part: Option<String>,
    streaming: Option<bool>,
    luminance_scale: Option<f64>,
    estimate: Option<PyRef<'_, PyEstimate>>,
    supersample: usize,
    operator: &str,
    operator_params: Option<&Bound<'_, PyDict>>,
    output_space: &str,
    gain_map: bool,
    hdr_headroom: Option<f64>,
    chromatic_adaptation: &str,
    working_space: &str,
    gamut_mapping: &str,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<PyEstimate> {
    let p = match &estimate {
        // The estimate's own parameters (Lda, Cmax, …) go with it.
        Some(e) if params.is_none() => {
            let own = PyParams {
                inner: e.params.clone(),
            };
            let own = Bound::new(py, own)?;
            params::resolve(Some(own.as_any()), luminance_scale, overrides)?
        }
        _ => params::resolve(params, luminance_scale, overrides)?,
    };
    if supersample == 0 {
        return Err(PyValueError::new_err("supersample = 0: expected ≥ 1"));
    }
    let op = operator_arg(operator)?;
    let mut job = hdrtm_pipeline::Job::new(src, Some(dst));
    job.params = p.clone();
    job.wide_working = match working_space {
        "auto" => true,
        "rec709" => false,
        other => {
            return Err(PyValueError::new_err(format!(
                "working_space = {other:?}: expected 'auto' or 'rec709'"
            )))
        }
    };
    job.open = hdrtm_io::OpenOptions {
        exr_part,
        adaptation: adaptation_arg(chromatic_adaptation)?,
        ..Default::default()
    };
    job.out_options = out_options(bit_depth, quality, png_compression)?;
    job.out_options.gamut =
        hdrtm_io::color::GamutMapping::from_name(gamut_mapping).ok_or_else(|| {
            PyValueError::new_err(format!(
                "gamut_mapping = {gamut_mapping:?}: expected 'toward-grey', 'compress' or 'clip'"
            ))
        })?;
    job.out_options.space = hdrtm_io::OutputSpace::from_name(output_space).ok_or_else(|| {
        PyValueError::new_err(format!(
            "output_space = {output_space:?}: expected 'srgb', 'display-p3', 'rec2020', \
             'rec2100-pq' or 'rec2100-hlg'"
        ))
    })?;
    let hdr_space = job.out_options.space.hdr_peak().is_some();
    if !gain_map && !hdr_space && hdr_headroom.is_some() {
        return Err(PyValueError::new_err(
            "hdr_headroom needs gain_map=True or output_space 'rec2100-pq' or 'rec2100-hlg'",
        ));
    }
    if hdr_space {
        job.hdr_headroom = headroom_arg(hdr_headroom)?;
    }
    job.gain_map = if gain_map {
        Some(hdrtm_pipeline::GainMap {
            headroom: headroom_arg(hdr_headroom)?,
        })
    } else {
        None
    };
    job.stream = streaming;
    job.keep_alpha = keep_alpha;
    job.supersample = supersample;
    job.operator = op;
    job.op_params = params::operator_params(op, operator_params)?;
    job.estimate = estimate.map(|e| e.inner.clone());
    let report = py
        .detach(|| hdrtm_pipeline::run(job))
        .map_err(|e| errors::pipeline_error(py, e))?;
    Ok(PyEstimate {
        inner: report.estimate,
        params: p,
    })
}

/// Tone maps an HDR video (PQ or HLG, decoded by ffmpeg) into a video, exactly as the
/// command line `hdrtm sequence SRC -o DST` does (the same `hdrtm_pipeline::video` code):
/// every frame estimated (pass 1), the estimates filtered over time at the video's own frame
/// rate (`time_constant`, `filter` as for `filter_estimates`; `temporal=False` maps every
/// frame with its own), every frame decoded again and mapped (pass 2; one pass in all when
/// `filter='causal'` or `temporal=False`, with the same estimates), encoded by ffmpeg into
/// `dst` (`.mp4`, `.mkv`, `.mov`, `.webm`) with `codec` ('h264', 'hevc', 'prores', 'av1';
/// None: H.264, AV1 for WebM) at `crf`, audio copied unless `audio=False`. PQ is absolute
/// (cd/m², the luminance scale 1); HLG's peak is `hlg_peak` cd/m². Returns the estimates the
/// frames were mapped with. An SDR video, a corrupt one or a failing ffmpeg is a
/// `ValueError` naming the file; nothing is written then.
#[pyfunction]
#[pyo3(signature = (src, dst, *, params=None, time_constant=0.5, filter="zero-lag",
    temporal=true, codec=None, crf=None, hlg_peak=1000.0, audio=true, operator="barladian2005",
    operator_params=None, luminance_scale=None, **overrides))]
#[allow(clippy::too_many_arguments)]
fn tonemap_video(
    py: Python<'_>,
    src: PathBuf,
    dst: PathBuf,
    params: Option<&Bound<'_, PyAny>>,
    time_constant: f64,
    filter: &str,
    temporal: bool,
    codec: Option<&str>,
    crf: Option<u32>,
    hlg_peak: f64,
    audio: bool,
    operator: &str,
    operator_params: Option<&Bound<'_, PyDict>>,
    luminance_scale: Option<f64>,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<Vec<PyEstimate>> {
    use hdrtm_core::temporal::{FilterKind, TemporalFilter};
    use hdrtm_pipeline::video;
    let p = params::resolve(params, luminance_scale, overrides)?;
    let kind = match filter {
        "zero-lag" => FilterKind::ZeroLag,
        "causal" => FilterKind::Causal,
        other => {
            return Err(PyValueError::new_err(format!(
                "filter = {other:?}: expected 'zero-lag' or 'causal'"
            )))
        }
    };
    if !(time_constant.is_finite() && time_constant >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "time_constant = {time_constant}: expected ≥ 0"
        )));
    }
    if !(hlg_peak.is_finite() && hlg_peak > 0.0) {
        return Err(PyValueError::new_err(format!(
            "hlg_peak = {hlg_peak}: expected > 0"
        )));
    }
    let codec = codec
        .map(|c| {
            video::Codec::from_name(c).ok_or_else(|| {
                PyValueError::new_err(format!(
                    "codec = {c:?}: expected 'h264', 'hevc', 'prores' or 'av1'"
                ))
            })
        })
        .transpose()?;
    let op = operator_arg(operator)?;
    let mut m = video::VideoMapping::new(p.clone());
    m.operator = op;
    m.op_params = params::operator_params(op, operator_params)?;
    m.hlg_peak = hlg_peak;
    let f = TemporalFilter {
        kind,
        fps: 24.0,
        time_constant: if temporal { time_constant } else { 0.0 },
    };
    let estimates = py
        .detach(|| video::tonemap_video(&src, &dst, &m, &f, codec, crf, audio))
        .map_err(|e| errors::pipeline_error(py, e))?;
    Ok(estimates
        .into_iter()
        .map(|inner| PyEstimate {
            inner,
            params: p.clone(),
        })
        .collect())
}

/// `chromatic_adaptation`'s choices.
fn adaptation_arg(name: &str) -> PyResult<hdrtm_io::color::Adaptation> {
    use hdrtm_io::color::Adaptation;
    match name {
        "bradford" => Ok(Adaptation::Bradford),
        "cat02" => Ok(Adaptation::Cat02),
        "none" => Ok(Adaptation::None),
        other => Err(PyValueError::new_err(format!(
            "chromatic_adaptation = {other:?}: expected 'bradford', 'cat02' or 'none'"
        ))),
    }
}

/// `hdr_headroom`, checked as the CLI checks `--hdr-headroom`.
fn headroom_arg(h: Option<f64>) -> PyResult<Option<f64>> {
    match h {
        Some(v) if !(0.5..=6.0).contains(&v) => Err(PyValueError::new_err(format!(
            "hdr_headroom = {v}: expected 0.5 to 6 stops"
        ))),
        _ => Ok(h),
    }
}

/// Tone maps the file `src` and returns an Ultra HDR gain-map JPEG's bytes (what
/// `tonemap_file(src, "x.jpg", gain_map=True)` writes): the SDR rendition as the primary
/// image, and a gain map to the same operator's HDR rendition with `hdr_headroom` stops
/// above SDR white (default: from the scene, 1 to 3 stops).
#[pyfunction]
#[pyo3(signature = (src, *, params=None, quality=92, hdr_headroom=None, exr_part=None,
    luminance_scale=None, estimate=None, chromatic_adaptation="bradford", **overrides))]
#[allow(clippy::too_many_arguments)]
fn gain_map_jpeg<'py>(
    py: Python<'py>,
    src: PathBuf,
    params: Option<&Bound<'_, PyAny>>,
    quality: u8,
    hdr_headroom: Option<f64>,
    exr_part: Option<String>,
    luminance_scale: Option<f64>,
    estimate: Option<PyRef<'_, PyEstimate>>,
    chromatic_adaptation: &str,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<Bound<'py, pyo3::types::PyBytes>> {
    let p = params::resolve(params, luminance_scale, overrides)?;
    let mut job = hdrtm_pipeline::Job::new(src, None);
    job.params = p;
    job.open = hdrtm_io::OpenOptions {
        exr_part,
        adaptation: adaptation_arg(chromatic_adaptation)?,
        ..Default::default()
    };
    job.out_options = out_options(8, quality, "fast")?;
    job.gain_map = Some(hdrtm_pipeline::GainMap {
        headroom: headroom_arg(hdr_headroom)?,
    });
    job.estimate = estimate.map(|e| e.inner.clone());
    let (_, bytes) = py
        .detach(|| hdrtm_pipeline::gain_map_jpeg(job))
        .map_err(|e| errors::pipeline_error(py, e))?;
    Ok(pyo3::types::PyBytes::new(py, &bytes))
}

/// Estimates the parameters of an HDR file without mapping it (section 3): reads only the
/// rows the sparse grid samples (and stops after the last), as the CLI's first pass does.
/// The luminance scale is the file's own unless given.
#[pyfunction]
#[pyo3(signature = (path, *, params=None, luminance_scale=None, exr_part=None, **overrides))]
fn estimate_file(
    py: Python<'_>,
    path: PathBuf,
    params: Option<&Bound<'_, PyAny>>,
    luminance_scale: Option<f64>,
    exr_part: Option<String>,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<PyEstimate> {
    let p = params::resolve(params, luminance_scale, overrides)?;
    let options = hdrtm_io::OpenOptions {
        exr_part,
        ..Default::default()
    };
    let est = py
        .detach(|| hdrtm_pipeline::estimate_file(&path, &p, &options))
        .map_err(|e| errors::pipeline_error(py, e))?;
    Ok(PyEstimate {
        inner: est,
        params: p,
    })
}

/// Filters per-frame estimates over time, so that an animation's brightness changes
/// smoothly (paper section 1): `ln Lwa` and `ln T⁻¹(W)` (the physical white) go through an
/// exponential filter with time constant `time_constant` seconds at `fps` frames a second,
/// `α = 1 − exp(−1/(fps·τ))`: `filter='zero-lag'` runs it forwards then backwards (offline
/// sequences: no delay), `'causal'` forwards only (live use, like eye adaptation). Returns
/// one estimate per frame, to pass as `tonemap_file(..., estimate=)`. One frame comes back
/// unchanged. The parameters are those of the first estimate.
#[pyfunction]
#[pyo3(signature = (estimates, *, fps=24.0, time_constant=0.5, filter="zero-lag"))]
fn filter_estimates(
    estimates: Vec<PyRef<'_, PyEstimate>>,
    fps: f64,
    time_constant: f64,
    filter: &str,
) -> PyResult<Vec<PyEstimate>> {
    use hdrtm_core::temporal::{FilterKind, TemporalFilter};
    let kind = match filter {
        "zero-lag" => FilterKind::ZeroLag,
        "causal" => FilterKind::Causal,
        other => {
            return Err(PyValueError::new_err(format!(
                "filter = {other:?}: expected 'zero-lag' or 'causal'"
            )))
        }
    };
    if !(fps.is_finite() && fps > 0.0) {
        return Err(PyValueError::new_err(format!("fps = {fps}: expected > 0")));
    }
    if !(time_constant.is_finite() && time_constant >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "time_constant = {time_constant}: expected ≥ 0"
        )));
    }
    let Some(first) = estimates.first() else {
        return Ok(Vec::new());
    };
    let params = first.params.clone();
    let own: Vec<hdrtm_core::Estimate> = estimates.iter().map(|e| e.inner.clone()).collect();
    let f = TemporalFilter {
        kind,
        fps,
        time_constant,
    };
    Ok(f.apply(&own, &params)
        .into_iter()
        .map(|inner| PyEstimate {
            inner,
            params: params.clone(),
        })
        .collect())
}

/// The `hdrtm` command (the console script of the wheel, `hdrtm._cli.main`): runs the Rust
/// binary's command line on `argv` (the first item is the program's name) and returns its
/// exit status. Once per process: it watches for signals (SIGINT, SIGTERM and SIGHUP remove
/// the temporaries and exit 128 + the signal) and `--threads` sets rayon's global pool.
#[pyfunction]
fn _run_cli(py: Python<'_>, argv: Vec<std::ffi::OsString>) -> u8 {
    py.detach(|| hdrtm_cli::exit_status(hdrtm_cli::run(argv)))
}

#[pymodule]
fn _hdrtm(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    let names: Vec<&str> = hdrtm_core::operators::Operator::ALL
        .iter()
        .map(|o| o.name())
        .collect();
    m.add("operators", PyTuple::new(py, names)?)?;
    m.add(
        "DEFAULT_LUMINANCE_SCALE",
        hdrtm_core::DEFAULT_LUMINANCE_SCALE,
    )?;
    m.add("FormatError", py.get_type::<errors::FormatError>())?;
    m.add("LimitError", py.get_type::<errors::LimitError>())?;
    m.add_class::<PyParams>()?;
    m.add_class::<PyEstimate>()?;
    m.add_function(wrap_pyfunction!(tonemap, m)?)?;
    m.add_function(wrap_pyfunction!(estimate, m)?)?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(write, m)?)?;
    m.add_function(wrap_pyfunction!(tonemap_file, m)?)?;
    m.add_function(wrap_pyfunction!(tonemap_video, m)?)?;
    m.add_function(wrap_pyfunction!(gain_map_jpeg, m)?)?;
    m.add_function(wrap_pyfunction!(filter_estimates, m)?)?;
    m.add_function(wrap_pyfunction!(estimate_file, m)?)?;
    m.add_function(wrap_pyfunction!(_run_cli, m)?)?;
    Ok(())
}
