//! Reference operators to compare against, as the paper does, each named after its paper and
//! year. [`Operator::Barladian2005`] is this crate's operator (the default everywhere); the
//! others are faithful implementations of the published operators, for side-by-side
//! comparisons (`hdrtm --operator NAME`, `hdrtm compare`).
//!
//! Every operator takes linear scene RGB (with the luminance scale `k` in cd/m² per unit) and
//! returns linear display RGB in [0, 1], which the caller encodes (sRGB for 8/16-bit files).
//!
//! All but fattal2002 stream ([`streaming`], [`stream`]): passes over the rows whose memory
//! does not grow with the height, the same passes [`run`] drives over an image in memory.

use crate::{estimate, CoreError, ImageView, Mapper, OutputBuf, Params};
use stream::StatsGather;

pub mod aces2;
pub mod barladian2005_local;
mod common;
pub mod drago2003;
pub mod durand2002;
pub mod fattal2002;
pub mod params;
pub mod reinhard2002;
pub mod stream;
pub mod tumblin1999;
pub mod view_transforms;
pub mod ward1997;

pub use barladian2005_local::{barladian2005_local, Barladian2005LocalParams};
pub use common::{Colour, LumStats, RowMapper};
pub use drago2003::{Drago2003, Drago2003Params};
pub use durand2002::{durand2002, Durand2002Params};
pub use fattal2002::{fattal2002, Fattal2002Params};
pub use params::{param_specs, ParamError, ParamSpec, ParamValue};
pub use reinhard2002::{reinhard2002_local, Reinhard2002, Reinhard2002Params};
pub use stream::{run_passes, Emit, Gather, Pass};
pub use tumblin1999::Tumblin1999;
pub use view_transforms::ViewTransform;
pub use ward1997::{Ward1997, Ward1997Params};

/// The operators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Operator {
    /// Barladian, Voloboi, Galaktionov, Kopylov 2005 (this crate's operator).
    Barladian2005,
    /// Tumblin, Hodgins, Guenter 1999: the revised Tumblin–Rushmeier curve alone, clipped.
    Tumblin1999,
    /// Reinhard, Stark, Shirley, Ferwerda 2002, global photographic operator.
    Reinhard2002,
    /// Reinhard et al. 2002, local (dodging and burning).
    Reinhard2002Local,
    /// Ward Larson, Rushmeier, Piatko 1997: histogram adjustment.
    Ward1997,
    /// Drago, Myszkowski, Annen, Chiba 2003: adaptive logarithmic mapping.
    Drago2003,
    /// Durand, Dorsey 2002: fast bilateral filtering.
    Durand2002,
    /// Fattal, Lischinski, Werman 2002: gradient-domain compression.
    Fattal2002,
    /// This crate's operator on an edge-aware base layer of log luminance, detail kept.
    Barladian2005Local,
    /// Troy Sobotka's AgX view transform (three.js's formulation), after an exposure that
    /// maps the paper's `Lwa` to 18 % grey.
    Agx,
    /// The Khronos PBR Neutral tone mapper, after the same exposure.
    KhronosPbrNeutral,
    /// The ACES 2.0 Output Transform (SDR, 100 cd/m², Rec. 709), after the same exposure.
    Aces2,
}

