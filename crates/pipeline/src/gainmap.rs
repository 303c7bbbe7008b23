//! The gain-map JPEG (`--gain-map`): the default operator's SDR rendition as the primary and
//! a gain map to its HDR rendition.
//!
//! The HDR rendition (shared with the `rec2100-pq`/`rec2100-hlg` outputs) is the same
//! operator and estimate carried to a display whose white is `H = 2^h` times SDR white
//! ([`HdrRendition`]): below a knee at half SDR white it is the SDR rendition itself (each
//! pixel's display luminance `Y` of eq. 1 and 6, so the gain there is 1), and above the knee
//! its luminance in stops follows `g(s) = t · (1 − e^(−κs)) / (1 − e^(−κ·sₚ))` of the scene's
//! stops `s` above the knee: continuous with the SDR curve in value and slope at the knee,
//! strictly increasing (what the SDR rendition clips or compresses keeps its order and its
//! detail), and reaching `Ldwt · H` (0.98 H) at the scene's brightest pixel (`s = sₚ`,
//! `t = log2(0.98 H / knee)`). κ follows from the slope; negative κ stretches a scene
//! whose SDR curve is compressed (a plain `x/(1 + x)`, `W = ∞`), positive κ compresses one
//! whose stops would overshoot. The default headroom is `log2 T(L₉₉.₉)`, how far the
//! uncompressed curve (eq. 1) puts the 99.9th percentile of the pixels' luminance above
//! SDR white, bounded to 1–3 stops (3 stops: 8× SDR white, about what current HDR phone and
//! laptop displays show over a 203 cd/m² SDR white).

use crate::{Error, Result};
use hdrtm_core::{srgb, CoreError, Estimate, ImageView, Mapper, OutputBuf, Params, RowStats};
use hdrtm_io::gainmap::GainMapMetadata;
use rayon::prelude::*;
use std::path::Path;

/// `--gain-map`'s settings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GainMap {
    /// The HDR rendition's headroom in stops above SDR white; `None`: from the scene.
    pub headroom: Option<f64>,
}

/// What a gain-map run made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainMapReport {
    /// The headroom used, in stops.
    pub headroom: f64,
    /// The metadata written.
    pub metadata: GainMapMetadata,
}

/// Bounds of the default headroom, in stops.
pub const DEFAULT_HEADROOM: (f64, f64) = (1.0, 3.0);
/// The offsets added before the ratios (ISO 21496-1's and Adobe's usual 1/64).
const OFFSET: f64 = 1.0 / 64.0;

/// The default headroom in stops: `log2 t` for the curve's value `t` at the 99.9th
/// percentile of the pixels' luminance, bounded to [`DEFAULT_HEADROOM`].
fn scene_headroom(t999: f64) -> f64 {
    if t999 > 0.0 {
        t999.log2().clamp(DEFAULT_HEADROOM.0, DEFAULT_HEADROOM.1)
    } else {
        DEFAULT_HEADROOM.0
    }
}

/// The 99.9th percentile of `values` (0 for none).
fn percentile_999(mut values: Vec<f32>) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let k = ((values.len() - 1) as f64 * 0.999) as usize;
    let (_, v, _) = values.select_nth_unstable_by(k, f32::total_cmp);
    f64::from(*v)
}

/// The luminance of SDR white in the HDR file outputs (ITU-R BT.2408's reference white).
pub const SDR_WHITE_CD_M2: f64 = 203.0;

