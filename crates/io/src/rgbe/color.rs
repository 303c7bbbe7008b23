//! RGBE pixels and Radiance's colour primaries.

/// Converts one RGBE pixel to linear RGB as Radiance's `colr_color` does:
/// `(m + 0.5) · 2^(e − 136)` for each mantissa `m`, and 0 when `e = 0`. The `+ 0.5` puts the
/// value in the middle of the interval that `setcolr`'s truncation mapped to `m`.
///
/// This is the reference the table-driven decoder is tested against.
pub fn rgbe_to_rgb(px: [u8; 4]) -> [f32; 3] {
    if px[3] == 0 {
        return [0.0; 3];
    }
    let f = 2f64.powi(i32::from(px[3]) - 136);
    [
        ((f64::from(px[0]) + 0.5) * f) as f32,
        ((f64::from(px[1]) + 0.5) * f) as f32,
        ((f64::from(px[2]) + 0.5) * f) as f32,
    ]
}

/// Converts linear RGB to one RGBE pixel as Radiance's `setcolr` does: with
/// `max = m · 2^e` (`frexp`, `m ∈ [0.5, 1)`), each mantissa is `⌊c · 2^(8 − e)⌋` and the
/// exponent byte is `e + 128`. Negative and non-finite components are written as 0; a
/// maximum below 10⁻³² gives black; values of 2¹²⁷ and more saturate.
pub fn rgb_to_rgbe(rgb: [f32; 3]) -> [u8; 4] {
    let c = rgb.map(|v| {
        if v.is_finite() && v > 0.0 {
            f64::from(v)
        } else {
            0.0
        }
    });
    let d = c[0].max(c[1]).max(c[2]);
    if d <= 1e-32 {
        return [0; 4];
    }
    // frexp for a positive normal f64 (every f32 is normal as an f64): d = m·2^e, m ∈ [0.5, 1).
    let e = ((d.to_bits() >> 52) & 0x7ff) as i32 - 1022;
    // Beyond 2^127 the exponent byte would overflow; the mantissas saturate at 255 instead.
    let e = e.min(127);
    let scale = 2f64.powi(8 - e);
    [
        (c[0] * scale) as u8,
        (c[1] * scale) as u8,
        (c[2] * scale) as u8,
        (e + 128) as u8,
    ]
}

/// `2^(e − 136)` for each exponent byte, 0 for `e = 0` (so `(m + 0.5) · table[0]` is 0).
pub(super) fn exponent_table() -> [f32; 256] {
    let mut t = [0.0f32; 256];
    for (e, v) in t.iter_mut().enumerate().skip(1) {
        *v = 2f64.powi(e as i32 - 136) as f32;
    }
    t
}

/// Radiance's standard primaries and equal-energy white, CIE (x, y): R, G, B, white.
pub const RADIANCE_PRIMARIES: [f64; 8] = [
    0.640,
    0.330,
    0.290,
    0.600,
    0.150,
    0.060,
    1.0 / 3.0,
    1.0 / 3.0,
];

/// The matrix taking linear RGB in `primaries` (CIE x, y of R, G, B, white) to XYZ, with
/// RGB (1, 1, 1) mapped to the white point at Y = 1 (Radiance's `comprgb2xyzmat`; computed by
/// [`crate::color::rgb_to_xyz`], the one colour module).
pub fn rgb_to_xyz_matrix(primaries: &[f64; 8]) -> Option<[[f64; 3]; 3]> {
    let p = primaries;
    crate::color::rgb_to_xyz(&crate::color::Primaries {
        red: [p[0], p[1]],
        green: [p[2], p[3]],
        blue: [p[4], p[5]],
        white: [p[6], p[7]],
    })
}

#[inline]
pub(super) fn pixel(exp: &[f32; 256], r: u8, g: u8, b: u8, e: u8) -> [f32; 3] {
    let f = exp[usize::from(e)];
    [
        (f32::from(r) + 0.5) * f,
        (f32::from(g) + 0.5) * f,
        (f32::from(b) + 0.5) * f,
    ]
}

