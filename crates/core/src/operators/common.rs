//! What the reference operators share: clean luminance, streaming statistics, colour by
//! ratio, the row-mapping trait of the global operators, and sampled Gaussian kernels.
// `!(x > y)` is meant where it appears: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::ImageView;
use rayon::prelude::*;

/// A component as the operators see it: non-finite and negative values are 0.
#[inline]
pub(crate) fn clean(v: f32) -> f32 {
    if v.is_finite() && v > 0.0 {
        v
    } else {
        0.0
    }
}

/// The unscaled luminance `Lw' = wR·R + wG·G + wB·B` of a pixel (cleaned components).
#[inline]
pub(crate) fn pixel_luminance(px: &[f32], weights: &[f64; 3]) -> f64 {
    let l = weights[0] * f64::from(clean(px[0]))
        + weights[1] * f64::from(clean(px[1]))
        + weights[2] * f64::from(clean(px[2]));
    if l.is_finite() {
        l
    } else {
        0.0
    }
}

/// How scene values become luminance and how display luminance becomes colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Colour {
    /// `k`, cd/m² per unit of the input.
    pub luminance_scale: f64,
    /// Weights of R, G, B in the luminance.
    pub weights: [f64; 3],
    /// Saturation exponent `s` of `C_out = Ld · (C / Lw')^s`.
    pub saturation: f64,
}

impl Colour {
    /// World luminance in cd/m² of a pixel.
    #[inline]
    pub fn world(&self, px: &[f32]) -> f64 {
        let l = self.luminance_scale * pixel_luminance(px, &self.weights);
        if l.is_finite() {
            l
        } else {
            0.0
        }
    }

    /// Writes `C_out = Ld · (C / Lw')^s`, clipped to [0, 1], for the pixel `px` whose
    /// display luminance is `ld`. A black pixel (`Lw' = 0`) or a non-finite `ld` gives black.
    #[inline]
    pub fn write(&self, px: &[f32], ld: f64, out: &mut [f32]) {
        let lw = pixel_luminance(px, &self.weights);
        if lw <= 0.0 || !ld.is_finite() || ld <= 0.0 {
            out[..3].fill(0.0);
            return;
        }
        for c in 0..3 {
            let ratio = f64::from(clean(px[c])) / lw;
            let r = if self.saturation == 1.0 {
                ratio
            } else {
                ratio.powf(self.saturation)
            };
            let v = ld * r;
            out[c] = if v.is_finite() {
                v.clamp(0.0, 1.0) as f32
            } else {
                1.0
            };
        }
    }
}

/// A global operator: display luminance is a function of world luminance only, so any row
/// can be mapped on its own once the statistics are known.
pub trait RowMapper: Sync {
    /// Luminance and colour settings.
    fn colour(&self) -> &Colour;

    /// Display luminance (1 = the display's maximum) of world luminance `lw` in cd/m².
    fn display_luminance(&self, lw: f64) -> f64;

    /// Maps one row of `channels`-valued pixels (3 or 4) to linear display RGB in [0, 1],
    /// `out.len() == 3 × width`.
    fn map_row(&self, row: &[f32], channels: usize, out: &mut [f32]) {
        let colour = *self.colour();
        for (px, o) in row.chunks_exact(channels).zip(out.chunks_exact_mut(3)) {
            let ld = self.display_luminance(colour.world(px));
            colour.write(px, ld, o);
        }
    }

    /// Maps a whole image, rows in parallel: `height × width × 3` values.
    fn map_image(&self, image: &ImageView<'_>) -> Vec<f32> {
        let w = image.width();
        let mut out = vec![0f32; w * image.height() * 3];
        out.par_chunks_mut(w * 3)
            .enumerate()
            .for_each(|(y, o)| self.map_row(image.row(y), image.channels(), o));
        out
    }
}

/// Bins per stop (factor 2) of [`LumStats`]' histogram.
const BINS_PER_STOP: f64 = 32.0;
/// log2 of the smallest luminance the histogram resolves (smaller go to the first bin).
const LOG2_LO: f64 = -160.0;
/// Histogram bins: log2 from −160 to +160 (the f64 range of `k` × f32).
const BINS: usize = (320.0 * BINS_PER_STOP) as usize;

