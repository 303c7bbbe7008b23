use crate::curve::{fine_tuned_white, Curve};
use crate::{CoreError, ImageView, Params, DEFAULT_LUMINANCE_SCALE};
use serde::{Deserialize, Serialize};

/// The sparse sampling grid of section 3: step `s = round(1/sqrt(fraction))` in x and y,
/// first sample at `s/2` (integer division).
///
/// An axis shorter than `s/2 + 1` pixels gets one sample, at its middle (`len / 2`), so every
/// non-empty image has at least one sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SampleGrid {
    /// The step `s` between samples, in pixels, on both axes.
    pub step: usize,
    /// The first sampled column.
    pub x0: usize,
    /// The first sampled row.
    pub y0: usize,
    /// Number of sampled columns.
    pub columns: usize,
    /// Number of sampled rows.
    pub rows: usize,
}

impl SampleGrid {
    /// The grid for a `width × height` image with step `step`.
    pub fn new(width: usize, height: usize, step: usize) -> Self {
        let step = step.max(1);
        let axis = |len: usize| {
            let first = step / 2;
            if first < len {
                (first, (len - first).div_ceil(step))
            } else {
                (len / 2, 1)
            }
        };
        let (x0, columns) = axis(width);
        let (y0, rows) = axis(height);
        SampleGrid {
            step,
            x0,
            y0,
            columns,
            rows,
        }
    }

    /// Whether row `y` holds samples.
    pub fn has_row(&self, y: usize) -> bool {
        y >= self.y0
            && (y - self.y0).is_multiple_of(self.step)
            && (y - self.y0) / self.step < self.rows
    }

    /// The sampled rows, top to bottom.
    pub fn row_indices(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.rows).map(move |i| self.y0 + i * self.step)
    }

    /// Total number of samples.
    pub fn len(&self) -> usize {
        self.rows * self.columns
    }

    /// Whether the grid is empty (never, for a non-empty image).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// What the estimation found (section 3), with everything needed to reproduce the mapping.
///
/// Luminances are world luminances in cd/m²; `reinhard_white` is in display units.
/// Infinite values (`reinhard_white`, `white_physical` when no finite white reaches
/// `white_display`) are written as `null` in JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// `k`, cd/m² per unit of the input, as used.
    pub luminance_scale: f64,
    /// `Lwa` of stage 1: eq. 2 over all samples.
    pub adaptation_initial: f64,
    /// `Lwa` after dark exclusion (stage 2): the adaptation the curve uses.
    pub adaptation: f64,
    /// `Lwhite0`: the `white_percentile` of the sample luminances.
    pub white_initial: f64,
    /// `Lt = min(Lwa₁ / 20, Lwhite0 / 100)`: samples below it were excluded in stage 2.
    pub dark_threshold: f64,
    /// `T(Lwhite0)`, the display value of the initial white before compression.
    pub white_display_initial: f64,
    /// `W` of eq. 6, fine-tuned so that `R(T(Lwhite0); W) = white_display`.
    #[serde(with = "infinite_as_null")]
    pub reinhard_white: f64,
    /// `T⁻¹(W)`: the world luminance that eq. 1 maps to `W`, in cd/m².
    #[serde(with = "infinite_as_null")]
    pub white_physical: f64,
    /// `γw = γ(Lwa)` (eq. 3).
    pub gamma_w: f64,
    /// `γd = γ(Lda)` (eq. 3).
    pub gamma_d: f64,
    /// `m` of eq. 4.
    pub multiplier: f64,
    /// The grid step in pixels.
    pub grid_step: usize,
    /// Samples taken.
    pub samples: usize,
    /// Samples at or above `Lt`, used in stage 2.
    pub samples_used: usize,
    /// Samples below `Lt`, excluded in stage 2.
    pub samples_excluded: usize,
    /// Samples with a NaN or infinite component (treated as 0).
    pub nonfinite_samples: usize,
    /// Samples with a negative component (treated as 0).
    pub negative_samples: usize,
    /// Whether `adaptation` was given rather than estimated.
    pub adaptation_fixed: bool,
    /// Whether `white_initial` was given rather than estimated.
    pub white_fixed: bool,
    /// Whether `Lwhite0` and the stage-2 `Lwa` came from a log histogram, because there were
    /// more than 2¹⁸ samples (see [`Sampler`]); `false`: exact.
    #[serde(default)]
    pub histogram: bool,
}