pub(super) fn apply_matrix(m: &[[f32; 3]; 3], dst: &mut [f32]) {
    for px in dst.chunks_exact_mut(3) {
        let (x, y, z) = (px[0], px[1], px[2]);
        px[0] = m[0][0] * x + m[0][1] * y + m[0][2] * z;
        px[1] = m[1][0] * x + m[1][1] * y + m[1][2] * z;
        px[2] = m[2][0] * x + m[2][1] * y + m[2][2] * z;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colr_color_hand_values() {
        // f = 2^(129-136) = 1/128: R = 128.5/128, G = 64.5/128, B = 32.5/128.
        assert_eq!(
            rgbe_to_rgb([128, 64, 32, 129]),
            [128.5 / 128.0, 64.5 / 128.0, 32.5 / 128.0]
        );
        // The same as decimals: 1.00390625, 0.50390625, 0.25390625.
        assert_eq!(rgbe_to_rgb([128, 64, 32, 129])[1], 0.503_906_25);
        // e = 128: f = 1/256, R = 128.5/256 = 0.501953125.
        assert_eq!(rgbe_to_rgb([128, 0, 255, 128])[0], 128.5 / 256.0);
        // m = 0 still gives half a step: 0.5/256.
        assert_eq!(rgbe_to_rgb([128, 0, 255, 128])[1], 0.001953125);
        // 255.5/256.
        assert_eq!(rgbe_to_rgb([128, 0, 255, 128])[2], 255.5 / 256.0);
        // e = 0 is black whatever the mantissas.
        assert_eq!(rgbe_to_rgb([200, 100, 50, 0]), [0.0; 3]);
    }

    #[test]
    fn table_matches_reference_for_every_byte() {
        let t = exponent_table();
        for e in 0..=255u8 {
            for m in [0u8, 1, 127, 128, 200, 255] {
                let want = rgbe_to_rgb([m, m, m, e]);
                assert_eq!(pixel(&t, m, m, m, e), want, "m={m} e={e}");
            }
        }
    }

    #[test]
    fn setcolr_hand_values() {
        // 1.0 = 0.5·2^1: e = 1, scale 2^7: R = 128; 0.5·128 = 64; 0.25·128 = 32; byte 129.
        assert_eq!(rgb_to_rgbe([1.0, 0.5, 0.25]), [128, 64, 32, 129]);
        // 3.0 = 0.75·2^2: scale 2^6: 192, and 1.0·64 = 64, byte 130.
        assert_eq!(rgb_to_rgbe([3.0, 1.0, 0.0]), [192, 64, 0, 130]);
        assert_eq!(rgb_to_rgbe([0.0, 0.0, 0.0]), [0; 4]);
        assert_eq!(rgb_to_rgbe([1e-33, 0.0, 0.0]), [0; 4]);
        assert_eq!(rgb_to_rgbe([-1.0, f32::NAN, f32::INFINITY]), [0; 4]);
        assert_eq!(rgb_to_rgbe([-1.0, 1.0, f32::NAN]), [0, 128, 0, 129]);
        assert_eq!(rgb_to_rgbe([f32::MAX, 0.0, 0.0]), [255, 0, 0, 255]);
    }

    #[test]
    fn setcolr_round_trip_within_half_a_mantissa_step() {
        let mut x = 1e-30f32;
        while x < 1e30 {
            for rgb in [[x, x * 0.3, x * 0.01], [x * 0.9, x, x * 0.5], [0.0, 0.0, x]] {
                let back = rgbe_to_rgb(rgb_to_rgbe(rgb));
                let max = rgb[0].max(rgb[1]).max(rgb[2]);
                for c in 0..3 {
                    let err = (back[c] - rgb[c]).abs();
                    assert!(err <= max / 256.0 * 1.0001, "{rgb:?} -> {back:?}");
                }
            }
            x *= 1.37;
        }
    }

    #[test]
    fn standard_primaries_give_radiance_luminance_weights() {
        // Radiance's CIE_rf, CIE_gf, CIE_bf (color.h): .265074126, .670114631, .064811243,
        // which differ from the exact 1/3 white's weights in the fifth decimal.
        let m = rgb_to_xyz_matrix(&RADIANCE_PRIMARIES).unwrap();
        for (got, want) in m[1].iter().zip([0.265074126, 0.670114631, 0.064811243]) {
            assert!((got - want).abs() < 1e-4, "{:?}", m[1]);
        }
        // White (1, 1, 1) maps to equal-energy X = Y = Z = 1.
        for row in m {
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        }
    }
}
