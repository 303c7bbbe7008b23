//! Reinhard, Stark, Shirley, Ferwerda, "Photographic Tone Reproduction for Digital Images",
//! ACM TOG 21(3), 2002 (SIGGRAPH), global operator (eq. 1–4) and local dodging and burning
//! (eq. 5–9), with the automatic key and white of Reinhard, "Parameter Estimation for
//! Photographic Tone Reproduction", Journal of Graphics Tools 7(1), 2002:
//!
//! - key `a = 0.18 · 4^((2·log2 L̄w − log2 Lmin − log2 Lmax) / (log2 Lmax − log2 Lmin))`,
//! - white `Lwhite = 1.5 · 2^(log2 Lmax − log2 Lmin − 5)` (in units of the scaled
//!   luminance `L` of eq. 2),
//!
//! where `Lmin` and `Lmax` are robust: the 1st and 99th percentiles of the positive world
//! luminances (as Banterle's HDR Toolbox `ReinhardAlpha` does; the JGT paper takes the
//! extremes "after excluding a small fraction of the lightest and darkest pixels").
//! `L̄w` is the log-average of eq. 1 with `δ = 2.3e-5` cd/m².
// `!(x > y)` is meant where it appears: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::common::{fir_kernel, fir_row, Colour, LumStats, RowMapper};
use super::stream::{par_pixels, run_passes, Emit, Gather, Pass};
use crate::ImageView;
use rayon::prelude::*;

/// Settings of both Reinhard operators.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reinhard2002Params {
    /// The key `a`; `None` estimates it (JGT 2002). The SIGGRAPH paper's default is 0.18.
    pub key: Option<f64>,
    /// `Lwhite` in scaled units (eq. 4); `None`: estimated (JGT) when the key is too, else
    /// the largest scaled luminance (the SIGGRAPH paper's suggestion). Global only.
    pub white: Option<f64>,
    /// Percentiles of `Lmin` and `Lmax` for the estimation. Default 1 and 99.
    pub percentiles: (f64, f64),
    /// `δ` of eq. 1, cd/m². Default 2.3e-5.
    pub delta: f64,
    /// Local: number of scales. Default 8.
    pub scales: usize,
    /// Local: ratio of successive scales (and of the surround to the centre). Default 1.6.
    pub scale_ratio: f64,
    /// Local: sharpening `φ` of eq. 7. Default 8.
    pub phi: f64,
    /// Local: threshold `ε` of eq. 8. Default 0.05.
    pub epsilon: f64,
}

impl Default for Reinhard2002Params {
    fn default() -> Self {
        Reinhard2002Params {
            key: None,
            white: None,
            percentiles: (1.0, 99.0),
            delta: 2.3e-5,
            scales: 8,
            scale_ratio: 1.6,
            phi: 8.0,
            epsilon: 0.05,
        }
    }
}

/// JGT 2002 key estimate from `L̄w`, `Lmin`, `Lmax` (cd/m²); 0.18 when the range is empty.
pub fn estimate_key(log_avg: f64, lmin: f64, lmax: f64) -> f64 {
    let (l2a, l2min, l2max) = (log_avg.log2(), lmin.log2(), lmax.log2());
    let range = l2max - l2min;
    if !(range > 1e-9) || !range.is_finite() || !l2a.is_finite() {
        return 0.18;
    }
    0.18 * 4f64.powf((2.0 * l2a - l2min - l2max) / range)
}

/// JGT 2002 white estimate `1.5 · 2^(log2 Lmax − log2 Lmin − 5)` (scaled units).
pub fn estimate_white(lmin: f64, lmax: f64) -> f64 {
    let range = lmax.log2() - lmin.log2();
    if !range.is_finite() || range < 0.0 {
        return 1.5 * 2f64.powi(-5);
    }
    1.5 * 2f64.powf(range - 5.0)
}

/// The key and log-average for `stats` under `p`, and the JGT white (scaled units).
fn key_and_white(stats: &LumStats, p: &Reinhard2002Params) -> (f64, f64, f64, f64, f64) {
    let log_avg = stats.log_mean();
    let lmin = stats.percentile(p.percentiles.0);
    let lmax = stats.percentile(p.percentiles.1);
    let key = p.key.unwrap_or_else(|| estimate_key(log_avg, lmin, lmax));
    (key, log_avg, lmin, lmax, estimate_white(lmin, lmax))
}