/// Writes the HDR rendition to an HDR output space's writer (`rec2100-pq`: absolute
/// luminance, SDR white at [`SDR_WHITE_CD_M2`]; `rec2100-hlg`: the same on its 1000 cd/m²
/// nominal display, the headroom at most `log2(1000 / 203)` = 2.3 stops). `writer` takes
/// linear Rec. 709 rows over the space's [`OutputSpace::hdr_peak`].
///
/// [`OutputSpace::hdr_peak`]: hdrtm_io::OutputSpace::hdr_peak
#[allow(clippy::too_many_arguments)]
pub(crate) fn write_hdr(
    mapper: &Mapper,
    params: &Params,
    image: &[f32],
    (width, height, sc): (usize, usize, usize),
    dc: usize,
    space: hdrtm_io::OutputSpace,
    headroom: Option<f64>,
    mut writer: Box<dyn hdrtm_io::RowWriter>,
) -> Result<RowStats> {
    let peak = space.hdr_peak().unwrap_or(SDR_WHITE_CD_M2);
    let cap = (peak / SDR_WHITE_CD_M2).log2();
    let mut hdr = HdrRendition::new(mapper, params, image, sc, headroom);
    if hdr.headroom > cap {
        hdr = HdrRendition::new(mapper, params, image, sc, Some(cap));
    }
    let scale = SDR_WHITE_CD_M2 / peak;
    let mut stats = RowStats::default();
    let mut row = vec![0f32; width * dc];
    for src in image.chunks_exact(width * sc).take(height) {
        let out: Vec<(RowStats, [f32; 4])> = src
            .par_chunks(sc)
            .map(|p| {
                let s = RowStats {
                    nonfinite: u64::from(p[..3].iter().any(|c| !c.is_finite())),
                    negative: u64::from(p[..3].iter().any(|&c| c < 0.0)),
                };
                let c = hdr.pixel(p).map(|v| (v * scale) as f32);
                let a = if sc == 4 && p[3].is_finite() {
                    p[3].clamp(0.0, 1.0)
                } else {
                    1.0
                };
                (s, [c[0], c[1], c[2], a])
            })
            .collect();
        for (d, (s, v)) in row.chunks_exact_mut(dc).zip(out) {
            stats += s;
            d.copy_from_slice(&v[..dc]);
        }
        writer.write_row(hdrtm_io::Row::F32(&row))?;
    }
    writer.finish()?;
    Ok(stats)
}

/// The knee: below half SDR white the HDR rendition is the SDR one.
const KNEE: f64 = 0.5;

/// The HDR rendition of one image: see the module documentation.
#[derive(Debug, Clone)]
pub(crate) struct HdrRendition<'a> {
    mapper: &'a Mapper,
    weights: [f64; 3],
    /// The headroom in stops.
    pub headroom: f64,
    /// The knee's input luminance (before `k`); `None`: the scene never reaches the knee,
    /// and the HDR rendition is the SDR one unclipped.
    knee: Option<f64>,
    /// `t`, `κ` and `sₚ` of `g`.
    stops: f64,
    kappa: f64,
    span: f64,
}

