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
//!
//! It streams ([`crate::operators::streaming`]): pass 1 is the paper's sampled estimate, pass 2 pushes rows
//! through the four box means as running sums down the rows, so an output row is out when
//! the row `2r` below it is in, and memory is a window of `2r + 1` rows of the input and of
//! each mean, whatever the height. The in-memory [`barladian2005_local`] drives the same passes, so both give the same
//! bits; `guided_self` (the whole-plane filter) is the reference they are tested against.
// `!(x > y)` is meant where it appears: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::common::Colour;
use super::stream::{Emit, Gather, Pass, SampledGather};
use super::OperatorOutput;
use crate::{CoreError, ImageView, Mapper, Params, Sampler};
use rayon::prelude::*;
use std::collections::VecDeque;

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
/// (`height × width × 3`) and the parameters used: the passes the streamed run makes
/// ([`crate::operators::streaming`]), over the rows in memory.
pub fn barladian2005_local(
    image: &ImageView<'_>,
    luminance_scale: f64,
    params: &Params,
    local: &Barladian2005LocalParams,
) -> Result<OperatorOutput, CoreError> {
    let (w, h, c) = (image.width(), image.height(), image.channels());
    let first = gather(w, h, c, luminance_scale, params, local)?;
    let (linear, params) = super::stream::run_passes(first, image);
    Ok(OperatorOutput { linear, params })
}

/// The first pass of the local mode over a `width × height` image of `channels`-valued
/// pixels: the paper's estimate from the sampled rows; then the mapping pass, a window of
/// rows ([`LocalEmit`]).
pub(crate) fn gather(
    width: usize,
    height: usize,
    channels: usize,
    luminance_scale: f64,
    params: &Params,
    local: &Barladian2005LocalParams,
) -> Result<Box<dyn Gather>, CoreError> {
    let p = Params {
        luminance_scale: Some(luminance_scale),
        ..params.clone()
    };
    p.validate()?;
    let sampler = Sampler::new(width, height, &p, None)?;
    let local = *local;
    let (w, h, c) = (width, height, channels);
    Ok(Box::new(SampledGather::new(sampler, c, move |e| {
        let mapper = Mapper::new(&e, &p).expect("a sampler's estimate, parameters checked");
        let colour = Colour {
            luminance_scale: e.luminance_scale,
            weights: p.luminance_weights,
            saturation: p.saturation,
        };
        let r = local.radius(w, h);
        let params = vec![
            ("adaptation", e.adaptation),
            ("white_initial", e.white_initial),
            ("reinhard_white", e.reinhard_white),
            ("radius", r as f64),
            ("epsilon", local.epsilon),
            ("detail", local.detail),
            ("luminance_scale", e.luminance_scale),
        ];
        Pass::Emit(Box::new(LocalEmit {
            // Centred on log10 Lwa, so that the f32 planes keep their precision in the
            // variances.
            centre: (e.adaptation + p.log_offset).log10(),
            log_offset: p.log_offset,
            mapper,
            colour,
            width: w,
            channels: c,
            eps: local.epsilon as f32,
            detail: local.detail,
            rows: VecDeque::new(),
            mean: RunningBox::new(w, h, r),
            mean_sq: RunningBox::new(w, h, r),
            mean_a: RunningBox::new(w, h, r),
            mean_b: RunningBox::new(w, h, r),
            params,
        }))
    })))
}

/// Pass 2: rows through the guided filter's box means, each a [`RunningBox`]; an output row
/// is ready once the means of its `a` and `b` are, when the row `2r` below it is in (or the
/// last row), so `2r + 1` input rows are held.
struct LocalEmit {
    centre: f64,
    log_offset: f64,
    mapper: Mapper,
    colour: Colour,
    width: usize,
    channels: usize,
    eps: f32,
    detail: f64,
    /// Input rows not yet output, with their log luminance (`I`, centred).
    rows: VecDeque<(Vec<f32>, Vec<f32>)>,
    mean: RunningBox,
    mean_sq: RunningBox,
    mean_a: RunningBox,
    mean_b: RunningBox,
    params: Vec<(&'static str, f64)>,
}

impl Emit for LocalEmit {
    fn params(&self) -> Vec<(&'static str, f64)> {
        self.params.clone()
    }

