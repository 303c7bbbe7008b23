//! `hdrtm compare`: one PNG sheet with every operator's result side by side (each labelled
//! with its parameters, time and TMQI), the input's false-colour luminance and its histogram
//! with the estimate marked; or, with `--score-table DIR`, a Markdown table of TMQI per file
//! and operator.

//!
//! [`sheet`] draws the sheet (panels, luminance map, histogram), [`table`] writes the table.

pub(crate) mod draw;
mod sheet;
mod table;

pub(crate) use sheet::write_png;

use anyhow::Context;
use clap::Args;
use hdrtm_cli::say;
use hdrtm_core::operators::{Operator, OperatorParams};
use hdrtm_core::tmqi::{self, Tmqi};
use hdrtm_core::{Estimate, ImageView, Mapped, Params, SampleKind};
use hdrtm_io::color::WorkingSpace;
use hdrtm_io::space::encode_u8;
use hdrtm_io::OutputSpace;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// `hdrtm compare` arguments.
#[derive(Debug, Args)]
#[command(after_help = "\
Examples:
  hdrtm compare memorial.hdr -o sheet.png
  hdrtm compare memorial.hdr -o sheet.png --operators barladian2005,reinhard2002,drago2003
  hdrtm compare --score-table corpus/ -o table.md
  hdrtm compare memorial.hdr -o sheet.png --gain-map    with the gain map and its HDR rendition
  hdrtm compare render.exr -o sheet.png --output-space display-p3    a wide-gamut sheet

Inputs larger than --max-size are downscaled first (area average in linear light), and every
operator runs on the downscaled image, for speed: the times, parameters and TMQI scores on the
sheet and in the table are those of the downscaled image (the sheet's title says so). An
operator that is not available is shown as such and the others go on. TMQI is Yeganeh & Wang
2013 (see 'hdrtm score --help'); it needs at least 161×161 pixels.

Exit status: 0 done, 1 an input could not be read or the output not written, 2 bad usage.")]
pub struct CompareArgs {
    /// The HDR input (.hdr, .exr, .pfm).
    #[arg(
        value_name = "INPUT",
        required_unless_present = "score_table",
        conflicts_with = "score_table"
    )]
    pub input: Option<PathBuf>,

    /// The sheet to write (.png); with --score-table, the Markdown file (default: stdout).
    #[arg(short, long, value_name = "OUTPUT")]
    pub output: Option<PathBuf>,

    /// Operators to show, comma-separated [default: all].
    #[arg(long, value_name = "A,B,...", value_delimiter = ',', value_parser = parse_operator)]
    pub operators: Vec<Operator>,

    /// Score every .hdr, .exr and .pfm file in DIR with every operator and write a Markdown
    /// table of TMQI per file and operator, with the mean per operator.
    #[arg(long, value_name = "DIR")]
    pub score_table: Option<PathBuf>,

    /// Downscale inputs whose width or height exceeds PX so that both fit (0: never).
    #[arg(long, value_name = "PX", default_value_t = 640)]
    pub max_size: usize,

    /// Panels per row [default: up to 4].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..=64))]
    pub columns: Option<u16>,

    /// Print the sheet's layout, parameters, times and scores as JSON on stdout.
    #[arg(long)]
    pub json: bool,

    /// Add the default operator's gain map (what `hdrtm INPUT -o OUT.jpg --gain-map` stores
    /// beside the SDR picture) and the HDR rendition it gives a display with the full
    /// headroom, shown that many stops darker so that it fits the sheet.
    #[arg(long, conflicts_with = "score_table")]
    pub gain_map: bool,

    /// The sheet's colour space: srgb, display-p3 or rec2020 (tagged with its ICC profile and
    /// cICP). An input whose primaries reach outside Rec. 709 is mapped by the default
    /// operator in the wide working space, as by the main command, so a wide sheet shows the
    /// colours the sRGB one brings in toward grey; the other operators map Rec. 709.
    #[arg(long, value_enum, default_value_t = crate::args::SpaceArg::Srgb)]
    pub output_space: crate::args::SpaceArg,

    /// With --gain-map: the HDR rendition's headroom in stops, 0.5 to 6 (default: from the
    /// scene, 1 to 3 stops, as for the file).
    #[arg(long, value_name = "STOPS", requires = "gain_map", value_parser = crate::args::parse_headroom)]
    pub hdr_headroom: Option<f64>,

    #[command(flatten)]
    pub params: crate::args::ParamArgs,
}

/// One name of `--operators`, spaces around it allowed (`a, b`).
fn parse_operator(s: &str) -> Result<Operator, String> {
    crate::args::parse_operator(s.trim())
}

