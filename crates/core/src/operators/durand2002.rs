//! Durand, Dorsey, "Fast Bilateral Filtering for the Display of High-Dynamic-Range
//! Images", ACM TOG 21(3), 2002 (SIGGRAPH), section 6: the log10 luminance is split into a
//! base (its bilateral filter) and a detail layer; the base is scaled by
//! `c = log10(contrast) / (max(base) − min(base))`, target contrast 5 by default, the
//! detail kept, and the result offset so that the largest base value maps to display 1:
//! `log10 Ld = c·(base − max(base)) + detail`. Colour by ratio, clipped.
//!
//! The bilateral filter (spatial σs = 2 % of the larger image side, range σr = 0.4 log10
//! units, the paper's values) is the bilateral grid of Paris and Durand, "A Fast
//! Approximation of the Bilateral Filter using a Signal Processing Approach", ECCV 2006:
//! values and weights splatted (trilinear) into a grid of cells `σs × σs × σr`, the grid
//! convolved in its three axes with the binomial kernel `[1 4 6 4 1]/16` (σ ≈ 1 cell),
//! then sliced (trilinear) and divided. It replaces the paper's piecewise-linear
//! approximation on a downsampled image, to the same end: O(pixels) whatever σs.
//!
//! It streams in four passes over the rows, memory the grid (about
//! `(W/σs) × (H/σs) × (6/σr)` cells, 2 floats each), each pass exact:
//!
//! 1. the largest and smallest luminance: the black floor (`1e-6 ×` the largest) and the
//!    grid's range extent (from the floor or the smallest to the largest log);
//! 2. splat every pixel into the grid, row by row; then blur the grid;
//! 3. slice the base at every pixel for its min and max (`c` and the offset need them
//!    before the first output row, and they are extremes over the pixels, not the cells);
//! 4. slice again and map, row by row.
//!
//! A first statistics pass rather than range cells anchored at absolute multiples of σr
//! growing as values arrive: the floor for black is relative to the largest luminance,
//! which only the end of a pass knows, and it is the lower range edge whenever a pixel is
//! black; so one cheap pass makes the grid the same as in memory, with no approximation.
// `!(x > y)` is meant where it appears: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::common::Colour;
use super::stream::{par_pixels, Emit, Gather, Pass, PendingRow};
use crate::ImageView;
use rayon::prelude::*;

/// Settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Durand2002Params {
    /// Target base contrast (paper: 5).
    pub contrast: f64,
    /// Spatial σ as a fraction of the larger side (paper: 0.02).
    pub sigma_spatial: f64,
    /// Range σ, log10 units (paper: 0.4).
    pub sigma_range: f64,
}

impl Default for Durand2002Params {
    fn default() -> Self {
        Durand2002Params {
            contrast: 5.0,
            sigma_spatial: 0.02,
            sigma_range: 0.4,
        }
    }
}

/// log10 of a luminance, with black lifted to a floor (a log needs a positive value).
fn log_floor(l: f32, floor: f32) -> f32 {
    l.max(floor).log10()
}

/// Cells of padding around the data on every side of the grid.
const PAD: usize = 2;

/// A bilateral grid of `(Σ value·weight, Σ weight)` cells `σs × σs × σr`, index
/// `(y·gw + x)·gd + z`, its range axis starting `PAD` cells under `lo`.
#[derive(Debug, Clone)]
pub(crate) struct Grid {
    cells: Vec<[f32; 2]>,
    gw: usize,
    gh: usize,
    gd: usize,
    ss: f64,
    sr: f64,
    lo: f32,
}

impl Grid {
    /// An empty grid for a `w × h` image with values in `lo..=hi`.
    pub(crate) fn new(w: usize, h: usize, ss: f64, sr: f64, lo: f32, hi: f32) -> Self {
        let ss = ss.max(1.0);
        let gw = (w as f64 / ss).ceil() as usize + 1 + 2 * PAD;
        let gh = (h as f64 / ss).ceil() as usize + 1 + 2 * PAD;
        let gd = (f64::from(hi - lo) / sr).ceil() as usize + 1 + 2 * PAD;
        Grid {
            cells: vec![[0f32; 2]; gw * gh * gd],
            gw,
            gh,
            gd,
            ss,
            sr,
            lo,
        }
    }