/// Statistics of world luminance gathered in one streaming pass over rows: count, the
/// log-mean sum, extremes, and a histogram of log2 luminance with 1/32-stop bins from which
/// percentiles are read (to within 1/32 stop, 2.2 %).
#[derive(Debug, Clone)]
pub struct LumStats {
    /// Pixels seen.
    pub count: u64,
    /// Pixels with luminance > 0.
    pub positive: u64,
    /// `Σ ln(L + δ)` over all pixels.
    pub log_sum: f64,
    /// `δ` of the log-mean, cd/m².
    pub delta: f64,
    /// Largest luminance (0 when all are black).
    pub max: f64,
    /// Smallest positive luminance (`+∞` when there is none).
    pub min_positive: f64,
    hist: Vec<u64>,
}

impl LumStats {
    /// Empty statistics whose log-mean uses `delta` (cd/m²).
    pub fn new(delta: f64) -> Self {
        LumStats {
            count: 0,
            positive: 0,
            log_sum: 0.0,
            delta,
            max: 0.0,
            min_positive: f64::INFINITY,
            hist: vec![0; BINS],
        }
    }

    /// Adds one world luminance (cd/m², finite and >= 0).
    #[inline]
    pub fn push(&mut self, l: f64) {
        self.count += 1;
        self.log_sum += (l + self.delta).ln();
        if l > 0.0 {
            self.positive += 1;
            self.max = self.max.max(l);
            self.min_positive = self.min_positive.min(l);
            let b = ((l.log2() - LOG2_LO) * BINS_PER_STOP).floor();
            let b = b.clamp(0.0, (BINS - 1) as f64) as usize;
            self.hist[b] += 1;
        }
    }

    /// Adds a row of pixels.
    pub fn push_row(&mut self, row: &[f32], channels: usize, colour: &Colour) {
        for px in row.chunks_exact(channels) {
            self.push(colour.world(px));
        }
    }

    /// Both together.
    pub fn merge(mut self, other: LumStats) -> LumStats {
        self.count += other.count;
        self.positive += other.positive;
        self.log_sum += other.log_sum;
        self.max = self.max.max(other.max);
        self.min_positive = self.min_positive.min(other.min_positive);
        for (a, b) in self.hist.iter_mut().zip(&other.hist) {
            *a += b;
        }
        self
    }

    /// The statistics of a whole image, rows in order (as a streaming pass adds them, so
    /// that both agree to the bit).
    pub fn of_image(image: &ImageView<'_>, colour: &Colour, delta: f64) -> LumStats {
        let mut s = LumStats::new(delta);
        for y in 0..image.height() {
            s.push_row(image.row(y), image.channels(), colour);
        }
        s
    }

    /// `exp(mean(ln(L + δ)))`, or `δ` for no pixels.
    pub fn log_mean(&self) -> f64 {
        if self.count == 0 {
            return self.delta;
        }
        (self.log_sum / self.count as f64).exp()
    }

    /// The `p`-th percentile (0..=100) of the *positive* luminances, from the histogram
    /// (interpolated in log2 within a bin, clamped to `[min_positive, max]`); 0 when no pixel
    /// is positive.
    pub fn percentile(&self, p: f64) -> f64 {
        if self.positive == 0 {
            return 0.0;
        }
        let rank = (p.clamp(0.0, 100.0) / 100.0) * (self.positive - 1) as f64;
        let mut seen = 0u64;
        for (i, &n) in self.hist.iter().enumerate() {
            if n == 0 {
                continue;
            }
            if (seen + n) as f64 > rank {
                let frac = ((rank - seen as f64) + 0.5) / n as f64;
                let l = (LOG2_LO + (i as f64 + frac) / BINS_PER_STOP).exp2();
                return l.clamp(self.min_positive, self.max);
            }
            seen += n;
        }
        self.max
    }
}

/// The `p`-th percentile (0..=100, nearest rank) of `values`, reordering a copy; 0 if empty.
pub(crate) fn percentile_of(values: &[f32], p: f64) -> f32 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    let i = ((p.clamp(0.0, 100.0) / 100.0) * (v.len() - 1) as f64).round() as usize;
    let (_, x, _) = v.select_nth_unstable_by(i, |a, b| a.total_cmp(b));
    *x
}