impl Estimate {
    /// The curve of eq. 1–4 for this estimate.
    pub fn curve(&self, params: &Params) -> Curve {
        Curve::new(self.adaptation, params)
    }

    /// Parameters that reproduce this estimate exactly without sampling: `params` with
    /// `adaptation`, `white` and `luminance_scale` fixed to the estimated values.
    pub fn fixed_params(&self, params: &Params) -> Params {
        Params {
            adaptation: Some(self.adaptation),
            white: Some(self.white_initial),
            luminance_scale: Some(self.luminance_scale),
            ..params.clone()
        }
    }
}

mod infinite_as_null {
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
    }
}

/// A component as the operator sees it: NaN, ±∞ and negative values are 0.
#[inline]
pub(crate) fn sanitize(c: f32) -> f32 {
    if c > 0.0 && c < f32::INFINITY {
        c
    } else {
        0.0
    }
}

/// Samples kept exactly up to this count; beyond it, in a [`LogHistogram`], so that memory
/// stays constant however large the image (2¹⁸ samples: 26 megapixels at the default 1 %).
const EXACT_SAMPLES: usize = 1 << 18;
/// Bins of the log histogram.
const BINS: usize = 1 << 16;

/// The sample luminances: exact, or binned once there are too many.
#[derive(Debug, Clone)]
enum Store {
    Exact(Vec<f64>),
    Hist(Box<LogHistogram>),
}

/// A histogram of `ln(L + offset)` over the range the first [`EXACT_SAMPLES`] samples span
/// (widened by 1 each side; values outside land in the end bins), keeping per bin the count
/// and the exact sum of the logs. The log-mean over all samples stays exact; over the samples
/// `≥ Lt` it is exact but for the one bin that holds `Lt` (counted whole when its mean is
/// `≥ ln(Lt + offset)`); the percentile is the log-mean of the bin that holds its rank. For
/// natural images both are within 0.1 % of the exact values (tested).
#[derive(Debug, Clone)]
struct LogHistogram {
    lo: f64,
    inv_step: f64,
    count: Vec<u32>,
    sum: Vec<f64>,
    n: usize,
    total: f64,
}

impl LogHistogram {
    fn from_exact(values: &[f64], off: f64) -> Self {
        let logs = values.iter().map(|&l| (l + off).ln());
        let (lo, hi) = logs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        let (lo, hi) = if lo.is_finite() {
            (lo - 1.0, hi + 1.0)
        } else {
            (off.ln() - 1.0, off.ln() + 1.0)
        };
        let mut h = LogHistogram {
            lo,
            inv_step: BINS as f64 / (hi - lo),
            count: vec![0; BINS],
            sum: vec![0.0; BINS],
            n: 0,
            total: 0.0,
        };
        for &l in values {
            h.push_log((l + off).ln());
        }
        h
    }

    fn push_log(&mut self, v: f64) {
        let b = (((v - self.lo) * self.inv_step) as isize).clamp(0, BINS as isize - 1) as usize;
        self.count[b] += 1;
        self.sum[b] += v;
        self.n += 1;
        self.total += v;
    }
}

impl Store {
    fn len(&self) -> usize {
        match self {
            Store::Exact(v) => v.len(),
            Store::Hist(h) => h.n,
        }
    }

    fn push(&mut self, l: f64, off: f64) {
        match self {
            Store::Exact(v) if v.len() < EXACT_SAMPLES => v.push(l),
            Store::Exact(v) => {
                let mut h = LogHistogram::from_exact(v, off);
                h.push_log((l + off).ln());
                *self = Store::Hist(Box::new(h));
            }
            Store::Hist(h) => h.push_log((l + off).ln()),
        }
    }