impl Operator {
    /// Every operator, the default first.
    pub const ALL: &'static [Operator] = &[
        Operator::Barladian2005,
        Operator::Tumblin1999,
        Operator::Reinhard2002,
        Operator::Reinhard2002Local,
        Operator::Ward1997,
        Operator::Drago2003,
        Operator::Durand2002,
        Operator::Fattal2002,
        Operator::Barladian2005Local,
        Operator::Agx,
        Operator::KhronosPbrNeutral,
        Operator::Aces2,
    ];

    /// The name used on the command line and in Python.
    pub fn name(self) -> &'static str {
        match self {
            Operator::Barladian2005 => "barladian2005",
            Operator::Tumblin1999 => "tumblin1999",
            Operator::Reinhard2002 => "reinhard2002",
            Operator::Reinhard2002Local => "reinhard2002-local",
            Operator::Ward1997 => "ward1997",
            Operator::Drago2003 => "drago2003",
            Operator::Durand2002 => "durand2002",
            Operator::Fattal2002 => "fattal2002",
            Operator::Barladian2005Local => "barladian2005-local",
            Operator::Agx => "agx",
            Operator::KhronosPbrNeutral => "khronos-pbr-neutral",
            Operator::Aces2 => "aces2",
        }
    }

    /// The operator called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Operator::ALL.iter().copied().find(|o| o.name() == name)
    }

    /// The paper.
    pub fn citation(self) -> &'static str {
        match self {
            Operator::Barladian2005 => "Barladian, Voloboi, Galaktionov, Kopylov. An Effective Tone Mapping Operator for High Dynamic Range Images. Programming and Computer Software 31(1), 2005",
            Operator::Tumblin1999 => "Tumblin, Hodgins, Guenter. Two Methods for Display of High Contrast Images. ACM TOG 18(1), 1999",
            Operator::Reinhard2002 | Operator::Reinhard2002Local => "Reinhard, Stark, Shirley, Ferwerda. Photographic Tone Reproduction for Digital Images. ACM TOG 21(3), 2002",
            Operator::Ward1997 => "Ward Larson, Rushmeier, Piatko. A Visibility Matching Tone Reproduction Operator for High Dynamic Range Scenes. IEEE TVCG 3(4), 1997",
            Operator::Drago2003 => "Drago, Myszkowski, Annen, Chiba. Adaptive Logarithmic Mapping for Displaying High Contrast Scenes. Computer Graphics Forum 22(3), 2003",
            Operator::Durand2002 => "Durand, Dorsey. Fast Bilateral Filtering for the Display of High-Dynamic-Range Images. ACM TOG 21(3), 2002",
            Operator::Fattal2002 => "Fattal, Lischinski, Werman. Gradient Domain High Dynamic Range Compression. ACM TOG 21(3), 2002",
            Operator::Barladian2005Local => "Barladian et al. 2005 (curve and estimation) on a base layer by He, Sun, Tang. Guided Image Filtering. IEEE TPAMI 35(6), 2013",
            Operator::Agx => "Sobotka. AgX (github.com/sobotka/AgX), as three.js's AgXToneMapping after Wrensch's minimal AgX (2023)",
            Operator::KhronosPbrNeutral => "Khronos 3D Formats Working Group. Khronos PBR Neutral Tone Mapper, 2024",
            Operator::Aces2 => "Academy of Motion Picture Arts and Sciences. ACES 2.0 Output Transform (aces-core, Lib.Academy.OutputTransform), 2024",
        }
    }
}

impl std::str::FromStr for Operator {
    type Err = UnknownOperator;

    /// The operator called `s` ([`Operator::name`]).
    fn from_str(s: &str) -> Result<Self, UnknownOperator> {
        Operator::from_name(s).ok_or_else(|| UnknownOperator {
            name: s.to_string(),
        })
    }
}

/// A name that is not an [`Operator`]'s.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownOperator {
    /// The name given.
    pub name: String,
}

impl UnknownOperator {
    /// `use one of barladian2005, ...`: every valid name, in [`Operator::ALL`] order.
    pub fn hint(&self) -> String {
        let names: Vec<&str> = Operator::ALL.iter().map(|o| o.name()).collect();
        format!("use one of {}", names.join(", "))
    }
}

impl std::fmt::Display for UnknownOperator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "unknown operator '{}' ({})", self.name, self.hint())
    }
}

impl std::error::Error for UnknownOperator {}

