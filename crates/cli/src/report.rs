//! The estimate as a table for people and as JSON for programs.

use hdrtm_pipeline::Report;
use serde_json::{json, Value};

fn num(v: f64) -> String {
    if v.is_infinite() {
        "∞".into()
    } else if v != 0.0 && (v.abs() >= 1e5 || v.abs() < 1e-3) {
        format!("{v:.4e}")
    } else {
        format!("{v:.5}")
    }
}

/// How the input was read, as `--print-params` and `-v` both say it: "decoded into memory",
/// "decoded once, held as f16", or "streamed in N passes" (only the sampled rows when nothing
/// is written), with the rows held from pass 1 if any.
pub fn reading(r: &Report) -> String {
    match (r.streamed, r.passes) {
        _ if r.held_half => "decoded once, held as f16".to_string(),
        (false, _) => "decoded into memory".to_string(),
        (true, 1) => "streamed in one pass".to_string(),
        (true, 2) if r.held_rows > 0 => format!(
            "streamed in two passes (the first {} of {} rows held from pass 1)",
            r.held_rows, r.info.height
        ),
        (true, 2) => "streamed in two passes".to_string(),
        (true, n) => format!("streamed in {n} passes"),
    }
}

/// The white fine-tuning's result: `W` and what it achieves. `W = ∞` is explained, since it
/// does not reach the target (section 3: no finite W exists once `T(Lwhite0) ≥
/// Ldwt/(1 − Ldwt)`, and a black initial white has nothing to tune).
fn white_line(r: &Report) -> String {
    let e = &r.estimate;
    let target = r.params.white_display;
    let ld0 = e.white_display_initial;
    let reached = hdrtm_core::curve::reinhard(ld0, e.reinhard_white);
    if e.reinhard_white.is_finite() {
        return format!(
            "{} so that R(T(Lwhite0)) = {target}; physical {} cd/m²",
            num(e.reinhard_white),
            num(e.white_physical)
        );
    }
    let why = if ld0 <= 0.0 {
        "the initial white is black, nothing to tune".to_string()
    } else if target * (1.0 + ld0) - ld0 <= 0.0 {
        format!(
            "no finite W gives R(T(Lwhite0)) = {target}, as T(Lwhite0) ≥ {target}/(1 − {target}) = {}",
            (target / (1.0 - target) * 1e4).round() / 1e4
        )
    } else {
        "given".to_string()
    };
    format!(
        "∞ ({why}): R(x) = x/(1 + x), R(T(Lwhite0)) = {}",
        num(reached)
    )
}