    #[inline]
    fn idx(&self, x: usize, y: usize, z: usize) -> usize {
        (y * self.gw + x) * self.gd + z
    }

    #[inline]
    fn coord(&self, x: usize, y: usize, val: f32) -> (f64, f64, f64) {
        (
            x as f64 / self.ss + PAD as f64,
            y as f64 / self.ss + PAD as f64,
            f64::from(val - self.lo) / self.sr + PAD as f64,
        )
    }

    /// Splats row `y` of values (trilinear), in the order of the pixels.
    pub(crate) fn splat_row(&mut self, y: usize, vals: &[f32]) {
        for (x, &val) in vals.iter().enumerate() {
            let (gx, gy, gz) = self.coord(x, y, val);
            let (x0, y0, z0) = (gx as usize, gy as usize, gz as usize);
            let (fx, fy, fz) = (gx - x0 as f64, gy - y0 as f64, gz - z0 as f64);
            for (dy, wy) in [(0, 1.0 - fy), (1, fy)] {
                for (dx, wx) in [(0, 1.0 - fx), (1, fx)] {
                    for (dz, wz) in [(0, 1.0 - fz), (1, fz)] {
                        let wt = (wx * wy * wz) as f32;
                        let i = self.idx(x0 + dx, y0 + dy, z0 + dz);
                        let c = &mut self.cells[i];
                        c[0] += wt * val;
                        c[1] += wt;
                    }
                }
            }
        }
    }

    /// Convolves the grid with `[1 4 6 4 1]/16` along z, x, y (cells in parallel, each on
    /// its own).
    pub(crate) fn blur(&mut self) {
        let k = [
            1.0f32 / 16.0,
            4.0 / 16.0,
            6.0 / 16.0,
            4.0 / 16.0,
            1.0 / 16.0,
        ];
        let mut b = vec![[0f32; 2]; self.cells.len()];
        let strides = [1usize, self.gd, self.gw * self.gd];
        let dims = [self.gd, self.gw, self.gh];
        for axis in 0..3 {
            let (st, len) = (strides[axis], dims[axis]);
            let a = &self.cells;
            b.par_iter_mut().enumerate().for_each(|(i, o)| {
                let pos = (i / st) % len;
                let mut s = [0f32; 2];
                for (j, &kv) in k.iter().enumerate() {
                    let q = pos as isize + j as isize - 2;
                    if q >= 0 && (q as usize) < len {
                        let c = a[i + q as usize * st - pos * st];
                        s[0] += kv * c[0];
                        s[1] += kv * c[1];
                    }
                }
                *o = s;
            });
            std::mem::swap(&mut self.cells, &mut b);
        }
    }

    /// The filtered value at pixel `(x, y)` of value `val` (trilinear slice, divided).
    #[inline]
    pub(crate) fn slice(&self, x: usize, y: usize, val: f32) -> f32 {
        let (gx, gy, gz) = self.coord(x, y, val);
        let (x0, y0, z0) = (gx as usize, gy as usize, gz as usize);
        let (fx, fy, fz) = (gx - x0 as f64, gy - y0 as f64, gz - z0 as f64);
        let mut s = [0f64; 2];
        for (dy, wy) in [(0, 1.0 - fy), (1, fy)] {
            for (dx, wx) in [(0, 1.0 - fx), (1, fx)] {
                for (dz, wz) in [(0, 1.0 - fz), (1, fz)] {
                    let c = self.cells[self.idx(x0 + dx, y0 + dy, z0 + dz)];
                    let wt = wx * wy * wz;
                    s[0] += wt * f64::from(c[0]);
                    s[1] += wt * f64::from(c[1]);
                }
            }
        }
        if s[1] > 1e-12 {
            (s[0] / s[1]) as f32
        } else {
            val
        }
    }
}

