//! The one linear-light downscaler, for previews, contact sheets and tiles: every output pixel
//! is the mean of the input area it covers, in linear values (averaging encoded values would
//! darken edges and highlights). `hdrtm compare` resamples to a size, `hdrtm view` by whole
//! factors for its tile pyramid; both are [`area`] with different steps.

use rayon::prelude::*;

/// A component as the averages count it: NaN, infinite and negative values are 0.
#[inline]
fn clean(v: f32) -> f32 {
    if v.is_finite() && v > 0.0 {
        v
    } else {
        0.0
    }
}

/// The weights of the input indices for each output index along one axis: output `o` covers
/// `[o·step, (o+1)·step)` clipped to `[0, n0)`, each input index weighted by its overlap over
/// the covered length.
fn taps(n0: usize, n: usize, step: f64) -> Vec<Vec<(usize, f64)>> {
    (0..n)
        .map(|o| {
            let (a, b) = (o as f64 * step, (o + 1) as f64 * step);
            // A last pixel that sticks out of the image (whole factors that do not divide the
            // size) is the mean of what it covers; rounding at an exact fit is not sticking out.
            let covered = if b > n0 as f64 + 1e-6 {
                n0 as f64 - a
            } else {
                step
            };
            let mut t = Vec::new();
            let mut i = a.floor() as usize;
            while (i as f64) < b && i < n0 {
                let wgt = (b.min(i as f64 + 1.0) - a.max(i as f64)) / covered;
                if wgt > 0.0 {
                    t.push((i, wgt));
                }
                i += 1;
            }
            t
        })
        .collect()
}

/// Resamples linear RGB(A) `src` (`w0 × h0` pixels of `ch` values, packed) to `w × h` RGB
/// (alpha dropped) by area averaging: a fit to the new size, with fractional edge weights.
/// The same size gives the cleaned input back.
pub fn area(src: &[f32], w0: usize, h0: usize, ch: usize, w: usize, h: usize) -> Vec<f32> {
    if (w, h) == (w0, h0) {
        return src
            .chunks_exact(ch)
            .flat_map(|p| [clean(p[0]), clean(p[1]), clean(p[2])])
            .collect();
    }
    let (sx, sy) = (w0 as f64 / w as f64, h0 as f64 / h as f64);
    resample(src, w0, h0, ch, (w, sx), (h, sy))
}

/// Averages `f × f` blocks of linear RGB(A) `src` into RGB (alpha dropped): the output is
/// `⌈w0/f⌉ × ⌈h0/f⌉`, and partial blocks at the right and bottom edges are the means of the
/// pixels they hold. Returns the pixels with the width and height.
pub fn blocks(src: &[f32], w0: usize, h0: usize, ch: usize, f: usize) -> (Vec<f32>, usize, usize) {
    let f = f.max(1);
    let (w, h) = (w0.div_ceil(f), h0.div_ceil(f));
    if f == 1 {
        return (area(src, w0, h0, ch, w, h), w, h);
    }
    let step = f as f64;
    (resample(src, w0, h0, ch, (w, step), (h, step)), w, h)
}

/// Output rows in parallel; each is the vertical weighted sum of its input rows, each of those
/// resampled horizontally first (in `f64`).
fn resample(
    src: &[f32],
    w0: usize,
    h0: usize,
    ch: usize,
    (w, sx): (usize, f64),
    (h, sy): (usize, f64),
) -> Vec<f32> {
    let (tx, ty) = (taps(w0, w, sx), taps(h0, h, sy));
    let horizontal = |y: usize, row: &mut [f64]| {
        row.fill(0.0);
        for (x, t) in tx.iter().enumerate() {
            for &(i, wgt) in t {
                let p = &src[(y * w0 + i) * ch..];
                for k in 0..3 {
                    row[x * 3 + k] += wgt * f64::from(clean(p[k]));
                }
            }
        }
    };
    let mut out = vec![0f32; w * h * 3];
    out.par_chunks_mut(w * 3)
        .zip(ty.par_iter())
        .for_each(|(o, t)| {
            let mut rows = vec![0f64; t.len() * w * 3];
            for (r, &(i, _)) in rows.chunks_exact_mut(w * 3).zip(t) {
                horizontal(i, r);
            }
            for (x, v) in o.iter_mut().enumerate() {
                let s: f64 = t
                    .iter()
                    .enumerate()
                    .map(|(j, &(_, wgt))| wgt * rows[j * w * 3 + x])
                    .sum();
                *v = s as f32;
            }
        });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fit_averages_areas_with_fractional_weights() {
        // 3 pixels to 2: [a, b, c] → [a + b/2, b/2 + c] / 1.5.
        let src: Vec<f32> = [1.0, 4.0, 7.0].iter().flat_map(|&v| [v, 0.0, v]).collect();
        let out = area(&src, 3, 1, 3, 2, 1);
        assert_eq!(out.len(), 6);
        assert!((out[0] - (1.0 + 2.0) / 1.5).abs() < 1e-6);
        assert!((out[3] - (2.0 + 7.0) / 1.5).abs() < 1e-6);
        assert_eq!(out[1], 0.0);
    }

    #[test]
    fn blocks_average_whole_and_partial_blocks() {
        // 5×1 by 2: [1+2]/2, [3+4]/2, [5]/1.
        let src: Vec<f32> = (1..=5).flat_map(|v| [v as f32, 1.0, 0.0, 9.0]).collect();
        let (out, w, h) = blocks(&src, 5, 1, 4, 2);
        assert_eq!((w, h), (3, 1));
        let red: Vec<f32> = out.chunks_exact(3).map(|p| p[0]).collect();
        assert_eq!(red, vec![1.5, 3.5, 5.0]);
        assert!(out.chunks_exact(3).all(|p| p[1] == 1.0 && p[2] == 0.0));
    }

    #[test]
    fn blocks_of_a_two_dimensional_image() {
        // 3×3 by 2: corner block of 4, edge blocks of 2, the last corner of 1.
        let v = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
        let src: Vec<f32> = v.iter().flat_map(|&x| [x, x, x]).collect();
        let (out, w, h) = blocks(&src, 3, 3, 3, 2);
        assert_eq!((w, h), (2, 2));
        let red: Vec<f32> = out.chunks_exact(3).map(|p| p[0]).collect();
        assert_eq!(red, vec![3.0, 4.5, 7.5, 9.0]);
    }

    #[test]
    fn bad_components_count_as_zero_and_energy_is_kept() {
        let mut src = vec![2.0f32; 6 * 4 * 3];
        src[0] = f32::NAN;
        src[3] = -5.0;
        src[6] = f32::INFINITY;
        let out = area(&src, 6, 4, 3, 4, 3);
        let sum_in: f64 = src.iter().map(|&v| f64::from(clean(v))).sum::<f64>() / 24.0;
        let sum_out: f64 = out.iter().map(|&v| f64::from(v)).sum::<f64>() / 12.0;
        assert!((sum_in - sum_out).abs() < 1e-5, "{sum_in} vs {sum_out}");
        assert!(out.iter().all(|v| v.is_finite() && *v >= 0.0));
    }
}
