//! Temporal filtering of per-frame estimates, so that an animation's displayed brightness
//! changes smoothly from frame to frame (paper section 1).
//!
//! The filtered quantities are `ln Lwa` and `ln T⁻¹(W)` (the physical white), as the
//! specification says; each frame is then mapped with the curve of the filtered `Lwa` and the
//! Reinhard white `W = T(filtered physical white)` under that curve. Two filters, both
//! exponential with time constant `τ` seconds at `fps` frames a second
//! (`α = 1 − exp(−1 / (fps · τ))`):
//!
//! - [`FilterKind::ZeroLag`] for offline sequences: a forward pass then a backward pass over
//!   the forward result (`filtfilt`). A steady trend passes without delay; a change is
//!   smoothed symmetrically around the frame where it happens.
//! - [`FilterKind::Causal`]: the forward pass only, using past frames alone, like eye
//!   adaptation (a step is followed with time constant `τ`); for live use.
//!
//! A sequence of one frame is returned unchanged.

use crate::curve::Curve;
use crate::{Estimate, Params};

/// Which filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FilterKind {
    /// Forward-backward exponential smoothing: no lag, needs every frame.
    ZeroLag,
    /// Forward exponential smoothing: past frames only.
    Causal,
}

/// A temporal filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TemporalFilter {
    /// The filter.
    pub kind: FilterKind,
    /// Frames per second.
    pub fps: f64,
    /// Time constant in seconds (0 disables the filter).
    pub time_constant: f64,
}

impl Default for TemporalFilter {
    fn default() -> Self {
        TemporalFilter {
            kind: FilterKind::ZeroLag,
            fps: 24.0,
            time_constant: 0.5,
        }
    }
}

/// Whites above this many display units map like an infinite one (`x / W²` below 10⁻¹²
/// for every displayable `x`); infinite physical whites are filtered as this value.
const WHITE_CAP: f64 = 1e6;

impl TemporalFilter {
    /// The smoothing factor `α` per frame.
    pub fn alpha(&self) -> f64 {
        if self.time_constant <= 0.0 || !self.time_constant.is_finite() {
            1.0
        } else {
            1.0 - (-1.0 / (self.fps * self.time_constant)).exp()
        }
    }

    /// Filters one series of values.
    ///
    /// The zero-lag filter runs over the series padded at both ends with its local trend (see
    /// `pad_with_trend`), then drops the padding: without it, the forward pass starts at the
    /// first value and the backward pass at the forward pass's lagging last value, so a series
    /// that rises or falls at an end comes out up to a fifth of its range off there.
    pub fn filter(&self, x: &[f64]) -> Vec<f64> {
        let a = self.alpha();
        if self.kind == FilterKind::Causal || x.len() < 2 || a >= 1.0 {
            return forward(x, a);
        }
        let (padded, pad) = pad_with_trend(x, a);
        let mut y = forward(&padded, a);
        for i in (0..y.len() - 1).rev() {
            y[i] = y[i + 1] + a * (y[i] - y[i + 1]);
        }
        y[pad..pad + x.len()].to_vec()
    }

    /// The estimates each frame is mapped with. `estimates` are the frames' own, in order.
    pub fn apply(&self, estimates: &[Estimate], params: &Params) -> Vec<Estimate> {
        if estimates.len() < 2 {
            return estimates.to_vec();
        }
        let log_a: Vec<f64> = estimates.iter().map(|e| e.adaptation.ln()).collect();
        let log_w: Vec<f64> = estimates
            .iter()
            .map(|e| physical_white(e, params).ln())
            .collect();
        let (fa, fw) = (self.filter(&log_a), self.filter(&log_w));
        estimates
            .iter()
            .zip(fa.iter().zip(&fw))
            .map(|(e, (&a, &w))| with_white(e, a.exp(), w.exp(), params))
            .collect()
    }
}

