//! The sheet: every operator's panel with its label, the false-colour luminance map with
//! its legend, and the histogram with the estimate marked.

use super::draw::{self, Canvas, Rect, Rgb};
use super::{prepare, run_operator, CompareArgs, Panel, Prepared};
use anyhow::{bail, Context};
use hdrtm_core::operators::Operator;
use hdrtm_core::tmqi::Tmqi;
use hdrtm_core::{Estimate, Params};
use std::path::Path;

const MARGIN: usize = 24;
const GAP: usize = 16;
const BG: Rgb = [246, 246, 244];
const INK: Rgb = [24, 24, 28];
const GREY: Rgb = [96, 98, 104];
const LIGHT: Rgb = [222, 222, 220];
const PANEL_BG: Rgb = [255, 255, 255];
const NAME_SIZE: f32 = 19.0;
const SCORE_SIZE: f32 = 15.0;
const PARAM_SIZE: f32 = 13.0;
const TITLE_SIZE: f32 = 22.0;
const MARK_LT: Rgb = [40, 110, 220];
const MARK_LWA: Rgb = [20, 150, 70];
const MARK_WHITE: Rgb = [210, 50, 40];

fn format_seconds(s: f64) -> String {
    if s < 1.0 {
        format!("{:.1} ms", s * 1e3)
    } else {
        format!("{s:.2} s")
    }
}

fn score_items(t: &Result<Tmqi, String>) -> Vec<String> {
    match t {
        Ok(t) => vec![
            format!("TMQI {:.4}", t.q),
            format!("S {:.4}", t.s),
            format!("N {:.4}", t.n),
        ],
        Err(e) => vec![format!("TMQI: {e}")],
    }
}

/// The lines of a panel's label below its name, each with whether it is a score line
/// (drawn larger): the score, then time and parameters, wrapped to `width` px.
fn label_lines(p: &Panel, width: f32) -> Vec<(String, bool)> {
    if let Some(e) = &p.error {
        let words: Vec<String> = e.split(' ').map(str::to_string).collect();
        let mut l = vec![("not available".to_string(), true)];
        l.extend(
            draw::wrap(&words, " ", PARAM_SIZE, width)
                .into_iter()
                .take(3)
                .map(|s| (s, false)),
        );
        return l;
    }
    let mut items = vec![format_seconds(p.seconds)];
    items.extend(
        p.params
            .iter()
            .map(|(k, v)| format!("{k} {}", draw::short(*v))),
    );
    // A score is three short items; a reason it is missing is words to wrap; a note (the
    // gain-map panels) stands in its place.
    let score_lines = match (&p.note, &p.tmqi) {
        (None, Ok(_)) => draw::wrap(&score_items(&p.tmqi), "   ", SCORE_SIZE, width),
        (note, _) => {
            let text = note
                .clone()
                .unwrap_or_else(|| score_items(&p.tmqi).remove(0));
            let words: Vec<String> = text.split(' ').map(str::to_string).collect();
            draw::wrap(&words, " ", SCORE_SIZE, width)
                .into_iter()
                .take(3)
                .collect()
        }
    };
    let mut l: Vec<(String, bool)> = score_lines.into_iter().map(|s| (s, true)).collect();
    l.extend(
        draw::wrap(&items, "  ·  ", PARAM_SIZE, width)
            .into_iter()
            .take(6)
            .map(|s| (s, false)),
    );
    l
}

/// Where everything goes.
#[derive(serde::Serialize)]
struct Layout {
    width: usize,
    height: usize,
    /// Each panel's image (where its pixels are drawn) and label.
    panels: Vec<(Rect, Rect)>,
    /// Each panel's cell: the image centred in it, the label below it.
    #[serde(skip)]
    cells: Vec<Rect>,
    /// Pixels are drawn `zoom × zoom` (images smaller than a cell are enlarged).
    zoom: usize,
    map: Rect,
    legend: Rect,
    histogram: Rect,
}

/// The smallest panel cell: room for the label's text and the legend's ticks, whatever the
/// image's size (1 × 1 and 100000 × 1 included).
const MIN_CELL: (usize, usize) = (240, 160);

