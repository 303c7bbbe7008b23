//! Ward Larson, Rushmeier, Piatko, "A Visibility Matching Tone Reproduction Operator for
//! High Dynamic Range Scenes", IEEE TVCG 3(4), 1997: histogram adjustment with the human
//! contrast ceiling (section 4 and 5.1, without the glare, acuity and colour-sensitivity
//! models of section 5.2–5.4).
//!
//! 1. The fovea image: the image box-averaged to blocks of about 1° of visual angle,
//!    given a horizontal field of view (default 60°, so about 60 blocks across).
//! 2. `Bw = ln Lw` of the fovea pixels, a histogram of `bins` (default 100) between their
//!    min and max, `P(b) = Σ_{bi<b} f(bi) / T` (eq. 5), and
//!    `Bde = ln Ldmin + (ln Ldmax − ln Ldmin)·P(Bw)` (eq. 4).
//! 3. The human contrast ceiling (eq. 13): `dLd/dLw <= ΔLt(Ld)/ΔLt(Lw)` with Ferwerda's
//!    threshold-versus-intensity `ΔLt` (eq. 10), i.e. for each bin
//!    `f(bi) <= ΔLt(Ld)·T·Δb·Lw / ((ln Ldmax − ln Ldmin)·Ld·ΔLt(Lw))`, counts above it
//!    trimmed, `T` and `P` recomputed, until fewer than `tolerance·T` (2.5 %) are trimmed
//!    (section 4.2's loop). If `T` falls under the tolerance of the original total, the
//!    linear mapping of the log range is used instead (the paper's remark that then "a
//!    linear operator would be adequate").
//! 4. Each pixel of the full image: `Ld = exp(Bde(ln Lw))`, `P` interpolated between bin
//!    edges. Display value `Ld / Ldmax`. Defaults `Ldmin = 1`, `Ldmax = 100` cd/m².
//!
//! It streams in two passes ([`Ward1997::gather`]): the fovea image is accumulated from the
//! rows one band of blocks at a time (memory: one row of block sums, then the fovea's logs,
//! about 60 × 30 values), the histogram and ceiling built from it; then every row is mapped
//! on its own.
// `!(x > y)` is meant where it appears: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::common::{Colour, RowMapper};
use super::stream::{Gather, Pass, RowEmit};
use crate::ImageView;

/// Settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ward1997Params {
    /// `Ldmin`, cd/m².
    pub display_min: f64,
    /// `Ldmax`, cd/m².
    pub display_max: f64,
    /// Histogram bins.
    pub bins: usize,
    /// Horizontal field of view in degrees (one fovea sample per degree).
    pub fov_degrees: f64,
    /// Stop when fewer than this fraction of the counts are trimmed.
    pub tolerance: f64,
}

impl Default for Ward1997Params {
    fn default() -> Self {
        Ward1997Params {
            display_min: 1.0,
            display_max: 100.0,
            bins: 100,
            fov_degrees: 60.0,
            tolerance: 0.025,
        }
    }
}

/// Ferwerda et al.'s threshold-versus-intensity function (the paper's eq. 10): the just
/// noticeable luminance difference `ΔLt` (cd/m²) at adaptation `la` (cd/m²).
pub fn tvi(la: f64) -> f64 {
    let l = la.max(1e-12).log10();
    let e = if l < -3.94 {
        -2.86
    } else if l < -1.44 {
        (0.405 * l + 1.6).powf(2.18) - 2.86
    } else if l < -0.0184 {
        l - 0.395
    } else if l < 1.9 {
        (0.249 * l + 0.65).powf(2.7) - 0.72
    } else {
        l - 1.255
    };
    10f64.powf(e)
}

/// The operator, ready to map rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Ward1997 {
    /// `ln Lw` of the first bin's lower edge.
    pub b_min: f64,
    /// Bin width `Δb` (natural log units).
    pub b_step: f64,
    /// `P` at each bin edge (`bins + 1` values, 0 to 1).
    pub cdf: Vec<f64>,
    /// Iterations of the ceiling loop.
    pub iterations: usize,
    /// Whether the linear fallback was used.
    pub linear: bool,
    ln_dmin: f64,
    ln_dmax: f64,
    display_max: f64,
    colour: Colour,
}

impl Ward1997 {
    /// Builds the fovea image and the adjusted histogram of `image` (the same passes as
    /// [`Ward1997::gather`], over the rows in memory).
    pub fn new(image: &ImageView<'_>, colour: Colour, p: &Ward1997Params) -> Self {
        let mut g = FoveaGather::new(image.width(), image.height(), image.channels(), colour, p);
        for y in 0..image.height() {
            g.push_row(image.row(y));
        }
        g.build()
    }

    /// The streaming pass that builds the fovea image of a `width × height` image of
    /// `channels`-valued pixels, then the operator; one band of fovea accumulators.
    pub fn gather(
        width: usize,
        height: usize,
        channels: usize,
        colour: Colour,
        p: &Ward1997Params,
    ) -> Box<dyn Gather> {
        Box::new(FoveaGather::new(width, height, channels, colour, p))
    }