impl TemporalFilter {
    /// Whether a frame's filtered estimate depends on the frames before it only: the causal
    /// filter, or any filter with `α ≥ 1` (no smoothing: `time_constant` 0). Such a filter
    /// runs one frame at a time ([`TemporalFilter::causal`]), so a video needs one pass.
    pub fn is_causal(&self) -> bool {
        self.kind == FilterKind::Causal || self.alpha() >= 1.0
    }

    /// The filter one frame at a time, when [`TemporalFilter::is_causal`].
    pub fn causal(&self, params: &Params) -> Option<CausalFilter> {
        self.is_causal().then(|| CausalFilter {
            alpha: self.alpha(),
            params: params.clone(),
            last: None,
        })
    }
}

/// [`TemporalFilter::apply`] one frame at a time, for a causal filter: [`CausalFilter::push`]
/// gives each frame exactly what `apply` gives it over the whole series, when the series has
/// two frames or more (`apply` leaves a single frame as it is; the caller that does not yet
/// know the length holds the first frame back until the second comes).
#[derive(Debug, Clone)]
pub struct CausalFilter {
    alpha: f64,
    params: Params,
    /// The filtered ln Lwa and ln W of the last frame.
    last: Option<(f64, f64)>,
}

impl CausalFilter {
    /// The next frame's filtered estimate, from its own (`e`) and the frames before it.
    pub fn push(&mut self, e: &Estimate) -> Estimate {
        let a = self.alpha;
        let x = (e.adaptation.ln(), physical_white(e, &self.params).ln());
        // `forward`'s step, the same operations.
        let y = match self.last {
            None => x,
            Some((ya, yw)) => (ya + a * (x.0 - ya), yw + a * (x.1 - yw)),
        };
        self.last = Some(y);
        with_white(e, y.0.exp(), y.1.exp(), &self.params)
    }
}

/// The forward exponential pass, starting at the first value.
fn forward(x: &[f64], a: f64) -> Vec<f64> {
    let mut y = x.to_vec();
    for i in 1..y.len() {
        y[i] = y[i - 1] + a * (x[i] - y[i - 1]);
    }
    y
}

/// `x` extended at each end by `⌈10/α⌉` values (ten time constants: what the two passes
/// start from at the far ends of the padding weighs e⁻¹⁰ ≈ 5 · 10⁻⁵ at the real ends) on the
/// least-squares line through the
/// `⌈1/α⌉` values nearest that end (one time constant; all of them for a shorter series).
/// Returns the padded series and the padding length.
///
/// The usual padding of zero-phase filters (scipy's `filtfilt`: an odd reflection about the
/// end value, 6 values for a first-order filter) leaves 2–3 % of a steady trend's range at
/// the ends for the time constants used here, and pivots on the last frame alone, so one
/// odd frame there tilts the whole end. A fitted line continues a linear trend exactly and
/// averages a flicker at the end into its mean.
fn pad_with_trend(x: &[f64], a: f64) -> (Vec<f64>, usize) {
    let n = x.len();
    let pad = ((10.0 / a).ceil() as usize).clamp(1, 1_000_000);
    let fit = ((1.0 / a).ceil() as usize).clamp(2, n);
    // The line through `vals` at positions 0..m: (value at 0, slope per frame).
    let line = |vals: &mut dyn Iterator<Item = f64>| -> (f64, f64) {
        let v: Vec<f64> = vals.collect();
        let m = v.len() as f64;
        let tm = (m - 1.0) / 2.0;
        let vm = v.iter().sum::<f64>() / m;
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for (t, &y) in v.iter().enumerate() {
            let dt = t as f64 - tm;
            sxy += dt * (y - vm);
            sxx += dt * dt;
        }
        let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
        (vm - slope * tm, slope)
    };
    // Counted from each end outwards: position 0 is the end frame itself.
    let (a0, s0) = line(&mut x[..fit].iter().copied());
    let (a1, s1) = line(&mut x[n - fit..].iter().rev().copied());
    let mut out = Vec::with_capacity(n + 2 * pad);
    out.extend((1..=pad).rev().map(|k| a0 - s0 * k as f64));
    out.extend_from_slice(x);
    out.extend((1..=pad).map(|k| a1 - s1 * k as f64));
    (out, pad)
}

