//! The options and parsers shared by the commands (leaf types: no module of this crate is
//! used from here).

use clap::{Args, ValueEnum};
use std::path::PathBuf;

/// `hdrtm sequence`.
#[derive(Debug, Args)]
pub struct SequenceArgs {
    /// Frames: files, glob patterns ('frames/*.exr') or a printf pattern ('frame_%04d.exr'),
    /// in order; or one HDR video (PQ or HLG: .mkv, .mp4, .mov, .webm, ...) decoded by ffmpeg.
    #[arg(required = true, value_name = "FRAMES")]
    pub inputs: Vec<String>,

    /// Output pattern: {stem}, {name}, {index} or a printf field ('out/frame_%04d.png',
    /// numbered like the input frame, or by position when the inputs carry no number); or a
    /// video file (.mp4, .mkv, .mov, .webm) encoded by ffmpeg.
    #[arg(short, long, value_name = "PATTERN")]
    pub output: String,

    /// Frames per second, for the filter's time constant and a video output's frame rate
    /// (default 24; a video input keeps its own rate).
    #[arg(long)]
    pub fps: Option<f64>,

    /// Video output codec (for -o out.mp4|.mkv|.mov|.webm): h264 (8-bit, the default),
    /// hevc, prores or av1 (10-bit; the default for .webm), through the installed ffmpeg.
    #[arg(long, value_enum)]
    pub codec: Option<VideoCodec>,

    /// Video output quality: the encoder's constant rate factor (lower is better; defaults
    /// h264 18, hevc 20, av1 30; ProRes takes none).
    #[arg(long, value_name = "N")]
    pub crf: Option<u32>,

    /// Video output speed for h264 and hevc: the x264/x265 preset, ultrafast … placebo
    /// (default: the encoder's medium). `veryfast` about triples the frame rate of 1080p here.
    #[arg(long, value_name = "NAME")]
    pub preset: Option<String>,

    /// The nominal peak of HLG video input, in cd/m² (BT.2100's reference display: 1000).
    #[arg(long, default_value_t = hdrtm_pipeline::video::DEFAULT_HLG_PEAK, value_name = "CD_M2")]
    pub hlg_peak: f64,

    /// Do not copy a video input's audio into the video output.
    #[arg(long)]
    pub no_audio: bool,

    /// Time constant of the temporal filter in seconds: how fast the displayed brightness
    /// follows a change of the scene.
    #[arg(long, default_value_t = 0.5, value_name = "SECONDS")]
    pub time_constant: f64,

    /// Temporal filter of log Lwa and log physical white: 'zero-lag' (forward-backward
    /// exponential, for offline sequences: no delay) or 'causal' (forward exponential, like eye
    /// adaptation: uses past frames only).
    #[arg(long, value_enum, default_value_t = Filter::ZeroLag)]
    pub filter: Filter,

    /// Map every frame with its own estimate (no temporal filtering).
    #[arg(long)]
    pub no_temporal: bool,

    /// Rewrite frames whose output exists already.
    #[arg(long)]
    pub force: bool,

    /// Write the per-frame estimates before and after filtering (.csv or .json).
    #[arg(long, value_name = "FILE")]
    pub params_out: Option<PathBuf>,

    /// Draw the per-frame estimates before and after filtering (log Lwa and log physical
    /// white against the frame) into a PNG.
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<PathBuf>,

    #[command(flatten)]
    pub common: Common,
}

/// Video codecs of `hdrtm sequence -o out.mp4`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum VideoCodec {
    H264,
    Hevc,
    Prores,
    Av1,
}

impl VideoCodec {
    pub fn codec(self) -> hdrtm_pipeline::video::Codec {
        use hdrtm_pipeline::video::Codec;
        match self {
            VideoCodec::H264 => Codec::H264,
            VideoCodec::Hevc => Codec::Hevc,
            VideoCodec::Prores => Codec::Prores,
            VideoCodec::Av1 => Codec::Av1,
        }
    }
}

