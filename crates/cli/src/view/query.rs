//! Query strings: decoding, the view settings they carry (input, operator, parameters), their
//! validation, and the `hdrtm` command line that reproduces a view.

use hdrtm_core::operators::Operator;
use hdrtm_core::temporal::{FilterKind, TemporalFilter};
use hdrtm_core::{Params, PARAM_FIELDS};

/// A client error: the message goes back with status 400.
#[derive(Debug)]
pub struct BadRequest(pub String);

/// Decodes `%XX` and `+`; `None` for a malformed escape or invalid UTF-8.
pub fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'%' => {
                let hex = b.get(i + 1..i + 3)?;
                let hex = std::str::from_utf8(hex).ok()?;
                out.push(u8::from_str_radix(hex, 16).ok()?);
                i += 3;
            }
            b'+' => {
                out.push(b' ');
                i += 1;
            }
            c => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8(out).ok()
}

/// The pairs of a query string, decoded.
#[derive(Debug, Default)]
pub struct Query(pub Vec<(String, String)>);

impl Query {
    pub fn parse(qs: &str) -> Result<Self, BadRequest> {
        let mut v = Vec::new();
        for part in qs.split('&').filter(|p| !p.is_empty()) {
            let (k, val) = part.split_once('=').unwrap_or((part, ""));
            let bad = || BadRequest(format!("malformed query component '{part}'"));
            v.push((
                percent_decode(k).ok_or_else(bad)?,
                percent_decode(val).ok_or_else(bad)?,
            ));
        }
        Ok(Query(v))
    }

    pub fn get(&self, key: &str) -> Option<&str> {
        self.0
            .iter()
            .rev()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// An unsigned integer parameter, required.
    pub fn usize(&self, key: &str) -> Result<usize, BadRequest> {
        let v = self
            .get(key)
            .ok_or_else(|| BadRequest(format!("missing parameter {key}")))?;
        v.parse::<usize>().map_err(|_| {
            BadRequest(format!(
                "invalid parameter {key}: '{v}' is not a whole number ≥ 0"
            ))
        })
    }

    /// A number parameter, optional.
    pub fn f64_opt(&self, key: &str) -> Result<Option<f64>, BadRequest> {
        match self.get(key) {
            None => Ok(None),
            Some(v) => parse_number(key, v).map(Some),
        }
    }
}

fn parse_number(key: &str, v: &str) -> Result<f64, BadRequest> {
    match v.trim().parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(BadRequest(format!(
            "invalid parameter {key}: '{v}' is not a finite number"
        ))),
    }
}

/// Query keys that are not parameters.
const OTHER_KEYS: &[&str] = &[
    "t", "img", "op", "mode", "z", "x", "y", "v", "fps", "tau", "filter", "out", "headroom",
    "space",
];

/// The value of a parameter as the query carries it ("" for an unset optional one).
pub fn param_value(p: &Params, name: &str) -> String {
    let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    match name {
        "display_adaptation" => p.display_adaptation.to_string(),
        "max_contrast" => p.max_contrast.to_string(),
        "display_max" => p.display_max.to_string(),
        "white_display" => p.white_display.to_string(),
        "sample_fraction" => p.sample_fraction.to_string(),
        "white_percentile" => p.white_percentile.to_string(),
        "dark_adaptation_divisor" => p.dark_adaptation_divisor.to_string(),
        "dark_white_divisor" => p.dark_white_divisor.to_string(),
        "log_offset" => p.log_offset.to_string(),
        "luminance_weights" => {
            let [r, g, b] = p.luminance_weights;
            format!("{r},{g},{b}")
        }
        "luminance_scale" => opt(p.luminance_scale),
        "saturation" => p.saturation.to_string(),
        "adaptation" => opt(p.adaptation),
        "white" => opt(p.white),
        _ => String::new(),
    }
}