    /// `exp(mean(ln(L + off)))` over the samples `L ≥ threshold`, and their count; `None`
    /// when there are none (eq. 2).
    fn log_mean_at_least(&self, off: f64, threshold: f64) -> Option<(f64, usize)> {
        let (sum, n) = match self {
            Store::Exact(v) => v
                .iter()
                .filter(|&&l| l >= threshold)
                .fold((0.0, 0usize), |(s, n), &l| (s + (l + off).ln(), n + 1)),
            Store::Hist(h) if threshold == f64::NEG_INFINITY => (h.total, h.n),
            Store::Hist(h) => {
                let t = (threshold + off).ln();
                h.count
                    .iter()
                    .zip(&h.sum)
                    .filter(|(&c, &s)| c > 0 && s / f64::from(c) >= t)
                    .fold((0.0, 0usize), |(acc, n), (&c, &s)| {
                        (acc + s, n + c as usize)
                    })
            }
        };
        (n > 0).then(|| ((sum / n as f64).exp(), n))
    }

    /// The sample of 0-based rank `idx` in ascending order.
    fn value_at(&mut self, idx: usize, off: f64) -> f64 {
        match self {
            Store::Exact(v) => *v.select_nth_unstable_by(idx, f64::total_cmp).1,
            Store::Hist(h) => {
                let mut seen = 0usize;
                for (&c, &s) in h.count.iter().zip(&h.sum) {
                    seen += c as usize;
                    if seen > idx {
                        return ((s / f64::from(c)).exp() - off).max(0.0);
                    }
                }
                0.0
            }
        }
    }
}

/// Streaming parameter estimation: show it the rows it wants, in any order, then
/// [`Sampler::finish`].
#[derive(Debug, Clone)]
pub struct Sampler {
    params: Params,
    width: usize,
    height: usize,
    grid: SampleGrid,
    scale: f64,
    samples: Store,
    nonfinite: usize,
    negative: usize,
}

impl Sampler {
    /// A sampler for a `width × height` image. `file_scale` is the luminance scale the file
    /// states (used unless `params.luminance_scale` is set; 179 when neither is).
    pub fn new(
        width: usize,
        height: usize,
        params: &Params,
        file_scale: Option<f64>,
    ) -> Result<Self, CoreError> {
        params.validate()?;
        if width == 0 || height == 0 {
            return Err(CoreError::InvalidBuffer(format!(
                "empty image ({width}×{height})"
            )));
        }
        let scale = match params.luminance_scale.or(file_scale) {
            Some(k) if k.is_finite() && k > 0.0 => k,
            Some(k) => {
                return Err(CoreError::InvalidParam {
                    name: "luminance_scale",
                    value: k,
                    expected: "> 0 cd/m² per unit",
                })
            }
            None => DEFAULT_LUMINANCE_SCALE,
        };
        let needs_samples = params.adaptation.is_none() || params.white.is_none();
        let grid = SampleGrid::new(width, height, params.grid_step());
        let samples = Store::Exact(Vec::with_capacity(if needs_samples {
            grid.len().min(EXACT_SAMPLES)
        } else {
            0
        }));
        Ok(Sampler {
            params: params.clone(),
            width,
            height,
            grid,
            scale,
            samples,
            nonfinite: 0,
            negative: 0,
        })
    }

    /// The sampling grid.
    pub fn grid(&self) -> &SampleGrid {
        &self.grid
    }

    /// The luminance scale `k` in use.
    pub fn luminance_scale(&self) -> f64 {
        self.scale
    }

    /// Whether row `y` must be shown to [`Sampler::push_row`]. False for every row when
    /// both `adaptation` and `white` are fixed.
    pub fn wants_row(&self, y: usize) -> bool {
        (self.params.adaptation.is_none() || self.params.white.is_none()) && self.grid.has_row(y)
    }

