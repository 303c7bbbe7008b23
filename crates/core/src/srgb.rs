//! The sRGB transfer function (IEC 61966-2-1) and fast encoders built on it.

use std::sync::OnceLock;

/// sRGB encoding of a linear value in [0, 1]: `12.92·v` below 0.0031308, else
/// `1.055·v^(1/2.4) − 0.055`.
pub fn encode(v: f64) -> f64 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// sRGB decoding, the inverse of [`encode`].
pub fn decode(e: f64) -> f64 {
    let e = e.clamp(0.0, 1.0);
    if e <= 0.040_45 {
        e / 12.92
    } else {
        ((e + 0.055) / 1.055).powf(2.4)
    }
}

/// Exact 8-bit encode: `round(255 · encode(v))`.
pub fn encode_u8(v: f64) -> u8 {
    (encode(v) * 255.0).round() as u8
}

/// Exact 16-bit encode: `round(65535 · encode(v))`.
pub fn encode_u16(v: f64) -> u16 {
    (encode(v) * 65535.0).round() as u16
}

/// A linear display value as [`encode_u8`] and [`encode_u16`] take it: clamped to [0, 1],
/// NaN and infinities as 0 (an operator's output holds none; this keeps garbage black).
pub fn clean(v: f32) -> f64 {
    if v.is_finite() {
        f64::from(v).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Exact 8-bit encode of a row of linear display values: `out[i] = encode_u8(clean(linear[i]))`
/// ([`clean`]), over the shorter of the two.
pub fn encode_row_u8(linear: &[f32], out: &mut [u8]) {
    for (o, &v) in out.iter_mut().zip(linear) {
        *o = encode_u8(clean(v));
    }
}

/// Encodes a row of linear display values into `out`'s sample type: 8- or 16-bit sRGB, or
/// the [`clean`]ed linear values for float outputs; over the shorter of the two.
pub fn encode_row(linear: &[f32], out: crate::OutputBuf<'_>) {
    match out {
        crate::OutputBuf::U8(o) => encode_row_u8(linear, o),
        crate::OutputBuf::U16(o) => o
            .iter_mut()
            .zip(linear)
            .for_each(|(d, &v)| *d = encode_u16(clean(v))),
        crate::OutputBuf::F32(o) => o
            .iter_mut()
            .zip(linear)
            .for_each(|(d, &v)| *d = clean(v) as f32),
    }
}

/// Entries of the 8-bit lookup table, indexed by `round(v · (LUT_SIZE − 1))`.
pub(crate) const LUT_SIZE: usize = 1 << 14;
/// The 8-bit table.
pub(crate) type Lut8 = [u8; LUT_SIZE];

/// The 8-bit table: entry `i` is [`level_u8`] of the index `i`, the encode of `i / (LUT_SIZE −
/// 1)` in levels, indexed by `round(v · (LUT_SIZE − 1))`. The steepest slope of the encode is
/// 12.92 · 255 = 3295 levels per unit, so a half step of the index, 0.5 / 16383, moves the
/// result by at most 0.1 level, and the cubics are within 0.03 level of the encode: the table
/// is never more than 1 level from [`encode_u8`] (tested over the `f32` values of [0, 1]).
///
/// The portable and AVX2 kernels read the table; the AVX-512 kernel evaluates [`level_u8`] in
/// vectors instead, which gives the table's bytes exactly (tested for every index). In AVX2,
/// with eight-entry permutations, the cubics were no faster than the table's byte reads.
pub(crate) fn lut_u8() -> &'static Lut8 {
    static LUT: OnceLock<Box<Lut8>> = OnceLock::new();
    LUT.get_or_init(|| {
        let c = cubics();
        let mut t = Box::new([0u8; LUT_SIZE]);
        for (i, e) in t.iter_mut().enumerate() {
            *e = level_u8(c, i as f32);
        }
        t
    })
}

/// The largest index in the encode's linear segment: `51 / 16383 ≤ 0.0031308 < 52 / 16383`.
pub(crate) const LINEAR_TOP: f32 = 51.0;
/// The linear segment in levels per index: `12.92 · 255 / (LUT_SIZE − 1)`.
pub(crate) const LINEAR_SLOPE: f32 = (12.92 * 255.0 / (LUT_SIZE - 1) as f64) as f32;
/// The biased exponent of the lowest binade of indices the cubics cover, `[2⁵, 2⁶)`.
pub(crate) const CUBIC_EXPONENT: u32 = 127 + 5;

/// The encode above its linear segment, in levels of the index, as one cubic a binade of the
/// index: for `2^(k+5) ≤ i < 2^(k+6)` (`k` = 0 to 8), with `t = i / 2^(k+5) − 1` in [0, 1),
/// `c[0][k] + t·(c[1][k] + t·(c[2][k] + t·c[3][k]))`. Interpolated at the four Chebyshev nodes
/// of [0, 1] in `f64`: that interpolation's error bound, `max |f⁗| / (2³ · 4!) · ½⁴`, is 0.065
/// level in the top binade; 0.022 is measured (tested: under 0.03 at every index; 122 of the
/// 16384 bytes differ from the exactly rounded encode's, by one level). Sixteen entries a row
/// (the rest zero), one AVX-512 register: the AVX-512 kernel finds the coefficients of a
/// binade with a permutation, no memory read.
#[derive(Debug)]
pub(crate) struct Cubics {
    pub(crate) c: [[f32; 16]; 4],
}

/// The cubics, fitted once.
pub(crate) fn cubics() -> &'static Cubics {
    static C: OnceLock<Cubics> = OnceLock::new();
    C.get_or_init(|| {
        let mut c = [[0f32; 16]; 4];
        for k in 0..9 {
            let lo = f64::from(1u32 << (k + 5));
            let f = |t: f64| {
                let x = lo * (1.0 + t) / (LUT_SIZE - 1) as f64;
                255.0 * (1.055 * x.powf(1.0 / 2.4) - 0.055)
            };
            // The Vandermonde system at the nodes, solved by Gauss–Jordan elimination (four
            // unknowns, once: not worth a linear-algebra dependency).
            let mut a = [[0f64; 5]; 4];
            for (j, row) in a.iter_mut().enumerate() {
                let t = 0.5 - 0.5 * ((2 * j + 1) as f64 * std::f64::consts::PI / 8.0).cos();
                *row = [1.0, t, t * t, t * t * t, f(t)];
            }
            for col in 0..4 {
                let piv = (col..4)
                    .max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))
                    .unwrap_or(col);
                a.swap(col, piv);
                let pivot_row = a[col];
                for (r, row) in a.iter_mut().enumerate() {
                    if r != col {
                        let q = row[col] / pivot_row[col];
                        for (x, p) in row.iter_mut().zip(pivot_row) {
                            *x -= q * p;
                        }
                    }
                }
            }
            for (d, cd) in c.iter_mut().enumerate() {
                cd[k] = (a[d][4] / a[d][d]) as f32;
            }
        }
        Cubics { c }
    })
}