/// Temporal filters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Filter {
    /// Forward-backward exponential smoothing (no lag; needs all frames).
    ZeroLag,
    /// Forward exponential smoothing (lags like eye adaptation; past frames only).
    Causal,
}

/// Options shared by single images and sequences.
#[derive(Debug, Args)]
pub struct Common {
    /// The tone mapping operator: barladian2005 (the paper's, default), or a reference
    /// operator to compare against: tumblin1999, reinhard2002, reinhard2002-local, ward1997,
    /// drago2003, durand2002, fattal2002; barladian2005-local (the paper's curve on an
    /// edge-aware base layer, detail kept); or a view transform after an exposure of the
    /// paper's Lwa to 18 % grey: agx, khronos-pbr-neutral, aces2 (the ACES 2.0 Output
    /// Transform, SDR Rec. 709).
    #[arg(long, value_name = "NAME", default_value = "barladian2005", value_parser = parse_operator)]
    pub operator: hdrtm_core::operators::Operator,

    /// A reference operator's own parameter, repeatable: NAME is a field of its settings
    /// (the README lists them per operator, with defaults), VALUE a number, `auto` (an
    /// estimated key or white) or `LO,HI` (percentiles). Example: --operator reinhard2002
    /// --op-param key=0.3.
    #[arg(long = "op-param", value_name = "NAME=VALUE")]
    pub op_params: Vec<String>,

    #[command(flatten)]
    pub params: ParamArgs,

    /// Re-apply a saved estimate: a JSON file written by --json (or a bare parameter object).
    /// Flags given on the command line override its values.
    #[arg(long = "params", value_name = "FILE.json")]
    pub params_file: Option<PathBuf>,

    /// Keep the input's alpha channel in outputs that can hold one (PNG, EXR).
    #[arg(long)]
    pub keep_alpha: bool,

    /// The input holds N×N subpixels per output pixel (an anti-aliased render): every
    /// subpixel is tone mapped (by any --operator), then each N×N block is averaged in
    /// linear display values (paper section 1). Width and height must be multiples of N.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub supersample: u32,

    /// PNG bit depth.
    #[arg(long, value_name = "8|16", default_value_t = 8, value_parser = parse_bit_depth)]
    pub bit_depth: u8,

    /// The output format, whatever the output's name: png, jpg, exr, pfm or hdr. Needed
    /// with '-o -' (standard output).
    #[arg(long, value_name = "FORMAT", value_parser = parse_format)]
    pub format: Option<String>,

    /// JPEG quality, 1 to 100.
    #[arg(long, default_value_t = 92, value_parser = clap::value_parser!(u8).range(1..=100))]
    pub quality: u8,

    /// PNG compression effort.
    #[arg(long, value_enum, default_value_t = PngLevel::Fast)]
    pub png_compression: PngLevel,

    /// PNG and JPEG: the colour space the output is converted to and tagged with (sRGB
    /// chunk for srgb PNG; ICC profile in JPEG and in other PNGs, which also get cICP).
    #[arg(long, value_enum, default_value_t = SpaceArg::Srgb)]
    pub output_space: SpaceArg,

    /// JPEG: write an Ultra HDR gain-map JPEG (ISO 21496-1 and Adobe/Google hdrgm XMP):
    /// the SDR image as the primary, plus a gain map that HDR displays apply to show the
    /// highlights the SDR image compresses or clips.
    #[arg(long)]
    pub gain_map: bool,

    /// With --gain-map or --output-space rec2100-pq|rec2100-hlg: the HDR rendition's
    /// headroom in stops above SDR white, 0.5 to 6 (default: from the scene, 1 to 3 stops;
    /// HLG at most 2.3; see the README).
    #[arg(long, value_name = "STOPS", value_parser = parse_headroom)]
    pub hdr_headroom: Option<f64>,

    /// How inputs whose white point is not D65 (OpenEXR chromaticities, RGBE PRIMARIES=)
    /// are brought to Rec. 709's D65 white.
    #[arg(long, value_enum, default_value_t = AdaptArg::Bradford)]
    pub chromatic_adaptation: AdaptArg,