/// The bilateral grid filter of `v` (`w × h`), spatial σ `ss` pixels, range σ `sr`: the
/// grid the passes build, in one call (for tests).
#[cfg(test)]
pub(crate) fn bilateral_grid(v: &[f32], w: usize, h: usize, ss: f64, sr: f64) -> Vec<f32> {
    let lo = v.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    if !(hi > lo) {
        return v.to_vec();
    }
    let mut g = Grid::new(w, h, ss, sr, lo, hi);
    for (y, r) in v.chunks_exact(w).enumerate() {
        g.splat_row(y, r);
    }
    g.blur();
    let mut out = v.to_vec();
    for (y, r) in out.chunks_exact_mut(w).enumerate() {
        for (x, d) in r.iter_mut().enumerate() {
            *d = g.slice(x, y, *d);
        }
    }
    out
}

/// What every pass knows.
#[derive(Debug, Clone, Copy)]
struct Setup {
    colour: Colour,
    p: Durand2002Params,
    width: usize,
    height: usize,
    channels: usize,
}

impl Setup {
    fn sigma_spatial_px(&self) -> f64 {
        self.p.sigma_spatial * self.width.max(self.height) as f64
    }

    /// World luminance of each pixel of `row`, as f32, into `out`.
    fn luminance(&self, row: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.extend(
            row.chunks_exact(self.channels)
                .map(|px| self.colour.world(px) as f32),
        );
    }
}

/// Pass 1: the largest and smallest luminance.
struct Extremes {
    s: Setup,
    min: f32,
    max: f32,
    lum: Vec<f32>,
}

impl Gather for Extremes {
    fn push_row(&mut self, row: &[f32]) {
        self.s.luminance(row, &mut self.lum);
        for &l in &self.lum {
            self.min = self.min.min(l);
            self.max = self.max.max(l);
        }
    }

    fn finish(self: Box<Self>) -> Pass {
        // Black pixels: a floor 1e-6 under the maximum (they stay black through the ratio).
        let max = self.max.max(0.0);
        let floor = if max > 0.0 { max * 1e-6 } else { 1.0 };
        let (lo, hi) = (log_floor(self.min, floor), log_floor(max, floor));
        let s = self.s;
        if !(hi > lo) {
            // One value (or none): the base is the image, there is nothing to filter.
            return Pass::Emit(Box::new(Map::new(s, floor, None, lo, hi)));
        }
        let grid = Grid::new(
            s.width,
            s.height,
            s.sigma_spatial_px(),
            s.p.sigma_range,
            lo,
            hi,
        );
        Pass::Gather(Box::new(Splat {
            s,
            floor,
            grid,
            y: 0,
            lum: Vec::new(),
        }))
    }
}

/// Pass 2: every pixel's log luminance splatted into the grid.
struct Splat {
    s: Setup,
    floor: f32,
    grid: Grid,
    y: usize,
    lum: Vec<f32>,
}

impl Gather for Splat {
    fn push_row(&mut self, row: &[f32]) {
        self.s.luminance(row, &mut self.lum);
        for l in &mut self.lum {
            *l = log_floor(*l, self.floor);
        }
        self.grid.splat_row(self.y, &self.lum);
        self.y += 1;
    }

    fn finish(self: Box<Self>) -> Pass {
        let Splat {
            s, floor, mut grid, ..
        } = *self;
        grid.blur();
        Pass::Gather(Box::new(BaseRange {
            s,
            floor,
            grid,
            y: 0,
            min: f32::INFINITY,
            max: f32::NEG_INFINITY,
            vb: vec![[0f32; 2]; s.width],
        }))
    }
}

/// The log luminance and the base of every pixel of row `y`, chunks in parallel.
fn log_and_base(
    s: &Setup,
    floor: f32,
    grid: Option<&Grid>,
    y: usize,
    row: &[f32],
    out: &mut [[f32; 2]],
) {
    out.par_chunks_mut(1024)
        .zip(row.par_chunks(1024 * s.channels))
        .enumerate()
        .for_each(|(i, (o, r))| {
            for (j, (px, d)) in r.chunks_exact(s.channels).zip(o).enumerate() {
                let v = log_floor(s.colour.world(px) as f32, floor);
                let b = grid.map_or(v, |g| g.slice(i * 1024 + j, y, v));
                *d = [v, b];
            }
        });
}