/// What an operator produced.
#[derive(Debug, Clone, PartialEq)]
pub struct OperatorOutput {
    /// Linear display RGB in [0, 1], `height × width × 3`.
    pub linear: Vec<f32>,
    /// The parameters it used (estimated or default), by name, for reports.
    pub params: Vec<(&'static str, f64)>,
}

/// The settings of the reference operators that have their own (each defaults to its
/// paper's values); by name with [`OperatorParams::set`], checked by
/// [`OperatorParams::validate`] (which [`run_with`] and [`streaming`] call).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OperatorParams {
    /// reinhard2002 and reinhard2002-local.
    pub reinhard2002: Reinhard2002Params,
    /// ward1997.
    pub ward1997: Ward1997Params,
    /// drago2003.
    pub drago2003: Drago2003Params,
    /// durand2002.
    pub durand2002: Durand2002Params,
    /// fattal2002.
    pub fattal2002: Fattal2002Params,
    /// barladian2005-local's constants (not settable by name: the mode is automatic).
    pub barladian2005_local: Barladian2005LocalParams,
}

/// Runs `op` on an image held in memory with the papers' defaults: [`run_with`] and
/// `OperatorParams::default()`.
pub fn run(
    op: Operator,
    image: &ImageView<'_>,
    luminance_scale: f64,
    params: &Params,
) -> Result<OperatorOutput, CoreError> {
    run_with(
        op,
        image,
        luminance_scale,
        params,
        &OperatorParams::default(),
    )
}

/// Runs `op` on an image held in memory. `luminance_scale` is `k` (cd/m² per unit);
/// `params` are this crate's parameters: all of them for [`Operator::Barladian2005`];
/// `luminance_weights` for every operator; `display_adaptation`, `max_contrast`,
/// `display_max`, `log_offset` and `saturation` for [`Operator::Tumblin1999`]. The other
/// operators take theirs from `op_params`.
///
/// Every operator but barladian2005 and fattal2002 runs through the
/// passes of [`streaming`] (over the rows in memory), so a streamed run gives the same bits.
/// barladian2005-local takes all of `params`, as barladian2005 does.
pub fn run_with(
    op: Operator,
    image: &ImageView<'_>,
    luminance_scale: f64,
    params: &Params,
    op_params: &OperatorParams,
) -> Result<OperatorOutput, CoreError> {
    if op == Operator::Barladian2005 {
        let p = Params {
            luminance_scale: Some(luminance_scale),
            ..params.clone()
        };
        let e = estimate(image, &p, None)?;
        let m = Mapper::new(&e, &p)?;
        let mut linear = vec![0f32; image.width() * image.height() * 3];
        m.map_image(image, OutputBuf::F32(&mut linear), 3)?;
        let params = vec![
            ("adaptation", e.adaptation),
            ("white_initial", e.white_initial),
            ("reinhard_white", e.reinhard_white),
            ("luminance_scale", e.luminance_scale),
        ];
        return Ok(OperatorOutput { linear, params });
    }
    if op == Operator::Barladian2005Local {
        let local = &op_params.barladian2005_local;
        return barladian2005_local(image, luminance_scale, params, local);
    }
    let (w, h, c) = (image.width(), image.height(), image.channels());
    let (linear, params) = match streaming(op, w, h, c, luminance_scale, params, op_params)? {
        Some(first) => stream::run_passes(first, image),
        None => {
            let colour = colour_of(luminance_scale, params);
            fattal2002(image, colour, &op_params.fattal2002)
        }
    };
    Ok(OperatorOutput { linear, params })
}

/// The colour settings of the reference operators (saturation 1).
fn colour_of(luminance_scale: f64, params: &Params) -> Colour {
    Colour {
        luminance_scale,
        weights: params.luminance_weights,
        saturation: 1.0,
    }
}