/// A sheet with more pixels than this is refused (a lower --max-size fits it).
const MAX_SHEET_PIXELS: usize = 1 << 27;

/// Enlarges an RGB image `zoom` times by pixel replication.
fn zoom_rgb(rgb: &[u8], w: usize, h: usize, zoom: usize) -> Vec<u8> {
    if zoom == 1 {
        return rgb.to_vec();
    }
    let mut out = Vec::with_capacity(rgb.len() * zoom * zoom);
    for y in 0..h {
        let start = out.len();
        for px in rgb[y * w * 3..(y + 1) * w * 3].chunks_exact(3) {
            for _ in 0..zoom {
                out.extend_from_slice(px);
            }
        }
        for _ in 1..zoom {
            out.extend_from_within(start..start + w * zoom * 3);
        }
    }
    out
}

/// `image` (`w × h`) centred in `cell`.
fn centred(cell: Rect, w: usize, h: usize) -> Rect {
    Rect {
        x: cell.x + (cell.width - w) / 2,
        y: cell.y + (cell.height - h) / 2,
        width: w,
        height: h,
    }
}

fn layout(p: &Prepared, panels: &[Panel], columns: usize) -> Layout {
    let zoom = (MIN_CELL.0 / p.width).min(MIN_CELL.1 / p.height).max(1);
    let (iw, ih) = (p.width * zoom, p.height * zoom);
    let (pw, ph) = (iw.max(MIN_CELL.0), ih.max(MIN_CELL.1));
    let cols = columns.min(panels.len()).max(1);
    let rows = panels.len().div_ceil(cols);
    let line_h = |n: usize| 8 + 26 + n * 19 + 6;
    let label_h = panels
        .iter()
        .map(|q| line_h(label_lines(q, pw as f32 - 20.0).len()))
        .max()
        .unwrap_or(line_h(2));
    let grid_w = cols * pw + (cols - 1) * GAP;
    let top = MARGIN + 40;
    let mut rects = Vec::new();
    let mut cells = Vec::new();
    for (i, _) in panels.iter().enumerate() {
        let (c, r) = (i % cols, i / cols);
        let x = MARGIN + c * (pw + GAP);
        let y = top + r * (ph + label_h + GAP);
        let cell = Rect {
            x,
            y,
            width: pw,
            height: ph,
        };
        cells.push(cell);
        rects.push((
            centred(cell, iw, ih),
            Rect {
                x,
                y: y + ph,
                width: pw,
                height: label_h,
            },
        ));
    }
    let bottom = top + rows * (ph + label_h + GAP) + 30;
    let map_cell = Rect {
        x: MARGIN,
        y: bottom,
        width: pw,
        height: ph,
    };
    let legend = Rect {
        x: map_cell.x + pw + 12,
        y: bottom,
        width: 96,
        height: ph,
    };
    let hist_x = legend.x + legend.width + GAP + 20;
    let hist_w = (MARGIN + grid_w).saturating_sub(hist_x).max(600);
    let hist_h = ph.max(240);
    let histogram = Rect {
        x: hist_x,
        y: bottom,
        width: hist_w,
        height: hist_h,
    };
    let width = (MARGIN + grid_w).max(hist_x + hist_w) + MARGIN;
    let height = bottom + ph.max(hist_h) + MARGIN + 44;
    Layout {
        width,
        height,
        panels: rects,
        cells,
        zoom,
        map: centred(map_cell, iw, ih),
        legend,
        histogram,
    }
}

/// World luminance `k·(w·RGB)` in cd/m² with the operator's luminance weights.
fn world_luminance(p: &Prepared, params: &Params) -> Vec<f64> {
    let [wr, wg, wb] = params.luminance_weights;
    let k = p.estimate.luminance_scale;
    p.rec709()
        .chunks_exact(3)
        .map(|c| k * (wr * f64::from(c[0]) + wg * f64::from(c[1]) + wb * f64::from(c[2])))
        .collect()
}