/// Pass 3: the smallest and largest base over the pixels.
struct BaseRange {
    s: Setup,
    floor: f32,
    grid: Grid,
    y: usize,
    min: f32,
    max: f32,
    vb: Vec<[f32; 2]>,
}

impl Gather for BaseRange {
    fn push_row(&mut self, row: &[f32]) {
        log_and_base(
            &self.s,
            self.floor,
            Some(&self.grid),
            self.y,
            row,
            &mut self.vb,
        );
        for &[_, b] in &self.vb {
            self.min = self.min.min(b);
            self.max = self.max.max(b);
        }
        self.y += 1;
    }

    fn finish(self: Box<Self>) -> Pass {
        let s = *self;
        Pass::Emit(Box::new(Map::new(s.s, s.floor, Some(s.grid), s.min, s.max)))
    }
}

/// Pass 4: `log10 Ld = c·(base − max(base)) + detail`, colour by ratio.
struct Map {
    s: Setup,
    floor: f32,
    grid: Option<Grid>,
    bmin: f32,
    bmax: f32,
    c: f64,
    y: usize,
    row: PendingRow,
    vb: Vec<[f32; 2]>,
}

impl Map {
    fn new(s: Setup, floor: f32, grid: Option<Grid>, bmin: f32, bmax: f32) -> Self {
        let spread = f64::from(bmax - bmin);
        let c = if spread > 1e-9 {
            s.p.contrast.log10() / spread
        } else {
            1.0
        };
        Map {
            s,
            floor,
            grid,
            bmin,
            bmax,
            c,
            y: 0,
            row: PendingRow::default(),
            vb: vec![[0f32; 2]; s.width],
        }
    }
}

impl Emit for Map {
    fn params(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("compression", self.c),
            ("base_min", f64::from(self.bmin)),
            ("base_max", f64::from(self.bmax)),
            ("sigma_spatial_px", self.s.sigma_spatial_px()),
            ("sigma_range", self.s.p.sigma_range),
            ("luminance_scale", self.s.colour.luminance_scale),
        ]
    }

    fn push_row(&mut self, row: &[f32]) {
        self.row.push(row);
    }

    fn pop_row(&mut self, out: &mut [f32]) -> bool {
        let Some(row) = self.row.take() else {
            return false;
        };
        let s = self.s;
        log_and_base(
            &s,
            self.floor,
            self.grid.as_ref(),
            self.y,
            row,
            &mut self.vb,
        );
        let (vb, c, bmax) = (&self.vb, self.c, self.bmax);
        par_pixels(row, s.channels, out, |x, px, o| {
            let [v, b] = vb[x];
            let detail = f64::from(v - b);
            let ld = 10f64.powf(c * f64::from(b - bmax) + detail);
            s.colour.write(px, ld, o);
        });
        self.y += 1;
        true
    }
}

/// The first of the streaming passes of Durand & Dorsey 2002 over a `width × height` image
/// of `channels`-valued pixels (see the module documentation).
pub fn gather(
    width: usize,
    height: usize,
    channels: usize,
    colour: Colour,
    p: &Durand2002Params,
) -> Box<dyn Gather> {
    Box::new(Extremes {
        s: Setup {
            colour,
            p: *p,
            width,
            height,
            channels,
        },
        min: f32::INFINITY,
        max: f32::NEG_INFINITY,
        lum: Vec::new(),
    })
}

