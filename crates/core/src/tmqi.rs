//! The Tone Mapped image Quality Index of Yeganeh and Wang, "Objective Quality Assessment of
//! Tone-Mapped Images", *IEEE Transactions on Image Processing* 22(2), 2013: a structural
//! fidelity `S` (a multi-scale SSIM variant that compares HDR and LDR local contrast through
//! a visibility model, eq. 1–4 and 6) and a statistical naturalness `N` (eq. 7–9), combined
//! into `Q = a·S^α + (1 − a)·N^β` (eq. 10, `a = 0.8012`, `α = 0.3046`, `β = 0.7088`).
//!
//! The reading here is the authors' reference code (`TMQI.m`, version 1.0), which fixes what
//! the paper leaves open:
//!
//! - Luminance: Rec. 709 weights (the Y row of the sRGB → XYZ matrix) on both images; the LDR
//!   stays in code values 0..255 (no sRGB decoding, no rescaling); the HDR is scaled
//!   linearly to `round((2³² − 1)/(Ymax − Ymin))·(Y − Ymin)` (the factor is rounded, as the
//!   reference code does). The HDR is taken in the units of its file (a luminance scale `k`
//!   would only change the rounding of that factor).
//! - In `s` (eq. 1), `x` is the HDR and `y` the LDR; the formula is symmetric in `x` and `y`,
//!   so the choice does not change the value. The visibility mapping `σ' = Φ((σ − u)/(u/3))`
//!   (eq. 3) is applied to both images with the same `u`, as the formula of the issue and the
//!   reference code do (the paper's text describes it for both signals as well).
//! - Scales: five, weights `(0.0448, 0.2856, 0.3001, 0.2363, 0.1333)`, spatial frequencies
//!   16, 8, 4, 2, 1 cycles/degree for the CSF of eq. 4; between scales a 2×2 mean with the
//!   last row/column repeated for odd sizes, then every other sample (MATLAB's
//!   `imfilter(…, ones(2)/4, 'symmetric')` then `(1:2:end, 1:2:end)`).
//! - Windows: 11×11 Gaussian, σ = 1.5, normalised, 'valid' placements only (no padding).
//! - Naturalness: non-overlapping 11×11 blocks; a partial block at the right or bottom edge is
//!   zero-padded to 121 values (MATLAB's `blkproc`), its sample standard deviation (N − 1)
//!   taken over those 121 values, and weighted by its number of real pixels in the mean `σ̄`.
//!
//! Numerical choices (not in the paper): local moments are computed in `f64` in two passes
//! (the weighted mean first, then weighted sums of deviations from it), because on the 2³²
//! scale `E[x²] − E[x]²` loses every digit that matters next to `C2 = 10`. A negative
//! per-scale mean of `s` (anti-correlated structure; the reference code's `S` would be
//! complex) counts as 0, so `S`, `N` and `Q` are always in [0, 1]. Row sums are computed
//! independently and added in row order, so results do not depend on the thread count.

use rayon::prelude::*;
use serde::Serialize;

use crate::ImageView;

/// Weights of the five scales in the geometric mean `S = Π S_l^{w_l}` (eq. 6).
pub const SCALE_WEIGHTS: [f64; 5] = [0.0448, 0.2856, 0.3001, 0.2363, 0.1333];
/// Spatial frequency (cycles/degree) of each scale, for the CSF of eq. 4.
pub const SCALE_FREQUENCIES: [f64; 5] = [16.0, 8.0, 4.0, 2.0, 1.0];
/// Side of the local window and of the naturalness blocks, pixels.
pub const WINDOW: usize = 11;
/// Standard deviation of the Gaussian window, pixels.
pub const WINDOW_SIGMA: f64 = 1.5;
/// `C1` of eq. 1 (stabilises the local-contrast term).
pub const C1: f64 = 0.01;
/// `C2` of eq. 1 (stabilises the structure term).
pub const C2: f64 = 10.0;
/// Smallest width and height that leave an 11×11 window at the fifth scale:
/// `ceil(n / 16) >= 11`.
pub const MIN_SIZE: usize = 161;
/// Mean (code values) of the Gaussian brightness model `P_m` (eq. 8).
pub const NATURAL_MEAN: f64 = 115.94;
/// Standard deviation of the Gaussian brightness model `P_m` (eq. 8).
pub const NATURAL_MEAN_SD: f64 = 27.99;
/// `α, β` of the Beta contrast model `P_d` (eq. 9).
pub const NATURAL_BETA: (f64, f64) = (4.4, 10.1);
/// Divisor that maps `σ̄` into [0, 1] for `P_d` (eq. 9).
pub const NATURAL_SIGMA_SCALE: f64 = 64.29;
/// `a`, `α`, `β` of eq. 10.
pub const QUALITY_WEIGHTS: (f64, f64, f64) = (0.8012, 0.3046, 0.7088);