fn set_param(p: &mut Params, name: &str, v: &str) -> Result<(), BadRequest> {
    let num = || parse_number(name, v);
    let opt = || -> Result<Option<f64>, BadRequest> {
        if v.is_empty() || v == "auto" {
            Ok(None)
        } else {
            parse_number(name, v).map(Some)
        }
    };
    match name {
        "display_adaptation" => p.display_adaptation = num()?,
        "max_contrast" => p.max_contrast = num()?,
        "display_max" => p.display_max = num()?,
        "white_display" => p.white_display = num()?,
        "sample_fraction" => p.sample_fraction = num()?,
        "white_percentile" => p.white_percentile = num()?,
        "dark_adaptation_divisor" => p.dark_adaptation_divisor = num()?,
        "dark_white_divisor" => p.dark_white_divisor = num()?,
        "log_offset" => p.log_offset = num()?,
        "luminance_weights" => {
            let w: Vec<f64> = v
                .split(',')
                .map(|x| parse_number(name, x))
                .collect::<Result<_, _>>()?;
            p.luminance_weights = match w[..] {
                [r, g, b] => [r, g, b],
                _ => {
                    return Err(BadRequest(format!(
                        "invalid parameter luminance_weights: '{v}' is not three numbers R,G,B"
                    )))
                }
            };
        }
        "luminance_scale" => p.luminance_scale = opt()?,
        "saturation" => p.saturation = num()?,
        "adaptation" => p.adaptation = opt()?,
        "white" => p.white = opt()?,
        other => return Err(BadRequest(format!("unknown parameter {other}"))),
    }
    Ok(())
}

/// What a request asks to see.
#[derive(Debug, Clone)]
pub struct Settings {
    pub img: usize,
    pub op: Operator,
    pub params: Params,
    pub temporal: TemporalFilter,
}

impl Settings {
    /// Reads the settings from `q`: parameters start at their defaults; every key must be
    /// known, every value valid.
    pub fn from_query(
        q: &Query,
        inputs: usize,
        temporal: TemporalFilter,
    ) -> Result<Self, BadRequest> {
        let img = match q.get("img") {
            None => 0,
            Some(_) => q.usize("img")?,
        };
        if img >= inputs {
            return Err(BadRequest(format!(
                "invalid parameter img: {img} is not an input (0 to {})",
                inputs - 1
            )));
        }
        let op = match q.get("op") {
            None => Operator::Barladian2005,
            Some(name) => name.parse::<Operator>().map_err(|e| {
                BadRequest(format!(
                    "invalid parameter op: unknown operator '{}'",
                    e.name
                ))
            })?,
        };
        let mut params = Params::default();
        for (k, v) in &q.0 {
            if OTHER_KEYS.contains(&k.as_str()) {
                continue;
            }
            set_param(&mut params, k, v)?;
        }
        params.validate().map_err(|e| BadRequest(e.to_string()))?;
        let mut temporal = temporal;
        if let Some(fps) = q.f64_opt("fps")? {
            if fps <= 0.0 {
                return Err(BadRequest(format!("invalid parameter fps: {fps}: > 0")));
            }
            temporal.fps = fps;
        }
        if let Some(tau) = q.f64_opt("tau")? {
            if tau < 0.0 {
                return Err(BadRequest(format!("invalid parameter tau: {tau}: ≥ 0")));
            }
            temporal.time_constant = tau;
        }
        match q.get("filter") {
            None => {}
            Some("zero-lag") => temporal.kind = FilterKind::ZeroLag,
            Some("causal") => temporal.kind = FilterKind::Causal,
            Some(o) => {
                return Err(BadRequest(format!(
                    "invalid parameter filter: '{o}' (zero-lag or causal)"
                )))
            }
        }
        Ok(Settings {
            img,
            op,
            params,
            temporal,
        })
    }

    /// A key that changes whenever the rendered pixels would.
    pub fn key(&self) -> String {
        let mut k = format!("{}|{}", self.img, self.op.name());
        for f in PARAM_FIELDS {
            k.push('|');
            k.push_str(&param_value(&self.params, f.name));
        }
        k
    }
}