/// The global operator (eq. 2–4), ready to map rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reinhard2002 {
    /// The key `a`.
    pub key: f64,
    /// The log-average `L̄w` of eq. 1, cd/m².
    pub log_average: f64,
    /// `Lwhite` of eq. 4, scaled units (`+∞` for `L / (1 + L)`).
    pub white: f64,
    /// Robust `Lmin`, `Lmax` (cd/m²).
    pub range: (f64, f64),
    colour: Colour,
}

impl Reinhard2002 {
    /// From statistics gathered with `colour` and `δ = p.delta`.
    pub fn from_stats(stats: &LumStats, colour: Colour, p: &Reinhard2002Params) -> Self {
        let (key, log_average, lmin, lmax, jgt_white) = key_and_white(stats, p);
        let white = match (p.white, p.key) {
            (Some(w), _) => w,
            (None, None) => jgt_white,
            // eq. 4 with Lwhite = the largest scaled luminance.
            (None, Some(_)) => key * stats.max / log_average,
        };
        let white = if white > 0.0 && white.is_finite() {
            white
        } else {
            f64::INFINITY
        };
        Reinhard2002 {
            key,
            log_average,
            white,
            range: (lmin, lmax),
            colour,
        }
    }

    /// Statistics pass, then the operator.
    pub fn new(image: &ImageView<'_>, colour: Colour, p: &Reinhard2002Params) -> Self {
        Self::from_stats(&LumStats::of_image(image, &colour, p.delta), colour, p)
    }

    /// What it used, for reports.
    pub fn params(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("key", self.key),
            ("log_average", self.log_average),
            ("white", self.white),
            ("lmin", self.range.0),
            ("lmax", self.range.1),
            ("luminance_scale", self.colour.luminance_scale),
        ]
    }
}

impl RowMapper for Reinhard2002 {
    fn colour(&self) -> &Colour {
        &self.colour
    }

    /// eq. 2 `L = a·Lw / L̄w`, eq. 4 `Ld = L·(1 + L/Lwhite²)/(1 + L)`, clipped at 1.
    fn display_luminance(&self, lw: f64) -> f64 {
        let l = self.key * lw / self.log_average;
        crate::curve::reinhard(l, self.white).min(1.0)
    }
}