    /// The operator from the log luminances `logs` (natural log, positive and finite) of the
    /// fovea image.
    fn from_fovea(logs: &[f64], colour: Colour, p: &Ward1997Params) -> Self {
        let (ln_dmin, ln_dmax) = (p.display_min.ln(), p.display_max.ln());
        let bins = p.bins.max(1);
        let (lo, hi) = logs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let mut op = Ward1997 {
            b_min: 0.0,
            b_step: 1.0,
            cdf: vec![0.0; bins + 1],
            iterations: 0,
            linear: true,
            ln_dmin,
            ln_dmax,
            display_max: p.display_max,
            colour,
        };
        if logs.is_empty() {
            return op;
        }
        if !(hi - lo > 1e-9) {
            // One luminance: the single bin maps to the middle of the display range.
            op.b_min = lo - 0.5;
            op.cdf = (0..=bins).map(|i| i as f64 / bins as f64).collect();
            op.b_step = 1.0 / bins as f64;
            return op;
        }
        let step = (hi - lo) / bins as f64;
        let mut f = vec![0f64; bins];
        for &v in logs {
            let b = (((v - lo) / step) as usize).min(bins - 1);
            f[b] += 1.0;
        }
        let t0: f64 = f.iter().sum();
        let range = ln_dmax - ln_dmin;
        let mut linear = false;
        let mut iterations = 0;
        loop {
            iterations += 1;
            let t: f64 = f.iter().sum();
            if t < p.tolerance * t0 {
                linear = true;
                break;
            }
            // P at bin centres for Bde of each bin (eq. 4, 5).
            let mut acc = 0.0;
            let mut trimmed = 0.0;
            let ceilings: Vec<f64> = f
                .iter()
                .enumerate()
                .map(|(i, &n)| {
                    let pc = (acc + 0.5 * n) / t;
                    acc += n;
                    let lw = (lo + (i as f64 + 0.5) * step).exp();
                    let ld = (ln_dmin + range * pc).exp();
                    // eq. 13.
                    tvi(ld) * t * step * lw / (range * ld * tvi(lw))
                })
                .collect();
            for (n, c) in f.iter_mut().zip(&ceilings) {
                if *n > *c {
                    trimmed += *n - c;
                    *n = *c;
                }
            }
            if trimmed <= p.tolerance * t || iterations >= 1000 {
                break;
            }
        }
        op.b_min = lo;
        op.b_step = step;
        op.iterations = iterations;
        op.linear = linear;
        if linear {
            op.cdf = (0..=bins).map(|i| i as f64 / bins as f64).collect();
        } else {
            let t: f64 = f.iter().sum();
            let mut acc = 0.0;
            op.cdf[0] = 0.0;
            for (i, &n) in f.iter().enumerate() {
                acc += n;
                op.cdf[i + 1] = acc / t;
            }
        }
        op
    }

    /// What it used, for reports.
    pub fn params(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("log_min", self.b_min),
            (
                "log_max",
                self.b_min + self.b_step * (self.cdf.len() - 1) as f64,
            ),
            ("iterations", self.iterations as f64),
            ("linear_fallback", if self.linear { 1.0 } else { 0.0 }),
            ("luminance_scale", self.colour.luminance_scale),
        ]
    }

    /// `P(ln lw)` interpolated between bin edges, clamped to [0, 1].
    pub fn cumulative(&self, ln_lw: f64) -> f64 {
        let n = self.cdf.len() - 1;
        let u = (ln_lw - self.b_min) / self.b_step;
        if !(u > 0.0) {
            return 0.0;
        }
        if u >= n as f64 {
            return 1.0;
        }
        let i = u as usize;
        let t = u - i as f64;
        self.cdf[i] + t * (self.cdf[i + 1] - self.cdf[i])
    }
}

impl RowMapper for Ward1997 {
    fn colour(&self) -> &Colour {
        &self.colour
    }

    /// `exp(Bde(ln Lw)) / Ldmax` (eq. 4), black for black.
    fn display_luminance(&self, lw: f64) -> f64 {
        if !(lw > 0.0) {
            return 0.0;
        }
        let pc = self.cumulative(lw.ln());
        ((self.ln_dmin + (self.ln_dmax - self.ln_dmin) * pc).exp() / self.display_max).min(1.0)
    }
}

/// Pass 1: the fovea image, block averages of world luminance, accumulated one band of
/// blocks at a time (sums in the order of the pixels, so in memory and streamed agree).
struct FoveaGather {
    colour: Colour,
    params: Ward1997Params,
    channels: usize,
    height: usize,
    block: usize,
    sum: Vec<f64>,
    cnt: Vec<u32>,
    y: usize,
    /// `ln` of the positive fovea pixels so far, in raster order.
    logs: Vec<f64>,
}