/// Runs `hdrtm compare`.
pub fn run(args: &CompareArgs) -> ExitCode {
    let params = args.params.apply(Params::default());
    if let Err(e) = params.validate() {
        return usage(crate::args::param_error(&e));
    }
    let ops: Vec<Operator> = if args.operators.is_empty() {
        Operator::ALL.to_vec()
    } else {
        args.operators.clone()
    };
    let result = if let Some(dir) = &args.score_table {
        table::score_table(dir, args, &ops, &params)
    } else {
        let Some(out) = &args.output else {
            return usage("compare needs -o SHEET.png");
        };
        if !out
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
        {
            return usage(format!("{}: the sheet is a PNG (.png)", out.display()));
        }
        if args.output_space.space().hdr_peak().is_some() {
            return usage(format!(
                "the sheet is an SDR picture: --output-space {} is for the main command",
                args.output_space.space().name()
            ));
        }
        let input = args.input.as_deref().expect("clap requires INPUT");
        sheet::sheet(input, out, args, &ops, &params)
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say!("hdrtm: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn usage(msg: impl std::fmt::Display) -> ExitCode {
    say!("hdrtm: error: {msg}");
    ExitCode::from(2)
}

/// An input decoded, downscaled to fit `max_size` (RGB), with its estimate.
struct Prepared {
    width: usize,
    height: usize,
    original: (usize, usize),
    /// In `working`'s primaries.
    rgb: Vec<f32>,
    /// Rec. 2020 for an input whose primaries reach outside Rec. 709, as the main command
    /// reads it; else Rec. 709.
    working: WorkingSpace,
    /// `rgb` in Rec. 709 when `working` is wide (negative components kept), for the other
    /// operators, the gain map and the luminance map.
    rgb709: Option<Vec<f32>>,
    /// The default operator's parameters: the luminance weights carried over to `working`.
    params: Params,
    estimate: Estimate,
    /// Rec. 709 luminance of `rgb` (file units), TMQI's HDR side.
    hdr_y: Vec<f64>,
}

impl Prepared {
    /// The pixels in linear Rec. 709.
    fn rec709(&self) -> &[f32] {
        self.rgb709.as_deref().unwrap_or(&self.rgb)
    }
}

/// `wide`: read an input whose primaries reach outside Rec. 709 into the wide working space
/// (the sheet, as the main command reads it); else into Rec. 709 (the score table, whose
/// published means were made so).
fn prepare(path: &Path, max_size: usize, params: &Params, wide: bool) -> anyhow::Result<Prepared> {
    let open = hdrtm_io::OpenOptions {
        wide_working: wide,
        ..hdrtm_io::OpenOptions::default()
    };
    let (info, data) = hdrtm_pipeline::input::read_image(path, &open)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let (w0, h0) = (info.width, info.height);
    let scale = if max_size > 0 {
        (max_size as f64 / w0 as f64)
            .min(max_size as f64 / h0 as f64)
            .min(1.0)
    } else {
        1.0
    };
    let (w, h) = (
        ((w0 as f64 * scale).round() as usize).max(1),
        ((h0 as f64 * scale).round() as usize).max(1),
    );
    let rgb = hdrtm_core::resample::area(&data, w0, h0, info.channels, w, h);
    let working = info.working;
    let mut own = params.clone();
    let rgb709 = (working != WorkingSpace::Rec709).then(|| {
        own.luminance_weights = working.weights_from_rec709(params.luminance_weights);
        let mut v = rgb.clone();
        working.convert_to_rec709(&mut v, 3);
        v
    });
    let view = ImageView::new(&rgb, w, h, 3)?;
    let estimate = hdrtm_core::estimate(&view, &own, info.luminance_scale)?;
    let view709 = ImageView::new(rgb709.as_deref().unwrap_or(&rgb), w, h, 3)?;
    let hdr_y = tmqi::hdr_luminance(&view709);
    Ok(Prepared {
        width: w,
        height: h,
        original: (w0, h0),
        rgb,
        working,
        rgb709,
        params: own,
        estimate,
        hdr_y,
    })
}

/// What a panel shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PanelKind {
    /// An operator's result.
    Operator(Operator),
    /// The default operator's gain map (`--gain-map`), its codes as grey levels.
    GainMap,
    /// The HDR rendition the gain map gives at full headroom, shown darker by the headroom.
    HdrRendition,
}

impl PanelKind {
    fn name(self) -> &'static str {
        match self {
            PanelKind::Operator(op) => op.name(),
            PanelKind::GainMap => "gain map",
            PanelKind::HdrRendition => "HDR rendition",
        }
    }

    /// The JSON `kind`.
    fn key(self) -> &'static str {
        match self {
            PanelKind::Operator(_) => "operator",
            PanelKind::GainMap => "gain-map",
            PanelKind::HdrRendition => "hdr-rendition",
        }
    }
}

