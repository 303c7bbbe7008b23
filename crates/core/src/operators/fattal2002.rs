//! Fattal, Lischinski, Werman, "Gradient Domain High Dynamic Range Compression", ACM TOG
//! 21(3), 2002 (SIGGRAPH):
//!
//! - `H = ln L` (luminance lifted to a floor of 1e-4·`Lwa` so black has a log);
//! - a Gaussian pyramid `H0 … Hd` (binomial `[1 4 6 4 1]/16` blur, then every second
//!   sample), down to a coarsest level of at least 32 pixels on its short side;
//! - at each level the central-difference gradient `∇Hk` divided by `2^(k+1)` (eq. 8) and
//!   the attenuation `φk = (α/‖∇Hk‖)·(‖∇Hk‖/α)^β` (eq. 5), `α` = 0.1 × the level's mean
//!   gradient magnitude, `β` = 0.85;
//! - `Φd = φd`, `Φk = L(Φk+1)·φk` with `L` bilinear upsampling (eq. 7), `Φ = Φ0`;
//! - `G = ∇H·Φ` with forward differences (eq. 6), `div G` with backward differences, and
//!   `∇²I = div G` solved with Neumann boundaries by a 2-D DCT-II / DCT-III (`rustdct`):
//!   the 5-point Laplacian is diagonal in that basis, eigenvalues
//!   `2cos(πu/W) + 2cos(πv/H) − 4`, the mean (`u = v = 0`) set to 0;
//! - `Lout = exp(I)`, normalised so its 0.1st and 99.5th percentiles map to 0 and 1 (the
//!   paper leaves the final scale open; these are pfstmo_fattal02's black and white
//!   points); colour `C_out = (C/L)^s · Lout` with `s = 0.6` (section 5), clipped.
//!
//! It does not stream: the Poisson solve is global (every output pixel depends on every
//! gradient of the image), and so are the percentiles of `Lout`; the whole image is held in
//! memory (a few planes of it). The other reference operators stream
//! ([`super::streaming`]).

use super::common::{luminance_image, percentile_of, Colour};
use crate::ImageView;
use rayon::prelude::*;
use rustdct::DctPlanner;

/// Settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fattal2002Params {
    /// `α` as a multiple of the mean gradient magnitude (paper: 0.1).
    pub alpha: f64,
    /// `β` (paper: 0.8 to 0.9; 0.85).
    pub beta: f64,
    /// Colour saturation `s` (paper: 0.4 to 0.6; 0.6).
    pub saturation: f64,
    /// Percentiles of `Lout` mapped to 0 and 1.
    pub black_white: (f64, f64),
}

impl Default for Fattal2002Params {
    fn default() -> Self {
        Fattal2002Params {
            alpha: 0.1,
            beta: 0.85,
            saturation: 0.6,
            black_white: (0.1, 99.5),
        }
    }
}

/// `[1 4 6 4 1]/16` blur then 2× decimation.
fn downsample(v: &[f32], w: usize, h: usize) -> (Vec<f32>, usize, usize) {
    let k = [1.0f32, 4.0, 6.0, 4.0, 1.0];
    let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
    let at = |x: isize, y: isize| {
        v[(y.clamp(0, h as isize - 1) as usize) * w + x.clamp(0, w as isize - 1) as usize]
    };
    let mut out = vec![0f32; nw * nh];
    out.par_chunks_mut(nw).enumerate().for_each(|(y, o)| {
        for (x, d) in o.iter_mut().enumerate() {
            let (cx, cy) = (2 * x as isize, 2 * y as isize);
            let mut s = 0f32;
            for (j, ky) in k.iter().enumerate() {
                for (i, kx) in k.iter().enumerate() {
                    s += ky * kx * at(cx + i as isize - 2, cy + j as isize - 2);
                }
            }
            *d = s / 256.0;
        }
    });
    (out, nw, nh)
}

/// φ of one level (eq. 5 with eq. 8's gradients).
fn attenuation(v: &[f32], w: usize, h: usize, level: usize, p: &Fattal2002Params) -> Vec<f32> {
    let scale = 2f32.powi(level as i32 + 1);
    let at = |x: usize, y: usize| v[y * w + x];
    let mut mag = vec![0f32; w * h];
    mag.par_chunks_mut(w).enumerate().for_each(|(y, o)| {
        for (x, m) in o.iter_mut().enumerate() {
            let gx = (at((x + 1).min(w - 1), y) - at(x.saturating_sub(1), y)) / scale;
            let gy = (at(x, (y + 1).min(h - 1)) - at(x, y.saturating_sub(1))) / scale;
            *m = (gx * gx + gy * gy).sqrt();
        }
    });
    let mean = mag.par_iter().map(|&m| f64::from(m)).sum::<f64>() / (w * h) as f64;
    let alpha = (p.alpha * mean).max(1e-12);
    let beta = p.beta;
    mag.par_iter_mut().for_each(|m| {
        // ‖∇H‖ floored so that flat regions get a finite (large) φ, multiplied by ~0.
        let g = f64::from(*m).max(alpha * 1e-3);
        *m = ((alpha / g) * (g / alpha).powf(beta)) as f32;
    });
    mag
}