/// The decades `[lo, hi]` (log10 cd/m²) shown by the map and the histogram: from the 0.1th
/// percentile of the positive luminances to the maximum, widened to hold the marked values.
fn decade_range(lum: &[f64], marks: &[f64]) -> (i32, i32) {
    let mut pos: Vec<f64> = lum.iter().copied().filter(|v| *v > 0.0).collect();
    if pos.is_empty() {
        return (-1, 1);
    }
    pos.sort_by(f64::total_cmp);
    let lo = pos[(pos.len() - 1) / 1000];
    let hi = pos[pos.len() - 1];
    let mut d0 = lo.log10().floor() as i32;
    let mut d1 = hi.log10().ceil() as i32;
    for &m in marks.iter().filter(|m| m.is_finite() && **m > 0.0) {
        d0 = d0.min(m.log10().floor() as i32);
        d1 = d1.max(m.log10().ceil() as i32);
    }
    if d1 <= d0 {
        d1 = d0 + 1;
    }
    (d0, d1)
}

fn decade_step(d0: i32, d1: i32) -> usize {
    (((d1 - d0) as usize).div_ceil(8)).max(1)
}

fn draw_sheet(
    input: &Path,
    p: &Prepared,
    panels: &[Panel],
    params: &Params,
    columns: usize,
) -> anyhow::Result<(Canvas, Layout)> {
    let lay = layout(p, panels, columns);
    if lay.width.saturating_mul(lay.height) > MAX_SHEET_PIXELS {
        bail!(
            "{}: the sheet would be {}×{} px for panels of {}×{}; a smaller --max-size fits it",
            input.display(),
            lay.width,
            lay.height,
            p.width,
            p.height
        );
    }
    let mut c = Canvas::new(lay.width, lay.height, BG);
    let name = input
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let x0 = MARGIN as f32;
    let tw = c.text(x0, (MARGIN + 20) as f32, TITLE_SIZE, INK, &name);
    let sub = if (p.width, p.height) == p.original {
        format!("{}×{} px", p.width, p.height)
    } else {
        format!(
            "{}×{} px, shown and tone mapped at {}×{} (downscaled for speed)",
            p.original.0, p.original.1, p.width, p.height
        )
    };
    c.text(
        x0 + tw + 14.0,
        (MARGIN + 20) as f32,
        PARAM_SIZE + 1.0,
        GREY,
        &sub,
    );

    for ((q, (img, lab)), cell) in panels.iter().zip(&lay.panels).zip(&lay.cells) {
        let (img, cell) = (*img, *cell);
        match &q.srgb {
            Some(rgb) => c.blit(
                img.x,
                img.y,
                img.width,
                img.height,
                &zoom_rgb(rgb, p.width, p.height, lay.zoom),
            ),
            None => {
                let img = cell;
                c.fill(img, [236, 236, 234]);
                for d in (0..img.width + img.height).step_by(14) {
                    for t in 0..img.height {
                        let x = d as i64 - t as i64;
                        if x >= 0 && (x as usize) < img.width {
                            c.blend((img.x + x as usize) as i64, (img.y + t) as i64, LIGHT, 1.0);
                        }
                    }
                }
                let cx = (img.x + img.width / 2) as f32;
                let cy = (img.y + img.height / 2) as f32;
                c.fill(
                    Rect {
                        x: img.x + img.width / 2 - 80,
                        y: img.y + img.height / 2 - 22,
                        width: 160,
                        height: 34,
                    },
                    [236, 236, 234],
                );
                c.text_centred(cx, cy, 17.0, GREY, "not available");
            }
        }
        c.fill(*lab, PANEL_BG);
        // Around the panel, never over the image.
        c.outline(
            Rect {
                x: cell.x - 1,
                y: cell.y - 1,
                width: cell.width + 2,
                height: cell.height + lab.height + 2,
            },
            LIGHT,
        );
        let lx = (lab.x + 10) as f32;
        let mut y = (lab.y + 8 + 19) as f32;
        c.text(lx, y, NAME_SIZE, INK, q.kind.name());
        y += 6.0;
        for (line, score) in label_lines(q, (lab.width - 20) as f32) {
            y += 19.0;
            let (size, col) = if score {
                (SCORE_SIZE, if q.error.is_some() { GREY } else { INK })
            } else {
                (PARAM_SIZE, GREY)
            };
            c.text(lx, y, size, col, &line);
        }
    }

    // False-colour map, legend, histogram.
    let lum = world_luminance(p, params);
    let e = &p.estimate;
    let marks = [e.dark_threshold, e.adaptation, e.white_initial];
    let (d0, d1) = decade_range(&lum, &marks);
    let span = f64::from(d1 - d0);
    let t_of = |l: f64| {
        if l > 0.0 {
            ((l.log10() - f64::from(d0)) / span).clamp(0.0, 1.0)
        } else {
            0.0
        }
    };
    let m = lay.map;
    // Above the map's cell (the legend's top), however small the map is.
    c.text(
        MARGIN as f32,
        (lay.legend.y - 10) as f32,
        SCORE_SIZE,
        INK,
        "Luminance (false colour)",
    );
    let mut map_rgb = Vec::with_capacity(lum.len() * 3);
    for &l in &lum {
        map_rgb.extend_from_slice(&draw::turbo(t_of(l)));
    }
    c.blit(
        m.x,
        m.y,
        m.width,
        m.height,
        &zoom_rgb(&map_rgb, p.width, p.height, lay.zoom),
    );

    let lg = lay.legend;
    let bar = Rect {
        x: lg.x,
        y: lg.y,
        width: 20,
        height: lg.height,
    };
    for row in 0..bar.height {
        let t = 1.0 - row as f64 / (bar.height - 1).max(1) as f64;
        c.hline(bar.x, bar.x + bar.width - 1, bar.y + row, draw::turbo(t));
    }
    c.outline(bar, GREY);
    let step = decade_step(d0, d1);
    for d in (d0..=d1).step_by(step) {
        let t = f64::from(d - d0) / span;
        let y = bar.y + ((1.0 - t) * (bar.height - 1) as f64).round() as usize;
        c.hline(bar.x + bar.width, bar.x + bar.width + 5, y, INK);
        c.text(
            (bar.x + bar.width + 9) as f32,
            (y as f32 + 5.0).clamp((bar.y + 11) as f32, (bar.y + bar.height) as f32),
            PARAM_SIZE,
            INK,
            &draw::decade_label(d),
        );
    }
    c.text(
        (bar.x) as f32,
        (bar.y + bar.height + 18) as f32,
        PARAM_SIZE,
        GREY,
        "cd/m², log",
    );

    draw_histogram(&mut c, lay.histogram, &lum, (d0, d1), e);
    Ok((c, lay))
}