/// The encode in levels (unrounded) of the table index `qf` (an integer from 0 to
/// `LUT_SIZE − 1`, as `f32`): linear up to [`LINEAR_TOP`], else the cubic of its binade, in
/// fused multiply-adds. The AVX-512 kernel performs these operations in this order (its
/// `vfmadd`s round as `mul_add` does, once, on every target: where the CPU has no FMA,
/// `mul_add` is libm's, run once a table entry, when the table is built).
#[inline(always)]
pub(crate) fn level(c: &Cubics, qf: f32) -> f32 {
    let bits = qf.to_bits();
    // Masked like the kernels' permutation (the low four bits): an index in the linear
    // segment reads some row and discards it.
    let k = ((bits >> 23).wrapping_sub(CUBIC_EXPONENT) & 15) as usize;
    let t = f32::from_bits(bits & 0x007f_ffff | 0x3f80_0000) - 1.0;
    let p = t.mul_add(c.c[3][k], c.c[2][k]);
    let p = t.mul_add(p, c.c[1][k]);
    let p = t.mul_add(p, c.c[0][k]);
    if qf <= LINEAR_TOP {
        qf * LINEAR_SLOPE
    } else {
        p
    }
}

/// [`level`] rounded to the nearest level (ties to even).
#[inline(always)]
pub(crate) fn level_u8(c: &Cubics, qf: f32) -> u8 {
    crate::fastmath::round_to_i32(level(c, qf)) as u8
}

/// The table index of `v`, clamped to [0, 1] (NaN gives 0). Vectorisable.
#[inline(always)]
pub(crate) fn lut_index(v: f32) -> u32 {
    // max/min map NaN to 0 (clamp would keep it); the rounding avoids a float-to-int
    // conversion (see fastmath).
    #[allow(clippy::manual_clamp)]
    let v = v.max(0.0).min(1.0);
    crate::fastmath::round_to_i32(v * (LUT_SIZE - 1) as f32) as u32
}