/// Why a pair of images cannot be scored.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TmqiError {
    /// The HDR and the LDR differ in size.
    #[error("the HDR is {hdr_width}×{hdr_height} but the LDR is {ldr_width}×{ldr_height}: TMQI compares images of the same size")]
    SizeMismatch {
        /// HDR width.
        hdr_width: usize,
        /// HDR height.
        hdr_height: usize,
        /// LDR width.
        ldr_width: usize,
        /// LDR height.
        ldr_height: usize,
    },
    /// Too small for five scales of 11×11 windows.
    #[error("{width}×{height} is too small for TMQI: five scales of 11×11 windows need at least {min}×{min} pixels")]
    TooSmall {
        /// Width.
        width: usize,
        /// Height.
        height: usize,
        /// [`MIN_SIZE`].
        min: usize,
    },
    /// The HDR luminance is the same everywhere, so it cannot be scaled to 0..2³² − 1.
    #[error("the HDR luminance is constant ({0}): TMQI's scaling to 0..2^32-1 is undefined")]
    ConstantHdr(f64),
    /// The HDR luminance range is so large that `round((2³² − 1)/range)` is 0.
    #[error("the HDR luminance range {0:e} exceeds 2^33: TMQI's rounded scale factor would be 0")]
    RangeTooLarge(f64),
    /// A buffer does not match the stated size.
    #[error("invalid buffer: {0}")]
    InvalidBuffer(String),
}

/// The index and its parts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tmqi {
    /// `Q` of eq. 10, in [0, 1].
    pub q: f64,
    /// Structural fidelity `S` (eq. 6), in [0, 1].
    pub s: f64,
    /// Statistical naturalness `N = P_m·P_d` (eq. 7), in [0, 1].
    pub n: f64,
    /// The mean local fidelity `S_l` of each scale, finest first (before clamping at 0).
    pub s_scales: [f64; 5],
    /// Mean LDR luminance (code values), the argument of `P_m`.
    pub ldr_mean: f64,
    /// `σ̄`: the mean block standard deviation of the LDR (code values), the argument of
    /// `P_d` (before division by 64.29).
    pub ldr_block_sd: f64,
}

/// Rec. 709 luminance `0.2126 R + 0.7152 G + 0.0722 B` of linear HDR pixels; NaN, ±∞ and
/// negative components count as 0.
pub fn hdr_luminance(image: &ImageView<'_>) -> Vec<f64> {
    let mut out = Vec::with_capacity(image.width() * image.height());
    let c = image.channels();
    for y in 0..image.height() {
        for px in image.row(y).chunks_exact(c) {
            let [r, g, b] = [px[0], px[1], px[2]].map(|v| f64::from(crate::estimate::sanitize(v)));
            out.push(0.2126 * r + 0.7152 * g + 0.0722 * b);
        }
    }
    out
}

/// Rec. 709 luminance of 8-bit code values (not decoded from sRGB: TMQI works on code
/// values 0..255). `channels` is 1 (grey, taken as is), 2 (grey + alpha), 3 or 4 (alpha
/// ignored).
pub fn ldr_luminance(pixels: &[u8], channels: usize) -> Result<Vec<f64>, TmqiError> {
    if !(1..=4).contains(&channels) || !pixels.len().is_multiple_of(channels) {
        return Err(TmqiError::InvalidBuffer(format!(
            "{} bytes of {channels}-channel pixels",
            pixels.len()
        )));
    }
    Ok(pixels
        .chunks_exact(channels)
        .map(|p| match channels {
            1 | 2 => f64::from(p[0]),
            _ => 0.2126 * f64::from(p[0]) + 0.7152 * f64::from(p[1]) + 0.0722 * f64::from(p[2]),
        })
        .collect())
}

