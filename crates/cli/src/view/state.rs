//! What the server holds: the decoded inputs, their preview copies and the token.

use super::ViewArgs;
use crate::args::Filter;
use anyhow::Context;
use hdrtm_core::operators::{self, Operator};
use hdrtm_core::temporal::{FilterKind, TemporalFilter};
use hdrtm_core::{ImageView, Params};
use std::path::PathBuf;
use std::sync::Mutex;

/// An image held in memory: linear RGB or RGBA rows.
#[derive(Clone)]
pub struct Image {
    pub data: Vec<f32>,
    pub width: usize,
    pub height: usize,
    pub channels: usize,
}

impl Image {
    pub fn view(&self) -> ImageView<'_> {
        ImageView::new(&self.data, self.width, self.height, self.channels)
            .expect("image buffers are built consistent")
    }

    /// A box-filtered copy whose long side is at most `max` pixels (`self` unchanged in
    /// size when it is smaller), always RGB. Averages linear values.
    pub fn downscaled(&self, max: usize) -> Image {
        let long = self.width.max(self.height);
        let f = long.div_ceil(max).max(1);
        self.reduced(f)
    }

    /// Averages `f × f` blocks (partial blocks at the right and bottom edges) by the one
    /// linear-light downscaler, [`hdrtm_core::resample::blocks`].
    pub fn reduced(&self, f: usize) -> Image {
        let (data, width, height) =
            hdrtm_core::resample::blocks(&self.data, self.width, self.height, self.channels, f);
        Image {
            data,
            width,
            height,
            channels: 3,
        }
    }
}

/// One input.
pub struct Input {
    /// The path as given on the command line (for the command line it reproduces).
    pub path: PathBuf,
    /// The canonical path (to refuse exporting onto it).
    pub canonical: PathBuf,
    pub name: String,
    pub full: Image,
    pub preview: Image,
    /// The factor between full and preview resolution.
    pub preview_factor: usize,
    pub file_scale: Option<f64>,
    /// The linear RGB space `full` and `preview` hold: Rec. 2020 for an input whose
    /// primaries reach outside Rec. 709 (with `--working-space auto`), else Rec. 709.
    pub working: hdrtm_io::color::WorkingSpace,
}

/// The linear display output of a reference operator on a full image, kept for tiles,
/// pixel readouts and exports while the same settings are in use.
pub struct OperatorCache {
    pub key: String,
    pub linear: std::sync::Arc<Vec<f32>>,
}

/// The server's state.
pub struct State {
    pub token: String,
    pub inputs: Vec<Input>,
    pub initial_params: Params,
    pub initial_operator: Operator,
    /// Operators whose `operators::run` works (the others are shown unavailable).
    pub available: Vec<Operator>,
    pub sequence: bool,
    pub temporal: TemporalFilter,
    pub export_dir: PathBuf,
    /// The decode limits the inputs were read with (exports that read a file again).
    pub limits: hdrtm_io::Limits,
    /// `--working-space auto`: exports map wide inputs in the wide working space too.
    pub wide_working: bool,
    pub cache: Mutex<Option<OperatorCache>>,
    pub seq_cache: Mutex<Option<std::sync::Arc<super::render::SequenceEstimates>>>,
}

impl State {
    pub fn load(
        args: &ViewArgs,
        params: Params,
        export_dir: PathBuf,
        limits: hdrtm_io::Limits,
    ) -> anyhow::Result<Self> {
        let wide_working = args.working_space == crate::args::WorkingArg::Auto;
        let open = hdrtm_io::OpenOptions {
            limits,
            wide_working,
            ..hdrtm_io::OpenOptions::default()
        };
        let mut inputs = Vec::with_capacity(args.inputs.len());
        for path in &args.inputs {
            let (info, data) = hdrtm_io::read_image(path, &open)
                .with_context(|| format!("cannot read {}", path.display()))?;
            let full = Image {
                data,
                width: info.width,
                height: info.height,
                channels: info.channels,
            };
            let long = full.width.max(full.height);
            let preview_factor = long.div_ceil(args.preview_size as usize).max(1);
            let preview = full.reduced(preview_factor);
            let canonical = path
                .canonicalize()
                .with_context(|| format!("cannot resolve {}", path.display()))?;
            inputs.push(Input {
                name: path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                path: path.clone(),
                canonical,
                full,
                preview,
                preview_factor,
                file_scale: info.luminance_scale,
                working: info.working,
            });
        }
        Ok(State {
            token: random_token()?,
            inputs,
            initial_params: params,
            initial_operator: args.operator,
            available: available_operators(),
            sequence: args.sequence && args.inputs.len() > 1,
            temporal: TemporalFilter {
                kind: match args.filter {
                    Filter::ZeroLag => FilterKind::ZeroLag,
                    Filter::Causal => FilterKind::Causal,
                },
                fps: args.fps,
                time_constant: args.time_constant,
            },
            export_dir,
            limits,
            wide_working,
            cache: Mutex::new(None),
            seq_cache: Mutex::new(None),
        })
    }
}

/// 128 random bits, hex.
fn random_token() -> anyhow::Result<String> {
    let mut b = [0u8; 16];
    getrandom::fill(&mut b).map_err(|e| anyhow::anyhow!("no random numbers for the token: {e}"))?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

/// The operators that run (on a tiny test image).
fn available_operators() -> Vec<Operator> {
    let data: Vec<f32> = (0..16 * 16 * 3)
        .map(|i| 10f32.powf((i % 37) as f32 / 6.0 - 3.0))
        .collect();
    let Ok(img) = ImageView::new(&data, 16, 16, 3) else {
        return vec![Operator::Barladian2005];
    };
    Operator::ALL
        .iter()
        .copied()
        .filter(|&op| operators::run(op, &img, 179.0, &Params::default()).is_ok())
        .collect()
}