    /// [`Sampler::wants_row`] as a standalone function, for readers told in advance which
    /// rows will be read (`hdrtm_io::RowReader::announce_rows`).
    pub fn row_filter(&self) -> impl Fn(usize) -> bool + Send + Sync + 'static {
        let needed = self.params.adaptation.is_none() || self.params.white.is_none();
        let grid = self.grid;
        move |y| needed && grid.has_row(y)
    }

    /// Takes the samples of row `y` (`width × channels` values, RGB or RGBA). Rows that
    /// [`Sampler::wants_row`] declines are ignored.
    pub fn push_row(&mut self, y: usize, row: &[f32], channels: usize) -> Result<(), CoreError> {
        if channels != 3 && channels != 4 {
            return Err(CoreError::InvalidBuffer(format!(
                "{channels} channels, expected 3 or 4"
            )));
        }
        if row.len() != self.width * channels {
            return Err(CoreError::InvalidBuffer(format!(
                "row of {} values, expected {}×{channels}",
                row.len(),
                self.width
            )));
        }
        if !self.wants_row(y) {
            return Ok(());
        }
        let [wr, wg, wb] = self.params.luminance_weights;
        for i in 0..self.grid.columns {
            let x = self.grid.x0 + i * self.grid.step;
            let px = &row[x * channels..x * channels + 3];
            if px.iter().any(|c| !c.is_finite()) {
                self.nonfinite += 1;
            }
            if px.iter().any(|&c| c < 0.0) {
                self.negative += 1;
            }
            let [r, g, b] = [sanitize(px[0]), sanitize(px[1]), sanitize(px[2])].map(f64::from);
            self.samples.push(
                self.scale * (wr * r + wg * g + wb * b),
                self.params.log_offset,
            );
        }
        Ok(())
    }

    /// Runs the two estimation stages and the white fine-tuning over the samples taken.
    ///
    /// With no samples (a caller that skipped rows it was asked for) the estimate is that of
    /// an all-black image: `Lwa` = the log offset, `Lwhite0` = 0, `W` = ∞.
    pub fn finish(self) -> Estimate {
        let p = &self.params;
        let off = p.log_offset;
        let mut store = self.samples;
        let samples = store.len();
        let histogram = matches!(store, Store::Hist(_));

        // Stage 1 (eq. 2 and the percentile white).
        let lwa1 = match p.adaptation {
            Some(a) => a,
            None => store
                .log_mean_at_least(off, f64::NEG_INFINITY)
                .map_or(off, |(m, _)| m),
        };
        let white_initial = match p.white {
            Some(w) => w,
            None if samples == 0 => 0.0,
            None => {
                let rank = ((p.white_percentile / 100.0) * samples as f64).ceil() as usize;
                store.value_at(rank.saturating_sub(1).min(samples - 1), off)
            }
        };

        // Stage 2: dark exclusion.
        let threshold =
            (lwa1 / p.dark_adaptation_divisor).min(white_initial / p.dark_white_divisor);
        let (adaptation, used) = match p.adaptation {
            Some(a) => (a, samples),
            None => store.log_mean_at_least(off, threshold).unwrap_or((lwa1, 0)),
        };

        // White fine-tuning: R(T(Lwhite0); W) = Ldwt.
        let curve = Curve::new(adaptation, p);
        let white_display_initial = curve.apply(white_initial);
        let reinhard_white = fine_tuned_white(white_display_initial, p.white_display);
        Estimate {
            width: self.width,
            height: self.height,
            luminance_scale: self.scale,
            adaptation_initial: lwa1,
            adaptation,
            white_initial,
            dark_threshold: threshold,
            white_display_initial,
            reinhard_white,
            white_physical: curve.inverse(reinhard_white),
            gamma_w: curve.gamma_w,
            gamma_d: curve.gamma_d,
            multiplier: curve.multiplier,
            grid_step: self.grid.step,
            samples,
            samples_used: used,
            samples_excluded: samples - used,
            nonfinite_samples: self.nonfinite,
            negative_samples: self.negative,
            adaptation_fixed: p.adaptation.is_some(),
            white_fixed: p.white.is_some(),
            histogram,
        }
    }
}

