//! The reference operators' own parameters by name (the `*Params` field names), for the
//! CLI's `--op-param NAME=VALUE` and Python's `operator_params={...}`: one table per operator
//! of names, what each means in its paper and the values it takes, and the checks.
// `!(x > y)` is meant where it appears: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::{Operator, OperatorParams};
use std::fmt;

/// A parameter value as given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// A number (integers too).
    Number(f64),
    /// Two numbers (`LO,HI` on the command line, a 2-tuple in Python).
    Pair(f64, f64),
    /// Estimated from the image (`auto`; `None` in Python).
    Auto,
}

impl fmt::Display for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamValue::Number(v) => write!(f, "{v}"),
            ParamValue::Pair(a, b) => write!(f, "{a},{b}"),
            ParamValue::Auto => f.write_str("auto"),
        }
    }
}

impl ParamValue {
    /// `auto`, `LO,HI` or a number.
    pub fn parse(s: &str) -> Option<ParamValue> {
        let s = s.trim();
        if s.eq_ignore_ascii_case("auto") {
            return Some(ParamValue::Auto);
        }
        if let Some((a, b)) = s.split_once(',') {
            return Some(ParamValue::Pair(
                a.trim().parse().ok()?,
                b.trim().parse().ok()?,
            ));
        }
        s.parse().ok().map(ParamValue::Number)
    }
}

/// One parameter of an operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamSpec {
    /// The field name of the operator's `*Params` struct.
    pub name: &'static str,
    /// What it is in the paper, with units.
    pub meaning: &'static str,
    /// The values it takes, in words.
    pub range: &'static str,
}

const fn spec(name: &'static str, meaning: &'static str, range: &'static str) -> ParamSpec {
    ParamSpec {
        name,
        meaning,
        range,
    }
}

const REINHARD: &[ParamSpec] = &[
    spec("key", "the key `a` of eq. 2 (SIGGRAPH default 0.18); auto: Reinhard's JGT 2002 estimate", "auto or a number in (0, 1]"),
    spec("white", "`Lwhite` of eq. 4 in scaled units (global only); auto: the JGT estimate when the key is auto, else the largest scaled luminance", "auto or a number > 0"),
    spec("percentiles", "percentiles of the positive world luminances taken as `Lmin`, `Lmax` for the key and white estimates", "LO,HI with 0 <= LO < HI <= 100"),
    spec("delta", "`δ` of the log-average of eq. 1, cd/m²", "a number in (0, 1]"),
    spec("scales", "local: number of scales `s = 1, 1.6, …` of eq. 5–8", "an integer in 1..=16"),
    spec("scale_ratio", "local: ratio of successive scales and of surround to centre", "a number in (1, 3] (local: 0.25·scale_ratio^scales <= 100, the largest σ in px)"),
    spec("phi", "local: sharpening `φ` of eq. 7", "a number in (0, 30]"),
    spec("epsilon", "local: threshold `ε` of eq. 8", "a number in (0, 1]"),
];

const WARD: &[ParamSpec] = &[
    spec(
        "display_min",
        "`Ldmin`, the display's black, cd/m²",
        "a number in (0, 1e6], below display_max",
    ),
    spec(
        "display_max",
        "`Ldmax`, the display's white, cd/m²",
        "a number in (0, 1e6]",
    ),
    spec(
        "bins",
        "histogram bins of `ln Lw` (section 4)",
        "an integer in 1..=10000",
    ),
    spec(
        "fov_degrees",
        "horizontal field of view, degrees: one fovea sample per degree",
        "a number in [1, 360]",
    ),
    spec(
        "tolerance",
        "the ceiling loop stops when less than this fraction is trimmed (section 4.2)",
        "a number in (0, 1)",
    ),
];

const DRAGO: &[ParamSpec] = &[
    spec(
        "bias",
        "bias `b` of eq. 4 (paper: 0.7 to 0.9)",
        "a number in (0, 1]",
    ),
    spec(
        "display_max",
        "`Ldmax` of eq. 4, cd/m² (100 gives the factor 1)",
        "a number in (0, 1e6]",
    ),
    spec(
        "delta",
        "`δ` of the log-average `Lwa`, cd/m²",
        "a number in (0, 1]",
    ),
];

