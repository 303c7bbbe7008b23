//! The 8-bit kernel in AVX-512 intrinsics, where the CPU has AVX-512 F, BW, DQ and VBMI.
//!
//! The same arithmetic as [`Mapper::map_chunks`] in the same order, with fused multiply-adds
//! only in the encode's cubics (fused too where the table is built), so the samples are the
//! portable kernel's bit for bit (tested against it). What AVX-512 adds over the AVX2 kernel
//! (`simd::map_avx2`):
//! - the 8-bit sRGB table is not read: its bytes are the cubics it is built from
//!   (`srgb::level_u8`), evaluated in vectors with the coefficients found by a permutation of
//!   one register. The table's reads, byte by byte or by a gather a channel, were half of the
//!   kernel's time (`bandwidth` example, one thread: 32 ms with gathers, 17 ms with none); the
//!   fused cubics are 8–9 % faster than their products and sums;
//! - sixteen pixels a vector, and 32 registers for the blocks of the three loops;
//! - the bytes of sixteen pixels put in place by one byte permutation (VBMI) and stored at once,
//!   instead of by scalar stores;
//! - the sanitising in one instruction a channel (`vfixupimmps`, by the value's class); the
//!   counts of NaN, ±∞ and negative values taken only in the blocks that have one (a class
//!   test a channel finds them);
//! - the roundings to the nearest integer in one instruction (`vrndscaleps`, `vcvtps2dq`) and
//!   `exp2`'s power of two by `vscalefps`, where the portable kernel adds and subtracts
//!   `1.5 · 2²³` and builds the power from its bits: the same values;
//! - a picture held as `f16` is widened as it is loaded (`vcvtph2ps`, exact), not converted
//!   to `f32` rows first.
//!
//! The intrinsics are stable since Rust 1.89, above the workspace's `rust-version`: the items
//! are compiled by 1.89 and newer only (`rustversion`), and older compilers keep the AVX2
//! kernel. Like `simd`, this module's `unsafe` is the intrinsics and their pointers.
#![allow(unsafe_code)]
// Every item using the 1.89 intrinsics is compiled by 1.89 or newer only (`rustversion`).
#![allow(clippy::incompatible_msrv)]

use crate::map::{Mapper, RowStats};
use half::f16;

/// The input values the kernel loads, sixteen at a time: `f32`, or `f16` (a held half
/// picture), widened exactly. Only the kernel reads its items, which older compilers and
/// other processors do not build.
#[rustversion::attr(before(1.89), allow(dead_code))]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) trait Source: Copy {
    /// Whether the values are `f16`.
    const HALF: bool;
    /// `f(values as f32)`, converting them first where they are not `f32` (at most 64 pixels
    /// of 4 channels: a block whose values the counts need, or the kernel's last pixels).
    fn with_f32<R>(values: &[Self], f: impl FnOnce(&[f32]) -> R) -> R;
}

impl Source for f32 {
    const HALF: bool = false;
    fn with_f32<R>(values: &[f32], f: impl FnOnce(&[f32]) -> R) -> R {
        f(values)
    }
}

impl Source for f16 {
    const HALF: bool = true;
    fn with_f32<R>(values: &[f16], f: impl FnOnce(&[f32]) -> R) -> R {
        use half::slice::HalfFloatSliceExt;
        let mut buf = [0f32; 4 * 64];
        let buf = &mut buf[..values.len()];
        values.convert_to_f32_slice(buf);
        f(buf)
    }
}

/// Whether the AVX-512 kernel may run: the CPU has AVX-512 F, BW, DQ and VBMI, and neither
/// `HDRTM_NO_SIMD` nor `HDRTM_NO_AVX512` is set (the latter keeps the AVX2 kernel, to compare).
#[cfg(target_arch = "x86_64")]
#[rustversion::since(1.89)]
fn has_avx512() -> bool {
    use std::sync::OnceLock;
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| {
        crate::simd::has_avx2()
            && std::env::var_os("HDRTM_NO_AVX512").is_none()
            && std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512bw")
            && std::is_x86_feature_detected!("avx512dq")
            && std::is_x86_feature_detected!("avx512vbmi")
    })
}