    fn push_row(&mut self, row: &[f32]) {
        let c = self.channels;
        let (colour, off, centre) = (self.colour, self.log_offset, self.centre);
        let mut log = vec![0f32; self.width];
        log.par_iter_mut()
            .zip(row.par_chunks_exact(c))
            .for_each(|(l, px)| *l = ((colour.world(px) + off).log10() - centre) as f32);
        let sq: Vec<f32> = log.par_iter().map(|v| v * v).collect();
        self.mean.push(&log);
        self.mean_sq.push(&sq);
        self.rows.push_back((row.to_vec(), log));
        // Every mean row out: its a and b, into the second pair of means.
        while let (Some(m), Some(m2)) = (self.mean.pop(), self.mean_sq.pop()) {
            let eps = self.eps;
            let (mut a, mut b) = (vec![0f32; self.width], vec![0f32; self.width]);
            a.par_iter_mut()
                .zip(b.par_iter_mut())
                .zip(m.par_iter().zip(&m2))
                .for_each(|((a, b), (&m, &m2))| {
                    let var = (m2 - m * m).max(0.0);
                    *a = var / (var + eps);
                    *b = (1.0 - *a) * m;
                });
            self.mean_a.push(&a);
            self.mean_b.push(&b);
        }
    }

    fn pop_row(&mut self, out: &mut [f32]) -> bool {
        let (Some(ma), Some(mb)) = (self.mean_a.pop(), self.mean_b.pop()) else {
            return false;
        };
        let (row, log) = self
            .rows
            .pop_front()
            .expect("a mean is out only after its row");
        let (c, g, centre) = (self.channels, self.detail, self.centre);
        let (mapper, colour) = (&self.mapper, &self.colour);
        out.par_chunks_exact_mut(3)
            .zip(row.par_chunks_exact(c))
            .zip(log.par_iter().zip(ma.par_iter().zip(&mb)))
            .for_each(|((o, px), (&i, (&a, &b)))| {
                let b = f64::from(a * i + b);
                let detail = f64::from(i) - b;
                let lb = 10f64.powf(b + centre);
                let ld = mapper.display_luminance(lb) * 10f64.powf(g * detail);
                colour.write(px, ld, o);
            });
        true
    }
}

/// [`box_mean`] over rows pushed one at a time: each row's mean along the row as it comes,
/// then the running sum down the rows, with the same operations in the same order as the
/// whole-plane one (so the same bits). A row's mean is out when the row `r` below it is in;
/// the rows of the window are held, `2r + 1` at most.
struct RunningBox {
    width: usize,
    height: usize,
    r: usize,
    acc: Vec<f64>,
    /// Row means from the window's top row (`emitted − r`, or 0) to the last pushed.
    window: VecDeque<Vec<f32>>,
    pushed: usize,
    emitted: usize,
    out: VecDeque<Vec<f32>>,
    prefix: Vec<f64>,
}

impl RunningBox {
    fn new(width: usize, height: usize, r: usize) -> Self {
        RunningBox {
            width,
            height,
            r,
            acc: vec![0.0; width],
            window: VecDeque::new(),
            pushed: 0,
            emitted: 0,
            out: VecDeque::new(),
            prefix: Vec::with_capacity(width + 1),
        }
    }

    /// Adds the next row; the means of the rows it completes become ready for [`Self::pop`].
    fn push(&mut self, src: &[f32]) {
        let (w, r) = (self.width, self.r);
        self.prefix.clear();
        self.prefix.push(0.0);
        let mut acc = 0f64;
        for &v in src {
            acc += f64::from(v);
            self.prefix.push(acc);
        }
        let prefix = &self.prefix;
        let along: Vec<f32> = (0..w)
            .map(|x| {
                let lo = x.saturating_sub(r);
                let hi = (x + r).min(w - 1);
                ((prefix[hi + 1] - prefix[lo]) / (hi + 1 - lo) as f64) as f32
            })
            .collect();
        // The whole-plane order: out(y), then row y + r + 1 in, then row y − r out. Here
        // row j = y + r + 1 comes in, row y − r leaves, and row y + 1's window is complete.
        let j = self.pushed;
        for (a, &v) in self.acc.iter_mut().zip(&along) {
            *a += f64::from(v);
        }
        self.window.push_back(along);
        self.pushed += 1;
        if j > r {
            self.retire();
            self.emit();
        } else if j == r.min(self.height - 1) {
            self.emit();
        }
        if self.pushed == self.height {
            while self.emitted < self.height {
                self.retire();
                self.emit();
            }
        }
    }

    /// Row `emitted`'s mean from the sums now held (its window's rows).
    fn emit(&mut self) {
        let y = self.emitted;
        let lo = y.saturating_sub(self.r);
        let hi = (y + self.r).min(self.height - 1);
        let n = (hi + 1 - lo) as f64;
        self.out
            .push_back(self.acc.iter().map(|&a| (a / n) as f32).collect());
        self.emitted += 1;
    }

    /// Before row `emitted` is out: the top row of the previous row's window leaves the sums.
    fn retire(&mut self) {
        let y = self.emitted - 1;
        if y >= self.r {
            let top = self.window.pop_front().expect("the window's top row");
            for (a, &v) in self.acc.iter_mut().zip(&top) {
                *a -= f64::from(v);
            }
        }
    }