    /// The space the default operator maps in: 'auto' maps an input whose primaries reach
    /// outside Rec. 709 (OpenEXR chromaticities, RGBE PRIMARIES= or XYZE) in linear
    /// Rec. 2020, so that none of its colours is clipped first, then brings the result into
    /// the output space toward grey of the same luminance (PNG, JPEG, OpenEXR); 'rec709'
    /// converts every input to Rec. 709 first, as hdrtm did before.
    #[arg(long, value_enum, default_value_t = WorkingArg::Auto)]
    pub working_space: WorkingArg,

    /// How the wide working space's colours outside the output space are brought into it
    /// (see --working-space): 'toward-grey' moves them toward the grey of the same luminance
    /// and keeps every colour inside the output space exactly; 'compress' compresses
    /// saturation smoothly near the boundary (ACES 1.3's reference gamut compression), so
    /// saturated gradients keep their steps, at the cost of moving saturated colours inside
    /// a little; 'clip' clips each component.
    #[arg(long, value_enum, default_value_t = GamutArg::TowardGrey)]
    pub gamut_mapping: GamutArg,

    /// OpenEXR: the part (name or index) or view/layer (e.g. 'right') to read.
    #[arg(long, value_name = "NAME|INDEX")]
    pub exr_part: Option<String>,

    /// Decode limits: 'none', or comma-separated width=N, height=N, pixels=N, alloc=N
    /// (suffixes k, M, G; e.g. 'pixels=2G,alloc=64G'). Defaults: 262144 × 262144, 2^30
    /// pixels, 16 GiB.
    #[arg(long, value_name = "LIMITS")]
    pub limits: Option<String>,

    /// Whether to stream (two passes over the file, memory independent of the height) or
    /// decode into memory (one pass). 'auto' streams images over 2 megapixels.
    #[arg(long, value_enum, default_value_t = Streaming::Auto)]
    pub streaming: Streaming,

    /// Worker threads, 1 to 1024 (default: all cores).
    #[arg(long, value_name = "N", value_parser = parse_threads)]
    pub threads: Option<usize>,

    /// Say what is done (format, streaming, timings) on stderr.
    #[arg(short, long)]
    pub verbose: bool,

    /// No progress bar and no summary.
    #[arg(short, long)]
    pub quiet: bool,
}

/// PNG compression choices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PngLevel {
    /// Stored, uncompressed.
    None,
    /// Fast deflate (default).
    Fast,
    /// Balanced zlib.
    Balanced,
    /// Best zlib.
    High,
}

/// `--output-space` choices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SpaceArg {
    /// sRGB (default).
    Srgb,
    /// Display P3 (DCI-P3 primaries, D65, sRGB transfer function).
    DisplayP3,
    /// ITU-R BT.2020 primaries with the BT.709 transfer function (SDR).
    Rec2020,
    /// HDR: ITU-R BT.2100 PQ, 16-bit PNG, SDR white at 203 cd/m².
    #[value(name = "rec2100-pq")]
    Rec2100Pq,
    /// HDR: ITU-R BT.2100 HLG, 16-bit PNG, SDR white at HLG 75 %.
    #[value(name = "rec2100-hlg")]
    Rec2100Hlg,
}

impl SpaceArg {
    /// The io crate's space.
    pub fn space(self) -> hdrtm_io::OutputSpace {
        match self {
            SpaceArg::Srgb => hdrtm_io::OutputSpace::Srgb,
            SpaceArg::DisplayP3 => hdrtm_io::OutputSpace::DisplayP3,
            SpaceArg::Rec2020 => hdrtm_io::OutputSpace::Rec2020,
            SpaceArg::Rec2100Pq => hdrtm_io::OutputSpace::Rec2100Pq,
            SpaceArg::Rec2100Hlg => hdrtm_io::OutputSpace::Rec2100Hlg,
        }
    }
}

