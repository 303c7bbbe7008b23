//! `barladian2005-local`: the paper's operator (Barladian, Voloboi, Galaktionov, Kopylov
//! 2005, eq. 1–6 with the estimation of section 3: the same `Lwa`, `Lwhite0`, dark exclusion
//! and white fine-tuning, from [`crate::estimate`]) applied to an edge-aware base layer of
//! log luminance, the detail layer kept. Beyond the paper (a global operator); in the spirit
//! of Durand & Dorsey 2002's base/detail split, with the base by the guided filter of He,
//! Sun, Tang, "Guided Image Filtering", IEEE TPAMI 35(6), 2013 (eq. 1–8, the image as its
//! own guide), which preserves edges without the bilateral filter's gradient reversal.
//!
//! With `I = log10(Lw + δ)` (`Lw` world luminance in cd/m², `δ` the paper's log offset),
//! `B = guided(I)` over a square window of radius `r` and regulariser `ε`, and the paper's
//! mapping `Ldf = R(T(L); W)`, display luminance is
//!
//! `Ld = Ldf(10^B) · 10^(g·(I − B))`
//!
//! then colour by ratio with the paper's saturation `s` and clipping, as the global operator
//! does. Defaults, measured on `../shared/hdr` (mean TMQI, README): `r` = 5 % of the larger
//! side, `ε = 0.04` (log10 units squared), detail gain `g = 1.6`.
//!
//! The guided filter is written here because no maintained crate offers one on `f32`
//! planes; it is four box means, each a running sum (`f64`) in O(1) per pixel.
// `!(x > y)` is meant where it appears: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::common::Colour;
use super::OperatorOutput;
use crate::{estimate, CoreError, ImageView, Mapper, Params};
use rayon::prelude::*;

/// The constants of the local mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Barladian2005LocalParams {
    /// Window radius of the guided filter as a fraction of the larger side. Default 0.05.
    pub radius_fraction: f64,
    /// `ε` of the guided filter, in (log10 units)². Default 0.04.
    pub epsilon: f64,
    /// Gain `g` of the detail layer. Default 1.6.
    pub detail: f64,
}

impl Default for Barladian2005LocalParams {
    fn default() -> Self {
        Barladian2005LocalParams {
            radius_fraction: 0.05,
            epsilon: 0.04,
            detail: 1.6,
        }
    }
}

impl Barladian2005LocalParams {
    /// The window radius in pixels for a `width × height` image (at least 1).
    pub fn radius(&self, width: usize, height: usize) -> usize {
        ((self.radius_fraction * width.max(height) as f64).round() as usize).max(1)
    }
}

/// The local mode on an image held in memory, `k = luminance_scale` cd/m² per unit and the
/// paper's `params` (all of them, as for the default operator): linear display RGB
/// (`height × width × 3`) and the parameters used.
pub fn barladian2005_local(
    image: &ImageView<'_>,
    luminance_scale: f64,
    params: &Params,
    local: &Barladian2005LocalParams,
) -> Result<OperatorOutput, CoreError> {
    let p = Params {
        luminance_scale: Some(luminance_scale),
        ..params.clone()
    };
    let e = estimate(image, &p, None)?;
    let mapper = Mapper::new(&e, &p)?;
    let (w, h, c) = (image.width(), image.height(), image.channels());
    let colour = Colour {
        luminance_scale: e.luminance_scale,
        weights: p.luminance_weights,
        saturation: p.saturation,
    };
    // Centred on log10 Lwa, so that the f32 planes keep their precision in the variances.
    let centre = (e.adaptation + p.log_offset).log10();
    let mut log = vec![0f32; w * h];
    log.par_chunks_mut(w.max(1)).enumerate().for_each(|(y, o)| {
        for (l, px) in o.iter_mut().zip(image.row(y).chunks_exact(c)) {
            *l = ((colour.world(px) + p.log_offset).log10() - centre) as f32;
        }
    });
    let r = local.radius(w, h);
    let base = guided_self(&log, w, h, r, local.epsilon as f32);
    let mut out = vec![0f32; w * h * 3];
    let g = local.detail;
    out.par_chunks_mut(w * 3).enumerate().for_each(|(y, o)| {
        let row = image.row(y);
        for x in 0..w {
            let i = y * w + x;
            let b = f64::from(base[i]);
            let detail = f64::from(log[i]) - b;
            let lb = 10f64.powf(b + centre);
            let ld = mapper.display_luminance(lb) * 10f64.powf(g * detail);
            colour.write(&row[x * c..x * c + c], ld, &mut o[x * 3..x * 3 + 3]);
        }
    });
    let params = vec![
        ("adaptation", e.adaptation),
        ("white_initial", e.white_initial),
        ("reinhard_white", e.reinhard_white),
        ("radius", r as f64),
        ("epsilon", local.epsilon),
        ("detail", g),
        ("luminance_scale", e.luminance_scale),
    ];
    Ok(OperatorOutput {
        linear: out,
        params,
    })
}