const DURAND: &[ParamSpec] = &[
    spec(
        "contrast",
        "target base contrast (section 6)",
        "a number in (1, 1e6]",
    ),
    spec(
        "sigma_spatial",
        "spatial σ of the bilateral filter, as a fraction of the larger side",
        "a number in [0.005, 1]",
    ),
    spec(
        "sigma_range",
        "range σ of the bilateral filter, log10 units",
        "a number in [0.1, 10]",
    ),
];

const FATTAL: &[ParamSpec] = &[
    spec(
        "alpha",
        "`α` of eq. 5 as a multiple of the level's mean gradient magnitude",
        "a number in (0, 10]",
    ),
    spec(
        "beta",
        "`β` of eq. 5 (paper: 0.8 to 0.9)",
        "a number in (0, 1]",
    ),
    spec(
        "saturation",
        "colour saturation `s` of section 5 (paper: 0.4 to 0.6)",
        "a number in (0, 1]",
    ),
    spec(
        "black_white",
        "percentiles of `Lout` mapped to 0 and 1",
        "LO,HI with 0 <= LO < HI <= 100",
    ),
];

/// The parameters `op` takes (empty for barladian2005, barladian2005-local and tumblin1999, whose settings are
/// the crate's [`crate::Params`]).
pub fn param_specs(op: Operator) -> &'static [ParamSpec] {
    match op {
        Operator::Reinhard2002 | Operator::Reinhard2002Local => REINHARD,
        Operator::Ward1997 => WARD,
        Operator::Drago2003 => DRAGO,
        Operator::Durand2002 => DURAND,
        Operator::Fattal2002 => FATTAL,
        Operator::Barladian2005
        | Operator::Tumblin1999
        | Operator::Barladian2005Local
        | Operator::Agx
        | Operator::KhronosPbrNeutral
        | Operator::Aces2 => &[],
    }
}

/// Why a parameter could not be set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ParamError {
    /// `op` has no parameter `name`.
    #[error("{}", unknown(.op, .name))]
    Unknown {
        /// The operator.
        op: &'static str,
        /// The name given.
        name: String,
    },
    /// The value is not one the parameter takes.
    #[error("{op}: {name} = {value}: expected {expected}")]
    Invalid {
        /// The operator.
        op: &'static str,
        /// The parameter.
        name: &'static str,
        /// The value given.
        value: String,
        /// What it takes.
        expected: &'static str,
    },
    /// Two parameters that must agree do not.
    #[error("{op}: {what}")]
    Inconsistent {
        /// The operator.
        op: &'static str,
        /// What must hold, with the values.
        what: String,
    },
}

/// "OP has no parameter NAME; valid: a, b, c" for the operator called `op`.
fn unknown(op: &str, name: &str) -> String {
    let specs = Operator::from_name(op).map_or(&[][..], param_specs);
    if specs.is_empty() {
        return format!("{op} has no operator parameters (its settings are this crate's Params)");
    }
    let names: Vec<_> = specs.iter().map(|s| s.name).collect();
    format!(
        "{op} has no parameter {name:?}; valid: {}",
        names.join(", ")
    )
}

fn in_range(v: f64, lo: f64, lo_open: bool, hi: f64, hi_open: bool) -> bool {
    v.is_finite()
        && if lo_open { v > lo } else { v >= lo }
        && if hi_open { v < hi } else { v <= hi }
}