/// `--chromatic-adaptation` choices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AdaptArg {
    /// Bradford (Lam 1985), as ICC profiles adapt (default).
    Bradford,
    /// CIECAM02's CAT02.
    Cat02,
    /// Through XYZ without moving the white (the file's white keeps its tint).
    None,
}

/// `--gamut-mapping` choices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GamutArg {
    /// Toward the grey of the same luminance, then the clip at white (default).
    TowardGrey,
    /// ACES-style smooth compression of the distance from the neutral axis.
    Compress,
    /// Each component clipped to [0, 1].
    Clip,
}

impl GamutArg {
    pub fn mapping(self) -> hdrtm_io::color::GamutMapping {
        match self {
            GamutArg::TowardGrey => hdrtm_io::color::GamutMapping::TowardGrey,
            GamutArg::Compress => hdrtm_io::color::GamutMapping::Compress,
            GamutArg::Clip => hdrtm_io::color::GamutMapping::Clip,
        }
    }
}

/// `--working-space` choices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum WorkingArg {
    /// Linear Rec. 2020 for inputs whose primaries reach outside Rec. 709 (default).
    Auto,
    /// Linear Rec. 709 for every input.
    Rec709,
}

/// The HDR headroom a user may ask for, in stops above SDR white.
pub(crate) const HEADROOM_RANGE: (f64, f64) = (0.5, 6.0);

pub(crate) fn parse_headroom(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("'{s}' is not a number"))?;
    let (lo, hi) = HEADROOM_RANGE;
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is outside {lo} to {hi} stops"))
    }
}

/// Streaming choices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Streaming {
    /// Stream large images only.
    Auto,
    /// Always stream.
    Always,
    /// Never stream.
    Never,
}

/// The operator's parameters (see OPERATOR.md and the README for the equations).
#[derive(Debug, Clone, Default, Args)]
#[command(next_help_heading = "Operator parameters (defaults: automatic / the paper's values)")]
pub struct ParamArgs {
    /// Display adaptation luminance Lda, cd/m² (eq. 1, 3, 4) [default: 20].
    #[arg(long, value_name = "CD/M2")]
    pub lda: Option<f64>,
    /// Maximum display contrast Cmax (eq. 4) [default: 100].
    #[arg(long, value_name = "RATIO")]
    pub cmax: Option<f64>,
    /// Display maximum luminance Ldmax, cd/m² (eq. 1) [default: 100].
    #[arg(long, value_name = "CD/M2")]
    pub ldmax: Option<f64>,
    /// Display value Ldwt the initial white is fine-tuned to (section 3) [default: 0.98].
    #[arg(long, value_name = "0..1")]
    pub white_display: Option<f64>,
    /// Fraction of pixels sampled on the sparse grid (section 3) [default: 0.01].
    #[arg(long, value_name = "0..1")]
    pub sample_fraction: Option<f64>,
    /// Percentile of sample luminance taken as the initial white Lwhite0 [default: 99].
    #[arg(long, value_name = "0..100")]
    pub white_percentile: Option<f64>,
    /// Dark exclusion: Lt = min(Lwa/A, Lwhite0/B); this is A [default: 20].
    #[arg(long, value_name = "A")]
    pub dark_adaptation_divisor: Option<f64>,
    /// Dark exclusion divisor B [default: 100].
    #[arg(long, value_name = "B")]
    pub dark_white_divisor: Option<f64>,
    /// Constant under the logarithms of eq. 2 and 3, cd/m² [default: 2.3e-5].
    #[arg(long, value_name = "CD/M2")]
    pub log_offset: Option<f64>,
    /// Luminance weights of R, G, B (eq. 5) [default: 0.252,0.664,0.084].
    #[arg(long, value_name = "R,G,B", value_parser = parse_weights)]
    pub luminance_weights: Option<Weights>,
    /// Luminance scale k, cd/m² per file unit [default: the file's EXPOSURE or
    /// whiteLuminance, else 179].
    #[arg(long, value_name = "K")]
    pub luminance_scale: Option<f64>,
    /// Colour saturation exponent s: C_out = Ldf·(C/Lw)^s [default: 1].
    #[arg(long, value_name = "S")]
    pub saturation: Option<f64>,
    /// Fix the scene adaptation Lwa, cd/m², instead of estimating it.
    #[arg(long, value_name = "CD/M2")]
    pub adaptation: Option<f64>,
    /// Fix the initial white Lwhite0, cd/m², instead of estimating it.
    #[arg(long, value_name = "CD/M2")]
    pub white: Option<f64>,
}