fn draw_histogram(c: &mut Canvas, r: Rect, lum: &[f64], (d0, d1): (i32, i32), e: &Estimate) {
    c.text(
        r.x as f32,
        (r.y - 10) as f32,
        SCORE_SIZE,
        INK,
        "Histogram of log₁₀ luminance (cd/m²) with the estimate",
    );
    c.fill(r, PANEL_BG);
    c.outline(r, LIGHT);
    let marks = [
        ("Lt (dark threshold)", e.dark_threshold, MARK_LT),
        ("Lwa (adaptation)", e.adaptation, MARK_LWA),
        ("Lwhite0 (initial white)", e.white_initial, MARK_WHITE),
    ];
    // The key above the plot, wrapped: (x, line) of each entry.
    let keys: Vec<String> = marks
        .iter()
        .map(|(label, v, _)| format!("{label} = {} cd/m²", draw::short(*v)))
        .collect();
    let mut at = Vec::new();
    let (mut kx, mut line) = (12.0f32, 0usize);
    for k in &keys {
        let w = 20.0 + draw::text_width(PARAM_SIZE, k);
        if kx > 12.0 && kx + w > (r.width - 12) as f32 {
            (kx, line) = (12.0, line + 1);
        }
        at.push((kx, line));
        kx += w + 18.0;
    }
    let key_h = 19 * (line + 1);
    let plot = Rect {
        x: r.x + 12,
        y: r.y + 45 + key_h,
        width: r.width - 40,
        height: r.height - 55 - key_h,
    };
    let span = f64::from(d1 - d0);
    let bins = (plot.width / 3).clamp(16, 200);
    let mut counts = vec![0usize; bins];
    let mut zeros = 0usize;
    for &l in lum {
        if l > 0.0 {
            let t = (l.log10() - f64::from(d0)) / span;
            let b = ((t * bins as f64) as isize).clamp(0, bins as isize - 1) as usize;
            counts[b] += 1;
        } else {
            zeros += 1;
        }
    }
    let max = counts.iter().copied().max().unwrap_or(1).max(1) as f64;
    let x_of = |t: f64| plot.x + (t.clamp(0.0, 1.0) * (plot.width - 1) as f64).round() as usize;
    for (b, &n) in counts.iter().enumerate() {
        let (xa, xb) = (
            x_of(b as f64 / bins as f64),
            x_of((b + 1) as f64 / bins as f64),
        );
        let hgt = ((n as f64 / max) * plot.height as f64).round() as usize;
        if hgt > 0 {
            let t = (b as f64 + 0.5) / bins as f64;
            let col = draw::turbo(t);
            let col = [col[0] / 2 + 100, col[1] / 2 + 100, col[2] / 2 + 100];
            c.fill(
                Rect {
                    x: xa,
                    y: plot.y + plot.height - hgt,
                    width: (xb - xa).max(1),
                    height: hgt,
                },
                col,
            );
        }
    }
    // Axis.
    let axis_y = plot.y + plot.height;
    c.hline(plot.x, plot.x + plot.width - 1, axis_y, INK);
    let step = decade_step(d0, d1);
    for d in (d0..=d1).step_by(step) {
        let x = x_of(f64::from(d - d0) / span);
        c.vline(x, axis_y, axis_y + 5, INK);
        c.text_centred(
            x as f32,
            (axis_y + 20) as f32,
            PARAM_SIZE,
            INK,
            &draw::decade_label(d),
        );
    }
    c.text_right(
        (r.x + r.width) as f32,
        (axis_y + 38) as f32,
        PARAM_SIZE,
        GREY,
        &if zeros > 0 {
            format!("cd/m²   ({zeros} pixels at 0 not shown)")
        } else {
            "cd/m²".to_string()
        },
    );
    // Marks, with the key above the plot.
    for (((_, v, col), text), (kx, line)) in marks.iter().zip(&keys).zip(&at) {
        if v.is_finite() && *v > 0.0 {
            let x = x_of((v.log10() - f64::from(d0)) / span);
            for y in plot.y - 8..axis_y {
                if (y / 4) % 3 != 2 {
                    c.blend(x as i64, y as i64, *col, 1.0);
                    c.blend(x as i64 + 1, y as i64, *col, 0.6);
                }
            }
        }
        let ky = (r.y + 24 + 19 * line) as f32;
        c.fill(
            Rect {
                x: r.x + *kx as usize,
                y: ky as usize - 10,
                width: 14,
                height: 4,
            },
            *col,
        );
        c.text(r.x as f32 + kx + 20.0, ky, PARAM_SIZE, INK, text);
    }
    let ky = (r.y + 24 + 19 * line) as f32;
    c.text(
        (r.x + 12) as f32,
        ky + 20.0,
        PARAM_SIZE - 1.0,
        GREY,
        &format!(
            "estimated on {} samples; {} below Lt excluded from Lwa",
            e.samples, e.samples_excluded
        ),
    );
}