/// Bilinear upsampling of `v` (`w × h`) to `nw × nh`.
fn upsample(v: &[f32], w: usize, h: usize, nw: usize, nh: usize) -> Vec<f32> {
    let mut out = vec![0f32; nw * nh];
    out.par_chunks_mut(nw).enumerate().for_each(|(y, o)| {
        // Coarse sample i lies on fine sample 2i (`downsample` keeps the even samples).
        let fy = (y as f32 * 0.5).min((h - 1) as f32);
        let y0 = fy as usize;
        let y1 = (y0 + 1).min(h - 1);
        let ty = fy - y0 as f32;
        for (x, d) in o.iter_mut().enumerate() {
            let fx = (x as f32 * 0.5).min((w - 1) as f32);
            let x0 = fx as usize;
            let x1 = (x0 + 1).min(w - 1);
            let tx = fx - x0 as f32;
            let top = v[y0 * w + x0] * (1.0 - tx) + v[y0 * w + x1] * tx;
            let bot = v[y1 * w + x0] * (1.0 - tx) + v[y1 * w + x1] * tx;
            *d = top * (1.0 - ty) + bot * ty;
        }
    });
    out
}

/// Solves `∇²I = f` (5-point Laplacian, Neumann boundaries, zero mean) by DCT.
pub(crate) fn poisson_neumann(f: &[f64], w: usize, h: usize) -> Vec<f64> {
    let mut planner = DctPlanner::new();
    let (d2w, d3w) = (planner.plan_dct2(w), planner.plan_dct3(w));
    let (d2h, d3h) = (planner.plan_dct2(h), planner.plan_dct3(h));
    let rows = |buf: &mut [f64],
                len: usize,
                plan: &std::sync::Arc<dyn rustdct::TransformType2And3<f64>>,
                inverse: bool| {
        let scratch_len = plan.get_scratch_len();
        buf.par_chunks_mut(len).for_each_init(
            || vec![0f64; scratch_len],
            |s, r| {
                if inverse {
                    plan.process_dct3_with_scratch(r, s)
                } else {
                    plan.process_dct2_with_scratch(r, s)
                }
            },
        );
    };
    let transpose = |src: &[f64], w: usize, h: usize| {
        let mut dst = vec![0f64; w * h];
        dst.par_chunks_mut(h).enumerate().for_each(|(x, row)| {
            for (y, d) in row.iter_mut().enumerate() {
                *d = src[y * w + x];
            }
        });
        dst
    };
    let mut a = f.to_vec();
    rows(&mut a, w, &d2w, false);
    let mut t = transpose(&a, w, h); // w rows of h: t[u*h + v]
    rows(&mut t, h, &d2h, false);
    let pi = std::f64::consts::PI;
    t.par_chunks_mut(h).enumerate().for_each(|(u, row)| {
        let cu = 2.0 * (pi * u as f64 / w as f64).cos() - 2.0;
        for (v, x) in row.iter_mut().enumerate() {
            let lambda = cu + 2.0 * (pi * v as f64 / h as f64).cos() - 2.0;
            *x = if u == 0 && v == 0 { 0.0 } else { *x / lambda };
        }
    });
    rows(&mut t, h, &d3h, true);
    let mut a = transpose(&t, h, w);
    rows(&mut a, w, &d3w, true);
    // DCT-III(DCT-II(x)) = (N/2)·x per axis.
    let norm = 4.0 / (w * h) as f64;
    a.par_iter_mut().for_each(|x| *x *= norm);
    a
}