/// Maps a row to 8-bit sRGB (`SC` source and `DC` destination channels) with the AVX-512
/// kernel, or returns `None` where it cannot run: no AVX-512 on the CPU, a saturation other
/// than 1, or a compiler older than 1.89.
#[rustversion::since(1.89)]
#[inline]
pub(crate) fn map_u8<S: Source, const SC: usize, const DC: usize>(
    m: &Mapper,
    src: &[S],
    dst: &mut [u8],
) -> Option<RowStats> {
    #[cfg(target_arch = "x86_64")]
    {
        if m.saturation32 == 1.0 && has_avx512() {
            // SAFETY: `kernel` only requires AVX-512 F, BW, DQ and VBMI (and AVX2 and FMA,
            // which `has_avx512` checks too), checked at run time.
            return Some(unsafe { kernel::<S, SC, DC>(m, src, dst) });
        }
    }
    let _ = (m, src, dst);
    None
}

/// Before Rust 1.89 the AVX-512 intrinsics are unstable: the AVX2 kernel runs.
#[rustversion::before(1.89)]
#[inline]
pub(crate) fn map_u8<S: Source, const SC: usize, const DC: usize>(
    _: &Mapper,
    _: &[S],
    _: &mut [u8],
) -> Option<RowStats> {
    None
}

/// Vectors of sixteen pixels per block.
#[cfg(target_arch = "x86_64")]
#[rustversion::since(1.89)]
const BLOCK: usize = 4;

/// Where the `SC == 3` loads put channel `c` of pixel `p`: the first permutation takes the
/// pixels whose value lies in the first two vectors (`3p + c < 32`) from them, the second
/// keeps those and takes the rest from the third vector.
#[cfg(target_arch = "x86_64")]
#[rustversion::since(1.89)]
const fn rgb_indices(c: usize) -> ([i32; 16], [i32; 16]) {
    let (mut first, mut second) = ([0i32; 16], [0i32; 16]);
    let mut p = 0;
    while p < 16 {
        let k = 3 * p + c;
        if k < 32 {
            first[p] = k as i32;
            second[p] = p as i32;
        } else {
            second[p] = (k - 32 + 16) as i32;
        }
        p += 1;
    }
    (first, second)
}

/// The byte permutation from four planes of sixteen bytes (R, G, B, A) to `DC` interleaved
/// samples a pixel. For `SC == 4` the loads' transpose leaves pixel `4j + k` in lane `4k + j`.
#[cfg(target_arch = "x86_64")]
#[rustversion::since(1.89)]
const fn pack_indices(sc: usize, dc: usize) -> [u8; 64] {
    let mut idx = [0u8; 64];
    let mut o = 0;
    while o < 16 * dc {
        let (q, c) = (o / dc, o % dc);
        let lane = if sc == 4 { 4 * (q % 4) + q / 4 } else { q };
        idx[o] = (16 * c + lane) as u8;
        o += 1;
    }
    idx
}