/// The local operator (dodging and burning, eq. 5–9) on a whole image: the passes of
/// [`local_gather`] over the rows in memory. Returns linear display RGB and the parameters
/// used.
pub fn reinhard2002_local(
    image: &ImageView<'_>,
    colour: Colour,
    p: &Reinhard2002Params,
) -> (Vec<f32>, Vec<(&'static str, f64)>) {
    let g = local_gather(image.width(), image.height(), image.channels(), colour, p);
    run_passes(g, image)
}

/// The local operator (dodging and burning, eq. 5–9) in two streaming passes over a
/// `width × height` image of `channels`-valued pixels.
///
/// Pass 1 gathers [`LumStats`] for the key (as the global operator). Pass 2 keeps a window
/// of rows, as tall as the largest kernel (`2⌈3σ⌉ + 1`, 67 rows for the default eight
/// scales), and emits each output row once the rows under it have arrived: memory is
/// `width × window × (scales + 5)` floats, whatever the height.
///
/// The centre and surround of eq. 5–6 are Gaussians `exp(−r²/(α s)²)`, i.e. of standard
/// deviation `σ = α s/√2` pixels, `α1 = 1/(2√2)` and `α2 = 1.6 α1`, at scales
/// `s = 1, 1.6, 1.6², …` (eight by default); the surround at scale `s` is the centre at
/// `1.6 s`, so `scales + 1` blurs are computed. Each is separable and sampled (radius
/// `⌈3σ⌉`, edges replicated), rows as they arrive, columns over the window.
/// Display luminance is eq. 9, `Ld = L / (1 + V1(x, y, s_m))`, clipped at 1 (eq. 9 has no
/// white).
pub fn local_gather(
    width: usize,
    height: usize,
    channels: usize,
    colour: Colour,
    p: &Reinhard2002Params,
) -> Box<dyn Gather> {
    Box::new(LocalStats {
        stats: LumStats::new(p.delta),
        colour,
        channels,
        width,
        height,
        p: *p,
    })
}

/// Pass 1 of the local operator.
struct LocalStats {
    stats: LumStats,
    colour: Colour,
    channels: usize,
    width: usize,
    height: usize,
    p: Reinhard2002Params,
}

impl Gather for LocalStats {
    fn push_row(&mut self, row: &[f32]) {
        self.stats.push_row(row, self.channels, &self.colour);
    }

    fn finish(self: Box<Self>) -> Pass {
        let p = self.p;
        let (key, log_avg, lmin, lmax, _) = key_and_white(&self.stats, &p);
        let alpha1 = 1.0 / (2.0 * 2f64.sqrt());
        let sigma = |s: f64| alpha1 * s / 2f64.sqrt();
        let scales = p.scales.max(1);
        // Blur i is the centre of scale i and the surround of scale i − 1.
        let mut kernels = vec![fir_kernel(sigma(1.0))];
        let mut s = 1.0f64;
        let mut terms = Vec::with_capacity(scales);
        for _ in 0..scales {
            kernels.push(fir_kernel(sigma(s * p.scale_ratio)));
            // eq. 7 denominator term 2^φ·a/s².
            terms.push((2f64.powf(p.phi) * key / (s * s)) as f32);
            s *= p.scale_ratio;
        }
        let radius = kernels.iter().map(|k| k.len() / 2).max().unwrap_or(0);
        let (w, h) = (self.width, self.height);
        let cap = (2 * radius + 1).min(h.max(1));
        let params = vec![
            ("key", key),
            ("log_average", log_avg),
            ("lmin", lmin),
            ("lmax", lmax),
            ("scales", scales as f64),
            ("phi", p.phi),
            ("epsilon", p.epsilon),
            ("luminance_scale", self.colour.luminance_scale),
        ];
        Pass::Emit(Box::new(LocalMap {
            colour: self.colour,
            channels: self.channels,
            width: w,
            height: h,
            scale: (key / log_avg) as f32,
            epsilon: p.epsilon as f32,
            terms,
            radius,
            cap,
            input: vec![0.0; cap * w * self.channels],
            lum: vec![0.0; cap * w],
            blurred: vec![vec![0.0; cap * w]; kernels.len()],
            columns: vec![vec![0.0; w]; kernels.len()],
            kernels,
            pushed: 0,
            popped: 0,
            params,
        }))
    }
}

/// Pass 2 of the local operator: a ring of `cap` rows (row `y` in slot `y % cap`) of the
/// input, the scaled luminance and its row-blurred planes.
struct LocalMap {
    colour: Colour,
    channels: usize,
    width: usize,
    height: usize,
    /// `a / L̄w` of eq. 2.
    scale: f32,
    epsilon: f32,
    /// `2^φ·a/s²` of each scale.
    terms: Vec<f32>,
    kernels: Vec<Vec<f32>>,
    radius: usize,
    cap: usize,
    input: Vec<f32>,
    lum: Vec<f32>,
    blurred: Vec<Vec<f32>>,
    /// Scratch: the column blurs of the row being emitted.
    columns: Vec<Vec<f32>>,
    pushed: usize,
    popped: usize,
    params: Vec<(&'static str, f64)>,
}

impl Emit for LocalMap {
    fn params(&self) -> Vec<(&'static str, f64)> {
        self.params.clone()
    }

    fn push_row(&mut self, row: &[f32]) {
        let (w, c, cap) = (self.width, self.channels, self.cap);
        assert!(
            self.pushed < self.height
                && self.pushed < cap + self.popped.saturating_sub(self.radius),
            "rows pushed past the window: pop the ready rows first"
        );
        let slot = self.pushed % cap;
        self.input[slot * w * c..(slot + 1) * w * c].copy_from_slice(row);
        let lum = &mut self.lum[slot * w..(slot + 1) * w];
        for (l, px) in lum.iter_mut().zip(row.chunks_exact(c)) {
            // eq. 2, scaled luminance.
            *l = self.colour.world(px) as f32 * self.scale;
        }
        let lum = &*lum;
        self.blurred
            .par_iter_mut()
            .zip(&self.kernels)
            .for_each(|(b, k)| fir_row(k, lum, &mut b[slot * w..(slot + 1) * w]));
        self.pushed += 1;
    }

    fn pop_row(&mut self, out: &mut [f32]) -> bool {
        let (w, h, c, cap) = (self.width, self.height, self.channels, self.cap);
        let y = self.popped;
        if y >= h || self.pushed < (y + self.radius + 1).min(h) {
            return false;
        }
        // Column blurs at row y over the window, edges replicated: the same sums, in the
        // same order, as a blur of the whole column.
        let last = h as isize - 1;
        self.columns
            .par_iter_mut()
            .zip(self.blurred.par_iter().zip(&self.kernels))
            .for_each(|(col, (b, k))| {
                let r = (k.len() / 2) as isize;
                col.fill(0.0);
                for (j, &kv) in k.iter().enumerate() {
                    let src = (y as isize - r + j as isize).clamp(0, last) as usize % cap;
                    for (d, &v) in col.iter_mut().zip(&b[src * w..(src + 1) * w]) {
                        *d += kv * v;
                    }
                }
            });
        let slot = y % cap;
        let row = &self.input[slot * w * c..(slot + 1) * w * c];
        let lum = &self.lum[slot * w..(slot + 1) * w];
        let (cols, terms, eps, colour) = (&self.columns, &self.terms, self.epsilon, self.colour);
        par_pixels(row, c, out, |x, px, o| {
            let mut chosen = 0f32;
            for (i, &term) in terms.iter().enumerate() {
                let (a, b) = (cols[i][x], cols[i + 1][x]);
                let v = (a - b) / (term + a);
                // eq. 8: s_m is the largest scale with |V| < ε; the smallest scale is used
                // when even it fails.
                let ok = v.abs() < eps;
                if ok || i == 0 {
                    chosen = a;
                }
                if !ok {
                    break;
                }
            }
            // eq. 9.
            let ld = f64::from(lum[x]) / (1.0 + f64::from(chosen.max(0.0)));
            colour.write(px, ld.min(1.0), o);
        });
        self.popped += 1;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jgt_estimates_hand_values() {
        // L̄w = 10, Lmin = 1, Lmax = 1000: log2 = 3.321928, 0, 9.965784;
        // (2·3.321928 − 0 − 9.965784)/9.965784 = −0.333333; a = 0.18·4^(−1/3) = 0.113393.
        assert!((estimate_key(10.0, 1.0, 1000.0) - 0.113_393).abs() < 1e-6);
        // A log-average in the middle of the range gives the classic 0.18.
        assert!((estimate_key(10.0, 1.0, 100.0) - 0.18).abs() < 1e-12);
        // Lwhite = 1.5·2^(9.965784 − 5) = 1.5·31.25 = 46.875.
        assert!((estimate_white(1.0, 1000.0) - 46.875).abs() < 1e-9);
        // Degenerate: no range.
        assert_eq!(estimate_key(5.0, 5.0, 5.0), 0.18);
    }

    #[test]
    fn global_hand_values_2x1() {
        // Fixed key 0.18, pixels 1 and 4 cd/m² (k = 1), δ = 0 for round numbers:
        // L̄w = exp((ln 1 + ln 4)/2) = 2; L = 0.09 and 0.36; Lwhite = max L = 0.36.
        // Ld(0.09) = 0.09·(1 + 0.09/0.1296)/1.09 = 0.09·1.694444/1.09 = 0.139908;
        // Ld(0.36) = 0.36·(1 + 0.36/0.1296)/1.36 = 0.36·3.777778/1.36 = 1.
        let px = [1.0f32, 1.0, 1.0, 4.0, 4.0, 4.0];
        let view = ImageView::new(&px, 2, 1, 3).unwrap();
        let colour = Colour {
            luminance_scale: 1.0,
            weights: [0.252, 0.664, 0.084],
            saturation: 1.0,
        };
        let p = Reinhard2002Params {
            key: Some(0.18),
            delta: 0.0,
            ..Default::default()
        };
        let op = Reinhard2002::new(&view, colour, &p);
        assert!((op.log_average - 2.0).abs() < 1e-12);
        assert!((op.white - 0.36).abs() < 1e-12);
        let out = op.map_image(&view);
        assert!((out[0] - 0.139_908).abs() < 1e-5, "{}", out[0]);
        assert!((out[3] - 1.0).abs() < 1e-5, "{}", out[3]);
    }

    #[test]
    fn local_on_a_constant_image_is_the_global_curve_without_white() {
        // Constant L: every blur is L, V = 0 < ε at every scale, V1 = L, Ld = L/(1 + L).
        // Key 0.18 and L̄w = Lw (δ = 0): L = 0.18, Ld = 0.18/1.18 = 0.152542.
        let px = vec![3.0f32; 5 * 4 * 3];
        let view = ImageView::new(&px, 5, 4, 3).unwrap();
        let colour = Colour {
            luminance_scale: 1.0,
            weights: [0.252, 0.664, 0.084],
            saturation: 1.0,
        };
        let p = Reinhard2002Params {
            key: Some(0.18),
            delta: 0.0,
            ..Default::default()
        };
        let (out, _) = reinhard2002_local(&view, colour, &p);
        assert!(
            out.iter().all(|&v| (v - 0.152_542).abs() < 1e-5),
            "{:?}",
            &out[..3]
        );
    }
}