impl ParamArgs {
    /// Applies the flags that were given on top of `base`.
    pub fn apply(&self, mut p: hdrtm_core::Params) -> hdrtm_core::Params {
        macro_rules! set {
            ($($f:ident => $g:ident),*) => { $( if let Some(v) = self.$f { p.$g = v; } )* };
        }
        set!(lda => display_adaptation, cmax => max_contrast, ldmax => display_max,
             white_display => white_display, sample_fraction => sample_fraction,
             white_percentile => white_percentile, dark_adaptation_divisor => dark_adaptation_divisor,
             dark_white_divisor => dark_white_divisor, log_offset => log_offset, saturation => saturation);
        if let Some(Weights(w)) = self.luminance_weights {
            p.luminance_weights = w;
        }
        if self.luminance_scale.is_some() {
            p.luminance_scale = self.luminance_scale;
        }
        if self.adaptation.is_some() {
            p.adaptation = self.adaptation;
        }
        if self.white.is_some() {
            p.white = self.white;
        }
        p
    }
}

/// A parameter error as a usage message naming the flag that sets the parameter.
pub fn param_error(e: &hdrtm_core::CoreError) -> String {
    if let hdrtm_core::CoreError::InvalidParam { name, .. } = e {
        let field = name.split('[').next().unwrap_or(name);
        if let Some(f) = hdrtm_core::PARAM_FIELDS.iter().find(|f| f.name == field) {
            return format!("{}: {e}", f.flag);
        }
    }
    e.to_string()
}

/// The most threads `--threads` accepts: far more than any machine's cores, few enough
/// that a typo cannot start a hundred thousand threads.
pub const MAX_THREADS: usize = 1024;

fn parse_threads(s: &str) -> Result<usize, String> {
    let n: usize = s
        .parse()
        .map_err(|_| format!("'{s}' is not a whole number"))?;
    if (1..=MAX_THREADS).contains(&n) {
        Ok(n)
    } else {
        Err(format!("{n} is not in 1..={MAX_THREADS}"))
    }
}

fn parse_format(s: &str) -> Result<String, String> {
    let s = s.to_ascii_lowercase();
    match hdrtm_io::OutputFormat::from_name(&s) {
        Some(_) => Ok(s),
        None => Err("use png, jpg, exr, pfm or hdr".into()),
    }
}

/// `--operator`'s parser (also `hdrtm view`'s and, per name, `hdrtm compare --operators`).
pub(crate) fn parse_operator(s: &str) -> Result<hdrtm_core::operators::Operator, String> {
    // clap quotes the value itself, so the message leaves the name out.
    s.parse()
        .map_err(|e: hdrtm_core::operators::UnknownOperator| {
            format!("unknown operator ({})", e.hint())
        })
}

/// The `--op-param NAME=VALUE` flags for `op`, set in order and then checked together;
/// `Err` is a usage error message naming the valid parameters.
pub fn parse_op_params(
    op: hdrtm_core::operators::Operator,
    flags: &[String],
) -> Result<hdrtm_core::operators::OperatorParams, String> {
    use hdrtm_core::operators::{param_specs, OperatorParams, ParamValue};
    let mut p = OperatorParams::default();
    let valid = || {
        let names: Vec<&str> = param_specs(op).iter().map(|s| s.name).collect();
        if names.is_empty() {
            format!("{} has no operator parameters", op.name())
        } else {
            format!("valid for {}: {}", op.name(), names.join(", "))
        }
    };
    for f in flags {
        let Some((name, value)) = f.split_once('=') else {
            return Err(format!(
                "--op-param {f:?}: expected NAME=VALUE ({})",
                valid()
            ));
        };
        let v = ParamValue::parse(value).ok_or_else(|| {
            format!("--op-param {f:?}: {value:?} is not a number, `auto` or `LO,HI`")
        })?;
        p.set(op, name.trim(), v)
            .map_err(|e| format!("--op-param {f:?}: {e}"))?;
    }
    p.validate(op).map_err(|e| format!("--op-param: {e}"))?;
    Ok(p)
}

