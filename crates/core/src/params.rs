use crate::CoreError;
use serde::{Deserialize, Serialize};

/// cd/m² per unit of a file that states no scale: the luminous efficacy Radiance assigns to
/// its equal-energy white (179 lm/W).
pub const DEFAULT_LUMINANCE_SCALE: f64 = 179.0;

/// Every constant of the operator, as a named default that can be overridden.
///
/// Luminances are in cd/m². Field names are the long CLI flags with `_` for `-`
/// (`display_adaptation` is `--lda`, see each field).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// `Lda`, the display adaptation luminance (eq. 1, 3, 4); the paper suggests 10 to 30.
    /// Default 20. CLI `--lda`.
    pub display_adaptation: f64,
    /// `Cmax`, the maximum display contrast (eq. 4); the paper suggests 30 to 100.
    /// Default 100. CLI `--cmax`.
    pub max_contrast: f64,
    /// `Ldmax`, the display's maximum luminance, which maps to display value 1 (eq. 1).
    /// Default 100. CLI `--ldmax`.
    pub display_max: f64,
    /// `Ldwt`, the display value the initial white `Lwhite0` is mapped to by the white
    /// fine-tuning (section 3). Default 0.98. CLI `--white-display`.
    pub white_display: f64,
    /// The fraction of pixels sampled on the sparse grid (section 3): grid step
    /// `round(1/sqrt(fraction))`. Default 0.01; 1 samples every pixel. CLI `--sample-fraction`.
    pub sample_fraction: f64,
    /// The percentile of the sample luminances taken as the initial white `Lwhite0`
    /// (section 3: "about 1 % of the pixels exceed it"). Default 99. CLI `--white-percentile`.
    pub white_percentile: f64,
    /// Dark exclusion: samples below `Lt = min(Lwa / a, Lwhite0 / b)` are left out of the
    /// second estimate of `Lwa`; this is `a`. Default 20. CLI `--dark-adaptation-divisor`.
    pub dark_adaptation_divisor: f64,
    /// Dark exclusion divisor `b` of `Lwhite0` (see above). Default 100.
    /// CLI `--dark-white-divisor`.
    pub dark_white_divisor: f64,
    /// The constant added under the logarithms of eq. 2 and 3, in cd/m². Default 2.3e-5.
    /// CLI `--log-offset`.
    pub log_offset: f64,
    /// Weights of R, G, B in the luminance (eq. 5). Default (0.252, 0.664, 0.084).
    /// CLI `--luminance-weights R,G,B`.
    pub luminance_weights: [f64; 3],
    /// `k`, cd/m² per unit of the input. `None` takes the file's own (RGBE `EXPOSURE`,
    /// OpenEXR `whiteLuminance`), else [`DEFAULT_LUMINANCE_SCALE`]. CLI `--luminance-scale`.
    pub luminance_scale: Option<f64>,
    /// Saturation exponent `s` of the colour ratio, `C_out = Ldf · (C / Lw)^s`. Default 1;
    /// 0 gives grey. CLI `--saturation`.
    pub saturation: f64,
    /// A fixed scene adaptation `Lwa` in cd/m², skipping its estimation. CLI `--adaptation`.
    pub adaptation: Option<f64>,
    /// A fixed initial white `Lwhite0` in cd/m², skipping its estimation. The fine-tuning
    /// to `white_display` still applies. CLI `--white`.
    pub white: Option<f64>,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            display_adaptation: 20.0,
            max_contrast: 100.0,
            display_max: 100.0,
            white_display: 0.98,
            sample_fraction: 0.01,
            white_percentile: 99.0,
            dark_adaptation_divisor: 20.0,
            dark_white_divisor: 100.0,
            log_offset: 2.3e-5,
            luminance_weights: [0.252, 0.664, 0.084],
            luminance_scale: None,
            saturation: 1.0,
            adaptation: None,
            white: None,
        }
    }
}

/// The bounds of [`Params::validate`] on magnitudes.
pub const MIN_MAGNITUDE: f64 = 1e-12;
/// See [`MIN_MAGNITUDE`].
pub const MAX_MAGNITUDE: f64 = 1e12;