/// The first pass of `op` over the rows of a `width × height` image of `channels`-valued
/// pixels (3 or 4), for every operator that streams: the global ones (tumblin1999,
/// reinhard2002, drago2003: statistics, then row by row), ward1997 (the fovea image, then
/// row by row), reinhard2002-local (statistics, then a window of rows), barladian2005-local
/// (the paper's sampled estimate, then a window of `2r + 2` rows for its guided filter) and
/// durand2002 (four passes, memory the bilateral grid), and the view transforms agx,
/// khronos-pbr-neutral and aces2 (the paper's sampled estimate for the exposure, then row by row).
/// `None` for barladian2005 (it streams through [`crate::Sampler`] and [`Mapper`]) and
/// fattal2002 (its Poisson solve needs the whole image).
/// Arguments as for [`run_with`].
pub fn streaming(
    op: Operator,
    width: usize,
    height: usize,
    channels: usize,
    luminance_scale: f64,
    params: &Params,
    op_params: &OperatorParams,
) -> Result<Option<Box<dyn Gather>>, CoreError> {
    if op == Operator::Barladian2005 {
        return Ok(None);
    }
    params.validate()?;
    op_params.validate(op)?;
    if !(luminance_scale > 0.0 && luminance_scale.is_finite()) {
        return Err(CoreError::InvalidParam {
            name: "luminance_scale",
            value: luminance_scale,
            expected: "> 0 cd/m² per unit",
        });
    }
    let colour = colour_of(luminance_scale, params);
    let c = channels;
    let g: Box<dyn Gather> = match op {
        Operator::Tumblin1999 => {
            let colour = Colour {
                saturation: params.saturation,
                ..colour
            };
            let params = params.clone();
            Box::new(StatsGather::new(colour, params.log_offset, c, move |s| {
                let m = Tumblin1999::from_stats(s, colour, &params);
                let p = m.params();
                (Box::new(m) as _, p)
            }))
        }
        Operator::Reinhard2002 => {
            let rp = op_params.reinhard2002;
            Box::new(StatsGather::new(colour, rp.delta, c, move |s| {
                let m = Reinhard2002::from_stats(s, colour, &rp);
                let p = m.params();
                (Box::new(m) as _, p)
            }))
        }
        Operator::Drago2003 => {
            let dp = op_params.drago2003;
            Box::new(StatsGather::new(colour, dp.delta, c, move |s| {
                let m = Drago2003::from_stats(s, colour, &dp);
                let p = m.params();
                (Box::new(m) as _, p)
            }))
        }
        Operator::Reinhard2002Local => {
            reinhard2002::local_gather(width, height, c, colour, &op_params.reinhard2002)
        }
        Operator::Ward1997 => Ward1997::gather(width, height, c, colour, &op_params.ward1997),
        Operator::Durand2002 => durand2002::gather(width, height, c, colour, &op_params.durand2002),
        Operator::Agx => view_transforms::gather(
            ViewTransform::Agx,
            width,
            height,
            c,
            luminance_scale,
            params,
        )?,
        Operator::KhronosPbrNeutral => view_transforms::gather(
            ViewTransform::KhronosPbrNeutral,
            width,
            height,
            c,
            luminance_scale,
            params,
        )?,
        Operator::Aces2 => view_transforms::gather(
            ViewTransform::Aces2,
            width,
            height,
            c,
            luminance_scale,
            params,
        )?,
        Operator::Barladian2005Local => barladian2005_local::gather(
            width,
            height,
            c,
            luminance_scale,
            params,
            &op_params.barladian2005_local,
        )?,
        Operator::Barladian2005 | Operator::Fattal2002 => return Ok(None),
    };
    Ok(Some(g))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_unknown_ones_list_the_valid_names() {
        for &op in Operator::ALL {
            assert_eq!(op.name().parse::<Operator>(), Ok(op));
        }
        let e = "x".parse::<Operator>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown operator 'x' (use one of barladian2005, tumblin1999, reinhard2002, \
             reinhard2002-local, ward1997, drago2003, durand2002, fattal2002, \
             barladian2005-local, agx, khronos-pbr-neutral, aces2)"
        );
    }
}