/// Writes `c` as a PNG (atomically).
pub(crate) fn write_png(path: &Path, c: &Canvas) -> anyhow::Result<()> {
    write_png_in(path, c, hdrtm_io::OutputSpace::Srgb)
}

/// Writes `c`, whose pixels are already encoded in `space`, as a PNG tagged with it.
fn write_png_in(path: &Path, c: &Canvas, space: hdrtm_io::OutputSpace) -> anyhow::Result<()> {
    let opts = hdrtm_io::OutputOptions {
        png_compression: hdrtm_io::PngCompression::High,
        space,
        ..Default::default()
    };
    let mut w: Box<dyn hdrtm_io::RowWriter> = if space == hdrtm_io::OutputSpace::Srgb {
        hdrtm_io::create_writer(path, c.width, c.height, 3, &opts)?
    } else {
        // The PNG writer itself only tags: the rows are encoded here.
        Box::new(hdrtm_io::ldr::PngWriter::create(
            path, c.width, c.height, 3, &opts,
        )?)
    };
    for row in c.pixels.chunks_exact(c.width * 3) {
        w.write_row(hdrtm_io::Row::U8(row))?;
    }
    w.finish()?;
    Ok(())
}

/// Re-encodes the sheet drawn in sRGB into `space`: every pixel's colour converted (the same
/// colours, other codes), then each panel's image drawn again from its own encoding in
/// `space`, which keeps the colours sRGB cannot hold.
fn into_space(
    c: &mut Canvas,
    lay: &Layout,
    p: &Prepared,
    panels: &[Panel],
    space: hdrtm_io::OutputSpace,
) {
    let conv = hdrtm_io::space::SpaceConverter::new(
        space,
        hdrtm_io::color::WorkingSpace::Rec709,
        hdrtm_io::color::GamutMapping::TowardGrey,
    );
    let decode: Vec<f32> = (0..=255u8)
        .map(|v| hdrtm_core::srgb::decode(f64::from(v) / 255.0) as f32)
        .collect();
    let mut cache = std::collections::HashMap::<[u8; 3], [u8; 3]>::new();
    for px in c.pixels.chunks_exact_mut(3) {
        let key = [px[0], px[1], px[2]];
        let v = *cache.entry(key).or_insert_with(|| {
            let lin = key.map(|k| decode[usize::from(k)]);
            conv.pixel(&lin).map(|e| (e * 255.0).round() as u8)
        });
        px.copy_from_slice(&v);
    }
    for (q, (img, _)) in panels.iter().zip(&lay.panels) {
        if let Some(d) = &q.display {
            c.blit(
                img.x,
                img.y,
                img.width,
                img.height,
                &zoom_rgb(d, p.width, p.height, lay.zoom),
            );
        }
    }
}