/// TMQI of an LDR luminance (code values 0..255) against its HDR source luminance (any
/// linear unit), both `width × height`, rows top first.
pub fn tmqi(hdr: &[f64], ldr: &[f64], width: usize, height: usize) -> Result<Tmqi, TmqiError> {
    let n = width
        .checked_mul(height)
        .ok_or_else(|| TmqiError::InvalidBuffer("width × height overflows".into()))?;
    for (what, len) in [("HDR", hdr.len()), ("LDR", ldr.len())] {
        if len != n {
            return Err(TmqiError::InvalidBuffer(format!(
                "{what}: {len} values for {width}×{height}"
            )));
        }
    }
    check_size(width, height)?;
    let scaled = scale_hdr(hdr)?;
    let s_scales = structural_fidelity(&scaled, ldr, width, height)?;
    let s = SCALE_WEIGHTS
        .iter()
        .zip(&s_scales)
        .map(|(w, &sl)| sl.clamp(0.0, 1.0).powf(*w))
        .product::<f64>();
    let (ldr_mean, ldr_block_sd) = ldr_statistics(ldr, width, height);
    let n = naturalness(ldr_mean, ldr_block_sd);
    Ok(Tmqi {
        q: quality(s, n),
        s,
        n,
        s_scales,
        ldr_mean,
        ldr_block_sd,
    })
}

/// `Q = a·S^α + (1 − a)·N^β` (eq. 10).
pub fn quality(s: f64, n: f64) -> f64 {
    let (a, alpha, beta) = QUALITY_WEIGHTS;
    a * s.powf(alpha) + (1.0 - a) * n.powf(beta)
}

fn check_size(width: usize, height: usize) -> Result<(), TmqiError> {
    let (mut w, mut h) = (width, height);
    for _ in 1..SCALE_WEIGHTS.len() {
        w = w.div_ceil(2);
        h = h.div_ceil(2);
    }
    if w < WINDOW || h < WINDOW {
        return Err(TmqiError::TooSmall {
            width,
            height,
            min: MIN_SIZE,
        });
    }
    Ok(())
}

/// `round((2³² − 1)/(Ymax − Ymin))·(Y − Ymin)`.
fn scale_hdr(hdr: &[f64]) -> Result<Vec<f64>, TmqiError> {
    let (lo, hi) = hdr
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let range = hi - lo;
    if range.is_nan() || range <= 0.0 {
        return Err(TmqiError::ConstantHdr(lo));
    }
    let factor = (u32::MAX as f64 / range).round();
    if factor == 0.0 || !factor.is_finite() {
        return Err(TmqiError::RangeTooLarge(range));
    }
    Ok(hdr.iter().map(|&v| factor * (v - lo)).collect())
}

/// The mean local fidelity `S_l` of each of the five scales (eq. 1–5), finest first.
/// `hdr` is already on the 2³² scale. The size must be at least [`MIN_SIZE`] on both axes.
pub fn structural_fidelity(
    hdr: &[f64],
    ldr: &[f64],
    width: usize,
    height: usize,
) -> Result<[f64; 5], TmqiError> {
    check_size(width, height)?;
    let mut out = [0.0; 5];
    let (mut x, mut y, mut w, mut h) = (hdr.to_vec(), ldr.to_vec(), width, height);
    for (l, &f) in SCALE_FREQUENCIES.iter().enumerate() {
        out[l] = local_fidelity(&x, &y, w, h, f);
        if l + 1 < SCALE_FREQUENCIES.len() {
            let (x2, w2, h2) = downsample(&x, w, h);
            let (y2, _, _) = downsample(&y, w, h);
            (x, y, w, h) = (x2, y2, w2, h2);
        }
    }
    Ok(out)
}

/// The Mannos–Sakrison contrast sensitivity `CSF(f) = 100·2.6·(0.0192 + 0.114 f)·
/// exp(−(0.114 f)^1.1)` (eq. 4), `f` in cycles/degree.
pub fn csf(f: f64) -> f64 {
    100.0 * 2.6 * (0.0192 + 0.114 * f) * (-(0.114 * f).powf(1.1)).exp()
}