fn magnitude(v: f64) -> bool {
    (MIN_MAGNITUDE..=MAX_MAGNITUDE).contains(&v)
}

fn check(
    name: &'static str,
    value: f64,
    ok: bool,
    expected: &'static str,
) -> Result<(), CoreError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(CoreError::InvalidParam {
            name,
            value,
            expected,
        })
    }
}

impl Params {
    /// Checks every field, naming the first that is out of range. Magnitudes are bounded to
    /// [1e-12, 1e12] (luminances from far below starlight to far above the sun's disc,
    /// scales and weights likewise): within these bounds no derived quantity overflows for
    /// any pixel value (`crates/core/tests/hostile.rs` tests the bounds themselves), where
    /// e.g. a scale of 1e308 made the adaptation infinite.
    pub fn validate(&self) -> Result<(), CoreError> {
        let p = self;
        check(
            "display_adaptation",
            p.display_adaptation,
            magnitude(p.display_adaptation),
            "a luminance in [1e-12, 1e12] cd/m²",
        )?;
        check(
            "max_contrast",
            p.max_contrast,
            p.max_contrast >= 1.0 && p.max_contrast <= MAX_MAGNITUDE,
            "a contrast in [1, 1e12]",
        )?;
        check(
            "display_max",
            p.display_max,
            magnitude(p.display_max),
            "a luminance in [1e-12, 1e12] cd/m²",
        )?;
        check(
            "white_display",
            p.white_display,
            p.white_display >= 1e-6 && p.white_display <= 1.0,
            "in [1e-6, 1]",
        )?;
        check(
            "sample_fraction",
            p.sample_fraction,
            p.sample_fraction >= MIN_MAGNITUDE && p.sample_fraction <= 1.0,
            "in [1e-12, 1]",
        )?;
        check(
            "white_percentile",
            p.white_percentile,
            (0.0..=100.0).contains(&p.white_percentile),
            "in [0, 100]",
        )?;
        check(
            "dark_adaptation_divisor",
            p.dark_adaptation_divisor,
            magnitude(p.dark_adaptation_divisor),
            "in [1e-12, 1e12]",
        )?;
        check(
            "dark_white_divisor",
            p.dark_white_divisor,
            magnitude(p.dark_white_divisor),
            "in [1e-12, 1e12]",
        )?;
        check(
            "log_offset",
            p.log_offset,
            magnitude(p.log_offset),
            "in [1e-12, 1e12] cd/m²",
        )?;
        for (i, &w) in p.luminance_weights.iter().enumerate() {
            const NAMES: [&str; 3] = [
                "luminance_weights[0] (R)",
                "luminance_weights[1] (G)",
                "luminance_weights[2] (B)",
            ];
            check(NAMES[i], w, magnitude(w), "in [1e-12, 1e12]")?;
        }
        if let Some(k) = p.luminance_scale {
            check(
                "luminance_scale",
                k,
                magnitude(k),
                "in [1e-12, 1e12] cd/m² per unit",
            )?;
        }
        check(
            "saturation",
            p.saturation,
            (0.0..=16.0).contains(&p.saturation),
            "in [0, 16]",
        )?;
        if let Some(a) = p.adaptation {
            check(
                "adaptation",
                a,
                magnitude(a),
                "a luminance in [1e-12, 1e12] cd/m²",
            )?;
        }
        if let Some(w) = p.white {
            check(
                "white",
                w,
                w == 0.0 || magnitude(w),
                "0 or a luminance in [1e-12, 1e12] cd/m²",
            )?;
        }
        Ok(())
    }

    /// The grid step `s = round(1 / sqrt(sample_fraction))`, at least 1.
    pub fn grid_step(&self) -> usize {
        ((1.0 / self.sample_fraction.sqrt()).round() as usize).max(1)
    }
}

/// One field of [`Params`] and the names that set it outside Rust.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamField {
    /// The field's name, which is also its Python keyword.
    pub name: &'static str,
    /// The `hdrtm` flag.
    pub flag: &'static str,
}