/// The kernel: blocks of 64 pixels in three loops (loads and luminances, the curve, the
/// encode), as in the AVX2 kernel, so that the curve's long chain of dependent operations
/// overlaps across a block; the last `width % 64` pixels go through [`Mapper::map_chunks`].
#[cfg(target_arch = "x86_64")]
#[rustversion::since(1.89)]
#[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512dq,avx512vbmi")]
fn kernel<S: Source, const SC: usize, const DC: usize>(
    m: &Mapper,
    src: &[S],
    dst: &mut [u8],
) -> RowStats {
    use std::arch::x86_64::*;
    let n = src.len() / SC;
    // The stores below rely on it (the callers' check_row makes it so).
    assert!(dst.len() >= n * DC, "destination shorter than the row");
    let n64 = n / (16 * BLOCK) * (16 * BLOCK);
    let ps = |v: f32| _mm512_set1_ps(v);
    let [wr, wg, wb] = m.weights32.map(ps);
    let (log2_a, p, inv_w2) = (ps(m.log2_a), ps(m.exponent), ps(m.inv_white2));
    let (zero, one) = (_mm512_setzero_ps(), ps(1.0));
    let load_i32 = |a: &[i32; 16]| {
        // SAFETY: sixteen i32 from an array of sixteen.
        unsafe { _mm512_loadu_si512(a.as_ptr().cast()) }
    };
    let rgb_idx = [0, 1, 2].map(|c| {
        let (a, b) = rgb_indices(c);
        (load_i32(&a), load_i32(&b))
    });
    const PACK3: [u8; 64] = pack_indices(3, 3);
    const PACK4: [u8; 64] = pack_indices(4, 4);
    const PACK34: [u8; 64] = pack_indices(3, 4);
    const PACK43: [u8; 64] = pack_indices(4, 3);
    let pack = match (SC, DC) {
        (3, 3) => &PACK3,
        (4, 4) => &PACK4,
        (3, _) => &PACK34,
        _ => &PACK43,
    };
    // SAFETY: 64 bytes from an array of 64.
    let pack = unsafe { _mm512_loadu_si512(pack.as_ptr().cast()) };
    // The 48 bytes of sixteen RGB pixels.
    let store_mask: __mmask64 = if DC == 4 { !0 } else { (1 << 48) - 1 };
    // The values the counts may have to count: NaN, ±∞, negative (finite), and subnormals of
    // either sign (whether the class "negative" holds negative subnormals or not); a superset,
    // so that a block without any is counted by none of its values (the common case).
    let unusual = |v: __m512| _mm512_fpclass_ps_mask::<0xf9>(v);
    // sanitize (c > 0 and c < ∞, else +0) in one instruction, by the value's class: quiet and
    // signalling NaN, ±0, −∞, +∞ and negative values give +0; +1 and other positive values
    // (subnormals too: the default MXCSR does not treat them as zero) keep themselves.
    let sanitize_table = _mm512_set1_epi32(0x1888_1888);
    let clean = |v: __m512| _mm512_fixupimm_ps::<0>(v, v, sanitize_table);
    let cubics = coefficients(crate::srgb::cubics());
    let (mut nonfinite, mut negative) = (0u64, 0u64);
    for i0 in (0..n64).step_by(16 * BLOCK) {
        let mut planes = [[zero; BLOCK]; 4];
        let mut lsel = [one; BLOCK];
        let mut inv = [zero; BLOCK];
        let mut flagged: __mmask16 = 0;
        for j in 0..BLOCK {
            let i = i0 + 16 * j;
            // SAFETY: pixels i..i + 16 lie inside `src` (i + 16 <= n64 <= n).
            let sp = unsafe { src.as_ptr().add(i * SC) };
            // SAFETY: values 16k..16k + 16 of those pixels (k < SC).
            let load = |k: usize| unsafe {
                if S::HALF {
                    _mm512_cvtph_ps(_mm256_loadu_si256(sp.add(16 * k).cast()))
                } else {
                    _mm512_loadu_ps(sp.add(16 * k).cast())
                }
            };
            let (r, g, b, a) = if SC == 3 {
                let (x, y, z) = (load(0), load(1), load(2));
                let [r, g, b] = rgb_idx.map(|(first, second)| {
                    _mm512_permutex2var_ps(_mm512_permutex2var_ps(x, first, y), second, z)
                });
                (r, g, b, one)
            } else {
                // A 4 × 4 transpose in each 128-bit lane: pixel 4j + k lands in lane 4k + j,
                // put right by the byte permutation of the encode.
                let (x, y, z, w) = (load(0), load(1), load(2), load(3));
                let (t0, t1) = (_mm512_unpacklo_ps(x, y), _mm512_unpackhi_ps(x, y));
                let (t2, t3) = (_mm512_unpacklo_ps(z, w), _mm512_unpackhi_ps(z, w));
                (
                    _mm512_shuffle_ps::<0x44>(t0, t2),
                    _mm512_shuffle_ps::<0xee>(t0, t2),
                    _mm512_shuffle_ps::<0x44>(t1, t3),
                    _mm512_shuffle_ps::<0xee>(t1, t3),
                )
            };
            flagged |= unusual(r) | unusual(g) | unusual(b);
            let (r, g, b) = (clean(r), clean(g), clean(b));
            let l = _mm512_add_ps(
                _mm512_add_ps(_mm512_mul_ps(wr, r), _mm512_mul_ps(wg, g)),
                _mm512_mul_ps(wb, b),
            );
            let valid = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(l, ps(f32::MIN_POSITIVE));
            lsel[j] = _mm512_mask_blend_ps(valid, one, l);
            inv[j] = _mm512_maskz_div_ps(valid, one, l);
            planes[0][j] = r;
            planes[1][j] = g;
            planes[2][j] = b;
            planes[3][j] = a;
        }
        if flagged != 0 {
            // As the portable kernel counts them, from the block's values.
            let block = &src[i0 * SC..(i0 + 16 * BLOCK) * SC];
            let counts = S::with_f32(block, crate::map::count_unusual::<SC>);
            nonfinite += counts.nonfinite;
            negative += counts.negative;
        }
        let mut ldf = [zero; BLOCK];
        for j in 0..BLOCK {
            let x = exp2(_mm512_add_ps(log2_a, _mm512_mul_ps(p, log2(lsel[j]))));
            let rh = _mm512_mul_ps(
                _mm512_div_ps(x, _mm512_add_ps(one, x)),
                _mm512_add_ps(one, _mm512_mul_ps(x, inv_w2)),
            );
            ldf[j] = _mm512_min_ps(rh, ps(crate::map::LDF_CEILING));
        }
        for j in 0..BLOCK {
            let i = i0 + 16 * j;
            let (ldf, inv) = (ldf[j], inv[j]);
            // clamp(ldf · (c · 1/Lw'), 0, 1), then its byte. The product is never below 0 nor
            // NaN (c ≥ 0 and finite, 1/Lw' ≥ 0 and finite, ldf > 0 and at most the ceiling),
            // so only the upper bound needs an instruction.
            let level = |c: __m512| {
                let v = _mm512_mul_ps(ldf, _mm512_mul_ps(c, inv));
                encode(_mm512_min_ps(v, one), &cubics)
            };
            let (r, g, b) = (
                level(planes[0][j]),
                level(planes[1][j]),
                level(planes[2][j]),
            );
            let a = if DC == 4 && SC == 4 {
                // T::alpha: (sanitize(a).min(1) · 255 + 0.5) truncated.
                let a = _mm512_min_ps(clean(planes[3][j]), one);
                _mm512_cvtepi32_epi8(_mm512_cvttps_epi32(_mm512_add_ps(
                    _mm512_mul_ps(a, ps(255.0)),
                    ps(0.5),
                )))
            } else {
                _mm_set1_epi8(-1)
            };
            let planes = _mm512_inserti64x4::<1>(
                _mm512_castsi256_si512(_mm256_set_m128i(g, r)),
                _mm256_set_m128i(a, b),
            );
            let bytes = _mm512_permutexvar_epi8(pack, planes);
            // SAFETY: pixels i..i + 16 lie inside `dst` (it holds n pixels of DC samples,
            // asserted above); the mask stores 16 · DC bytes.
            unsafe {
                _mm512_mask_storeu_epi8(dst.as_mut_ptr().add(i * DC).cast(), store_mask, bytes)
            };
        }
    }
    let tail = &mut dst[n64 * DC..];
    let mut stats = S::with_f32(&src[n64 * SC..], |src| {
        m.map_chunks::<u8, SC, DC>(src, tail)
    });
    stats.nonfinite += nonfinite;
    stats.negative += negative;
    stats
}

