//! Routing, the token check and the endpoints.
//!
//! Every route is a fixed path; inputs are addressed by their index on the command line
//! (`img=N`), so no part of a URL ever becomes a path on disk. The one path a client sends
//! is an export's file name, which must stay inside the export directory and may not be an
//! input.

use super::query::{self, BadRequest, Query, Settings};
use super::render::{self, Mode};
use super::state::State;
use hdrtm_core::operators::Operator;
use hyper::Method;
use std::path::{Component, Path, PathBuf};

/// Request bodies larger than this are refused (413).
pub const MAX_BODY: usize = 64 << 10;

const INDEX_HTML: &str = include_str!("../../assets/view/index.html");
const APP_JS: &str = include_str!("../../assets/view/app.js");
const APP_CSS: &str = include_str!("../../assets/view/app.css");

/// A response: status, headers in order, body.
pub struct Reply {
    pub status: u16,
    pub headers: Vec<(&'static str, String)>,
    pub body: Vec<u8>,
}

impl Reply {
    pub fn with_header(mut self, name: &'static str, value: impl Into<String>) -> Self {
        self.headers.push((name, value.into()));
        self
    }
}

fn reply(status: u16, content_type: &str, body: Vec<u8>) -> Reply {
    Reply {
        status,
        headers: Vec::new(),
        body,
    }
    .with_header("Content-Type", content_type)
    .with_header("Cache-Control", "no-store")
    .with_header("X-Content-Type-Options", "nosniff")
    .with_header("Referrer-Policy", "no-referrer")
    .with_header("X-Frame-Options", "DENY")
    .with_header(
        "Content-Security-Policy",
        "default-src 'self'; img-src 'self' blob: data:; style-src 'self'; script-src 'self'; frame-ancestors 'none'",
    )
}

/// A plain-text response.
pub fn text(status: u16, msg: &str) -> Reply {
    reply(status, "text/plain; charset=utf-8", msg.as_bytes().to_vec())
}

fn json(v: &serde_json::Value) -> Reply {
    reply(200, "application/json", v.to_string().into_bytes())
}

fn png(img: &render::Rgb8) -> Reply {
    reply(200, "image/png", render::png(img))
        .with_header("X-Width", img.width.to_string())
        .with_header("X-Height", img.height.to_string())
}

fn eq_ct(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

fn forbidden() -> Reply {
    text(
        403,
        "forbidden: this server needs its token (see the URL it printed)",
    )
}

/// Checks the token, in the query (`t=`) or a `Cookie` header: the query on success, else
/// the response (403, or 400 for a malformed query that tries to carry a token). Runs before
/// any byte of a body is read.
pub fn authorise<'a>(
    state: &State,
    qs: &str,
    cookies: impl IntoIterator<Item = &'a str>,
) -> Result<Query, Reply> {
    let token = state.token.as_bytes();
    match Query::parse(qs) {
        Err(_) if qs.contains("t=") => Err(text(400, "malformed query")),
        Err(_) => Err(forbidden()),
        Ok(q) => {
            let in_query = q.get("t").is_some_and(|t| eq_ct(t.as_bytes(), token));
            let in_cookie = || {
                cookies
                    .into_iter()
                    .flat_map(|h| h.split(';'))
                    .filter_map(|c| c.trim().split_once('='))
                    .any(|(k, v)| k == "hdrtm_token" && eq_ct(v.as_bytes(), token))
            };
            if in_query || in_cookie() {
                Ok(q)
            } else {
                Err(forbidden())
            }
        }
    }
}

/// Answers an authorised request (CPU work: runs off the network thread).
pub fn respond(
    state: &State,
    method: &Method,
    path: &str,
    q: &Query,
    body: Option<&[u8]>,
) -> Reply {
    match route(state, method, path, q, body) {
        Ok(r) => r,
        Err(BadRequest(msg)) => text(400, &msg),
    }
}

fn route(
    state: &State,
    method: &Method,
    path: &str,
    q: &Query,
    body: Option<&[u8]>,
) -> Result<Reply, BadRequest> {
    let get = *method == Method::GET || *method == Method::HEAD;
    let settings = || Settings::from_query(q, state.inputs.len(), state.temporal);
    let mode = || match q.get("mode") {
        None | Some("mapped") => Ok(Mode::Mapped),
        Some("false") => Ok(Mode::FalseColour),
        Some(m) => Err(BadRequest(format!(
            "invalid parameter mode: '{m}' (mapped or false)"
        ))),
    };
    // The canvas's colour space: sRGB, or Display P3 where the page has a wide canvas.
    let space = || match q.get("space") {
        None | Some("srgb") => Ok(hdrtm_io::OutputSpace::Srgb),
        Some("display-p3") => Ok(hdrtm_io::OutputSpace::DisplayP3),
        Some(v) => Err(BadRequest(format!(
            "invalid parameter space: '{v}' (srgb or display-p3)"
        ))),
    };
    Ok(match (get, path) {
        (true, "/") => reply(200, "text/html; charset=utf-8", INDEX_HTML.into()).with_header(
            "Set-Cookie",
            format!(
                "hdrtm_token={}; Path=/; HttpOnly; SameSite=Strict",
                state.token
            ),
        ),
        (true, "/app.js") => reply(200, "text/javascript; charset=utf-8", APP_JS.into()),
        (true, "/app.css") => reply(200, "text/css; charset=utf-8", APP_CSS.into()),
        (true, "/api/info") => json(&info(state)),
        (true, "/api/preview") => {
            let t = std::time::Instant::now();
            let img = render::preview(state, &settings()?, mode()?, space()?)?;
            png(&img).with_header(
                "X-Render-Ms",
                format!("{:.1}", t.elapsed().as_secs_f64() * 1e3),
            )
        }
        (true, "/api/tile") => {
            let (z, x, y) = (q.usize("z")?, q.usize("x")?, q.usize("y")?);
            png(&render::tile(
                state,
                &settings()?,
                mode()?,
                space()?,
                z,
                x,
                y,
            )?)
        }
        (true, "/api/gainmap") => {
            let (bytes, r) = render::gain_map_preview(state, &settings()?, q.f64_opt("headroom")?)?;
            let m = r.metadata;
            reply(200, "image/jpeg", bytes)
                .with_header("X-Headroom", format!("{}", r.headroom))
                .with_header("X-Gain-Min", format!("{}", m.gain_min))
                .with_header("X-Gain-Max", format!("{}", m.gain_max))
        }
        (true, "/api/thumb") => png(&render::thumbnail(state, &settings()?)?),
        (true, "/api/analysis") => json(&render::analysis(state, &settings()?)?),
        (true, "/api/pixel") => {
            let (x, y) = (q.usize("x")?, q.usize("y")?);
            json(&render::pixel(state, &settings()?, x, y)?)
        }
        (true, "/api/command") => {
            let s = settings()?;
            let out = q.get("out").filter(|o| !o.is_empty());
            text(200, &command(state, &s, out))
        }
        (true, "/api/sequence") => json(&sequence(state, &settings()?)?),
        (false, "/api/export") if *method == Method::POST => export(state, body.unwrap_or(&[]))?,
        _ => text(404, "not found"),
    })
}

fn info(state: &State) -> serde_json::Value {
    let p = &state.initial_params;
    let d = hdrtm_core::Params::default();
    let values = |p: &hdrtm_core::Params| -> serde_json::Map<String, serde_json::Value> {
        hdrtm_core::PARAM_FIELDS
            .iter()
            .map(|f| (f.name.to_string(), query::param_value(p, f.name).into()))
            .collect()
    };
    serde_json::json!({
        "inputs": state.inputs.iter().enumerate().map(|(i, inp)| serde_json::json!({
            "id": i,
            "name": inp.name,
            "width": inp.full.width,
            "height": inp.full.height,
            "levels": render::levels(inp.full.width, inp.full.height),
            "preview_width": inp.preview.width,
            "preview_height": inp.preview.height,
            "preview_factor": inp.preview_factor,
        })).collect::<Vec<_>>(),
        "operators": Operator::ALL.iter().map(|&o| serde_json::json!({
            "name": o.name(),
            "available": state.available.contains(&o),
            "citation": o.citation(),
        })).collect::<Vec<_>>(),
        "initial": { "op": state.initial_operator.name(), "params": values(p) },
        "defaults": values(&d),
        "flags": hdrtm_core::PARAM_FIELDS.iter().map(|f| serde_json::json!([f.name, f.flag])).collect::<Vec<_>>(),
        "sequence": state.sequence,
        "temporal": {
            "fps": state.temporal.fps,
            "tau": state.temporal.time_constant,
            "filter": match state.temporal.kind {
                hdrtm_core::temporal::FilterKind::ZeroLag => "zero-lag",
                hdrtm_core::temporal::FilterKind::Causal => "causal",
            },
        },
        "tile": render::TILE,
        "false_colour": render::FALSE_COLOUR.iter().map(|(x, c)| serde_json::json!([x, c])).collect::<Vec<_>>(),
        "export_dir": state.export_dir.display().to_string(),
    })
}

/// The default output name for an input: its stem with `.png`.
fn default_output(input: &Path, sequence: bool) -> String {
    let stem = input
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    if sequence {
        "out/{stem}.png".into()
    } else {
        format!("{stem}.png")
    }
}

fn command(state: &State, s: &Settings, out: Option<&str>) -> String {
    let mut c = if state.sequence {
        let inputs: Vec<&Path> = state.inputs.iter().map(|i| i.path.as_path()).collect();
        let out = out.map_or_else(|| default_output(inputs[0], true), str::to_string);
        query::command_line(&inputs, &out, s, Some(&s.temporal))
    } else {
        let input = state.inputs[s.img].path.as_path();
        let out = out.map_or_else(|| default_output(input, false), str::to_string);
        query::command_line(&[input], &out, s, None)
    };
    // The view's working space, where it is not the command's default.
    if !state.wide_working {
        c.push_str(" --working-space rec709");
    }
    c
}

fn sequence(state: &State, s: &Settings) -> Result<serde_json::Value, BadRequest> {
    if !state.sequence {
        return Err(BadRequest(
            "not a sequence (start hdrtm view with --sequence and several frames)".into(),
        ));
    }
    let e = render::sequence_estimates(state, s)?;
    let series = |v: &[hdrtm_core::Estimate]| {
        serde_json::json!({
            "adaptation": v.iter().map(|e| e.adaptation).collect::<Vec<_>>(),
            "white_physical": v.iter().map(|e| e.white_physical.is_finite().then_some(e.white_physical)).collect::<Vec<_>>(),
            "reinhard_white": v.iter().map(|e| e.reinhard_white.is_finite().then_some(e.reinhard_white)).collect::<Vec<_>>(),
        })
    };
    Ok(serde_json::json!({ "raw": series(&e.raw), "filtered": series(&e.filtered) }))
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ExportRequest {
    /// The settings, as the query string of the other endpoints.
    query: String,
    /// The file name, relative to the export directory.
    path: String,
    #[serde(default)]
    overwrite: bool,
    /// The output space (`srgb`, `display-p3`, `rec2020`, `rec2100-pq`, `rec2100-hlg`).
    #[serde(default)]
    space: Option<String>,
    /// A gain-map JPEG (Ultra HDR).
    #[serde(default)]
    gain_map: bool,
}

/// The target of an export: inside the export directory, PNG or JPEG, never an input.
pub fn export_target(state: &State, name: &str, overwrite: bool) -> Result<PathBuf, BadRequest> {
    let rel = Path::new(name);
    if name.is_empty() || name.contains('\0') {
        return Err(BadRequest("invalid parameter path: empty".into()));
    }
    if !rel.components().all(|c| matches!(c, Component::Normal(_))) {
        return Err(BadRequest(format!(
            "invalid parameter path: '{name}' must be a relative path inside the export \
             directory, without '..'"
        )));
    }
    let ext = rel
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if !matches!(ext.as_str(), "png" | "jpg" | "jpeg") {
        return Err(BadRequest(format!(
            "invalid parameter path: '{name}' must end in .png, .jpg or .jpeg"
        )));
    }
    let target = state.export_dir.join(rel);
    let parent = target.parent().unwrap_or(&state.export_dir);
    let parent = parent.canonicalize().map_err(|_| {
        BadRequest(format!(
            "invalid parameter path: the directory of '{name}' does not exist"
        ))
    })?;
    if !parent.starts_with(&state.export_dir) {
        return Err(BadRequest(format!(
            "invalid parameter path: '{name}' leaves the export directory"
        )));
    }
    let target = parent.join(target.file_name().unwrap_or_default());
    let resolved = target.canonicalize().unwrap_or_else(|_| target.clone());
    if state.inputs.iter().any(|i| i.canonical == resolved) {
        return Err(BadRequest(format!(
            "refusing to overwrite the input '{name}'"
        )));
    }
    if target.symlink_metadata().is_ok() && !overwrite {
        return Err(BadRequest(format!(
            "'{name}' exists (export again with overwrite to replace it)"
        )));
    }
    Ok(target)
}

fn export(state: &State, body: &[u8]) -> Result<Reply, BadRequest> {
    let r: ExportRequest = serde_json::from_slice(body)
        .map_err(|e| BadRequest(format!("invalid export request: {e}")))?;
    let s = Settings::from_query(&Query::parse(&r.query)?, state.inputs.len(), state.temporal)?;
    let target = export_target(state, &r.path, r.overwrite)?;
    let space = match r.space.as_deref() {
        None => hdrtm_io::OutputSpace::Srgb,
        Some(name) => hdrtm_io::OutputSpace::from_name(name).ok_or_else(|| {
            BadRequest(format!(
                "invalid parameter space: '{name}' (srgb, display-p3, rec2020, rec2100-pq or rec2100-hlg)"
            ))
        })?,
    };
    let kind = render::ExportKind {
        space,
        gain_map: r.gain_map,
    };
    let t = std::time::Instant::now();
    match render::export(state, &s, &target, kind) {
        Ok(()) => {}
        Err(render::ExportError::Bad(b)) => return Err(b),
        Err(render::ExportError::Write(e)) => {
            let full = e
                .io_error()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::StorageFull);
            return Ok(text(if full { 507 } else { 500 }, &e.to_string()));
        }
    }
    Ok(json(&serde_json::json!({
        "path": target.display().to_string(),
        "seconds": t.elapsed().as_secs_f64(),
        "command": command_for(state, &s, Some(&r.path), kind),
    })))
}

/// [`command`] with the export's space and gain map.
fn command_for(state: &State, s: &Settings, out: Option<&str>, kind: render::ExportKind) -> String {
    let mut c = command(state, s, out);
    if kind.space != hdrtm_io::OutputSpace::Srgb {
        c.push_str(" --output-space ");
        c.push_str(kind.space.name());
    }
    if kind.gain_map {
        c.push_str(" --gain-map");
    }
    c
}