/// `T⁻¹(W)`, with an infinite white taken as [`WHITE_CAP`] display units.
fn physical_white(e: &Estimate, params: &Params) -> f64 {
    if e.reinhard_white.is_finite() && e.reinhard_white <= WHITE_CAP {
        e.white_physical
    } else {
        Curve::new(e.adaptation, params).inverse(WHITE_CAP)
    }
}

/// `e` with adaptation `lwa` and physical white `white`: the curve's values and `W` follow.
fn with_white(e: &Estimate, lwa: f64, white: f64, params: &Params) -> Estimate {
    let curve = Curve::new(lwa, params);
    let w = curve.apply(white);
    let (w, white) = if w >= WHITE_CAP * (1.0 - 1e-9) {
        (f64::INFINITY, f64::INFINITY)
    } else {
        (w, white)
    };
    Estimate {
        adaptation: lwa,
        reinhard_white: w,
        white_physical: white,
        white_display_initial: curve.apply(e.white_initial),
        gamma_w: curve.gamma_w,
        gamma_d: curve.gamma_d,
        multiplier: curve.multiplier,
        ..e.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alpha_from_time_constant() {
        // τ = 0.5 s at 24 fps: α = 1 − exp(−1/12) = 0.0799556.
        let f = TemporalFilter::default();
        assert!((f.alpha() - 0.079_955_6).abs() < 1e-7);
        assert_eq!(
            TemporalFilter {
                time_constant: 0.0,
                ..f
            }
            .alpha(),
            1.0
        );
    }

    #[test]
    fn zero_lag_passes_a_ramp_without_delay_and_causal_lags() {
        let x: Vec<f64> = (0..200).map(|i| i as f64 * 0.01).collect();
        let zl = TemporalFilter::default().filter(&x);
        let c = TemporalFilter {
            kind: FilterKind::Causal,
            ..Default::default()
        }
        .filter(&x);
        // Interior frames (away from the ends by more than 5 τ = 60 frames): no delay.
        for i in 60..140 {
            assert!(
                (zl[i] - x[i]).abs() < 1e-3,
                "frame {i}: {} vs {}",
                zl[i],
                x[i]
            );
        }
        // Causal: steady-state lag (1 − α)/α · slope = 11.5 frames × 0.01 = 0.115.
        let lag =
            (1.0 - TemporalFilter::default().alpha()) / TemporalFilter::default().alpha() * 0.01;
        assert!(
            (x[150] - c[150] - lag).abs() < 1e-4,
            "{} vs {lag}",
            x[150] - c[150]
        );
    }

    /// The largest error of the zero-lag filter over `x`, in fractions of `x`'s range.
    fn worst_error(x: &[f64]) -> (f64, usize) {
        let y = TemporalFilter::default().filter(x);
        let lo = x.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        y.iter()
            .zip(x)
            .map(|(a, b)| (a - b).abs() / (hi - lo))
            .enumerate()
            .fold((0.0, 0), |m, (i, e)| if e > m.0 { (e, i) } else { m })
    }

    #[test]
    fn zero_lag_follows_trends_to_both_ends() {
        // ln Lwa trends over 200 frames (8.3 s at 24 fps), rising and falling, linear and
        // curved: each frame within 2 % of the range, the ends included. (Without the
        // padding the ends miss by up to 12 %, with scipy's odd padding by up to 7 %.) A trend
        // curved within a few time constants cannot pass: the smoothing itself biases a
        // quadratic by c·σ², σ² = 2(1 − α)/α² ≈ 288 frames² here (23 % of the range over 36
        // frames).
        let n = 200;
        type Shape = (&'static str, fn(f64) -> f64);
        let shapes: [Shape; 4] = [
            ("linear", |u| u),
            ("quadratic", |u| u * u),
            ("smoothstep", |u| u * u * (3.0 - 2.0 * u)),
            ("exp", |u| (2.0 * u).exp()),
        ];
        for (name, f) in shapes {
            for reversed in [false, true] {
                for scale in [1.5, -7.0] {
                    let x: Vec<f64> = (0..n)
                        .map(|i| {
                            let u = i as f64 / (n - 1) as f64;
                            scale * f(if reversed { 1.0 - u } else { u })
                        })
                        .collect();
                    let (e, at) = worst_error(&x);
                    assert!(
                        e < 0.02,
                        "{name} reversed {reversed} scale {scale}: {e} at frame {at}"
                    );
                }
            }
        }
        // A linear trend passes exactly, the ends included, short sequences too (the issue's
        // 36 frames of a scene brightening 4.5×).
        for n in [36, 200] {
            let x: Vec<f64> = (0..n).map(|i| 2.47 + 1.5 * i as f64 / 35.0).collect();
            assert!(worst_error(&x).0 < 1e-4, "linear n={n}");
        }
    }

    #[test]
    fn zero_lag_ends_hold_a_flicker_to_its_mean() {
        // A light blinking every other frame: the ends stay near the mean as the middle does.
        for n in [7usize, 36, 101] {
            let blink: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 1.0 } else { 0.0 }).collect();
            let y = TemporalFilter::default().filter(&blink);
            let swing = y
                .windows(2)
                .map(|w| (w[1] - w[0]).abs())
                .fold(0.0, f64::max);
            assert!(swing < 0.05, "n={n}: swing {swing}");
            assert!(y.iter().all(|v| (v - 0.5).abs() < 0.1), "n={n}: {y:?}");
        }
    }

    #[test]
    fn constant_series_is_unchanged_and_alternation_is_damped() {
        let x = vec![2.5; 30];
        assert!(TemporalFilter::default()
            .filter(&x)
            .iter()
            .all(|&v| (v - 2.5).abs() < 1e-12));
        let blink: Vec<f64> = (0..100)
            .map(|i| if i % 2 == 0 { 1.0 } else { 0.0 })
            .collect();
        let y = TemporalFilter::default().filter(&blink);
        let swing = y[40..60]
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max);
        // An alternation of amplitude 1 keeps a swing of about α²/(2 − α)² ≈ 0.2 %.
        assert!(swing < 0.01, "{swing}");
    }

    #[test]
    fn the_causal_filter_one_frame_at_a_time_is_apply_over_the_series() {
        // A rising, flickering series of estimates with finite and infinite white points.
        let params = Params::default();
        let series: Vec<Estimate> = (0..40)
            .map(|i| {
                let l = 50.0 * (1.0 + 0.05 * i as f64) * (1.0 + 0.2 * (i as f64 * 1.3).sin());
                let img: Vec<f32> = (0..64 * 64 * 3)
                    .map(|k| (l * (1.0 + (k % 17) as f64 / 4.0)) as f32 / 179.0)
                    .collect();
                let mut img = img;
                if i % 7 == 3 {
                    img[..3].fill(1e6);
                }
                let view = crate::ImageView::new(&img, 64, 64, 3).unwrap();
                crate::estimate(&view, &params, None).unwrap()
            })
            .collect();
        for filter in [
            TemporalFilter {
                kind: FilterKind::Causal,
                ..Default::default()
            },
            TemporalFilter {
                kind: FilterKind::Causal,
                fps: 60.0,
                time_constant: 2.0,
            },
            // No smoothing, either kind.
            TemporalFilter {
                time_constant: 0.0,
                ..Default::default()
            },
        ] {
            assert!(filter.is_causal());
            for n in [2, 3, 17, 40] {
                let want = filter.apply(&series[..n], &params);
                let mut c = filter.causal(&params).unwrap();
                let got: Vec<Estimate> = series[..n].iter().map(|e| c.push(e)).collect();
                assert_eq!(got, want, "{filter:?}, {n} frames");
            }
        }
        let zero_lag = TemporalFilter::default();
        assert!(!zero_lag.is_causal() && zero_lag.causal(&params).is_none());
    }
}