/// Rounding to the nearest integer, ties to even (the default rounding of `fastmath`'s
/// `1.5 · 2²³` trick), without raising the inexact exception.
#[cfg(target_arch = "x86_64")]
#[rustversion::since(1.89)]
const NEAREST: i32 =
    std::arch::x86_64::_MM_FROUND_TO_NEAREST_INT | std::arch::x86_64::_MM_FROUND_NO_EXC;

/// The coefficients of `srgb::Cubics`, one register a degree.
#[cfg(target_arch = "x86_64")]
#[rustversion::since(1.89)]
#[target_feature(enable = "avx512f")]
fn coefficients(c: &crate::srgb::Cubics) -> [std::arch::x86_64::__m512; 4] {
    // SAFETY: sixteen f32 from each row of sixteen.
    c.c.map(|row| unsafe { std::arch::x86_64::_mm512_loadu_ps(row.as_ptr()) })
}

/// The 8-bit sRGB samples of sixteen display values in [0, 1]: the table index
/// `round(v · (LUT_SIZE − 1))` as a float, then `srgb::level_u8` of it, the operations in the
/// same order, with the cubics' coefficients found by a permutation on the binade. Gives the
/// bytes of the table (tested for every index).
#[cfg(target_arch = "x86_64")]
#[rustversion::since(1.89)]
#[target_feature(enable = "avx512f")]
#[inline]
fn encode(
    v: std::arch::x86_64::__m512,
    cubics: &[std::arch::x86_64::__m512; 4],
) -> std::arch::x86_64::__m128i {
    use crate::srgb::{CUBIC_EXPONENT, LINEAR_SLOPE, LINEAR_TOP, LUT_SIZE};
    use std::arch::x86_64::*;
    let ps = |v: f32| _mm512_set1_ps(v);
    // Rounded in one instruction, as adding and subtracting `fastmath::MAGIC` rounds values
    // below 2²² (these are below 2¹²).
    let qf = _mm512_roundscale_ps::<NEAREST>(_mm512_mul_ps(v, ps((LUT_SIZE - 1) as f32)));
    let bits = _mm512_castps_si512(qf);
    let k = _mm512_sub_epi32(
        _mm512_srli_epi32::<23>(bits),
        _mm512_set1_epi32(CUBIC_EXPONENT as i32),
    );
    let mantissa = _mm512_and_si512(bits, _mm512_set1_epi32(0x007f_ffff));
    let t = _mm512_castsi512_ps(_mm512_or_si512(mantissa, _mm512_castps_si512(ps(1.0))));
    let t = _mm512_sub_ps(t, ps(1.0));
    let coef = |d: usize| _mm512_permutexvar_ps(k, cubics[d]);
    let poly = _mm512_fmadd_ps(t, coef(3), coef(2));
    let poly = _mm512_fmadd_ps(t, poly, coef(1));
    let poly = _mm512_fmadd_ps(t, poly, coef(0));
    let linear = _mm512_cmp_ps_mask::<_CMP_LE_OQ>(qf, ps(LINEAR_TOP));
    let level = _mm512_mask_mul_ps(poly, linear, qf, ps(LINEAR_SLOPE));
    _mm512_cvtepi32_epi8(_mm512_cvt_roundps_epi32::<NEAREST>(level))
}