/// World luminance (cd/m²) of every pixel, rows in parallel.
pub(crate) fn luminance_image(image: &ImageView<'_>, colour: &Colour) -> Vec<f32> {
    let w = image.width();
    let mut out = vec![0f32; w * image.height()];
    out.par_chunks_mut(w).enumerate().for_each(|(y, o)| {
        for (px, l) in image.row(y).chunks_exact(image.channels()).zip(o) {
            *l = colour.world(px) as f32;
        }
    });
    out
}

/// A sampled 1-D Gaussian of standard deviation `sigma` pixels: radius `⌈3σ⌉`, normalised
/// to sum 1 (`[1]` for `σ <= 0.05`).
pub(crate) fn fir_kernel(sigma: f64) -> Vec<f32> {
    if !(sigma > 0.05) {
        return vec![1.0];
    }
    let r = (3.0 * sigma).ceil() as i64;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
        .collect();
    let s: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    k
}

/// Filters `row` into `out` (same length) with the odd-length kernel `k`, edges replicated.
pub(crate) fn fir_row(k: &[f32], row: &[f32], out: &mut [f32]) {
    let r = (k.len() / 2) as isize;
    let last = row.len() as isize - 1;
    for (i, o) in out.iter_mut().enumerate() {
        let i = i as isize;
        let mut s = 0f32;
        if i >= r && i + r <= last {
            for (j, &kv) in k.iter().enumerate() {
                s += kv * row[(i - r) as usize + j];
            }
        } else {
            for (j, &kv) in k.iter().enumerate() {
                let x = (i - r + j as isize).clamp(0, last) as usize;
                s += kv * row[x];
            }
        }
        *o = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_preserves_constants_and_mass() {
        for sigma in [0.01, 0.3, 1.0, 2.9, 8.0, 11.9, 12.0, 20.0] {
            let k = fir_kernel(sigma);
            let row = vec![2.5f32; 200];
            let mut out = vec![0f32; 200];
            fir_row(&k, &row, &mut out);
            assert!(out.iter().all(|v| (v - 2.5).abs() < 1e-4), "σ {sigma}");
            // An impulse far from the edges: unit mass, variance ≈ σ².
            let mut row = vec![0f32; 601];
            row[300] = 1.0;
            let mut out = vec![0f32; 601];
            fir_row(&k, &row, &mut out);
            let mass: f64 = out.iter().map(|&v| f64::from(v)).sum();
            let var: f64 = out
                .iter()
                .enumerate()
                .map(|(i, &v)| f64::from(v) * (i as f64 - 300.0).powi(2))
                .sum();
            assert!((mass - 1.0).abs() < 1e-3, "σ {sigma} mass {mass}");
            // (A sampled kernel of σ < 1 is narrower than σ: only its mass is checked.)
            assert!(
                sigma < 1.0 || (var.sqrt() - sigma).abs() < 0.02 * sigma + 0.05,
                "σ {sigma} measured {}",
                var.sqrt()
            );
        }
        // Edges replicated: [1, 2, 1]/4 at the first sample of 3, 5 sees 3, 3, 5.
        let mut out = [0f32; 2];
        fir_row(&[0.25, 0.5, 0.25], &[3.0, 5.0], &mut out);
        assert_eq!(out, [3.5, 4.5]);
    }

    #[test]
    fn stats_hand_values() {
        // Luminances 1, 2, 4, 8 with δ = 0: log-mean = exp((0 + ln2 + ln4 + ln8)/4)
        // = exp(1.5 ln 2) = 2^1.5 = 2.8284271. Median (50th) ≈ between 2 and 4.
        let mut s = LumStats::new(0.0);
        for l in [1.0, 2.0, 4.0, 8.0] {
            s.push(l);
        }
        assert!((s.log_mean() - 2f64.powf(1.5)).abs() < 1e-12);
        assert_eq!(s.max, 8.0);
        assert_eq!(s.min_positive, 1.0);
        // 0th and 100th percentiles are the extremes to within one bin (1/32 stop).
        assert!((s.percentile(0.0).log2() - 0.0).abs() <= 1.0 / 32.0);
        assert!((s.percentile(100.0).log2() - 3.0).abs() <= 1.0 / 32.0);
        let m = s.percentile(50.0).log2();
        assert!((1.0..=2.0 + 1.0 / 32.0).contains(&m), "{m}");
    }
}