/// What one operator (or the gain map) gave on a prepared input.
struct Panel {
    kind: PanelKind,
    /// What the panel shows, in place of the score (the gain-map panels).
    note: Option<String>,
    /// 8-bit sRGB, `height × width × 3`; `None` when the operator failed.
    srgb: Option<Vec<u8>>,
    /// The same in the sheet's space where that is not sRGB (`None`: `srgb` as it is).
    display: Option<Vec<u8>>,
    params: Vec<(&'static str, f64)>,
    seconds: f64,
    tmqi: Result<Tmqi, String>,
    error: Option<String>,
}

fn run_operator(op: Operator, p: &Prepared, params: &Params, space: OutputSpace) -> Panel {
    let t0 = Instant::now();
    let op_params = OperatorParams::default();
    // The default operator maps in the working space (unclipped in a wide one, as the file
    // pipeline does); the others map Rec. 709.
    let wide = op == Operator::Barladian2005 && p.working != WorkingSpace::Rec709;
    let (rgb, params, from) = if wide {
        (&p.rgb[..], &p.params, p.working)
    } else {
        (p.rec709(), params, WorkingSpace::Rec709)
    };
    let view = ImageView::new(rgb, p.width, p.height, 3).expect("checked in prepare");
    let mut m = hdrtm_pipeline::Mapping::new(op, params, &op_params);
    m.estimate = Some(&p.estimate);
    m.kind = SampleKind::F32;
    m.unclipped = wide;
    let out = hdrtm_pipeline::map_image(&view, &m);
    let seconds = t0.elapsed().as_secs_f64();
    match out {
        Ok(o) => {
            let Mapped::F32(linear) = &o.data else {
                unreachable!("asked for floats")
            };
            let srgb = encode_u8(linear, from, OutputSpace::Srgb);
            let display = (space != OutputSpace::Srgb).then(|| encode_u8(linear, from, space));
            // TMQI scores the sRGB rendition, whatever the sheet's space.
            let ldr_y = tmqi::ldr_luminance(&srgb, 3).expect("RGB buffer");
            let score = tmqi::tmqi(&p.hdr_y, &ldr_y, p.width, p.height).map_err(|e| e.to_string());
            Panel {
                kind: PanelKind::Operator(op),
                note: None,
                srgb: Some(srgb),
                display,
                params: o.operator_params,
                seconds,
                tmqi: score,
                error: None,
            }
        }
        Err(e) => Panel {
            kind: PanelKind::Operator(op),
            note: None,
            srgb: None,
            display: None,
            params: Vec::new(),
            seconds,
            tmqi: Err("not available".into()),
            error: Some(e.to_string()),
        },
    }
}

/// `--gain-map`'s two panels: the default operator's gain map on the prepared input (the
/// codes the file's second picture holds, before its JPEG compression) and what it gives a
/// display with the full headroom, [`hdrtm_pipeline::reconstruct`] of the SDR rendition and
/// the map, divided by `2^headroom` (SDR white drawn at that fraction, the brightest pixel
/// near white) and encoded as sRGB.
fn gain_map_panels(
    p: &Prepared,
    params: &Params,
    headroom: Option<f64>,
    space: OutputSpace,
) -> anyhow::Result<(Vec<Panel>, hdrtm_pipeline::GainMapReport)> {
    // Gain maps are made in Rec. 709, as the file pipeline makes them.
    let view = ImageView::new(p.rec709(), p.width, p.height, 3)?;
    let t0 = Instant::now();
    let g = hdrtm_pipeline::gain_map_images(
        &view,
        &p.estimate,
        params,
        hdrtm_pipeline::GainMap { headroom },
    )?;
    let seconds = t0.elapsed().as_secs_f64();
    let r = g.report;
    let m = r.metadata;
    let grey: Vec<u8> = g.map.iter().flat_map(|&c| [c; 3]).collect();
    let hdr = hdrtm_pipeline::reconstruct(&g.sdr, &g.map, &m, r.headroom);
    let scale = (-r.headroom).exp2() as f32;
    let shown: Vec<f32> = hdr.iter().map(|v| (v * scale).clamp(0.0, 1.0)).collect();
    let srgb = encode_u8(&shown, WorkingSpace::Rec709, OutputSpace::Srgb);
    let display =
        (space != OutputSpace::Srgb).then(|| encode_u8(&shown, WorkingSpace::Rec709, space));
    let params = vec![
        ("headroom", r.headroom),
        ("log2 boost min", m.gain_min),
        ("log2 boost max", m.gain_max),
        ("capacity", m.capacity_max),
    ];
    let stops = draw::short(r.headroom);
    let panels = vec![
        Panel {
            kind: PanelKind::GainMap,
            note: Some(format!(
                "log2 boost {} (black) to {} (white)",
                draw::short(m.gain_min),
                draw::short(m.gain_max)
            )),
            srgb: Some(grey),
            // Grey is the same code in every space here (one white, one transfer function).
            display: None,
            params: params.clone(),
            seconds,
            tmqi: Err("not scored".into()),
            error: None,
        },
        Panel {
            kind: PanelKind::HdrRendition,
            note: Some(format!(
                "on a display {stops} stops above SDR white, shown {stops} stops darker"
            )),
            srgb: Some(srgb),
            display,
            params,
            seconds,
            tmqi: Err("not scored".into()),
            error: None,
        },
    ];
    Ok((panels, r))
}