/// Durand & Dorsey 2002 on a whole image: linear display RGB and the parameters used.
pub fn durand2002(
    image: &ImageView<'_>,
    colour: Colour,
    p: &Durand2002Params,
) -> (Vec<f32>, Vec<(&'static str, f64)>) {
    let g = gather(image.width(), image.height(), image.channels(), colour, p);
    super::stream::run_passes(g, image)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_keeps_constants_and_edges() {
        let v = vec![0.7f32; 40 * 30];
        let b = bilateral_grid(&v, 40, 30, 4.0, 0.4);
        assert!(b.iter().all(|x| (x - 0.7).abs() < 1e-6));
        // A step of 3 log units (≫ σr): the halves stay apart.
        let v: Vec<f32> = (0..40 * 30)
            .map(|i| if i % 40 < 20 { 0.0 } else { 3.0 })
            .collect();
        let b = bilateral_grid(&v, 40, 30, 4.0, 0.4);
        for (x, y) in v.iter().zip(&b) {
            assert!((x - y).abs() < 0.05, "{x} {y}");
        }
    }

    #[test]
    fn hand_values_2x1() {
        // Luminances 1 and 1000 (k = 1): log10 0 and 3; σs = max(0.02·2, 1) = 1 px but
        // σr = 0.4 ≪ 3, so the base is the image itself (detail 0), to within the grid's
        // leakage between range cells 7.5 apart (none with a 5-tap kernel).
        // c = log10 5 / 3 = 0.232990; Ld(1000) = 10^0 = 1; Ld(1) = 10^(−3c) = 1/5 = 0.2.
        let px = [1.0f32, 1.0, 1.0, 1000.0, 1000.0, 1000.0];
        let view = ImageView::new(&px, 2, 1, 3).unwrap();
        let colour = Colour {
            luminance_scale: 1.0,
            weights: [0.252, 0.664, 0.084],
            saturation: 1.0,
        };
        let (out, params) = durand2002(&view, colour, &Durand2002Params::default());
        assert!((params[0].1 - 0.232_990).abs() < 1e-5, "{params:?}");
        assert!((out[0] - 0.2).abs() < 1e-4, "{}", out[0]);
        assert!((out[3] - 1.0).abs() < 1e-4, "{}", out[3]);
    }

    #[test]
    fn passes_match_the_whole_image_recipe() {
        // The four passes against the recipe on whole planes: floor and extent from the
        // image, grid filter, base extremes over the pixels, then the mapping.
        let (w, h) = (23, 17);
        let mut px = Vec::new();
        for i in 0..w * h {
            let (x, y) = ((i % w) as f32, (i / w) as f32);
            let l = if i % 7 == 3 {
                0.0
            } else {
                10f32.powf(x / 5.0 - 1.0 + (y / 3.0).sin())
            };
            px.extend_from_slice(&[l, l * 0.9, l * 1.1]);
        }
        let view = ImageView::new(&px, w, h, 3).unwrap();
        let colour = Colour {
            luminance_scale: 1.0,
            weights: [0.252, 0.664, 0.084],
            saturation: 1.0,
        };
        let p = Durand2002Params::default();
        let (out, params) = durand2002(&view, colour, &p);
        let lum: Vec<f32> = px.chunks_exact(3).map(|q| colour.world(q) as f32).collect();
        let floor = lum.iter().copied().fold(0f32, f32::max) * 1e-6;
        let logl: Vec<f32> = lum.iter().map(|&l| log_floor(l, floor)).collect();
        let base = bilateral_grid(&logl, w, h, 0.02 * 23.0, 0.4);
        let bmin = base.iter().copied().fold(f32::INFINITY, f32::min);
        let bmax = base.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let c = p.contrast.log10() / f64::from(bmax - bmin);
        assert_eq!(params[0].1, c);
        assert_eq!(params[2].1, f64::from(bmax));
        // Black pixels sit on the floor, so the base spans about 6 decades.
        assert!(bmax - bmin > 5.0, "{bmin} {bmax}");
        for i in 0..w * h {
            let ld = 10f64.powf(c * f64::from(base[i] - bmax) + f64::from(logl[i] - base[i]));
            let mut want = [0f32; 3];
            colour.write(&px[i * 3..i * 3 + 3], ld, &mut want);
            assert_eq!(&out[i * 3..i * 3 + 3], &want, "pixel {i}");
        }
    }
}