/// Estimates the parameters of an image held in memory (see [`Sampler`]).
pub fn estimate(
    image: &ImageView<'_>,
    params: &Params,
    file_scale: Option<f64>,
) -> Result<Estimate, CoreError> {
    let mut sampler = Sampler::new(image.width(), image.height(), params, file_scale)?;
    for y in 0..image.height() {
        if sampler.wants_row(y) {
            sampler.push_row(y, image.row(y), image.channels())?;
        }
    }
    Ok(sampler.finish())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curve::reinhard;

    fn image(width: usize, height: usize, f: impl Fn(usize, usize) -> f32) -> Vec<f32> {
        let mut v = Vec::with_capacity(width * height * 3);
        for y in 0..height {
            for x in 0..width {
                let l = f(x, y);
                v.extend_from_slice(&[l, l, l]);
            }
        }
        v
    }

    fn est(data: &[f32], w: usize, h: usize, p: &Params) -> Estimate {
        estimate(&ImageView::new(data, w, h, 3).unwrap(), p, None).unwrap()
    }

    #[test]
    fn grid_layout() {
        // Step 10 on 100×50: columns 5, 15, …, 95 (10); rows 5, 15, …, 45 (5).
        let g = SampleGrid::new(100, 50, 10);
        assert_eq!((g.x0, g.columns, g.y0, g.rows), (5, 10, 5, 5));
        assert!(g.has_row(5) && g.has_row(45) && !g.has_row(55) && !g.has_row(6) && !g.has_row(0));
        assert_eq!(g.row_indices().collect::<Vec<_>>(), vec![5, 15, 25, 35, 45]);
        // 101 wide: 5..=95 and also 105? No: 105 >= 101. (101 − 5)/10 rounded up = 10.
        assert_eq!(SampleGrid::new(101, 1, 10).columns, 10);
        // 106 wide: 5, …, 105 = 11 columns.
        assert_eq!(SampleGrid::new(106, 1, 10).columns, 11);
        // Axes shorter than the first offset get one sample in the middle.
        let g = SampleGrid::new(3, 1, 10);
        assert_eq!((g.x0, g.columns, g.y0, g.rows), (1, 1, 0, 1));
        // Step 1 samples everything.
        assert_eq!(SampleGrid::new(7, 9, 1).len(), 63);
    }

    #[test]
    fn uniform_image() {
        // Every sample has L = 179 · 0.5 · (0.252 + 0.664 + 0.084) = 89.5 cd/m²:
        // Lwa = exp(ln(89.5 + 2.3e-5)) = 89.500023, Lwhite0 = 89.5, Lt = min(4.475, 0.895).
        let d = image(200, 100, |_, _| 0.5);
        let e = est(&d, 200, 100, &Params::default());
        assert_eq!(e.samples, 20 * 10);
        assert!((e.adaptation_initial - 89.500_023).abs() < 1e-9);
        assert!((e.adaptation - 89.500_023).abs() < 1e-9);
        assert_eq!(e.white_initial, 89.5);
        assert!((e.dark_threshold - 0.895).abs() < 1e-12);
        assert_eq!(e.samples_excluded, 0);
        assert_eq!(e.luminance_scale, 179.0);
    }

    #[test]
    fn two_levels_give_the_geometric_mean() {
        // Alternate columns of samples at 1 and 100 units (k = 1 to keep numbers round):
        // Lwa = sqrt((1 + 2.3e-5)(100 + 2.3e-5)) = 10.000116.
        let p = Params {
            luminance_scale: Some(1.0),
            sample_fraction: 1.0,
            ..Params::default()
        };
        let d = image(10, 10, |x, _| if x % 2 == 0 { 1.0 } else { 100.0 });
        let e = est(&d, 10, 10, &p);
        assert!(
            (e.adaptation - 10.000_116_5).abs() < 1e-6,
            "{}",
            e.adaptation
        );
        assert!((e.white_initial - 100.0).abs() < 1e-12);
    }

    #[test]
    fn percentile_white_has_one_percent_above() {
        // 1000 samples with luminance 1..=1000: rank ceil(0.99·1000) = 990 -> value 990, and
        // exactly 10 samples (1 %) exceed it.
        let p = Params {
            luminance_scale: Some(1.0),
            sample_fraction: 1.0,
            ..Params::default()
        };
        let d = image(1000, 1, |x, _| (x + 1) as f32);
        let e = est(&d, 1000, 1, &p);
        assert_eq!(e.white_initial, 990.0);
        let p100 = Params {
            white_percentile: 100.0,
            ..p.clone()
        };
        assert_eq!(est(&d, 1000, 1, &p100).white_initial, 1000.0);
        let p0 = Params {
            white_percentile: 0.0,
            ..p
        };
        assert_eq!(est(&d, 1000, 1, &p0).white_initial, 1.0);
    }

    #[test]
    fn dark_exclusion_removes_black_samples() {
        // 90 % black, 10 % at 100 cd/m² (k = 1, every pixel sampled).
        // Stage 1: ln Lwa = 0.9·ln(2.3e-5) + 0.1·ln(100.000023) = −9.61251 + 0.46052 = −9.15199,
        // Lwa₁ = 1.06061e-4. Lwhite0 = 100 (10 % of samples are at 100).
        // Lt = min(1.06061e-4 / 20, 100 / 100) = 5.303e-6: the black samples are excluded and
        // stage 2 gives Lwa = 100.000023.
        let p = Params {
            luminance_scale: Some(1.0),
            sample_fraction: 1.0,
            ..Params::default()
        };
        let d = image(10, 10, |x, _| if x == 0 { 100.0 } else { 0.0 });
        let e = est(&d, 10, 10, &p);
        assert!(
            (e.adaptation_initial - 1.060_61e-4).abs() < 1e-9,
            "{}",
            e.adaptation_initial
        );
        assert!((e.white_initial - 100.0).abs() < 1e-12);
        assert!((e.dark_threshold - 1.060_61e-4 / 20.0).abs() < 1e-10);
        assert_eq!((e.samples_used, e.samples_excluded), (10, 90));
        assert!((e.adaptation - 100.000_023).abs() < 1e-9);
    }

    #[test]
    fn white_fine_tuning_hits_the_target() {
        for (lo, hi) in [(0.01f32, 5.0f32), (1.0, 1000.0), (0.5, 0.6), (1e-3, 1e4)] {
            let d = image(64, 64, |x, y| {
                lo + (hi - lo) * ((x * 64 + y) % 97) as f32 / 96.0
            });
            let p = Params::default();
            let e = est(&d, 64, 64, &p);
            let ld0 = e.curve(&p).apply(e.white_initial);
            if e.reinhard_white.is_finite() {
                assert!((reinhard(ld0, e.reinhard_white) - 0.98).abs() < 1e-6);
            } else {
                assert!(ld0 >= 49.0);
            }
            // The physical white maps through eq. 1 to W.
            if e.white_physical.is_finite() {
                let w = e.curve(&p).apply(e.white_physical);
                assert!((w - e.reinhard_white).abs() < 1e-9 * e.reinhard_white);
            }
        }
    }

    #[test]
    fn degenerate_images_are_defined() {
        // All black: Lwa = 2.3e-5 (exp(ln(0 + 2.3e-5))), Lwhite0 = 0, no finite white.
        let d = image(5, 5, |_, _| 0.0);
        let e = est(&d, 5, 5, &Params::default());
        assert!((e.adaptation - 2.3e-5).abs() < 1e-15);
        assert_eq!(e.white_initial, 0.0);
        assert_eq!(e.reinhard_white, f64::INFINITY);
        // 1×1.
        let e = est(&[1.0, 2.0, 3.0], 1, 1, &Params::default());
        assert_eq!(e.samples, 1);
        assert!(e.adaptation.is_finite() && e.reinhard_white > 0.0);
        // NaN, ∞ and negatives count and act as 0.
        let d = [f32::NAN, 1.0, 1.0, -1.0, 0.0, 0.0, f32::INFINITY, 0.0, 0.0];
        let p = Params {
            sample_fraction: 1.0,
            luminance_scale: Some(1.0),
            ..Params::default()
        };
        let e = est(&d, 3, 1, &p);
        assert_eq!((e.nonfinite_samples, e.negative_samples), (2, 1));
        assert!(e.adaptation.is_finite());
    }

    #[test]
    fn fixed_parameters_skip_sampling_and_reproduce() {
        let d = image(50, 40, |x, y| (x * y) as f32 * 0.01 + 0.001);
        let p = Params::default();
        let e = est(&d, 50, 40, &p);
        let q = e.fixed_params(&p);
        let s = Sampler::new(50, 40, &q, None).unwrap();
        assert!((0..40).all(|y| !s.wants_row(y)));
        assert!((0..40).all(|y| !s.row_filter()(y)));
        let free = Sampler::new(50, 40, &p, None).unwrap();
        let filter = free.row_filter();
        assert!((0..40).all(|y| filter(y) == free.wants_row(y)));
        assert!((0..40).any(&filter));
        let e2 = s.finish();
        assert_eq!(e2.adaptation, e.adaptation);
        assert_eq!(e2.white_initial, e.white_initial);
        assert_eq!(e2.reinhard_white, e.reinhard_white);
    }

    #[test]
    fn file_scale_and_override() {
        let d = image(10, 10, |_, _| 1.0);
        let v = ImageView::new(&d, 10, 10, 3).unwrap();
        assert_eq!(
            estimate(&v, &Params::default(), Some(50.0))
                .unwrap()
                .luminance_scale,
            50.0
        );
        let p = Params {
            luminance_scale: Some(7.0),
            ..Params::default()
        };
        assert_eq!(estimate(&v, &p, Some(50.0)).unwrap().luminance_scale, 7.0);
    }

    #[test]
    fn histogram_mode_matches_the_exact_estimate() {
        // 640×500 with every pixel sampled: 320 000 samples, past the 2¹⁸ kept exactly, so
        // the sampler bins them. Luminances: a smooth field over six decades with a few
        // bright spots and 5 % black, like a real scene.
        let (w, h) = (640usize, 500usize);
        let d = image(w, h, |x, y| {
            if (x * 7 + y * 13) % 20 == 0 {
                0.0
            } else if (x / 40 + y / 40) % 17 == 0 {
                300.0
            } else {
                10f32.powf(
                    -3.0 + 6.0 * ((x as f32 * 0.011).sin() * (y as f32 * 0.017).cos() * 0.5 + 0.5),
                )
            }
        });
        let p = Params {
            sample_fraction: 1.0,
            ..Params::default()
        };
        let e = est(&d, w, h, &p);
        assert!(e.histogram);
        assert_eq!(e.samples, w * h);
        // The spec computed exactly, by sorting.
        let off = 2.3e-5;
        let mut lum: Vec<f64> = d.chunks(3).map(|c| 179.0 * f64::from(c[0])).collect();
        let lwa1 = (lum.iter().map(|l| (l + off).ln()).sum::<f64>() / lum.len() as f64).exp();
        lum.sort_by(f64::total_cmp);
        let white = lum[(0.99 * lum.len() as f64).ceil() as usize - 1];
        let lt = (lwa1 / 20.0).min(white / 100.0);
        let kept: Vec<f64> = lum.iter().copied().filter(|&l| l >= lt).collect();
        let lwa = (kept.iter().map(|l| (l + off).ln()).sum::<f64>() / kept.len() as f64).exp();
        let rel = |a: f64, b: f64| (a - b).abs() / b;
        assert!(
            rel(e.adaptation_initial, lwa1) < 1e-9,
            "stage 1 stays exact"
        );
        assert!(
            rel(e.white_initial, white) < 1e-3,
            "{} vs {white}",
            e.white_initial
        );
        assert!(rel(e.adaptation, lwa) < 1e-3, "{} vs {lwa}", e.adaptation);
        assert!(
            (e.samples_excluded as f64 - (lum.len() - kept.len()) as f64).abs()
                <= 0.001 * lum.len() as f64
        );
    }

    #[test]
    fn json_writes_infinite_white_as_null() {
        let d = image(5, 5, |_, _| 0.0);
        let e = est(&d, 5, 5, &Params::default());
        let s = serde_json::to_string(&e).unwrap();
        assert!(s.contains("\"reinhard_white\":null"), "{s}");
        let back: Estimate = serde_json::from_str(&s).unwrap();
        assert_eq!(back.reinhard_white, f64::INFINITY);
    }
}