pub(super) fn sheet(
    input: &Path,
    out: &Path,
    args: &CompareArgs,
    ops: &[Operator],
    params: &Params,
) -> anyhow::Result<()> {
    let p = prepare(input, args.max_size, params, true)?;
    let space = args.output_space.space();
    let mut panels: Vec<Panel> = ops
        .iter()
        .map(|&op| run_operator(op, &p, params, space))
        .collect();
    let gain_map = if args.gain_map {
        let (extra, report) = super::gain_map_panels(&p, params, args.hdr_headroom, space)
            .with_context(|| format!("{}: the gain map", input.display()))?;
        panels.extend(extra);
        Some(report)
    } else {
        None
    };
    let columns = args.columns.map(usize::from).unwrap_or(4);
    let (mut canvas, lay) = draw_sheet(input, &p, &panels, params, columns)?;
    if space != hdrtm_io::OutputSpace::Srgb {
        into_space(&mut canvas, &lay, &p, &panels, space);
    }
    write_png_in(out, &canvas, space).with_context(|| format!("cannot write {}", out.display()))?;
    if args.json {
        let panels_json: Vec<serde_json::Value> = panels
            .iter()
            .zip(&lay.panels)
            .map(|(q, (img, lab))| {
                serde_json::json!({
                    "kind": q.kind.key(),
                    "operator": match q.kind {
                        super::PanelKind::Operator(op) => Some(op.name()),
                        _ => None,
                    },
                    "name": q.kind.name(),
                    "note": q.note,
                    "available": q.error.is_none(),
                    "error": q.error,
                    "image": img,
                    "label": lab,
                    "seconds": q.seconds,
                    "params": q.params.iter().map(|(k, v)| (k.to_string(), serde_json::json!(v))).collect::<serde_json::Map<_, _>>(),
                    "tmqi": q.tmqi.as_ref().ok(),
                })
            })
            .collect();
        let v = serde_json::json!({
            "input": input,
            "output": out,
            "original_size": [p.original.0, p.original.1],
            "size": [p.width, p.height],
            "sheet": {"width": lay.width, "height": lay.height},
            "panels": panels_json,
            "luminance_map": lay.map,
            "legend": lay.legend,
            "histogram": lay.histogram,
            "estimate": p.estimate,
            "space": space.name(),
            "working_space": p.working.name(),
            "gain_map": gain_map.as_ref().map(crate::report::gain_map_json),
        });
        hdrtm_cli::stdio::out(&format!("{v}\n")).map_err(anyhow::Error::msg)?;
    }
    Ok(())
}