/// Every field of [`Params`], in declaration order: the one table the CLI flags, `hdrtm
/// view`'s queries and the Python keywords are read from.
pub const PARAM_FIELDS: &[ParamField] = &[
    ParamField {
        name: "display_adaptation",
        flag: "--lda",
    },
    ParamField {
        name: "max_contrast",
        flag: "--cmax",
    },
    ParamField {
        name: "display_max",
        flag: "--ldmax",
    },
    ParamField {
        name: "white_display",
        flag: "--white-display",
    },
    ParamField {
        name: "sample_fraction",
        flag: "--sample-fraction",
    },
    ParamField {
        name: "white_percentile",
        flag: "--white-percentile",
    },
    ParamField {
        name: "dark_adaptation_divisor",
        flag: "--dark-adaptation-divisor",
    },
    ParamField {
        name: "dark_white_divisor",
        flag: "--dark-white-divisor",
    },
    ParamField {
        name: "log_offset",
        flag: "--log-offset",
    },
    ParamField {
        name: "luminance_weights",
        flag: "--luminance-weights",
    },
    ParamField {
        name: "luminance_scale",
        flag: "--luminance-scale",
    },
    ParamField {
        name: "saturation",
        flag: "--saturation",
    },
    ParamField {
        name: "adaptation",
        flag: "--adaptation",
    },
    ParamField {
        name: "white",
        flag: "--white",
    },
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn param_fields_name_every_field_in_order() {
        let s = serde_json::to_string(&Params::default()).unwrap();
        let v: serde_json::Value = serde_json::from_str(&s).unwrap();
        assert_eq!(v.as_object().unwrap().len(), PARAM_FIELDS.len());
        let at: Vec<usize> = PARAM_FIELDS
            .iter()
            .map(|f| s.find(&format!("\"{}\":", f.name)).expect(f.name))
            .collect();
        assert!(at.windows(2).all(|w| w[0] < w[1]), "{at:?}");
    }

    #[test]
    fn defaults_are_valid_and_match_the_spec() {
        let p = Params::default();
        p.validate().unwrap();
        assert_eq!(p.display_adaptation, 20.0);
        assert_eq!(p.max_contrast, 100.0);
        assert_eq!(p.display_max, 100.0);
        assert_eq!(p.white_display, 0.98);
        assert_eq!(p.log_offset, 2.3e-5);
        // 1 / sqrt(0.01) = 10.
        assert_eq!(p.grid_step(), 10);
    }

    #[test]
    fn out_of_range_values_are_named() {
        let p = Params {
            white_display: 1.5,
            ..Params::default()
        };
        let err = p.validate().unwrap_err();
        assert!(err.to_string().contains("white_display = 1.5"), "{err}");
        let p = Params {
            sample_fraction: f64::NAN,
            ..Params::default()
        };
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("sample_fraction"));
        let p = Params {
            luminance_scale: Some(-3.0),
            ..Params::default()
        };
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("luminance_scale"));
    }

    #[test]
    fn grid_step_rounds() {
        // 1/sqrt(0.02) = 7.07 -> 7; 1/sqrt(1) = 1; 1/sqrt(0.003) = 18.26 -> 18.
        let step = |f| {
            Params {
                sample_fraction: f,
                ..Params::default()
            }
            .grid_step()
        };
        assert_eq!(step(0.02), 7);
        assert_eq!(step(1.0), 1);
        assert_eq!(step(0.003), 18);
    }

    #[test]
    fn json_round_trip_and_unknown_fields_refused() {
        let p = Params {
            saturation: 0.7,
            adaptation: Some(12.5),
            ..Params::default()
        };
        let s = serde_json::to_string(&p).unwrap();
        let q: Params = serde_json::from_str(&s).unwrap();
        assert_eq!(p, q);
        assert!(serde_json::from_str::<Params>(r#"{"no_such_field": 1}"#).is_err());
        // Missing fields take their defaults.
        let q: Params = serde_json::from_str(r#"{"max_contrast": 50}"#).unwrap();
        assert_eq!(q.max_contrast, 50.0);
        assert_eq!(q.display_adaptation, 20.0);
    }
}