/// Fattal et al. 2002 on a whole image: linear display RGB and the parameters used.
pub fn fattal2002(
    image: &ImageView<'_>,
    colour: Colour,
    p: &Fattal2002Params,
) -> (Vec<f32>, Vec<(&'static str, f64)>) {
    let (w, h) = (image.width(), image.height());
    let lum = luminance_image(image, &colour);
    let n = (w * h) as f64;
    let lsum: f64 = lum.par_iter().map(|&l| (f64::from(l) + 1e-30).ln()).sum();
    let lwa = (lsum / n).exp();
    let floor = ((1e-4 * lwa).max(1e-30)) as f32;
    let hlog: Vec<f32> = lum.par_iter().map(|&l| l.max(floor).ln()).collect();

    // Pyramid and attenuation, coarse to fine (eq. 7).
    let mut levels = vec![(hlog.clone(), w, h)];
    while levels
        .last()
        .map(|l| l.1.min(l.2) / 2 >= 32)
        .unwrap_or(false)
    {
        let (v, lw, lh) = levels.last().unwrap();
        let next = downsample(v, *lw, *lh);
        levels.push(next);
    }
    let mut phi: Option<(Vec<f32>, usize, usize)> = None;
    for (k, (v, lw, lh)) in levels.iter().enumerate().rev() {
        let mut a = attenuation(v, *lw, *lh, k, p);
        if let Some((c, cw, ch)) = &phi {
            let up = upsample(c, *cw, *ch, *lw, *lh);
            a.par_iter_mut().zip(&up).for_each(|(x, u)| *x *= u);
        }
        phi = Some((a, *lw, *lh));
    }
    let phi = phi.unwrap().0;
    let n_levels = levels.len();
    drop(levels);

    // G = ∇H·Φ (forward differences, 0 across the border), div G (backward).
    let at = |x: usize, y: usize| f64::from(hlog[y * w + x]);
    let gx = |x: usize, y: usize| {
        if x + 1 < w {
            (at(x + 1, y) - at(x, y)) * f64::from(phi[y * w + x])
        } else {
            0.0
        }
    };
    let gy = |x: usize, y: usize| {
        if y + 1 < h {
            (at(x, y + 1) - at(x, y)) * f64::from(phi[y * w + x])
        } else {
            0.0
        }
    };
    let mut div = vec![0f64; w * h];
    div.par_chunks_mut(w).enumerate().for_each(|(y, o)| {
        for (x, d) in o.iter_mut().enumerate() {
            let mut s = gx(x, y) + gy(x, y);
            if x > 0 {
                s -= gx(x - 1, y);
            }
            if y > 0 {
                s -= gy(x, y - 1);
            }
            *d = s;
        }
    });
    let i = poisson_neumann(&div, w, h);
    drop(div);
    let lout: Vec<f32> = i.par_iter().map(|&v| v.exp() as f32).collect();
    let lo = percentile_of(&lout, p.black_white.0);
    let hi = percentile_of(&lout, p.black_white.1);
    let span = if hi > lo { hi - lo } else { 1.0 };
    let c = Colour {
        saturation: p.saturation,
        ..colour
    };
    let mut out = vec![0f32; w * h * 3];
    out.par_chunks_mut(w * 3).enumerate().for_each(|(y, o)| {
        let row = image.row(y);
        for x in 0..w {
            let ld = if hi > lo {
                f64::from((lout[y * w + x] - lo) / span)
            } else {
                // A flat result (constant image): mid grey.
                0.5
            };
            c.write(&row[x * image.channels()..], ld, &mut o[x * 3..x * 3 + 3]);
        }
    });
    let params = vec![
        ("alpha", p.alpha),
        ("beta", p.beta),
        ("saturation", p.saturation),
        ("levels", n_levels as f64),
        ("black", f64::from(lo)),
        ("white", f64::from(hi)),
        ("luminance_scale", colour.luminance_scale),
    ];
    (out, params)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upsampling_registers_coarse_samples_on_the_even_fine_ones() {
        // A ramp v = x + 10 y survives downsample (binomial, keeps the even samples) and
        // upsample away from the clamped borders: coarse (i, j) lies on fine (2i, 2j).
        let (w, h) = (16, 12);
        let v: Vec<f32> = (0..w * h)
            .map(|i| (i % w) as f32 + 10.0 * (i / w) as f32)
            .collect();
        let (c, cw, ch) = downsample(&v, w, h);
        assert_eq!((cw, ch), (8, 6));
        assert!((c[2 * cw + 3] - (6.0 + 10.0 * 4.0)).abs() < 1e-4);
        let up = upsample(&c, cw, ch, w, h);
        for y in 2..h - 3 {
            for x in 2..w - 3 {
                let (got, want) = (up[y * w + x], v[y * w + x]);
                assert!((got - want).abs() < 1e-3, "({x}, {y}): {got} vs {want}");
            }
        }
    }

    #[test]
    fn poisson_solves_a_known_laplacian() {
        // I = a 3×2 field with zero mean; f = its Neumann 5-point Laplacian, worked by hand:
        // I = [1 0 -1; 2 0 -2] (rows). Laplacian at (0,0): (0 − 1) + (2 − 1) = 0;
        // (1,0): (1 − 0) + (−1 − 0) + (0 − 0) = 0; (2,0): (0 − (−1)) + (−2 − (−1)) = 0;
        // (0,1): (0 − 2) + (1 − 2) = −3; (1,1): (2 − 0) + (−2 − 0) + (0 − 0) = 0;
        // (2,1): (0 + 2) + (−1 + 2) = 3. The solver must return I (mean 0).
        let f = [0.0, 0.0, 0.0, -3.0, 0.0, 3.0];
        let i = poisson_neumann(&f, 3, 2);
        let want = [1.0, 0.0, -1.0, 2.0, 0.0, -2.0];
        for (a, b) in i.iter().zip(want) {
            assert!((a - b).abs() < 1e-9, "{i:?}");
        }
    }

    #[test]
    fn a_constant_image_is_mid_grey() {
        // Constant luminance: every gradient 0, div G = 0, I = 0, Lout = 1 everywhere: the
        // percentiles coincide and the documented flat result, 0.5, is used.
        let px = vec![2.0f32; 4 * 3 * 3];
        let view = ImageView::new(&px, 4, 3, 3).unwrap();
        let colour = Colour {
            luminance_scale: 1.0,
            weights: [0.252, 0.664, 0.084],
            saturation: 1.0,
        };
        let (out, _) = fattal2002(&view, colour, &Fattal2002Params::default());
        assert!(out.iter().all(|&v| (v - 0.5).abs() < 1e-6));
    }
}