/// Fast 8-bit encode through the table.
#[cfg(test)]
pub(crate) fn encode_u8_lut(lut: &Lut8, v: f32) -> u8 {
    lut[(lut_index(v) as usize).min(LUT_SIZE - 1)]
}

/// Fast 16-bit encode with the vectorisable `log2`/`exp2` (error under 0.1 level).
#[inline(always)]
pub(crate) fn encode_u16_fast(v: f32) -> u16 {
    let v = v.clamp(0.0, 1.0);
    let curve =
        1.055 * crate::fastmath::exp2(crate::fastmath::log2(v.max(1e-30)) * (1.0 / 2.4)) - 0.055;
    let e = if v <= 0.003_130_8 { 12.92 * v } else { curve };
    crate::fastmath::round_to_i32(e * 65535.0) as u16
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_values() {
        // 0.5 -> 1.055·0.5^(1/2.4) − 0.055 = 1.055·0.7491535 − 0.055 = 0.7353569 -> 187.5 -> 188.
        assert!((encode(0.5) - 0.735_356_9).abs() < 1e-7);
        assert_eq!(encode_u8(0.5), 188);
        // 18 % grey -> 0.4613561 -> 117.6 -> 118.
        assert_eq!(encode_u8(0.18), 118);
        assert_eq!(encode_u8(0.0), 0);
        assert_eq!(encode_u8(1.0), 255);
        assert_eq!(encode_u16(1.0), 65535);
        // Linear segment: 0.001 -> 0.01292 -> 3.29 -> 3.
        assert_eq!(encode_u8(0.001), 3);
        for e in [0.0, 0.02, 0.3, 0.7, 1.0] {
            assert!((encode(decode(e)) - e).abs() < 1e-12);
        }
    }

    #[test]
    fn row_encoder_is_the_exact_encode() {
        let lin = [
            0.5,
            0.18,
            0.0,
            1.0,
            0.001,
            -1.0,
            7.0,
            f32::NAN,
            f32::INFINITY,
        ];
        let mut out = [9u8; 9];
        encode_row_u8(&lin, &mut out);
        assert_eq!(out, [188, 118, 0, 255, 3, 0, 255, 0, 0]);
    }

    #[test]
    fn lut_is_within_one_level_everywhere() {
        let lut = lut_u8();
        let mut bits = 0u32;
        let one = 1.0f32.to_bits();
        let mut worst = 0i32;
        // Every f32 in [0, 1] with a stride of 16 ulps (over 66 million values).
        while bits <= one {
            let v = f32::from_bits(bits);
            let d = (encode_u8_lut(lut, v) as i32 - encode_u8(f64::from(v)) as i32).abs();
            worst = worst.max(d);
            bits += 16;
        }
        assert!(worst <= 1, "worst {worst}");
        assert_eq!(encode_u8_lut(lut, f32::NAN), 0);
        assert_eq!(encode_u8_lut(lut, 7.0), 255);
    }

    #[test]
    fn cubics_follow_the_encode_at_every_index() {
        let c = cubics();
        let mut worst = 0f64;
        for i in 0..LUT_SIZE {
            let exact = 255.0 * encode(i as f64 / (LUT_SIZE - 1) as f64);
            worst = worst.max((f64::from(level(c, i as f32)) - exact).abs());
        }
        // 0.022 level measured (the interpolation bound is 0.065); a wrong coefficient, node
        // or binade is far more.
        assert!(worst < 0.03, "worst {worst} levels");
        // The ends of the segments: the last linear index, the first cubic one, the ends of
        // the binades, and the last index.
        assert_eq!(level(c, 51.0), 51.0 * LINEAR_SLOPE);
        for i in [52u32, 63, 64, 8191, 8192, 16383] {
            let exact = 255.0 * encode(f64::from(i) / (LUT_SIZE - 1) as f64);
            assert!(
                (f64::from(level(c, i as f32)) - exact).abs() < 0.03,
                "index {i}"
            );
        }
        assert_eq!(level_u8(c, 16383.0), 255);
        assert_eq!(level_u8(c, 0.0), 0);
    }

    #[test]
    fn fast_u16_is_within_one_level() {
        let mut worst = 0i32;
        for i in 0..=1_000_000u32 {
            let v = i as f32 / 1_000_000.0;
            let d = (encode_u16_fast(v) as i32 - encode_u16(f64::from(v)) as i32).abs();
            worst = worst.max(d);
        }
        assert!(worst <= 1, "worst {worst}");
    }
}