/// Three luminance weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights(pub [f64; 3]);

fn parse_weights(s: &str) -> Result<Weights, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("'{x}': {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [r, g, b] => Ok(Weights([r, g, b])),
        _ => Err(format!(
            "expected three comma-separated numbers, got {}",
            v.len()
        )),
    }
}

fn parse_bit_depth(s: &str) -> Result<u8, String> {
    match s {
        "8" => Ok(8),
        "16" => Ok(16),
        _ => Err("expected 8 or 16".into()),
    }
}

/// Parses `--limits`.
pub fn parse_limits(s: &str) -> Result<hdrtm_io::Limits, String> {
    parse_limits_from(s, hdrtm_io::Limits::default())
}

/// Parses `--limits`: the limits named replace those of `base`.
pub fn parse_limits_from(s: &str, base: hdrtm_io::Limits) -> Result<hdrtm_io::Limits, String> {
    if s.trim().eq_ignore_ascii_case("none") {
        return Ok(hdrtm_io::Limits::none());
    }
    let mut l = base;
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (key, value) = part
            .split_once('=')
            .ok_or_else(|| format!("'{part}': expected KEY=VALUE"))?;
        let n = parse_size(value)
            .ok_or_else(|| format!("'{value}': expected a number with an optional k/M/G suffix"))?;
        match key.trim() {
            "width" => l.max_width = n,
            "height" => l.max_height = n,
            "pixels" => l.max_pixels = n,
            "alloc" => l.max_alloc = n,
            other => {
                return Err(format!(
                    "unknown limit '{other}' (use width, height, pixels, alloc)"
                ))
            }
        }
    }
    Ok(l)
}

fn parse_size(s: &str) -> Option<u64> {
    let s = s.trim();
    let (num, mul) = match s.chars().last()? {
        'k' | 'K' => (&s[..s.len() - 1], 1u64 << 10),
        'm' | 'M' => (&s[..s.len() - 1], 1 << 20),
        'g' | 'G' => (&s[..s.len() - 1], 1 << 30),
        't' | 'T' => (&s[..s.len() - 1], 1 << 40),
        _ => (s, 1),
    };
    num.trim().parse::<u64>().ok()?.checked_mul(mul)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_parse() {
        let l = parse_limits("pixels=2G, alloc=64G,width=100k").unwrap();
        assert_eq!(l.max_pixels, 2 << 30);
        assert_eq!(l.max_alloc, 64 << 30);
        assert_eq!(l.max_width, 100 << 10);
        assert_eq!(parse_limits("none").unwrap(), hdrtm_io::Limits::none());
        assert!(parse_limits("depth=3").is_err());
        assert!(parse_limits("pixels=lots").is_err());
    }

    #[test]
    fn flags_override_only_what_is_given() {
        let a = ParamArgs {
            cmax: Some(50.0),
            adaptation: Some(3.0),
            ..Default::default()
        };
        let p = a.apply(hdrtm_core::Params::default());
        assert_eq!(p.max_contrast, 50.0);
        assert_eq!(p.adaptation, Some(3.0));
        assert_eq!(p.display_adaptation, 20.0);
    }

    #[test]
    fn weights_parse() {
        assert_eq!(
            parse_weights("0.2, 0.7,0.1").unwrap(),
            Weights([0.2, 0.7, 0.1])
        );
        assert!(parse_weights("0.2,0.7").is_err());
        assert!(parse_weights("a,b,c").is_err());
    }
}