/// The human table printed by `--print-params`.
pub fn table(r: &Report) -> String {
    let e = &r.estimate;
    let i = &r.info;
    let k_src = if r.params.luminance_scale.is_some() {
        "given"
    } else if i.luminance_scale.is_some() {
        "from the file"
    } else {
        "default"
    };
    let mut s = format!(
        "{}: {}×{} {}, {}\n",
        i.path.display(),
        i.width,
        i.height,
        i.format.name(),
        reading(r)
    );
    let mut line = |k: &str, v: String| s.push_str(&format!("  {k:<28} {v}\n"));
    line(
        "luminance scale k",
        format!("{} cd/m² per unit ({k_src})", num(e.luminance_scale)),
    );
    line(
        "scene adaptation Lwa",
        format!(
            "{} cd/m²{}",
            num(e.adaptation),
            if e.adaptation_fixed { " (given)" } else { "" }
        ),
    );
    if !e.adaptation_fixed {
        line(
            "  stage 1 (all samples)",
            format!("{} cd/m²", num(e.adaptation_initial)),
        );
        line(
            "  dark threshold Lt",
            format!(
                "{} cd/m²: {} of {} samples excluded",
                num(e.dark_threshold),
                e.samples_excluded,
                e.samples
            ),
        );
    }
    line(
        "initial white Lwhite0",
        format!(
            "{} cd/m² ({})",
            num(e.white_initial),
            if e.white_fixed {
                "given".to_string()
            } else {
                format!("{}th percentile", r.params.white_percentile)
            }
        ),
    );
    line(
        "T(Lwhite0)",
        format!(
            "{} (display units, 1 = Ldmax)",
            num(e.white_display_initial)
        ),
    );
    line("Reinhard white W", white_line(r));
    line(
        "γw, γd, m",
        format!(
            "{}, {}, {}",
            num(e.gamma_w),
            num(e.gamma_d),
            num(e.multiplier)
        ),
    );
    line(
        "samples",
        format!(
            "{} on a {}-pixel grid{}; {} non-finite, {} negative",
            e.samples,
            e.grid_step,
            if e.histogram {
                " (binned: over 2^18)"
            } else {
                ""
            },
            e.nonfinite_samples,
            e.negative_samples
        ),
    );
    if let Some(p) = r.pixels {
        line(
            "pixels repaired",
            format!(
                "{} non-finite, {} negative (treated as 0)",
                p.nonfinite, p.negative
            ),
        );
    }
    if r.operator != hdrtm_core::operators::Operator::Barladian2005 {
        let settings = settings(r);
        let settings: Vec<String> = settings.iter().map(|(k, v)| format!("{k} {v}")).collect();
        let used: Vec<String> = r
            .operator_params
            .iter()
            .map(|(k, v)| format!("{k} {}", num(*v)))
            .collect();
        line("operator", r.operator.name().to_string());
        if !settings.is_empty() {
            line("  settings", settings.join(", "));
        }
        line("  used", used.join(", "));
    }
    if let Some(g) = &r.gain_map {
        let m = &g.metadata;
        line(
            "gain map",
            format!(
                "headroom {} stops; log2 boost {} to {}",
                num(g.headroom),
                num(m.gain_min),
                num(m.gain_max)
            ),
        );
    }
    if let Some(o) = &r.output {
        line(
            "output",
            format!("{} ({:.3} s)", o.display(), r.seconds_total),
        );
    }
    s
}

/// A reference operator's settings by name (`--op-param` names).
fn settings(r: &Report) -> Vec<(&'static str, hdrtm_core::operators::ParamValue)> {
    hdrtm_core::operators::param_specs(r.operator)
        .iter()
        .filter_map(|s| Some((s.name, r.op_settings.get(r.operator, s.name)?)))
        .collect()
}

/// The JSON object printed by `--json`; `--params` reads it back.
pub fn json(r: &Report) -> Value {
    use hdrtm_core::operators::ParamValue;
    let settings: serde_json::Map<String, Value> = settings(r)
        .into_iter()
        .map(|(k, v)| {
            let v = match v {
                ParamValue::Number(x) => json!(x),
                ParamValue::Pair(a, b) => json!([a, b]),
                ParamValue::Auto => json!("auto"),
            };
            (k.to_string(), v)
        })
        .collect();
    let used: serde_json::Map<String, Value> = r
        .operator_params
        .iter()
        .map(|(k, v)| (k.to_string(), json!(v)))
        .collect();
    json!({
        "operator": r.operator.name(),
        "operator_settings": settings,
        "operator_params": used,
        "input": r.info.path,
        "format": r.info.format.name(),
        "width": r.info.width,
        "height": r.info.height,
        "output": r.output,
        "streamed": r.streamed,
        "passes": r.passes,
        "held_half": r.held_half,
        "held_rows": r.held_rows,
        "params": r.params,
        "estimate": r.estimate,
        "pixels": r.pixels.map(|p| json!({"nonfinite": p.nonfinite, "negative": p.negative})),
        "gain_map": r.gain_map.as_ref().map(gain_map_json),
        "seconds": {"estimate": r.seconds_estimate, "total": r.seconds_total},
        "notes": r.info.notes.iter().map(|(k, v)| json!([k, v])).collect::<Vec<_>>(),
    })
}

/// A gain map's headroom and metadata (ISO 21496-1's fields, log2 units), as `--json` and
/// `hdrtm compare --json` print them.
pub fn gain_map_json(g: &hdrtm_pipeline::GainMapReport) -> Value {
    let m = &g.metadata;
    json!({
        "headroom": g.headroom,
        "gain_min": m.gain_min,
        "gain_max": m.gain_max,
        "gamma": m.gamma,
        "offset_sdr": m.offset_sdr,
        "offset_hdr": m.offset_hdr,
        "capacity_min": m.capacity_min,
        "capacity_max": m.capacity_max,
    })
}