impl FoveaGather {
    fn new(
        width: usize,
        height: usize,
        channels: usize,
        colour: Colour,
        p: &Ward1997Params,
    ) -> Self {
        let block = ((width as f64 / p.fov_degrees.max(1.0)).round() as usize).max(1);
        let fw = width.div_ceil(block);
        FoveaGather {
            colour,
            params: *p,
            channels,
            height,
            block,
            sum: vec![0.0; fw],
            cnt: vec![0; fw],
            y: 0,
            logs: Vec::new(),
        }
    }

    fn push_row(&mut self, row: &[f32]) {
        let block = self.block;
        for (x, px) in row.chunks_exact(self.channels).enumerate() {
            self.sum[x / block] += self.colour.world(px);
            self.cnt[x / block] += 1;
        }
        self.y += 1;
        if self.y.is_multiple_of(block) || self.y == self.height {
            // Black fovea pixels have no log: left out of the histogram.
            for (s, n) in self.sum.iter_mut().zip(&mut self.cnt) {
                let l = *s / f64::from((*n).max(1));
                if l > 0.0 && l.is_finite() {
                    self.logs.push(l.ln());
                }
                *s = 0.0;
                *n = 0;
            }
        }
    }

    fn build(&self) -> Ward1997 {
        Ward1997::from_fovea(&self.logs, self.colour, &self.params)
    }
}

impl Gather for FoveaGather {
    fn push_row(&mut self, row: &[f32]) {
        FoveaGather::push_row(self, row);
    }

    fn finish(self: Box<Self>) -> Pass {
        let op = self.build();
        let params = op.params();
        Pass::Emit(Box::new(RowEmit::new(Box::new(op), params, self.channels)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tvi_hand_values() {
        // log10 La = 3 (photopic): log10 ΔLt = 3 − 1.255 = 1.745 → ΔLt = 55.590.
        assert!((tvi(1000.0) - 55.590).abs() < 1e-2);
        // log10 La = 0 (mesopic branch): (0.65)^2.7 − 0.72 = 0.312427 − 0.72 = −0.407573
        // → ΔLt = 0.391302.
        assert!((tvi(1.0) - 0.391_302).abs() < 1e-5);
        // Scotopic floor: 10^−2.86 = 0.0013804.
        assert!((tvi(1e-6) - 0.001_380_4).abs() < 1e-7);
    }

    #[test]
    fn hand_values_3x1() {
        // FOV 3° on a 3×1 image: block 1, the fovea image is the image. Luminances
        // 1, 10, 100 cd/m² (k = 1), 2 bins over ln 1 .. ln 100 (Δb = 2.302585): counts
        // [1, 2] (ln 10 is the upper bin's edge). The ceiling with Ldmin 1, Ldmax 100 (range
        // ln 100 = 4.605170) for T = 3: bin 0 centre Lw = 10^0.5 = 3.162278, P = 1/6,
        // Ld = 100^(1/6) = 2.154435; ceiling = ΔLt(2.154)·3·2.302585·3.162278 /
        // (4.605170·2.154435·ΔLt(3.162)) ≈ 2.2 > 1: no trim. Bin 1 centre 31.62, P = 4/6,
        // Ld = 21.544; both photopic (ΔLt ∝ L): ceiling = 3·2.302585/4.605170 = 1.5 < 2:
        // trims 0.5 (> 2.5 % of 3). Next round T = 2.5 and the ceilings settle
        // (1.25·(mesopic factor) for bin 0 ≥ 1, 1.25 for bin 1 → trims 0.25, then 0.125…)
        // until the trim is ≤ 2.5 % of T. The CDF is monotone and ends at 1, so
        // Lw = 100 maps to Ldmax (display 1) and Lw = 1 to Ldmin (display 0.01).
        let px = [1.0f32, 1.0, 1.0, 10.0, 10.0, 10.0, 100.0, 100.0, 100.0];
        let view = ImageView::new(&px, 3, 1, 3).unwrap();
        let colour = Colour {
            luminance_scale: 1.0,
            weights: [0.252, 0.664, 0.084],
            saturation: 1.0,
        };
        let p = Ward1997Params {
            bins: 2,
            fov_degrees: 3.0,
            ..Default::default()
        };
        let op = Ward1997::new(&view, colour, &p);
        assert!(!op.linear);
        assert!(op.iterations >= 2, "{}", op.iterations);
        let out = op.map_image(&view);
        assert!((out[0] - 0.01).abs() < 1e-6, "{}", out[0]);
        assert!((out[6] - 1.0).abs() < 1e-6, "{}", out[6]);
        // The middle pixel sits at the bin edge: P = f0/T, between the untrimmed 1/3 and
        // 1/2 (both bins equal after trimming); Ld/Ldmax = 100^(P−1).
        assert!(
            out[3] > 100f32.powf(1.0 / 3.0 - 1.0) - 1e-6 && out[3] < 0.1 + 1e-6,
            "{}",
            out[3]
        );
    }
}