/// Quotes `s` for a POSIX shell when it needs it.
pub fn shell_quote(s: &str) -> String {
    let safe = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-./:=,+@%".contains(c));
    if safe {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// A file name as one shell word that the parser cannot take for an option: a leading `-`
/// gets `./` before it, then [`shell_quote`].
pub fn path_word(s: &str) -> String {
    if s.starts_with('-') {
        shell_quote(&format!("./{s}"))
    } else {
        shell_quote(s)
    }
}

/// The `hdrtm` flags of every parameter that differs from its default.
pub fn param_flags(p: &Params) -> Vec<String> {
    let d = Params::default();
    let mut out = Vec::new();
    for f in PARAM_FIELDS {
        let (v, dv) = (param_value(p, f.name), param_value(&d, f.name));
        if v != dv && !v.is_empty() {
            out.push(f.flag.to_string());
            out.push(v);
        }
    }
    out
}

/// The command line that writes what the view shows: `inputs` (one, or a sequence's frames),
/// `output`, the operator and every non-default parameter.
pub fn command_line(
    inputs: &[&std::path::Path],
    output: &str,
    s: &Settings,
    sequence: Option<&TemporalFilter>,
) -> String {
    let mut words: Vec<String> = vec!["hdrtm".into()];
    if sequence.is_some() {
        words.push("sequence".into());
    }
    words.extend(inputs.iter().map(|p| path_word(&p.to_string_lossy())));
    words.push("-o".into());
    words.push(path_word(output));
    if s.op != Operator::Barladian2005 {
        words.push("--operator".into());
        words.push(s.op.name().into());
    }
    if let Some(t) = sequence {
        let d = TemporalFilter::default();
        if t.fps != d.fps {
            words.push(format!("--fps {}", t.fps));
        }
        if t.time_constant != d.time_constant {
            words.push(format!("--time-constant {}", t.time_constant));
        }
        if t.kind == FilterKind::Causal {
            words.push("--filter causal".into());
        }
    }
    words.extend(param_flags(&s.params).into_iter().map(|w| shell_quote(&w)));
    words.join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(qs: &str) -> Result<Settings, BadRequest> {
        Settings::from_query(&Query::parse(qs)?, 2, TemporalFilter::default())
    }

    #[test]
    fn decoding() {
        assert_eq!(percent_decode("a%2e%2E+b").unwrap(), "a.. b");
        assert!(percent_decode("%zz").is_none());
        assert!(percent_decode("%2").is_none());
    }

    #[test]
    fn parameters_are_validated_and_named() {
        let s = settings("img=1&max_contrast=50&adaptation=&white=300").unwrap();
        assert_eq!(s.img, 1);
        assert_eq!(s.params.max_contrast, 50.0);
        assert_eq!(s.params.adaptation, None);
        assert_eq!(s.params.white, Some(300.0));
        for (qs, name) in [
            ("white_display=1.5", "white_display"),
            ("max_contrast=abc", "max_contrast"),
            ("saturation=NaN", "saturation"),
            ("luminance_weights=1,2", "luminance_weights"),
            ("img=2", "img"),
            ("img=-1", "img"),
            ("op=nope", "op"),
            ("bogus=1", "bogus"),
        ] {
            let e = settings(qs).unwrap_err().0;
            assert!(e.contains(name), "{qs}: {e}");
        }
    }

    #[test]
    fn command_line_has_only_non_default_flags() {
        let s = settings("max_contrast=50&saturation=0.8").unwrap();
        let c = command_line(&[std::path::Path::new("my dir/in.hdr")], "in.png", &s, None);
        assert_eq!(
            c,
            "hdrtm 'my dir/in.hdr' -o in.png --cmax 50 --saturation 0.8"
        );
    }

    #[test]
    fn names_starting_with_a_dash_are_not_options() {
        let s = settings("").unwrap();
        let c = command_line(&[std::path::Path::new("-x.hdr")], "-x.png", &s, None);
        assert_eq!(c, "hdrtm ./-x.hdr -o ./-x.png");
        let c = command_line(&[std::path::Path::new("-a b.hdr")], "--.png", &s, None);
        assert_eq!(c, "hdrtm './-a b.hdr' -o ./--.png");
        let seq = TemporalFilter::default();
        let c = command_line(
            &[
                std::path::Path::new("-f1.exr"),
                std::path::Path::new("f2.exr"),
            ],
            "out/{stem}.png",
            &s,
            Some(&seq),
        );
        assert_eq!(c, "hdrtm sequence ./-f1.exr f2.exr -o 'out/{stem}.png'");
    }
}