impl OperatorParams {
    /// Sets `op`'s parameter `name` to `value`, checked against its range. Reinhard's
    /// parameters are shared by reinhard2002 and reinhard2002-local. Constraints between two
    /// parameters are [`OperatorParams::validate`]'s, once all are set.
    pub fn set(&mut self, op: Operator, name: &str, value: ParamValue) -> Result<(), ParamError> {
        let spec = param_specs(op)
            .iter()
            .find(|s| s.name == name)
            .ok_or_else(|| ParamError::Unknown {
                op: op.name(),
                name: name.to_string(),
            })?;
        let bad = || ParamError::Invalid {
            op: op.name(),
            name: spec.name,
            value: value.to_string(),
            expected: spec.range,
        };
        use ParamValue::{Auto, Number as N, Pair};
        let num = |lo, lo_open, hi, hi_open| match value {
            N(v) if in_range(v, lo, lo_open, hi, hi_open) => Ok(v),
            _ => Err(bad()),
        };
        let int = |lo: f64, hi: f64| match value {
            N(v) if v.fract() == 0.0 && in_range(v, lo, false, hi, false) => Ok(v as usize),
            _ => Err(bad()),
        };
        let pct = || match value {
            Pair(a, b) if in_range(a, 0.0, false, 100.0, false) && b > a && b <= 100.0 => {
                Ok((a, b))
            }
            _ => Err(bad()),
        };
        let auto_or = |v: Result<f64, ParamError>| match value {
            Auto => Ok(None),
            _ => v.map(Some),
        };
        match (op, spec.name) {
            (Operator::Reinhard2002 | Operator::Reinhard2002Local, n) => {
                let r = &mut self.reinhard2002;
                match n {
                    "key" => r.key = auto_or(num(0.0, true, 1.0, false))?,
                    "white" => r.white = auto_or(num(0.0, true, f64::MAX, false))?,
                    "percentiles" => r.percentiles = pct()?,
                    "delta" => r.delta = num(0.0, true, 1.0, false)?,
                    "scales" => r.scales = int(1.0, 16.0)?,
                    "scale_ratio" => r.scale_ratio = num(1.0, true, 3.0, false)?,
                    "phi" => r.phi = num(0.0, true, 30.0, false)?,
                    _ => r.epsilon = num(0.0, true, 1.0, false)?,
                }
            }
            (Operator::Ward1997, n) => {
                let w = &mut self.ward1997;
                match n {
                    "display_min" => w.display_min = num(0.0, true, 1e6, false)?,
                    "display_max" => w.display_max = num(0.0, true, 1e6, false)?,
                    "bins" => w.bins = int(1.0, 10000.0)?,
                    "fov_degrees" => w.fov_degrees = num(1.0, false, 360.0, false)?,
                    _ => w.tolerance = num(0.0, true, 1.0, true)?,
                }
            }
            (Operator::Drago2003, n) => {
                let d = &mut self.drago2003;
                match n {
                    "bias" => d.bias = num(0.0, true, 1.0, false)?,
                    "display_max" => d.display_max = num(0.0, true, 1e6, false)?,
                    _ => d.delta = num(0.0, true, 1.0, false)?,
                }
            }
            (Operator::Durand2002, n) => {
                let d = &mut self.durand2002;
                match n {
                    "contrast" => d.contrast = num(1.0, true, 1e6, false)?,
                    "sigma_spatial" => d.sigma_spatial = num(0.005, false, 1.0, false)?,
                    _ => d.sigma_range = num(0.1, false, 10.0, false)?,
                }
            }
            (Operator::Fattal2002, n) => {
                let f = &mut self.fattal2002;
                match n {
                    "alpha" => f.alpha = num(0.0, true, 10.0, false)?,
                    "beta" => f.beta = num(0.0, true, 1.0, false)?,
                    "saturation" => f.saturation = num(0.0, true, 1.0, false)?,
                    _ => f.black_white = pct()?,
                }
            }
            (
                Operator::Barladian2005
                | Operator::Tumblin1999
                | Operator::Barladian2005Local
                | Operator::Agx
                | Operator::KhronosPbrNeutral
                | Operator::Aces2,
                _,
            ) => {
                unreachable!("no parameters to find")
            }
        }
        Ok(())
    }