/// The visibility threshold `u = 128/(1.4·CSF(f))` of eq. 3 (code values).
pub fn visibility_threshold(f: f64) -> f64 {
    128.0 / (1.4 * csf(f))
}

/// The normalised 11×11 Gaussian window, σ = 1.5, as an outer product of its normalised
/// 1-D profile (equal to MATLAB's `fspecial('gaussian', 11, 1.5)` up to rounding).
fn window_1d() -> [f64; WINDOW] {
    let mut g = [0.0; WINDOW];
    let r = (WINDOW / 2) as f64;
    for (i, v) in g.iter_mut().enumerate() {
        let d = i as f64 - r;
        *v = (-(d * d) / (2.0 * WINDOW_SIGMA * WINDOW_SIGMA)).exp();
    }
    let sum: f64 = g.iter().sum();
    g.map(|v| v / sum)
}

/// Mean of the local fidelity map `s` (eq. 1) over every 'valid' window position.
fn local_fidelity(x: &[f64], y: &[f64], width: usize, height: usize, f: f64) -> f64 {
    let g = window_1d();
    let mut win = [0.0; WINDOW * WINDOW];
    for (i, wi) in g.iter().enumerate() {
        for (j, wj) in g.iter().enumerate() {
            win[i * WINDOW + j] = wi * wj;
        }
    }
    let u = visibility_threshold(f);
    let spread = u / 3.0;
    let (ow, oh) = (width + 1 - WINDOW, height + 1 - WINDOW);
    let row_sums: Vec<f64> = (0..oh)
        .into_par_iter()
        .map(|i| {
            let mut sum = 0.0;
            for j in 0..ow {
                let (mut mx, mut my) = (0.0, 0.0);
                for a in 0..WINDOW {
                    let base = (i + a) * width + j;
                    let (xr, yr) = (&x[base..base + WINDOW], &y[base..base + WINDOW]);
                    let wr = &win[a * WINDOW..(a + 1) * WINDOW];
                    for b in 0..WINDOW {
                        mx += wr[b] * xr[b];
                        my += wr[b] * yr[b];
                    }
                }
                let (mut vx, mut vy, mut cxy) = (0.0, 0.0, 0.0);
                for a in 0..WINDOW {
                    let base = (i + a) * width + j;
                    let (xr, yr) = (&x[base..base + WINDOW], &y[base..base + WINDOW]);
                    let wr = &win[a * WINDOW..(a + 1) * WINDOW];
                    for b in 0..WINDOW {
                        let (dx, dy) = (xr[b] - mx, yr[b] - my);
                        vx += wr[b] * dx * dx;
                        vy += wr[b] * dy * dy;
                        cxy += wr[b] * dx * dy;
                    }
                }
                let (sx, sy) = (vx.sqrt(), vy.sqrt());
                let px = normal_cdf((sx - u) / spread);
                let py = normal_cdf((sy - u) / spread);
                sum += ((2.0 * px * py + C1) / (px * px + py * py + C1))
                    * ((cxy + C2) / (sx * sy + C2));
            }
            sum
        })
        .collect();
    row_sums.iter().sum::<f64>() / (ow * oh) as f64
}

/// 2×2 mean (last row/column repeated when the size is odd), then every other sample:
/// `ceil(w/2) × ceil(h/2)`.
fn downsample(img: &[f64], width: usize, height: usize) -> (Vec<f64>, usize, usize) {
    let (w2, h2) = (width.div_ceil(2), height.div_ceil(2));
    let mut out = Vec::with_capacity(w2 * h2);
    for i in 0..h2 {
        let (r0, r1) = (2 * i, (2 * i + 1).min(height - 1));
        for j in 0..w2 {
            let (c0, c1) = (2 * j, (2 * j + 1).min(width - 1));
            out.push(
                (img[r0 * width + c0]
                    + img[r0 * width + c1]
                    + img[r1 * width + c0]
                    + img[r1 * width + c1])
                    / 4.0,
            );
        }
    }
    (out, w2, h2)
}

