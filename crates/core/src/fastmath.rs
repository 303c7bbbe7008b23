//! Branch-free `log2`, `exp2` and rounding for `f32` that the compiler vectorises.
//!
//! Error bound (checked in the tests): relative error of `exp2(log2(x) · p)` below 2e-5
//! (5.7e-6 measured, for `x` in [1e-20, 1e20] and `p` in [0.3, 1.4]; most of it the `f32`
//! rounding of `log2(x) · p` for large |log2 x|), far below the 1/255 of an 8-bit level and
//! the 1/65535 of a 16-bit level after the sRGB encode (whose slope is at most 12.92).

/// Plain multiply-adds, not `mul_add`: without FMA in the target that calls libm.
///
/// `log2(x)` for positive normal `x`: exponent plus `2·atanh(z)/ln 2` of the mantissa,
/// `z = (m − 1)/(m + 1)` with `m` in [√½, √2), series to `z⁷` (|z| ≤ 0.1716: truncation
/// error at most 4.2e-8, about the `f32` rounding of the result; the `z⁹` term cost 4 % of
/// the kernel's time).
#[inline(always)]
pub(crate) fn log2(x: f32) -> f32 {
    let bits = x.to_bits();
    // Move the mantissa into [√½, √2) by borrowing from the exponent.
    let offset = 0x3f35_04f3u32; // bits of √½
    let e = (bits.wrapping_sub(offset) as i32) >> 23;
    let m = f32::from_bits(bits.wrapping_sub((e as u32) << 23));
    let z = (m - 1.0) / (m + 1.0);
    let z2 = z * z;
    // 2/ln2 · (z + z³/3 + z⁵/5 + z⁷/7)
    let poly = z2 * (1.0 / 7.0) + 1.0 / 5.0;
    let poly = z2 * poly + 1.0 / 3.0;
    let poly = z2 * poly + 1.0;
    e as f32 + z * poly * std::f32::consts::LOG2_E * 2.0
}

/// 1.5·2²³: adding it rounds an `f32` of magnitude below 2²² to an integer.
pub(crate) const MAGIC: f32 = 12_582_912.0;

/// Rounds `x` (|x| < 2²²) to the nearest integer (ties to even) as an `i32`, in a form
/// the compiler vectorises.
#[inline(always)]
pub(crate) fn round_to_i32(x: f32) -> i32 {
    (x + MAGIC).to_bits().wrapping_sub(MAGIC.to_bits()) as i32
}

/// `2^x`, with `x` clamped to [-126, 126]: integer part into the exponent bits, fraction by
/// a degree-5 polynomial `1 + f·q(f)` on [-0.5, 0.5], fitted for relative error (iteratively
/// reweighted least squares, `2^0 = 1` exactly): 1.9e-7 in `f32`, about the rounding of the
/// degree-6 Taylor polynomial it replaced, with one multiply-add and one multiply fewer.
#[inline(always)]
// The first coefficient is fitted, 2e-7 below ln 2: not the constant.
#[allow(clippy::approx_constant)]
pub(crate) fn exp2(x: f32) -> f32 {
    let x = x.clamp(-126.0, 126.0);
    // Round to nearest by the 1.5·2²³ trick (exact for |x| < 2²²): the integer then sits in
    // the low mantissa bits of `t`, so no float-to-int conversion is needed (Rust's
    // saturating `as i32` does not vectorise on SSE2; `round` is a libm call there).
    let t = x + MAGIC;
    let n = t - MAGIC;
    let f = x - n;
    let p = f * 0.001_326_472_6 + 0.009_671_513;
    let p = f * p + 0.055_507_336;
    let p = f * p + 0.240_222_42;
    let p = f * p + 0.693_147;
    let p = f * p + 1.0;
    let int = t.to_bits().wrapping_sub(MAGIC.to_bits()) as i32;
    let scale = f32::from_bits(((int + 127) as u32) << 23);
    p * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log2_is_accurate_over_the_normal_range() {
        let mut x = f32::MIN_POSITIVE;
        let mut worst = 0.0f64;
        while x < 1e38 {
            let got = f64::from(log2(x));
            let want = f64::from(x).log2();
            worst = worst.max((got - want).abs() / want.abs().max(1.0));
            x *= 1.000_37;
        }
        // Error relative to max(1, |log2 x|): f32 rounding of the result alone is 6e-8.
        eprintln!("log2: worst error {worst:.2e}");
        assert!(worst < 3e-7, "worst log2 error {worst}");
    }

    #[test]
    fn exp2_is_accurate() {
        let mut worst = 0.0f64;
        let mut x = -126.0f32;
        while x <= 126.0 {
            let got = f64::from(exp2(x));
            let want = f64::from(x).exp2();
            worst = worst.max(((got - want) / want).abs());
            x += 0.0137;
        }
        eprintln!("exp2: worst relative error {worst:.2e}");
        assert!(worst < 1e-6, "worst exp2 relative error {worst}");
        assert_eq!(exp2(1000.0), exp2(126.0));
    }

    #[test]
    fn power_is_accurate() {
        let mut worst = 0.0f64;
        for &p in &[0.3f32, 0.61, 1.0, 1.117, 1.4] {
            let mut x = 1e-20f32;
            while x < 1e20 {
                let got = f64::from(exp2(log2(x) * p));
                let want = f64::from(x).powf(f64::from(p));
                worst = worst.max(((got - want) / want).abs());
                x *= 1.013;
            }
        }
        eprintln!("power: worst relative error {worst:.2e}");
        assert!(worst < 2e-5, "worst power relative error {worst}");
    }
}