    /// The value of `op`'s parameter `name`, if it has one.
    pub fn get(&self, op: Operator, name: &str) -> Option<ParamValue> {
        use ParamValue::{Auto, Number as N, Pair};
        let opt = |v: Option<f64>| v.map_or(Auto, N);
        let (r, w, d, b, f) = (
            &self.reinhard2002,
            &self.ward1997,
            &self.drago2003,
            &self.durand2002,
            &self.fattal2002,
        );
        let v = match (op, name) {
            (Operator::Reinhard2002 | Operator::Reinhard2002Local, n) => match n {
                "key" => opt(r.key),
                "white" => opt(r.white),
                "percentiles" => Pair(r.percentiles.0, r.percentiles.1),
                "delta" => N(r.delta),
                "scales" => N(r.scales as f64),
                "scale_ratio" => N(r.scale_ratio),
                "phi" => N(r.phi),
                "epsilon" => N(r.epsilon),
                _ => return None,
            },
            (Operator::Ward1997, n) => match n {
                "display_min" => N(w.display_min),
                "display_max" => N(w.display_max),
                "bins" => N(w.bins as f64),
                "fov_degrees" => N(w.fov_degrees),
                "tolerance" => N(w.tolerance),
                _ => return None,
            },
            (Operator::Drago2003, n) => match n {
                "bias" => N(d.bias),
                "display_max" => N(d.display_max),
                "delta" => N(d.delta),
                _ => return None,
            },
            (Operator::Durand2002, n) => match n {
                "contrast" => N(b.contrast),
                "sigma_spatial" => N(b.sigma_spatial),
                "sigma_range" => N(b.sigma_range),
                _ => return None,
            },
            (Operator::Fattal2002, n) => match n {
                "alpha" => N(f.alpha),
                "beta" => N(f.beta),
                "saturation" => N(f.saturation),
                "black_white" => Pair(f.black_white.0, f.black_white.1),
                _ => return None,
            },
            _ => return None,
        };
        Some(v)
    }