impl<'a> HdrRendition<'a> {
    /// The rendition for `image` (`sc` channels a pixel) with `headroom` stops (`None`:
    /// from the scene), fitted to the image's brightest pixel.
    pub(crate) fn new(
        mapper: &'a Mapper,
        params: &Params,
        image: &[f32],
        sc: usize,
        headroom: Option<f64>,
    ) -> Self {
        let weights = params.luminance_weights;
        let input: Vec<f32> = image
            .par_chunks(sc)
            .map(|p| input_luminance(weights, p) as f32)
            .collect();
        let k = mapper.luminance_scale();
        let peak = f64::from(input.par_iter().copied().reduce(|| 0.0, f32::max));
        let headroom = headroom
            .unwrap_or_else(|| scene_headroom(mapper.curve().apply(k * percentile_999(input))));
        let y = |l: f64| mapper.display_luminance(k * l);
        let mut r = HdrRendition {
            mapper,
            weights,
            headroom,
            knee: None,
            stops: 0.0,
            kappa: 0.0,
            span: 0.0,
        };
        if !(peak > 0.0 && y(peak) > KNEE) {
            return r;
        }
        // The knee by bisection in stops of input luminance (Y is increasing in L).
        let (mut lo, mut hi) = (peak.log2() - 200.0, peak.log2());
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if y(mid.exp2()) > KNEE {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let knee = hi.exp2();
        let span = (peak / knee).log2();
        // The SDR curve's slope at the knee, in stops per stop.
        let d = 1e-4;
        let slope = (y((hi + d).exp2()) / y((hi - d).exp2())).log2() / (2.0 * d);
        let stops = (params.white_display * headroom.exp2() / KNEE).log2();
        if !(span > 1e-6 && slope.is_finite() && slope > 0.0 && stops > 0.0) {
            return r;
        }
        r.knee = Some(knee);
        r.stops = stops;
        r.span = span;
        r.kappa = solve_kappa(stops / (slope * span)) / span;
        r
    }

    /// The HDR rendition of one pixel: linear display RGB in units of SDR white, each
    /// component clipped to [0, 2^headroom].
    pub(crate) fn pixel(&self, p: &[f32]) -> [f64; 3] {
        let c = self.mapper.unclipped_pixel([p[0], p[1], p[2]]);
        let top = self.headroom.exp2();
        let Some(knee) = self.knee else {
            return c.map(|v| v.clamp(0.0, top));
        };
        let lw = input_luminance(self.weights, p);
        let y = self
            .mapper
            .display_luminance(self.mapper.luminance_scale() * lw);
        if y.is_nan() || y <= KNEE {
            return c.map(|v| v.clamp(0.0, top));
        }
        let s = (lw / knee).log2().max(0.0);
        let g = if self.kappa.abs() * self.span < 1e-9 {
            self.stops * s / self.span
        } else {
            self.stops * (-self.kappa * s).exp_m1() / (-self.kappa * self.span).exp_m1()
        };
        let gain = KNEE * g.exp2() / y;
        c.map(|v| (v * gain).clamp(0.0, top))
    }

    /// [`HdrRendition::pixel`]'s luminance.
    pub(crate) fn luminance(&self, p: &[f32]) -> f64 {
        let c = self.pixel(p);
        self.weights[0] * c[0] + self.weights[1] * c[1] + self.weights[2] * c[2]
    }
}

/// The input's luminance of one pixel (before `k`), non-finite and negative components as
/// 0, as the mapping treats them.
fn input_luminance(w: [f64; 3], p: &[f32]) -> f64 {
    let c = [p[0], p[1], p[2]].map(|v| {
        if v > 0.0 && v.is_finite() {
            f64::from(v)
        } else {
            0.0
        }
    });
    w[0] * c[0] + w[1] * c[1] + w[2] * c[2]
}

/// `u` with `(1 − e^(−u)) / u = r` (r > 0; `u = 0` at `r = 1`): the left side falls
/// strictly from +∞ to 0 over the reals, so bisection finds the one root.
fn solve_kappa(r: f64) -> f64 {
    let psi = |u: f64| {
        if u.abs() < 1e-12 {
            1.0
        } else {
            -(-u).exp_m1() / u
        }
    };
    let (mut lo, mut hi) = (-700.0f64, (2.0 / r).max(1.0) + 1.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if psi(mid) > r {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The two pictures of a gain-map file before their JPEG compression: the SDR rendition
/// (the primary) and the gain map, with the metadata that says how to read the map.
#[derive(Debug, Clone, PartialEq)]
pub struct GainMapImages {
    pub width: usize,
    pub height: usize,
    /// The SDR rendition, 8-bit sRGB, `height × width × 3`: the pixels the plain JPEG holds.
    pub sdr: Vec<u8>,
    /// The gain map's codes, `height × width` (0: `gain_min`, 255: `gain_max`).
    pub map: Vec<u8>,
    pub report: GainMapReport,
}

/// The SDR rendition of `image` and its gain map, in memory: what `--gain-map` encodes,
/// for a picture already decoded (`hdrtm compare`'s panels, `hdrtm view`'s HDR preview).
/// `estimate` is the default operator's (the image's own, or a sequence's filtered one).
pub fn gain_map_images(
    image: &ImageView<'_>,
    estimate: &Estimate,
    params: &Params,
    settings: GainMap,
) -> std::result::Result<GainMapImages, CoreError> {
    let mapper = Mapper::new(estimate, params)?;
    let (w, h, sc) = (image.width(), image.height(), image.channels());
    // A strided view is packed first: the rendition reads the pixels as one slice.
    let packed: std::borrow::Cow<'_, [f32]> = match image.packed_rows(0, h) {
        Some(p) => p.into(),
        None => (0..h).flat_map(|y| image.row(y)).copied().collect(),
    };
    compute(&mapper, params, &packed, (w, h, sc), settings).map(|(images, _)| images)
}

/// What a display with `display_headroom` stops above SDR white shows of a gain-map file
/// (ISO 21496-1 § 5.2, the same as Adobe's gain map specification): linear Rec. 709 in
/// units of SDR white, `height × width × 3`. The weight of the map is
/// `(display_headroom − capacity_min) / (capacity_max − capacity_min)` clamped to [0, 1];
/// each pixel's log2 boost is `gain_min + code^(1/γ) · (gain_max − gain_min)` (codes over
/// 255), and each component `(sdr + offset_sdr) · 2^(weight · boost) − offset_hdr`, `sdr`
/// decoded from sRGB. What libultrahdr and the browsers compute; written here so that the
/// sheet and the tests can show it without a decoder.
pub fn reconstruct(
    sdr: &[u8],
    map: &[u8],
    meta: &GainMapMetadata,
    display_headroom: f64,
) -> Vec<f32> {
    let span = meta.capacity_max - meta.capacity_min;
    let weight = if span > 0.0 {
        ((display_headroom - meta.capacity_min) / span).clamp(0.0, 1.0)
    } else if display_headroom >= meta.capacity_max {
        1.0
    } else {
        0.0
    };
    let decode: Vec<f64> = (0..=255u8)
        .map(|c| srgb::decode(f64::from(c) / 255.0))
        .collect();
    let boost: Vec<f64> = (0..=255u8)
        .map(|c| {
            let n = (f64::from(c) / 255.0).powf(1.0 / meta.gamma);
            (weight * (meta.gain_min + n * (meta.gain_max - meta.gain_min))).exp2()
        })
        .collect();
    let mut out = vec![0f32; sdr.len()];
    out.par_chunks_mut(3)
        .zip(sdr.par_chunks(3))
        .zip(map.par_iter())
        .for_each(|((o, s), &g)| {
            let b = boost[usize::from(g)];
            for (o, &c) in o.iter_mut().zip(s) {
                *o = ((decode[usize::from(c)] + meta.offset_sdr) * b - meta.offset_hdr) as f32;
            }
        });
    out
}

/// Maps `image` (`width × height × sc`, in memory) to the SDR rendition and its gain map.
/// The SDR pixels are the fast kernel's, as without a gain map.
fn compute(
    mapper: &Mapper,
    params: &Params,
    image: &[f32],
    (width, height, sc): (usize, usize, usize),
    settings: GainMap,
) -> std::result::Result<(GainMapImages, RowStats), CoreError> {
    let mut sdr = vec![0u8; width * height * 3];
    let stats = sdr
        .par_chunks_mut(width * 3)
        .zip(image.par_chunks(width * sc))
        .map(|(d, s)| mapper.map_row(s, sc, OutputBuf::U8(d), 3))
        .try_reduce(RowStats::default, |mut a, b| {
            a += b;
            Ok(a)
        })?;
    let weights = params.luminance_weights;
    let luminance = |c: [f64; 3]| weights[0] * c[0] + weights[1] * c[1] + weights[2] * c[2];
    let hdr = HdrRendition::new(mapper, params, image, sc, settings.headroom);
    let headroom = hdr.headroom;
    let y_hdr: Vec<f64> = image.par_chunks(sc).map(|p| hdr.luminance(p)).collect();
    let decode: Vec<f64> = (0..=255u8)
        .map(|c| srgb::decode(f64::from(c) / 255.0))
        .collect();
    // log2 boost per pixel: HDR luminance over the decoded SDR's.
    let boost: Vec<f32> = y_hdr
        .par_iter()
        .zip(sdr.par_chunks(3))
        .map(|(&yhdr, c)| {
            let ysdr = luminance([0, 1, 2].map(|k| decode[usize::from(c[k])]));
            ((yhdr + OFFSET) / (ysdr + OFFSET)).log2() as f32
        })
        .collect();
    let (lo, hi) = boost
        .par_iter()
        .fold(
            || (f32::INFINITY, f32::NEG_INFINITY),
            |(a, b), &v| (a.min(v), b.max(v)),
        )
        .reduce(
            || (f32::INFINITY, f32::NEG_INFINITY),
            |x, y| (x.0.min(y.0), x.1.max(y.1)),
        );
    // An empty image has no boost at all.
    let gain_min = if lo.is_finite() { f64::from(lo) } else { 0.0 };
    // A flat map still needs a range to divide by.
    let gain_max = f64::from(hi).max(gain_min + 1.0 / 1024.0);
    let range = (gain_max - gain_min) as f32;
    let lo = gain_min as f32;
    let map: Vec<u8> = boost
        .par_iter()
        .map(|&g| ((g - lo) / range * 255.0).round().clamp(0.0, 255.0) as u8)
        .collect();
    let metadata = GainMapMetadata {
        gain_min,
        gain_max,
        gamma: 1.0,
        offset_sdr: OFFSET,
        offset_hdr: OFFSET,
        capacity_min: 0.0,
        capacity_max: headroom,
    };
    let images = GainMapImages {
        width,
        height,
        sdr,
        map,
        report: GainMapReport { headroom, metadata },
    };
    Ok((images, stats))
}

/// Maps `image` (`width × height × sc`, in memory) to the SDR rendition and its gain map and
/// encodes the gain-map JPEG.
#[allow(clippy::too_many_arguments)]
pub(crate) fn encode(
    path: &Path,
    mapper: &Mapper,
    params: &Params,
    image: &[f32],
    (width, height, sc): (usize, usize, usize),
    quality: u8,
    settings: GainMap,
) -> Result<(Vec<u8>, GainMapReport, RowStats)> {
    let (Ok(w16), Ok(h16)) = (u16::try_from(width), u16::try_from(height)) else {
        return Err(Error::usage(
            path,
            format!("{width}×{height} is larger than JPEG allows (65535 × 65535)"),
        ));
    };
    let (images, stats) = compute(mapper, params, image, (width, height, sc), settings)
        .map_err(|e| Error::core(path, e))?;
    let bytes = hdrtm_io::gainmap::encode(
        path,
        &images.sdr,
        &images.map,
        (w16, h16),
        quality,
        hdrtm_io::OutputSpace::Srgb,
        &images.report.metadata,
    )?;
    Ok((bytes, images.report, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kappa_solves_its_equation() {
        // (1 − e^(−u))/u = 0.5 at u = 1.593624 (and 2 at u = −1.256431), by a separate root
        // finder (scipy's brentq); 1 at u = 0.
        assert!((solve_kappa(0.5) - 1.593_624_26).abs() < 1e-7);
        assert!((solve_kappa(2.0) + 1.256_431_21).abs() < 1e-7);
        assert!(solve_kappa(1.0).abs() < 1e-9);
    }

    /// A grey ramp over 8 decades (the operator's white near its top, W = ∞), its mapper.
    fn ramp() -> (Vec<f32>, Mapper, Params) {
        let image: Vec<f32> = (0..800)
            .flat_map(|i| [10f32.powf(i as f32 / 100.0 - 4.0); 3])
            .collect();
        let params = Params::default();
        let view = hdrtm_core::ImageView::new(&image, 800, 1, 3).unwrap();
        let e = hdrtm_core::estimate(&view, &params, None).unwrap();
        let m = Mapper::new(&e, &params).unwrap();
        (image, m, params)
    }

    #[test]
    fn the_hdr_rendition_is_the_sdr_one_below_the_knee_and_fills_the_headroom() {
        let (image, m, params) = ramp();
        for h in [1.0, 2.0, 3.0] {
            let r = HdrRendition::new(&m, &params, &image, 3, Some(h));
            let y: Vec<f64> = image.chunks(3).map(|p| r.luminance(p)).collect();
            let mut below = 0;
            for (p, &yh) in image.chunks(3).zip(&y) {
                let ys = m.display_luminance(179.0 * f64::from(p[0]));
                if ys <= KNEE {
                    assert!((yh - ys).abs() <= 1e-12 * ys, "{h}");
                    below += 1;
                }
            }
            assert!(below > 100);
            // Strictly increasing, and the brightest pixel at 0.98 · 2^h.
            assert!(y.windows(2).all(|w| w[1] > w[0]), "{h}");
            let peak = y[799];
            assert!((peak - 0.98 * h.exp2()).abs() < 1e-9 * peak, "{h}: {peak}");
            // Continuous at the knee: the first pixels above it are within 1 % of the SDR
            // curve (steps of 2.3 % in luminance along the ramp).
            let first = y.iter().position(|&v| v > KNEE).unwrap();
            let ys = m.display_luminance(179.0 * f64::from(image[3 * first]));
            assert!((y[first] / ys - 1.0).abs() < 0.01, "{h}");
        }
        // The default: T(L₉₉.₉) is far above SDR white here, so 3 stops.
        assert_eq!(
            HdrRendition::new(&m, &params, &image, 3, None).headroom,
            3.0
        );
    }

    #[test]
    fn a_scene_below_the_knee_keeps_its_sdr_rendition() {
        let (image, m, params) = ramp();
        let dim: Vec<f32> = image.iter().map(|v| v.min(1e-3)).collect();
        let r = HdrRendition::new(&m, &params, &dim, 3, Some(2.0));
        for p in dim.chunks(3) {
            let want = m.unclipped_pixel([p[0], p[1], p[2]]);
            assert!(want[0] <= KNEE);
            assert_eq!(r.pixel(p), want);
        }
    }

    #[test]
    fn scene_headroom_is_bounded() {
        assert_eq!(scene_headroom(0.5), 1.0);
        assert_eq!(scene_headroom(0.0), 1.0);
        assert_eq!(scene_headroom(100.0), 3.0);
        assert!((scene_headroom(4.0) - 2.0).abs() < 1e-12);
        // Rank ⌊0.999 · 1999⌋ = 1997 of 0..2000: the value 1997.
        let v: Vec<f32> = (0..2000).rev().map(|i| i as f32).collect();
        assert_eq!(percentile_999(v), 1997.0);
    }

    #[test]
    fn the_reconstruction_gives_the_hdr_renditions_luminance_within_a_code_step() {
        // A grey ramp and a coloured one (the map is one channel: every component gets the
        // luminance's boost, so the luminance is what must come back).
        let (grey, _, params) = ramp();
        let colour: Vec<f32> = grey
            .chunks(3)
            .flat_map(|p| [p[0], 0.6 * p[1], 0.25 * p[2]])
            .collect();
        for image in [grey, colour] {
            let view = hdrtm_core::ImageView::new(&image, 800, 1, 3).unwrap();
            let e = hdrtm_core::estimate(&view, &params, None).unwrap();
            let m = Mapper::new(&e, &params).unwrap();
            for h in [None, Some(1.5)] {
                let g = gain_map_images(&view, &e, &params, GainMap { headroom: h }).unwrap();
                let meta = g.report.metadata;
                let r = HdrRendition::new(&m, &params, &image, 3, h);
                assert_eq!(g.report.headroom, r.headroom);
                assert_eq!(meta.capacity_max, r.headroom);
                // The SDR rendition is the plain mapping's.
                let mut plain = vec![0u8; image.len()];
                m.map_row(&image, 3, OutputBuf::U8(&mut plain), 3).unwrap();
                assert_eq!(g.sdr, plain);
                // At full headroom: the luminance of eq. (HDR) within half a code step of
                // log2 boost (rounding), the offsets included.
                let full = reconstruct(&g.sdr, &g.map, &meta, r.headroom);
                let half_step = 0.5 * (meta.gain_max - meta.gain_min) / 255.0;
                let w = params.luminance_weights;
                let mut worst: f64 = 0.0;
                for (p, c) in image.chunks(3).zip(full.chunks(3)) {
                    let got =
                        w[0] * f64::from(c[0]) + w[1] * f64::from(c[1]) + w[2] * f64::from(c[2]);
                    let want = r.luminance(p);
                    let err = ((got + OFFSET) / (want + OFFSET)).log2().abs();
                    worst = worst.max(err);
                }
                // f32 output: 1e-6 on top of the rounding.
                assert!(worst <= half_step + 1e-6, "{h:?}: {worst} > {half_step}");
                // With no headroom the display shows the SDR rendition itself.
                let none = reconstruct(&g.sdr, &g.map, &meta, 0.0);
                for (c, &s) in none.iter().zip(&g.sdr) {
                    let want = srgb::decode(f64::from(s) / 255.0);
                    assert!((f64::from(*c) - want).abs() < 1e-6);
                }
                // Half the capacity: half the boost in stops.
                let half = reconstruct(&g.sdr, &g.map, &meta, 0.5 * r.headroom);
                let i = 3 * 799;
                let s = srgb::decode(f64::from(g.sdr[i]) / 255.0) + OFFSET;
                let b_full = (f64::from(full[i]) + OFFSET) / s;
                let b_half = (f64::from(half[i]) + OFFSET) / s;
                assert!((b_half.log2() - 0.5 * b_full.log2()).abs() < 1e-5);
            }
        }
    }
}