/// The mean LDR luminance and `σ̄`, the mean of the sample standard deviations (N − 1) of
/// non-overlapping 11×11 blocks, a partial edge block zero-padded to 121 values and weighted
/// by its number of real pixels.
pub fn ldr_statistics(ldr: &[f64], width: usize, height: usize) -> (f64, f64) {
    let mean = ldr.iter().sum::<f64>() / ldr.len() as f64;
    let full = (WINDOW * WINDOW) as f64;
    let mut weighted = 0.0;
    for by in (0..height).step_by(WINDOW) {
        for bx in (0..width).step_by(WINDOW) {
            let (ys, xs) = (by..(by + WINDOW).min(height), bx..(bx + WINDOW).min(width));
            let real = (ys.len() * xs.len()) as f64;
            let block = || {
                ys.clone()
                    .flat_map(|y| xs.clone().map(move |x| ldr[y * width + x]))
            };
            let m = block().sum::<f64>() / full;
            let ss = block().map(|v| (v - m) * (v - m)).sum::<f64>() + (full - real) * m * m;
            weighted += (ss / (full - 1.0)).sqrt() * real;
        }
    }
    (mean, weighted / (width * height) as f64)
}

/// `N = P_m·P_d` (eq. 7–9) from the LDR mean and `σ̄`, both models divided by their peaks:
/// `P_m = exp(−(mean − 115.94)²/(2·27.99²))`, `P_d = Beta(σ̄/64.29; 4.4, 10.1) / Beta(mode)`.
pub fn naturalness(mean: f64, block_sd: f64) -> f64 {
    let d = mean - NATURAL_MEAN;
    let pm = (-(d * d) / (2.0 * NATURAL_MEAN_SD * NATURAL_MEAN_SD)).exp();
    pm * contrast_naturalness(block_sd)
}

/// `P_d`: the Beta(4.4, 10.1) density of `σ̄/64.29` over its value at the mode
/// `(α − 1)/(α + β − 2)`; 0 outside (0, 1).
pub fn contrast_naturalness(block_sd: f64) -> f64 {
    let (a, b) = NATURAL_BETA;
    let x = block_sd / NATURAL_SIGMA_SCALE;
    if x.is_nan() || x <= 0.0 || x >= 1.0 {
        return 0.0;
    }
    let mode = (a - 1.0) / (a + b - 2.0);
    (x / mode).powf(a - 1.0) * ((1.0 - x) / (1.0 - mode)).powf(b - 1.0)
}

/// The standard normal CDF Φ, to about 1e-15 absolute.
pub fn normal_cdf(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    let t = x.abs() / std::f64::consts::SQRT_2;
    let tail = 0.5 * erfc_nonneg(t);
    if x < 0.0 {
        tail
    } else {
        1.0 - tail
    }
}