    fn pop(&mut self) -> Option<Vec<f32>> {
        self.out.pop_front()
    }
}

/// The guided filter of `src` guided by itself (He et al. 2013, eq. 1–8 with `I = p`):
/// `a = var/(var + ε)`, `b = (1 − a)·mean`, output `mean(a)·I + mean(b)`, every mean a box
/// of radius `r` (clipped at the borders, divided by the pixels inside). The whole-plane
/// reference of the streamed filter.
#[cfg(test)]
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
#[cfg(test)]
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

    /// The local mode as it was written before it streamed: the whole log plane, the
    /// whole-plane guided filter, then every pixel.
    fn whole_plane(
        image: &ImageView<'_>,
        k: f64,
        params: &Params,
        local: &Barladian2005LocalParams,
    ) -> Vec<f32> {
        let p = Params {
            luminance_scale: Some(k),
            ..params.clone()
        };
        let e = crate::estimate(image, &p, None).unwrap();
        let mapper = Mapper::new(&e, &p).unwrap();
        let (w, h, c) = (image.width(), image.height(), image.channels());
        let colour = Colour {
            luminance_scale: e.luminance_scale,
            weights: p.luminance_weights,
            saturation: p.saturation,
        };
        let centre = (e.adaptation + p.log_offset).log10();
        let mut log = vec![0f32; w * h];
        for (y, o) in log.chunks_mut(w).enumerate() {
            for (l, px) in o.iter_mut().zip(image.row(y).chunks_exact(c)) {
                *l = ((colour.world(px) + p.log_offset).log10() - centre) as f32;
            }
        }
        let base = guided_self(&log, w, h, local.radius(w, h), local.epsilon as f32);
        let mut out = vec![0f32; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let b = f64::from(base[i]);
                let detail = f64::from(log[i]) - b;
                let ld = mapper.display_luminance(10f64.powf(b + centre))
                    * 10f64.powf(local.detail * detail);
                let px = &image.row(y)[x * c..x * c + c];
                colour.write(px, ld, &mut out[i * 3..i * 3 + 3]);
            }
        }
        out
    }

    #[test]
    fn the_streamed_filter_gives_the_whole_planes_bits_with_a_bounded_window() {
        // Windows smaller than the image, about its size and larger (every row in every
        // window), 3 and 4 channels, one row and one column; a scene with a 10⁴:1 step, a
        // gradient and texture, so that every box sees different values.
        let cases = [
            (40, 30, 3, 0.05),
            (57, 23, 4, 0.1),
            (23, 57, 3, 0.3),
            (16, 9, 3, 1.5),
            (1, 12, 3, 0.2),
            (12, 1, 4, 0.2),
        ];
        for (w, h, c, fraction) in cases {
            let data: Vec<f32> = (0..w * h)
                .flat_map(|i| {
                    let (x, y) = ((i % w) as f32, (i / w) as f32);
                    let step = if x > w as f32 / 3.0 { 1e4 } else { 1.0 };
                    let l = step * (1.0 + 0.1 * y) * (1.0 + 0.3 * ((x * 1.7 + y * 0.9).sin()));
                    let px = [l, 0.6 * l, 0.3 * l + 0.01, 1.0];
                    px.into_iter().take(c).collect::<Vec<_>>()
                })
                .collect();
            let image = ImageView::new(&data, w, h, c).unwrap();
            let local = Barladian2005LocalParams {
                radius_fraction: fraction,
                ..Default::default()
            };
            let params = Params::default();
            let want = whole_plane(&image, 179.0, &params, &local);
            let got = barladian2005_local(&image, 179.0, &params, &local).unwrap();
            assert_eq!(got.linear.len(), want.len());
            let same = got
                .linear
                .iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{w}×{h}×{c}, r = {}", local.radius(w, h));
            // Rows pushed one at a time, popped as soon as they are ready: row y is out once
            // row y + 2r is in (both means' windows), and all are out after the last push.
            let r = local.radius(w, h);
            let mut pass = gather(w, h, c, 179.0, &params, &local).unwrap();
            let mut emit = loop {
                for y in 0..h {
                    pass.push_row(image.row(y));
                }
                match pass.finish() {
                    Pass::Gather(g) => pass = g,
                    Pass::Emit(e) => break e,
                }
            };
            let mut row = vec![0f32; w * 3];
            let mut popped = 0;
            for y in 0..h {
                emit.push_row(image.row(y));
                while emit.pop_row(&mut row) {
                    assert_eq!(row[..], want[popped * w * 3..(popped + 1) * w * 3]);
                    popped += 1;
                }
                let due = (y + 1).saturating_sub(2 * r);
                assert!(popped >= due, "row {y}: {popped} out, {due} due");
                assert!(popped <= y + 1);
            }
            assert_eq!(popped, h);
        }
    }
}