    /// Checks every parameter of `op`: each in its range (as [`OperatorParams::set`] checks
    /// it, so values set on the structs directly are held to the same), and the constraints
    /// between them.
    pub fn validate(&self, op: Operator) -> Result<(), ParamError> {
        let mut fresh = OperatorParams::default();
        for spec in param_specs(op) {
            let v = self
                .get(op, spec.name)
                .expect("every listed name has a value");
            fresh.set(op, spec.name, v)?;
        }
        let what = match op {
            Operator::Ward1997 if !(self.ward1997.display_min < self.ward1997.display_max) => {
                format!(
                    "display_min ({}) must be below display_max ({})",
                    self.ward1997.display_min, self.ward1997.display_max
                )
            }
            Operator::Reinhard2002Local => {
                let r = &self.reinhard2002;
                // The surround of the last scale sets the streaming window's height.
                let sigma = 0.25 * r.scale_ratio.powi(r.scales as i32);
                if sigma <= 100.0 {
                    return Ok(());
                }
                format!(
                    "the largest Gaussian, σ = 0.25·scale_ratio^scales = 0.25·{}^{} = {sigma:.1} px, \
                     must be at most 100 px",
                    r.scale_ratio, r.scales
                )
            }
            _ => return Ok(()),
        };
        Err(ParamError::Inconsistent {
            op: op.name(),
            what,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_name_reads_back_and_defaults_validate() {
        let p = OperatorParams::default();
        for &op in Operator::ALL {
            for s in param_specs(op) {
                let v = p.get(op, s.name).unwrap();
                let mut q = OperatorParams::default();
                q.set(op, s.name, v).unwrap();
                assert_eq!(q, p, "{} {}", op.name(), s.name);
            }
            p.validate(op).unwrap();
        }
    }

    #[test]
    fn values_are_set_and_checked() {
        let mut p = OperatorParams::default();
        p.set(Operator::Reinhard2002, "key", ParamValue::Number(0.3))
            .unwrap();
        assert_eq!(p.reinhard2002.key, Some(0.3));
        p.set(Operator::Reinhard2002Local, "key", ParamValue::Auto)
            .unwrap();
        assert_eq!(p.reinhard2002.key, None);
        p.set(Operator::Ward1997, "bins", ParamValue::Number(50.0))
            .unwrap();
        assert_eq!(p.ward1997.bins, 50);
        p.set(
            Operator::Fattal2002,
            "black_white",
            ParamValue::Pair(1.0, 99.0),
        )
        .unwrap();
        assert_eq!(p.fattal2002.black_white, (1.0, 99.0));
        let before = p;
        for (op, name, v) in [
            (Operator::Reinhard2002, "key", ParamValue::Number(f64::NAN)),
            (Operator::Reinhard2002, "key", ParamValue::Number(0.0)),
            (
                Operator::Reinhard2002,
                "percentiles",
                ParamValue::Pair(99.0, 1.0),
            ),
            (Operator::Reinhard2002, "scales", ParamValue::Number(2.5)),
            (
                Operator::Reinhard2002Local,
                "scale_ratio",
                ParamValue::Number(1.0),
            ),
            (Operator::Ward1997, "bins", ParamValue::Number(0.0)),
            (Operator::Ward1997, "display_min", ParamValue::Number(-1.0)),
            (Operator::Ward1997, "tolerance", ParamValue::Auto),
            (Operator::Drago2003, "bias", ParamValue::Number(1.5)),
            (
                Operator::Durand2002,
                "sigma_range",
                ParamValue::Number(f64::INFINITY),
            ),
            (Operator::Durand2002, "contrast", ParamValue::Pair(1.0, 2.0)),
            (Operator::Fattal2002, "beta", ParamValue::Number(-0.5)),
        ] {
            let e = p.set(op, name, v).unwrap_err();
            assert!(matches!(e, ParamError::Invalid { .. }), "{e}");
            assert!(e.to_string().contains(name), "{e}");
        }
        assert_eq!(p, before, "a refused value changes nothing");
        let e = p
            .set(Operator::Durand2002, "key", ParamValue::Number(0.3))
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "durand2002 has no parameter \"key\"; valid: contrast, sigma_spatial, sigma_range"
        );
        let e = p
            .set(Operator::Tumblin1999, "key", ParamValue::Number(0.3))
            .unwrap_err();
        assert!(e.to_string().contains("no operator parameters"), "{e}");
        // Constraints between two: checked once all are set, in any order.
        let mut q = OperatorParams::default();
        q.set(
            Operator::Reinhard2002Local,
            "scale_ratio",
            ParamValue::Number(3.0),
        )
        .unwrap();
        // 0.25·3^8 = 1640 px: too large a window.
        let e = q.validate(Operator::Reinhard2002Local).unwrap_err();
        assert!(e.to_string().contains("1640.2 px"), "{e}");
        q.set(
            Operator::Reinhard2002Local,
            "scales",
            ParamValue::Number(4.0),
        )
        .unwrap();
        // 0.25·3^4 = 20.25 px.
        q.validate(Operator::Reinhard2002Local).unwrap();
        q.set(Operator::Ward1997, "display_min", ParamValue::Number(200.0))
            .unwrap();
        let e = q.validate(Operator::Ward1997).unwrap_err();
        assert_eq!(
            e.to_string(),
            "ward1997: display_min (200) must be below display_max (100)"
        );
        // Set on the struct directly, out of range: validate says so.
        let mut q = OperatorParams::default();
        q.durand2002.sigma_spatial = 0.0;
        assert!(q.validate(Operator::Durand2002).is_err());
        assert!(q.validate(Operator::Ward1997).is_ok());
    }

    #[test]
    fn values_parse() {
        assert_eq!(ParamValue::parse(" 0.3 "), Some(ParamValue::Number(0.3)));
        assert_eq!(ParamValue::parse("AUTO"), Some(ParamValue::Auto));
        assert_eq!(
            ParamValue::parse("1, 99"),
            Some(ParamValue::Pair(1.0, 99.0))
        );
        assert_eq!(ParamValue::parse("x"), None);
        assert_eq!(ParamValue::parse("1,"), None);
    }
}