/// `erfc(t)` for `t >= 0`: `1 − erf` from the everywhere-positive series
/// `erf t = 2/√π·e^{−t²}·Σ 2ⁿ t^{2n+1}/(2n+1)!!` below 3, the continued fraction
/// `erfc t = e^{−t²}/√π · 1/(t + ½/(t + 1/(t + 3⁄2/(t + …))))` above.
fn erfc_nonneg(t: f64) -> f64 {
    const FRAC_1_SQRT_PI: f64 = 0.564_189_583_547_756_3;
    if t > 27.3 {
        return 0.0;
    }
    if t < 3.0 {
        let (mut term, mut sum, mut n) = (t, t, 0.0);
        while term > 1e-17 * sum {
            n += 1.0;
            term *= 2.0 * t * t / (2.0 * n + 1.0);
            sum += term;
        }
        1.0 - 2.0 * FRAC_1_SQRT_PI * (-t * t).exp() * sum
    } else {
        let mut f = t;
        for k in (1..=60).rev() {
            f = t + (k as f64 / 2.0) / f;
        }
        FRAC_1_SQRT_PI * (-t * t).exp() / f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A smooth, textured HDR luminance over about four decades.
    fn scene(w: usize, h: usize) -> Vec<f64> {
        let mut v = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let (fx, fy) = (x as f64, y as f64);
                let base = 10f64.powf(4.0 * fx / w as f64 - 1.0);
                let tex = 1.0 + 0.5 * (fx * 0.7).sin() * (fy * 0.45).cos();
                v.push(base * tex);
            }
        }
        v
    }

    #[test]
    fn normal_cdf_values() {
        // Φ(0) = ½; Φ(1), Φ(−3), Φ(4.5) from tables of the normal distribution.
        assert_eq!(normal_cdf(0.0), 0.5);
        assert!((normal_cdf(1.0) - 0.841_344_746_068_542_9).abs() < 1e-15);
        assert!((normal_cdf(-1.0) - 0.158_655_253_931_457_05).abs() < 1e-15);
        assert!((normal_cdf(-3.0) - 1.349_898_031_630_094_6e-3).abs() < 1e-15);
        assert!((normal_cdf(-4.5) - 3.397_673_124_730_062e-6).abs() < 1e-19);
        assert!((normal_cdf(2.0) - 0.977_249_868_051_820_8).abs() < 1e-15);
        // Both branches of erfc meet at t = 3: erfc(3) = 2.209049699858544e-5.
        assert!((erfc_nonneg(3.0) - 2.209_049_699_858_544e-5).abs() < 1e-18);
        assert!((erfc_nonneg(2.999_999_999) - 2.209_049_699_858_544e-5).abs() < 1e-12);
        assert_eq!(normal_cdf(1e12), 1.0);
        assert_eq!(normal_cdf(-1e12), 0.0);
    }

    #[test]
    fn csf_and_thresholds() {
        // CSF(16) = 260·1.8432·exp(−1.824^1.1) = 260·1.8432·0.14412 = 69.07;
        // u = 128/(1.4·69.07) = 1.3238.
        assert!((csf(16.0) - 69.07).abs() < 0.01, "{}", csf(16.0));
        assert!((visibility_threshold(16.0) - 1.3238).abs() < 1e-3);
        // CSF(1) = 260·0.1332·exp(−0.114^1.1) = 260·0.1332·0.91243 = 31.60.
        assert!((csf(1.0) - 31.60).abs() < 0.01, "{}", csf(1.0));
    }

    #[test]
    fn window_is_normalised_gaussian() {
        let g = window_1d();
        assert!((g.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        // Ratio centre/edge = exp(25/4.5).
        assert!((g[5] / g[0] - (25.0f64 / 4.5).exp()).abs() < 1e-9);
    }

    #[test]
    fn downsample_repeats_the_odd_edge() {
        // 3×3: [[1,2,3],[4,5,6],[7,8,9]] → [[(1+2+4+5)/4, (3+3+6+6)/4], [(7+8+7+8)/4, 9]].
        let img: Vec<f64> = (1..=9).map(f64::from).collect();
        let (d, w, h) = downsample(&img, 3, 3);
        assert_eq!((w, h), (2, 2));
        assert_eq!(d, vec![3.0, 4.5, 7.5, 9.0]);
    }

    #[test]
    fn naturalness_peaks_at_the_stated_mean_and_deviation() {
        // The mode of Beta(4.4, 10.1) is (α − 1)/(α + β − 2) = 3.4/12.5 = 0.272, so the peak
        // is at σ̄ = 64.29·0.272 = 17.487 (the "3.4/13.5" is an arithmetic slip).
        let mode_sd = NATURAL_SIGMA_SCALE * 3.4 / 12.5;
        assert!((naturalness(115.94, mode_sd) - 1.0).abs() < 1e-12);
        for (m, s) in [
            (110.0, mode_sd),
            (121.0, mode_sd),
            (115.94, mode_sd * 0.95),
            (115.94, mode_sd * 1.05),
        ] {
            assert!(naturalness(m, s) < 1.0 - 1e-4, "{m} {s}");
        }
        // One standard deviation off the mean: P_m = exp(−½).
        let one_sd = naturalness(115.94 + 27.99, mode_sd);
        assert!((one_sd - (-0.5f64).exp()).abs() < 1e-12);
        assert_eq!(contrast_naturalness(0.0), 0.0);
        assert_eq!(contrast_naturalness(64.29), 0.0);
    }

    #[test]
    fn naturalness_of_an_image_built_at_the_peak() {
        // 121×121 = 11×11 whole blocks, each 115.94 + σ·z with z of mean 0 and sample
        // standard deviation 1: mean and σ̄ are exactly the peak, so N = 1.
        let sd = NATURAL_SIGMA_SCALE * 3.4 / 12.5;
        let z: Vec<f64> = (0..121)
            .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let mz = z.iter().sum::<f64>() / 121.0;
        let szz = (z.iter().map(|v| (v - mz) * (v - mz)).sum::<f64>() / 120.0).sqrt();
        let (w, h) = (121, 121);
        let mut img = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let k = (y % 11) * 11 + x % 11;
                img[y * w + x] = 115.94 + sd * (z[k] - mz) / szz;
            }
        }
        let (m, s) = ldr_statistics(&img, w, h);
        assert!(
            (m - 115.94).abs() < 1e-9 && (s - sd).abs() < 1e-9,
            "{m} {s}"
        );
        assert!((naturalness(m, s) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn partial_blocks_are_zero_padded_and_weighted() {
        // 12×11: a whole block of 10s (σ = 0, 121 pixels) and an 1×11 partial block of 10s
        // padded with 110 zeros: mean 110/121, ss = 11·(10 − m)² + 110·m², σ = √(ss/120),
        // weighted by 11 of 132 pixels.
        let img = vec![10.0; 12 * 11];
        let (_, s) = ldr_statistics(&img, 12, 11);
        let m = 110.0 / 121.0;
        let sd = ((11.0 * (10.0 - m) * (10.0 - m) + 110.0 * m * m) / 120.0f64).sqrt();
        assert!((s - sd * 11.0 / 132.0).abs() < 1e-12);
    }

    #[test]
    fn monotone_mapping_keeps_structure() {
        let (w, h) = (176, 168);
        let hdr = scene(w, h);
        let max = hdr.iter().cloned().fold(0.0, f64::max);
        let ldr: Vec<f64> = hdr
            .iter()
            .map(|&v| (255.0 * (v / max).powf(0.25)).round())
            .collect();
        let t = tmqi(&hdr, &ldr, w, h).unwrap();
        assert!(t.s > 0.95, "{t:?}");
        assert!((0.0..=1.0).contains(&t.q));
    }

    #[test]
    fn shuffled_pixels_lose_structure() {
        let (w, h) = (176, 168);
        let hdr = scene(w, h);
        let max = hdr.iter().cloned().fold(0.0, f64::max);
        let mut ldr: Vec<f64> = hdr
            .iter()
            .map(|&v| (255.0 * (v / max).powf(0.25)).round())
            .collect();
        let mut seed = 3;
        for i in (1..ldr.len()).rev() {
            let j = (lcg(&mut seed) * (i + 1) as f64) as usize;
            ldr.swap(i, j);
        }
        let t = tmqi(&hdr, &ldr, w, h).unwrap();
        assert!(t.s < 0.3, "{t:?}");
    }

    #[test]
    fn quality_stays_in_the_unit_interval() {
        let mut seed = 11;
        for case in 0..6 {
            let (w, h) = (161 + case * 3, 161 + case);
            let hdr: Vec<f64> = (0..w * h).map(|_| lcg(&mut seed).powi(3) * 1e4).collect();
            let ldr: Vec<f64> = (0..w * h)
                .map(|i| match case % 3 {
                    0 => (lcg(&mut seed) * 255.0).round(),
                    1 => 255.0 - (hdr[i] / 1e4).powf(0.3) * 255.0,
                    _ => 0.0,
                })
                .collect();
            let t = tmqi(&hdr, &ldr, w, h).unwrap();
            for v in [t.q, t.s, t.n] {
                assert!((0.0..=1.0).contains(&v), "case {case}: {t:?}");
            }
        }
    }

    #[test]
    fn errors_are_clear() {
        let v = vec![1.0; 160 * 200];
        assert!(matches!(
            tmqi(&v, &v, 160, 200),
            Err(TmqiError::TooSmall { min: 161, .. })
        ));
        let v = vec![1.0; 161 * 161];
        assert!(matches!(
            tmqi(&v, &v, 161, 161),
            Err(TmqiError::ConstantHdr(_))
        ));
        assert!(matches!(
            tmqi(&v, &v[1..], 161, 161),
            Err(TmqiError::InvalidBuffer(_))
        ));
        let mut big = v.clone();
        big[0] = 1e10;
        assert!(matches!(
            tmqi(&big, &v, 161, 161),
            Err(TmqiError::RangeTooLarge(_))
        ));
        assert!(TmqiError::TooSmall {
            width: 1,
            height: 2,
            min: 161
        }
        .to_string()
        .contains("161×161"));
    }
}