/// `fastmath::log2`, sixteen lanes, the same operations.
#[cfg(target_arch = "x86_64")]
#[rustversion::since(1.89)]
#[target_feature(enable = "avx512f")]
fn log2(x: std::arch::x86_64::__m512) -> std::arch::x86_64::__m512 {
    use std::arch::x86_64::*;
    let ps = |v: f32| _mm512_set1_ps(v);
    let bits = _mm512_castps_si512(x);
    let e = _mm512_srai_epi32::<23>(_mm512_sub_epi32(bits, _mm512_set1_epi32(0x3f35_04f3)));
    let m = _mm512_castsi512_ps(_mm512_sub_epi32(bits, _mm512_slli_epi32::<23>(e)));
    let one = ps(1.0);
    let z = _mm512_div_ps(_mm512_sub_ps(m, one), _mm512_add_ps(m, one));
    let z2 = _mm512_mul_ps(z, z);
    let poly = _mm512_add_ps(_mm512_mul_ps(z2, ps(1.0 / 7.0)), ps(1.0 / 5.0));
    let poly = _mm512_add_ps(_mm512_mul_ps(z2, poly), ps(1.0 / 3.0));
    let poly = _mm512_add_ps(_mm512_mul_ps(z2, poly), one);
    // (z · poly · log2 e) · 2 as one product by 2 · log2 e: doubling is exact either way.
    let t = _mm512_mul_ps(_mm512_mul_ps(z, poly), ps(std::f32::consts::LOG2_E * 2.0));
    _mm512_add_ps(_mm512_cvtepi32_ps(e), t)
}

/// `fastmath::exp2`, sixteen lanes, the same operations.
#[cfg(target_arch = "x86_64")]
#[rustversion::since(1.89)]
#[target_feature(enable = "avx512f")]
#[allow(clippy::approx_constant)]
fn exp2(x: std::arch::x86_64::__m512) -> std::arch::x86_64::__m512 {
    use std::arch::x86_64::*;
    let ps = |v: f32| _mm512_set1_ps(v);
    let x = _mm512_min_ps(_mm512_max_ps(x, ps(-126.0)), ps(126.0));
    // The nearest integer, as `fastmath::MAGIC` rounds.
    let n = _mm512_roundscale_ps::<NEAREST>(x);
    let f = _mm512_sub_ps(x, n);
    let step = |p: __m512, c: f32| _mm512_add_ps(_mm512_mul_ps(f, p), ps(c));
    let p = _mm512_add_ps(_mm512_mul_ps(f, ps(0.001_326_472_6)), ps(0.009_671_513));
    let p = step(p, 0.055_507_336);
    let p = step(p, 0.240_222_42);
    let p = step(p, 0.693_147);
    let p = step(p, 1.0);
    // p · 2ⁿ, rounded once as the product with the power of two built from its bits is.
    _mm512_scalef_ps(p, n)
}

#[cfg(all(test, target_arch = "x86_64"))]
#[rustversion::since(1.89)]
mod tests {
    use super::*;
    use crate::srgb::{cubics, encode_u8_lut, lut_index, lut_u8, LUT_SIZE};