/// The guided filter of `src` guided by itself (He et al. 2013, eq. 1–8 with `I = p`):
/// `a = var/(var + ε)`, `b = (1 − a)·mean`, output `mean(a)·I + mean(b)`, every mean a box
/// of radius `r` (clipped at the borders, divided by the pixels inside).
pub(crate) fn guided_self(src: &[f32], w: usize, h: usize, r: usize, eps: f32) -> Vec<f32> {
    let sq: Vec<f32> = src.par_iter().map(|v| v * v).collect();
    let mean = box_mean(src, w, h, r);
    let mean_sq = box_mean(&sq, w, h, r);
    drop(sq);
    let mut a = vec![0f32; w * h];
    let mut b = vec![0f32; w * h];
    a.par_iter_mut()
        .zip(b.par_iter_mut())
        .zip(mean.par_iter().zip(&mean_sq))
        .for_each(|((a, b), (&m, &m2))| {
            let var = (m2 - m * m).max(0.0);
            *a = var / (var + eps);
            *b = (1.0 - *a) * m;
        });
    drop((mean, mean_sq));
    let ma = box_mean(&a, w, h, r);
    let mb = box_mean(&b, w, h, r);
    src.par_iter()
        .zip(ma.par_iter().zip(&mb))
        .map(|(&i, (&a, &b))| a * i + b)
        .collect()
}

/// The mean over the `(2r + 1)²` window around each pixel, clipped to the image: rows by
/// prefix sums, then columns by a running sum, both in `f64`.
pub(crate) fn box_mean(src: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    let mut rows = vec![0f32; w * h];
    rows.par_chunks_mut(w.max(1))
        .zip(src.par_chunks(w.max(1)))
        .for_each(|(o, s)| {
            let mut prefix = Vec::with_capacity(w + 1);
            prefix.push(0f64);
            let mut acc = 0f64;
            for &v in s {
                acc += f64::from(v);
                prefix.push(acc);
            }
            for (x, o) in o.iter_mut().enumerate() {
                let lo = x.saturating_sub(r);
                let hi = (x + r).min(w - 1);
                *o = ((prefix[hi + 1] - prefix[lo]) / (hi + 1 - lo) as f64) as f32;
            }
        });
    let mut out = vec![0f32; w * h];
    let mut acc = vec![0f64; w];
    // Rows 0..=r in the window of row 0.
    for y in 0..=r.min(h.saturating_sub(1)) {
        for (a, &v) in acc.iter_mut().zip(&rows[y * w..(y + 1) * w]) {
            *a += f64::from(v);
        }
    }
    for y in 0..h {
        let lo = y.saturating_sub(r);
        let hi = (y + r).min(h - 1);
        let n = (hi + 1 - lo) as f64;
        for (o, &a) in out[y * w..(y + 1) * w].iter_mut().zip(&acc) {
            *o = (a / n) as f32;
        }
        if y + r + 1 < h {
            let add = &rows[(y + r + 1) * w..(y + r + 2) * w];
            for (a, &v) in acc.iter_mut().zip(add) {
                *a += f64::from(v);
            }
        }
        if y >= r {
            let sub = &rows[(y - r) * w..(y - r + 1) * w];
            for (a, &v) in acc.iter_mut().zip(sub) {
                *a -= f64::from(v);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_mean_hand_values() {
        // 3 × 2, r = 1: every window covers the whole image except the columns' ends.
        // Row means over x-windows: row 0 [1,2,3] → [1.5, 2, 2.5]; row 1 [4,5,6] → [4.5, 5,
        // 5.5]; both rows in every column window: [3, 3.5, 4].
        let m = box_mean(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], 3, 2, 1);
        assert_eq!(m, vec![3.0, 3.5, 4.0, 3.0, 3.5, 4.0]);
        // r = 0 is the identity.
        let src: Vec<f32> = (0..35).map(|i| (i * 7 % 11) as f32).collect();
        assert_eq!(box_mean(&src, 7, 5, 0), src);
        // Against a direct sum on a 9 × 6 image, r = 2.
        let (w, h, r) = (9usize, 6usize, 2usize);
        let src: Vec<f32> = (0..w * h).map(|i| ((i * 13) % 17) as f32 - 8.0).collect();
        let m = box_mean(&src, w, h, r);
        for y in 0..h {
            for x in 0..w {
                let (mut s, mut n) = (0f64, 0f64);
                for yy in y.saturating_sub(r)..=(y + r).min(h - 1) {
                    for xx in x.saturating_sub(r)..=(x + r).min(w - 1) {
                        s += f64::from(src[yy * w + xx]);
                        n += 1.0;
                    }
                }
                assert!((f64::from(m[y * w + x]) - s / n).abs() < 1e-5, "{x},{y}");
            }
        }
    }

    #[test]
    fn guided_filter_keeps_constants_and_strong_edges_smooths_weak_texture() {
        let (w, h) = (40, 30);
        let flat = vec![1.5f32; w * h];
        assert!(guided_self(&flat, w, h, 4, 0.04)
            .iter()
            .all(|v| (v - 1.5).abs() < 1e-6));
        // A step of 4 log units: variance ≈ 4 ≫ ε at the edge, so a ≈ 1 and the step stays.
        let step: Vec<f32> = (0..w * h)
            .map(|i| if i % w < w / 2 { 0.0 } else { 4.0 })
            .collect();
        let q = guided_self(&step, w, h, 4, 0.04);
        for y in 0..h {
            assert!(q[y * w + w / 2 - 1] < 0.05, "{}", q[y * w + w / 2 - 1]);
            assert!(q[y * w + w / 2] > 3.95, "{}", q[y * w + w / 2]);
        }
        // Texture of ±0.01 (variance 1e-4 ≪ ε): a ≈ 0.0025, flattened to its mean.
        let tex: Vec<f32> = (0..w * h)
            .map(|i| {
                if (i % w + i / w) % 2 == 0 {
                    0.01
                } else {
                    -0.01
                }
            })
            .collect();
        let q = guided_self(&tex, w, h, 4, 0.04);
        assert!(q.iter().all(|v| v.abs() < 1e-3), "{:?}", &q[..4]);
    }
}