    /// `encode` of sixteen values at a time, or `None` without AVX-512.
    fn encode16(values: &[f32; 16]) -> Option<[u8; 16]> {
        if !has_avx512() {
            return None;
        }
        #[target_feature(enable = "avx512f")]
        fn run(values: &[f32; 16]) -> [u8; 16] {
            use std::arch::x86_64::*;
            let c = coefficients(cubics());
            // SAFETY: sixteen f32 in, sixteen bytes out.
            let v = unsafe { _mm512_loadu_ps(values.as_ptr()) };
            let mut out = [0u8; 16];
            unsafe { _mm_storeu_si128(out.as_mut_ptr().cast(), encode(v, &c)) };
            out
        }
        // SAFETY: `has_avx512` has checked the CPU.
        Some(unsafe { run(values) })
    }

    #[test]
    fn the_vector_encode_gives_the_table_at_every_index_and_value() {
        let lut = lut_u8();
        let check = |vals: &[f32; 16]| {
            let Some(got) = encode16(vals) else {
                return false;
            };
            for (v, g) in vals.iter().zip(got) {
                assert_eq!(g, encode_u8_lut(lut, *v), "value {v:e}");
            }
            true
        };
        // Every index, from the value i / (LUT_SIZE − 1).
        for i0 in (0..LUT_SIZE).step_by(16) {
            let vals: [f32; 16] = std::array::from_fn(|k| (i0 + k) as f32 / (LUT_SIZE - 1) as f32);
            for (k, v) in vals.iter().enumerate() {
                assert_eq!(lut_index(*v) as usize, i0 + k);
            }
            if !check(&vals) {
                eprintln!("no AVX-512 on this CPU: its encode is not tested");
                return;
            }
        }
        // Every 61st f32 of [0, 1] (17 million values, each rounding of the index).
        let one = 1f32.to_bits();
        let mut bits = 0u32;
        while bits <= one {
            let vals: [f32; 16] =
                std::array::from_fn(|k| f32::from_bits((bits + 61 * k as u32).min(one)));
            check(&vals);
            bits += 61 * 16;
        }
    }

    /// `f` (one of the vector functions) of sixteen values, or `None` without AVX-512.
    fn vector16(
        f: unsafe fn(std::arch::x86_64::__m512) -> std::arch::x86_64::__m512,
        values: &[f32; 16],
    ) -> Option<[f32; 16]> {
        if !has_avx512() {
            return None;
        }
        let mut out = [0f32; 16];
        // SAFETY: `has_avx512` has checked the CPU; sixteen f32 in and out.
        unsafe {
            use std::arch::x86_64::*;
            _mm512_storeu_ps(out.as_mut_ptr(), f(_mm512_loadu_ps(values.as_ptr())));
        }
        Some(out)
    }

    #[test]
    fn the_vector_log2_and_exp2_are_the_scalar_ones_bit_for_bit() {
        use crate::fastmath;
        // log2: every 97th f32 from the smallest normal to +∞ (the kernel's inputs).
        let mut bits = f32::MIN_POSITIVE.to_bits();
        while bits <= f32::INFINITY.to_bits() {
            let vals: [f32; 16] = std::array::from_fn(|k| {
                f32::from_bits((bits + 97 * k as u32).min(f32::INFINITY.to_bits()))
            });
            let Some(got) = vector16(log2, &vals) else {
                eprintln!("no AVX-512 on this CPU: its log2 and exp2 are not tested");
                return;
            };
            for (v, g) in vals.iter().zip(got) {
                assert_eq!(g.to_bits(), fastmath::log2(*v).to_bits(), "log2 {v:e}");
            }
            bits += 97 * 16;
        }
        // exp2: past both clamps, every 2⁻¹⁶ (so the halves that round to even), and values
        // whose power of two is the smallest normal (results below it are subnormal).
        let mut xs: Vec<f32> = (-130 * 65_536..=130 * 65_536)
            .map(|i| i as f32 / 65_536.0)
            .collect();
        xs.extend([-126.5, -125.5, -126.49, f32::NEG_INFINITY, f32::INFINITY]);
        for chunk in xs.chunks(16) {
            let mut vals = [0f32; 16];
            vals[..chunk.len()].copy_from_slice(chunk);
            let got = vector16(exp2, &vals).expect("AVX-512 found above");
            for (v, g) in vals.iter().zip(got) {
                assert_eq!(g.to_bits(), fastmath::exp2(*v).to_bits(), "exp2 {v:e}");
            }
        }
    }
}
