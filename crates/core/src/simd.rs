//! Runtime dispatch of the row kernel to AVX2 where the CPU has it.
//!
//! The kernel (`Mapper::map_chunks`) is plain Rust that the compiler vectorises; compiled once
//! for the baseline target (SSE2 on x86-64) and once more inside a `#[target_feature]`
//! function for AVX2 + FMA, which doubles the vector width. No fused multiply-adds are formed
//! (Rust does not contract `a * b + c`), so both versions give bit-identical results (tested).
//! At saturation 1, the common case, the AVX2 kernel is written out in intrinsics instead
//! (`map_avx2`), the same arithmetic in the same order, so its samples are the portable
//! kernel's too (tested). Beside it, two more kernels written in intrinsics: `lerp_pow4`
//! (AVX2 gathers, for the HDR10 conversion) and `running_sums_interleaved` (SSE2, OpenEXR's
//! ZIP predictor). With `memory`'s system calls, these are the crate's only `unsafe`.
#![allow(unsafe_code)]

use crate::map::{Mapper, RowStats, Sample};
#[cfg(target_arch = "x86_64")]
use crate::srgb::LUT_SIZE;
use crate::OutputBuf;

/// Whether the AVX2 path may run: the CPU has AVX2 and FMA, and `HDRTM_NO_SIMD` is unset.
pub(crate) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static OK: OnceLock<bool> = OnceLock::new();
        *OK.get_or_init(|| {
            std::env::var_os("HDRTM_NO_SIMD").is_none()
                && std::is_x86_feature_detected!("avx2")
                && std::is_x86_feature_detected!("fma")
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The kernel compiled for AVX2 + FMA, or `None` when the CPU lacks them.
#[inline]
pub(crate) fn map_chunks_avx2<T: Sample, const SC: usize, const DC: usize>(
    m: &Mapper,
    src: &[f32],
    dst: &mut [T],
) -> Option<RowStats> {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2() {
            // SAFETY: `avx2_fma` only requires the CPU to support AVX2 and FMA, which
            // `has_avx2` has just checked at run time.
            return Some(unsafe { avx2_fma::<T, SC, DC>(m, src, dst) });
        }
    }
    let _ = (m, src, dst);
    None
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn avx2_fma<T: Sample, const SC: usize, const DC: usize>(
    m: &Mapper,
    src: &[f32],
    dst: &mut [T],
) -> RowStats {
    if m.saturation32 == 1.0 {
        return map_avx2::<SC, DC>(m, src, T::buf(dst));
    }
    m.map_chunks::<T, SC, DC>(src, dst)
}

/// Vectors of eight pixels per block of the hand-written kernel.
#[cfg(target_arch = "x86_64")]
const BLOCK: usize = 8;

/// The kernel written out in AVX2 intrinsics for saturation 1 (the default), blocks of 64
/// pixels at a time; the last `width % 64` pixels go through [`Mapper::map_chunks`].
///
/// The compiled form of `map_chunks` spends much of its time outside the arithmetic: the
/// interleaved RGB loads and the validity counts become scalar code. Here the loads are three
/// (RGB) or four (RGBA) vector loads and a fixed shuffle, the counts stay in vector lanes, and
/// the curve runs in its own loop over the block. The 8-bit sRGB table is still read one byte
/// at a time, from indices found in vectors: gathers were slower (see the 8-bit arm). 16-bit
/// and float samples are encoded in vectors and interleaved by scalar stores. Every arithmetic
/// step is the one `map_chunk` performs, in the same order and without fused multiply-adds,
/// so the samples are those of the portable kernel, bit for bit (tested against it).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn map_avx2<const SC: usize, const DC: usize>(
    m: &Mapper,
    src: &[f32],
    mut out: OutputBuf<'_>,
) -> RowStats {
    use std::arch::x86_64::*;
    let n = src.len() / SC;
    let n8 = n / (8 * BLOCK) * (8 * BLOCK);
    let ps = |v: f32| _mm256_set1_ps(v);
    let [wr, wg, wb] = m.weights32.map(ps);
    let (log2_a, p, inv_w2) = (ps(m.log2_a), ps(m.exponent), ps(m.inv_white2));
    let (zero, one) = (_mm256_setzero_ps(), ps(1.0));
    let exp_mask = _mm256_set1_epi32(0x7f80_0000);
    let inf = ps(f32::INFINITY);
    let magic = ps(crate::fastmath::MAGIC);
    let magic_bits = _mm256_set1_epi32(crate::fastmath::MAGIC.to_bits() as i32);
    // Float outputs clip at the mapper's ceiling, 8 and 16 bits at display white.
    let hi = match out {
        OutputBuf::F32(_) => ps(m.ceiling),
        _ => one,
    };
    // Where pixel p of a group sits in the lanes: RGBA loads leave them as 0 2 4 6 1 3 5 7.
    let lane: [usize; 8] = if SC == 4 {
        [0, 4, 1, 5, 2, 6, 3, 7]
    } else {
        [0, 1, 2, 3, 4, 5, 6, 7]
    };
    // Per-lane counts: a row of up to 2^34 pixels cannot overflow them.
    let (mut nonfinite, mut negative) = (_mm256_setzero_si256(), _mm256_setzero_si256());
    // Exponent all ones: NaN or ±∞. Sign bit on a non-zero value: negative.
    let special = |v: __m256| {
        let e = _mm256_and_si256(_mm256_castps_si256(v), exp_mask);
        _mm256_cmpeq_epi32(e, exp_mask)
    };
    let lt0 = |v: __m256| _mm256_cmp_ps::<_CMP_LT_OQ>(v, zero);
    // sanitize: c > 0 and c < ∞, else 0.
    let clean = |v: __m256| {
        let ok = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GT_OQ>(v, zero),
            _mm256_cmp_ps::<_CMP_LT_OQ>(v, inf),
        );
        _mm256_and_ps(ok, v)
    };
    // T::alpha for 8 and 16 bits: (sanitize(a).min(1) · full + 0.5) truncated.
    let alpha_levels = |a: __m256, full: f32| {
        let a = _mm256_min_ps(clean(a), one);
        _mm256_cvttps_epi32(_mm256_add_ps(_mm256_mul_ps(a, ps(full)), ps(0.5)))
    };
    // Blocks of BLOCK vectors in three loops: the loads and luminances, the curve, the
    // encode. The curve is a long chain of dependent operations (two divisions, two
    // polynomials); in one loop with the rest, too few iterations fit the CPU's window to
    // overlap, and the kernel ran at the chain's latency.
    for i0 in (0..n8).step_by(8 * BLOCK) {
        let mut planes = [[zero; BLOCK]; 4];
        let mut lsel = [one; BLOCK];
        let mut inv = [zero; BLOCK];
        for j in 0..BLOCK {
            let i = i0 + 8 * j;
            // SAFETY: pixels i..i + 8 lie inside `src` (i + 8 <= n8 <= n) and `dst`
            // (check_row made dst hold n pixels of DC samples).
            let sp = unsafe { src.as_ptr().add(i * SC) };
            let load = |k: usize| unsafe { _mm256_loadu_ps(sp.add(8 * k)) };
            let (r, g, b, a) = if SC == 3 {
                // a = r0 g0 b0 r1 g1 b1 r2 g2, b = b2 r3 g3 b3 r4 g4 b4 r5, c = g5 b5 r6 g6 b6 r7 g7 b7.
                let (x, y, z) = (load(0), load(1), load(2));
                let pick = |t: __m256, [a, b, c, d, e, f, g, h]: [i32; 8]| {
                    _mm256_permutevar8x32_ps(t, _mm256_setr_epi32(a, b, c, d, e, f, g, h))
                };
                let r = _mm256_blend_ps::<0x24>(_mm256_blend_ps::<0x92>(x, y), z);
                let g = _mm256_blend_ps::<0x49>(_mm256_blend_ps::<0x24>(x, y), z);
                let b = _mm256_blend_ps::<0x92>(_mm256_blend_ps::<0x49>(x, y), z);
                (
                    pick(r, [0, 3, 6, 1, 4, 7, 2, 5]),
                    pick(g, [1, 4, 7, 2, 5, 0, 3, 6]),
                    pick(b, [2, 5, 0, 3, 6, 1, 4, 7]),
                    one,
                )
            } else {
                // Four pixels to a pair of registers; a 4 × 4 transpose in each lane leaves the
                // pixels in the order 0 2 4 6 1 3 5 7, put right when the bytes are packed.
                let (x, y, z, w) = (load(0), load(1), load(2), load(3));
                let (t0, t1) = (_mm256_unpacklo_ps(x, y), _mm256_unpackhi_ps(x, y));
                let (t2, t3) = (_mm256_unpacklo_ps(z, w), _mm256_unpackhi_ps(z, w));
                (
                    _mm256_shuffle_ps::<0x44>(t0, t2),
                    _mm256_shuffle_ps::<0xee>(t0, t2),
                    _mm256_shuffle_ps::<0x44>(t1, t3),
                    _mm256_shuffle_ps::<0xee>(t1, t3),
                )
            };
            // A true lane is all ones, -1: subtracting it counts the pixel.
            let bad = _mm256_or_si256(_mm256_or_si256(special(r), special(g)), special(b));
            nonfinite = _mm256_sub_epi32(nonfinite, bad);
            let neg = _mm256_or_ps(_mm256_or_ps(lt0(r), lt0(g)), lt0(b));
            negative = _mm256_sub_epi32(negative, _mm256_castps_si256(neg));
            let (r, g, b) = (clean(r), clean(g), clean(b));
            let l = _mm256_add_ps(
                _mm256_add_ps(_mm256_mul_ps(wr, r), _mm256_mul_ps(wg, g)),
                _mm256_mul_ps(wb, b),
            );
            let valid = _mm256_cmp_ps::<_CMP_GE_OQ>(l, ps(f32::MIN_POSITIVE));
            lsel[j] = _mm256_blendv_ps(one, l, valid);
            inv[j] = _mm256_and_ps(valid, _mm256_div_ps(one, l));
            planes[0][j] = r;
            planes[1][j] = g;
            planes[2][j] = b;
            planes[3][j] = a;
        }
        let mut ldf = [zero; BLOCK];
        for j in 0..BLOCK {
            let x = exp2(_mm256_add_ps(log2_a, _mm256_mul_ps(p, log2(lsel[j]))));
            let rh = _mm256_mul_ps(
                _mm256_div_ps(x, _mm256_add_ps(one, x)),
                _mm256_add_ps(one, _mm256_mul_ps(x, inv_w2)),
            );
            ldf[j] = _mm256_min_ps(rh, ps(super::map::LDF_CEILING));
        }
        for j in 0..BLOCK {
            let i = i0 + 8 * j;
            let (ldf, inv) = (ldf[j], inv[j]);
            let (r, g, b, a) = (planes[0][j], planes[1][j], planes[2][j], planes[3][j]);
            // clamp(ldf · (c · 1/Lw'), 0, hi): the display values.
            let disp = |c: __m256| {
                let v = _mm256_mul_ps(ldf, _mm256_mul_ps(c, inv));
                _mm256_min_ps(_mm256_max_ps(v, zero), hi)
            };
            let (r, g, b) = (disp(r), disp(g), disp(b));
            match &mut out {
                OutputBuf::U8(d) => {
                    // The table index round(v · (LUT_SIZE − 1)) of a display value.
                    let index = |v: __m256| {
                        let t = _mm256_add_ps(_mm256_mul_ps(v, ps((LUT_SIZE - 1) as f32)), magic);
                        _mm256_sub_epi32(_mm256_castps_si256(t), magic_bits)
                    };
                    // The table read one byte at a time: on this kind of CPU (AMD Zen 3) the
                    // three 32-bit gathers it replaced cost more than 24 scalar loads
                    // (`bandwidth` example, one thread, median of 9 interleaved: 35.4 → 31.3 ms).
                    // Every index is at most LUT_SIZE − 1 (the value is clamped to [0, 1]), so
                    // the mask changes none and lets the compiler drop the bounds checks.
                    let ix = [index(r), index(g), index(b)].map(|v| lanes_u32(v));
                    let al = if DC == 4 {
                        lanes_u32(alpha_levels(a, 255.0))
                    } else {
                        [0; 8]
                    };
                    let look = |k: u32| m.lut[k as usize & (LUT_SIZE - 1)];
                    let px = &mut d[i * DC..(i + 8) * DC];
                    for (p, px) in px.chunks_exact_mut(DC).enumerate() {
                        let l = lane[p];
                        px[0] = look(ix[0][l]);
                        px[1] = look(ix[1][l]);
                        px[2] = look(ix[2][l]);
                        if DC == 4 {
                            px[3] = al[l] as u8;
                        }
                    }
                }
                OutputBuf::U16(d) => {
                    // srgb::encode_u16_fast, then T::alpha.
                    let enc = |v: __m256| {
                        // v is in [0, 1] already (hi is 1): the encode's own clamp is a no-op.
                        let lg = log2(_mm256_max_ps(v, ps(1e-30)));
                        let pw = exp2(_mm256_mul_ps(lg, ps(1.0 / 2.4)));
                        let curve = _mm256_sub_ps(_mm256_mul_ps(ps(1.055), pw), ps(0.055));
                        let lin = _mm256_mul_ps(ps(12.92), v);
                        let low = _mm256_cmp_ps::<_CMP_LE_OQ>(v, ps(0.003_130_8));
                        let e = _mm256_blendv_ps(curve, lin, low);
                        let t = _mm256_add_ps(_mm256_mul_ps(e, ps(65535.0)), magic);
                        _mm256_sub_epi32(_mm256_castps_si256(t), magic_bits)
                    };
                    let v =
                        [enc(r), enc(g), enc(b), alpha_levels(a, 65535.0)].map(|v| lanes_u32(v));
                    for (p, px) in d[i * DC..(i + 8) * DC].chunks_exact_mut(DC).enumerate() {
                        for (k, s) in px.iter_mut().enumerate() {
                            *s = v[k][lane[p]] as u16;
                        }
                    }
                }
                OutputBuf::F32(d) => {
                    let a = _mm256_min_ps(clean(a), one);
                    let v = [r, g, b, a].map(|v| lanes_f32(v));
                    for (p, px) in d[i * DC..(i + 8) * DC].chunks_exact_mut(DC).enumerate() {
                        for (k, s) in px.iter_mut().enumerate() {
                            *s = v[k][lane[p]];
                        }
                    }
                }
            }
        }
    }
    let mut stats = match out {
        OutputBuf::U8(d) => m.map_chunks::<u8, SC, DC>(&src[n8 * SC..], &mut d[n8 * DC..]),
        OutputBuf::U16(d) => m.map_chunks::<u16, SC, DC>(&src[n8 * SC..], &mut d[n8 * DC..]),
        OutputBuf::F32(d) => m.map_chunks::<f32, SC, DC>(&src[n8 * SC..], &mut d[n8 * DC..]),
    };
    let total = |v: __m256i| lanes_u32(v).iter().map(|&c| u64::from(c)).sum::<u64>();
    stats.nonfinite += total(nonfinite);
    stats.negative += total(negative);
    stats
}

/// `fastmath::log2`, eight lanes, the same operations.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn log2(x: std::arch::x86_64::__m256) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    let ps = |v: f32| _mm256_set1_ps(v);
    let bits = _mm256_castps_si256(x);
    let e = _mm256_srai_epi32::<23>(_mm256_sub_epi32(bits, _mm256_set1_epi32(0x3f35_04f3)));
    let m = _mm256_castsi256_ps(_mm256_sub_epi32(bits, _mm256_slli_epi32::<23>(e)));
    let one = ps(1.0);
    let z = _mm256_div_ps(_mm256_sub_ps(m, one), _mm256_add_ps(m, one));
    let z2 = _mm256_mul_ps(z, z);
    let poly = _mm256_add_ps(_mm256_mul_ps(z2, ps(1.0 / 7.0)), ps(1.0 / 5.0));
    let poly = _mm256_add_ps(_mm256_mul_ps(z2, poly), ps(1.0 / 3.0));
    let poly = _mm256_add_ps(_mm256_mul_ps(z2, poly), one);
    let t = _mm256_mul_ps(_mm256_mul_ps(z, poly), ps(std::f32::consts::LOG2_E));
    _mm256_add_ps(_mm256_cvtepi32_ps(e), _mm256_mul_ps(t, ps(2.0)))
}

/// `fastmath::exp2`, eight lanes, the same operations.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::approx_constant)]
fn exp2(x: std::arch::x86_64::__m256) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    let ps = |v: f32| _mm256_set1_ps(v);
    let magic = ps(crate::fastmath::MAGIC);
    let x = _mm256_min_ps(_mm256_max_ps(x, ps(-126.0)), ps(126.0));
    let t = _mm256_add_ps(x, magic);
    let f = _mm256_sub_ps(x, _mm256_sub_ps(t, magic));
    let step = |p: __m256, c: f32| _mm256_add_ps(_mm256_mul_ps(f, p), ps(c));
    let p = _mm256_add_ps(_mm256_mul_ps(f, ps(0.001_326_472_6)), ps(0.009_671_513));
    let p = step(p, 0.055_507_336);
    let p = step(p, 0.240_222_42);
    let p = step(p, 0.693_147);
    let p = step(p, 1.0);
    let int = _mm256_sub_epi32(
        _mm256_castps_si256(t),
        _mm256_set1_epi32(crate::fastmath::MAGIC.to_bits() as i32),
    );
    let scale = _mm256_slli_epi32::<23>(_mm256_add_epi32(int, _mm256_set1_epi32(127)));
    _mm256_mul_ps(p, _mm256_castsi256_ps(scale))
}

/// The eight lanes of an integer vector.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn lanes_u32(v: std::arch::x86_64::__m256i) -> [u32; 8] {
    let mut out = [0u32; 8];
    // SAFETY: eight 32-bit lanes into an array of eight u32.
    unsafe { std::arch::x86_64::_mm256_storeu_si256(out.as_mut_ptr().cast(), v) };
    out
}

/// The eight lanes of a float vector.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn lanes_f32(v: std::arch::x86_64::__m256) -> [f32; 8] {
    let mut out = [0f32; 8];
    // SAFETY: eight f32 lanes into an array of eight f32.
    unsafe { std::arch::x86_64::_mm256_storeu_ps(out.as_mut_ptr(), v) };
    out
}

/// Work to run compiled for the CPU's vector extensions where it has them: see [`with_simd`].
pub trait SimdWork {
    /// What the work returns.
    type Output;
    /// Does the work. Mark it `#[inline(always)]`, and the functions its loops call too: only
    /// code inlined into it is compiled for the extensions.
    fn run(self) -> Self::Output;
}

/// Runs `work` in a copy compiled for AVX2 and FMA when the CPU has them (and
/// `HDRTM_NO_SIMD` is unset), else in the baseline build (SSE2 on x86-64): the compiler then
/// vectorises the work's loops eight floats wide instead of four. Rust forms no fused
/// multiply-adds on its own, so both copies give the same bits.
#[inline]
pub fn with_simd<W: SimdWork>(work: W) -> W::Output {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2() {
            // SAFETY: `simd_work_avx2` only requires the CPU to support AVX2 and FMA, which
            // `has_avx2` has just checked at run time.
            return unsafe { simd_work_avx2(work) };
        }
    }
    work.run()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn simd_work_avx2<W: SimdWork>(work: W) -> W::Output {
    work.run()
}

/// Looks every value of `values` up in a table of `pairs.len()` intervals over [0, 1], each
/// `[value at its start, step to the next]`, linear between the points, and raises the
/// result to the fourth power: a table of a function's fourth root (smoother, so finer for
/// the same size) read back as the function. The value is clamped to [0, 1] first (NaN stays
/// NaN, and reads the last interval); with `t = value·len`, the interval is `t − ½` rounded
/// to the nearest, ties to even, at most the last: `floor(t)` when `t` is not whole; when it
/// is, `t` itself if even and `t − 1` with a weight of 1 if odd, which interpolates the same
/// where the table is continuous (each start plus its step is the next start).
///
/// The lookups are AVX2 gathers where the CPU has them: by hand because the compiler leaves
/// a table lookup scalar, and it was half of the HDR10 conversion's time. The same arithmetic
/// in the same order either way, so the same bits (tested).
///
/// # Panics
/// When `pairs` is empty or longer than 2²².
pub fn lerp_pow4(pairs: &[[f32; 2]], values: &mut [f32]) {
    assert!(
        !pairs.is_empty() && pairs.len() <= 1 << 22,
        "a table of 1 to 2²² intervals"
    );
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2() {
            // SAFETY: `lerp_pow4_avx2` only requires the CPU to support AVX2 and FMA, which
            // `has_avx2` has just checked at run time.
            return unsafe { lerp_pow4_avx2(pairs, values) };
        }
    }
    lerp_pow4_scalar(pairs, values);
}

/// Values of [`lerp_pow4_scalar`]'s runs: their indices and weights fit on the stack.
const LERP_RUN: usize = 64;

/// [`lerp_pow4`] without SIMD: its definition. Each run's indices and weights are found in
/// one loop, which the compiler vectorises, and the table read in another: the loop doing
/// both stays scalar and takes about 1.5 times as long (`yuv_row_speed` with
/// `HDRTM_NO_SIMD` set: 29–31 against 23–26 ms a frame).
#[inline(always)]
fn lerp_pow4_scalar(pairs: &[[f32; 2]], values: &mut [f32]) {
    let n = pairs.len() as f32;
    let last = pairs.len() as u32 - 1;
    for run in values.chunks_mut(LERP_RUN) {
        let (mut ks, mut ws) = ([0u32; LERP_RUN], [0f32; LERP_RUN]);
        for ((e, k), w) in run.iter().zip(&mut ks).zip(&mut ws) {
            let t = e.clamp(0.0, 1.0) * n;
            // `t − ½` is at least −½, which rounds to 0 (ties to even).
            *k = (crate::fastmath::round_to_i32(t - 0.5) as u32).min(last);
            *w = t - *k as i32 as f32;
        }
        for ((e, &k), &w) in run.iter_mut().zip(&ks).zip(&ws) {
            let [a, d] = pairs[k as usize];
            let q = a + d * w;
            let q2 = q * q;
            *e = q2 * q2;
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn lerp_pow4_avx2(pairs: &[[f32; 2]], values: &mut [f32]) {
    use std::arch::x86_64::*;
    let n = _mm256_set1_ps(pairs.len() as f32);
    let last = _mm256_set1_epi32(pairs.len() as i32 - 1);
    let (zero, one) = (_mm256_setzero_ps(), _mm256_set1_ps(1.0));
    // `fastmath::round_to_i32` in vectors.
    let magic = crate::fastmath::MAGIC;
    let (half, magic, magic_bits) = (
        _mm256_set1_ps(0.5),
        _mm256_set1_ps(magic),
        _mm256_set1_epi32(magic.to_bits() as i32),
    );
    let base = pairs.as_ptr().cast::<f32>();
    let mut chunks = values.chunks_exact_mut(8);
    for c in &mut chunks {
        // SAFETY: `c` holds eight floats, read and written unaligned.
        let e = unsafe { _mm256_loadu_ps(c.as_ptr()) };
        // `max(0, e)` and `min(1, ·)` return their second operand for a NaN, as `clamp`
        // keeps it; -0 stays -0 as there.
        let t = _mm256_mul_ps(_mm256_min_ps(one, _mm256_max_ps(zero, e)), n);
        let r = _mm256_add_ps(_mm256_sub_ps(t, half), magic);
        let k = _mm256_min_epu32(_mm256_sub_epi32(_mm256_castps_si256(r), magic_bits), last);
        let w = _mm256_sub_ps(t, _mm256_cvtepi32_ps(k));
        // SAFETY: every index is at most `last`, so both gathers read inside `pairs`
        // (a pair is 8 bytes: the scale; the step is the float after the value).
        let (a, d) = unsafe {
            (
                _mm256_i32gather_ps::<8>(base, k),
                _mm256_i32gather_ps::<8>(base.add(1), k),
            )
        };
        let q = _mm256_add_ps(a, _mm256_mul_ps(d, w));
        let q2 = _mm256_mul_ps(q, q);
        // SAFETY: as the load.
        unsafe { _mm256_storeu_ps(c.as_mut_ptr(), _mm256_mul_ps(q2, q2)) };
    }
    lerp_pow4_scalar(pairs, chunks.into_remainder());
}

/// Running sums of two byte streams, interleaved: with `a` and `b` the values before the
/// first byte, `a += evens[i] − 128` and `b += odds[i] − 128` (modulo 256) for each `i`, and
/// `out[2i] = a`, `out[2i + 1] = b`. Returns the last `a` and `b`. This is OpenEXR's ZIP
/// predictor undone (the stored bytes are running differences of a buffer split into its even
/// and odd bytes), which is a serial chain of adds: on x86-64, SSE2 (the baseline, so no
/// dispatch) sums 16 bytes of each stream at once in four shifted adds, and only carrying
/// the last byte to the next 16 stays serial. By hand because no compiler vectorises a
/// running sum, and no crate offers one; elsewhere, the plain loop.
///
/// # Panics
/// When the streams differ in length or `out` is not twice as long.
pub fn running_sums_interleaved(
    evens: &[u8],
    odds: &[u8],
    a: u8,
    b: u8,
    out: &mut [u8],
) -> (u8, u8) {
    let m = evens.len();
    assert!(
        odds.len() == m && out.len() == 2 * m,
        "two streams of one length, out twice as long"
    );
    // SAFETY: SSE2 is part of every x86-64 CPU (the target's baseline).
    #[cfg(target_arch = "x86_64")]
    let (done, a, b) = unsafe { running_sums_sse2(evens, odds, a, b, out) };
    #[cfg(not(target_arch = "x86_64"))]
    let done = 0;
    let (mut a, mut b) = (a, b);
    for ((&e, &o), pair) in evens[done..]
        .iter()
        .zip(&odds[done..])
        .zip(out[2 * done..].chunks_exact_mut(2))
    {
        a = a.wrapping_add(e ^ 0x80);
        b = b.wrapping_add(o ^ 0x80);
        pair[0] = a;
        pair[1] = b;
    }
    (a, b)
}

/// [`running_sums_interleaved`] over the whole blocks of 16: how many bytes of each stream it
/// did, and the running values after them.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse2")]
fn running_sums_sse2(evens: &[u8], odds: &[u8], a: u8, b: u8, out: &mut [u8]) -> (usize, u8, u8) {
    use std::arch::x86_64::*;
    // Every byte's running sum within its block of 16, in four shifted adds.
    #[target_feature(enable = "sse2")]
    fn within(x: __m128i) -> __m128i {
        let x = _mm_add_epi8(x, _mm_slli_si128::<1>(x));
        let x = _mm_add_epi8(x, _mm_slli_si128::<2>(x));
        let x = _mm_add_epi8(x, _mm_slli_si128::<4>(x));
        _mm_add_epi8(x, _mm_slli_si128::<8>(x))
    }
    // The last byte in every lane.
    #[target_feature(enable = "sse2")]
    fn last(x: __m128i) -> __m128i {
        let words = _mm_shufflehi_epi16::<0xff>(_mm_unpackhi_epi8(x, x));
        _mm_shuffle_epi32::<0xff>(words)
    }
    let blocks = evens.len() / 16;
    let bias = _mm_set1_epi8(i8::MIN);
    let (mut ca, mut cb) = (_mm_set1_epi8(a as i8), _mm_set1_epi8(b as i8));
    for k in 0..blocks {
        // SAFETY: bytes 16k..16k + 16 lie inside both streams (k < len / 16), and
        // 32k..32k + 32 inside `out` (twice as long); unaligned loads and stores.
        let (e, o) = unsafe {
            (
                _mm_loadu_si128(evens.as_ptr().add(16 * k).cast()),
                _mm_loadu_si128(odds.as_ptr().add(16 * k).cast()),
            )
        };
        let sa = _mm_add_epi8(within(_mm_xor_si128(e, bias)), ca);
        let sb = _mm_add_epi8(within(_mm_xor_si128(o, bias)), cb);
        (ca, cb) = (last(sa), last(sb));
        // SAFETY: as for the loads.
        unsafe {
            let at = out.as_mut_ptr().add(32 * k);
            _mm_storeu_si128(at.cast(), _mm_unpacklo_epi8(sa, sb));
            _mm_storeu_si128(at.add(16).cast(), _mm_unpackhi_epi8(sa, sb));
        }
    }
    (
        16 * blocks,
        _mm_cvtsi128_si32(ca) as u8,
        _mm_cvtsi128_si32(cb) as u8,
    )
}

#[cfg(test)]
mod running_sum_tests {
    use super::*;

    /// Against the plain loop, on every length from 0 to 99 and some long ones (the blocks
    /// of 16, the tail after them, and the carry from block to block), from random starting values.
    #[test]
    fn the_blocks_give_the_plain_running_sums() {
        let mut x = 0x2545_f491u32;
        let mut byte = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x as u8
        };
        for m in (0..100).chain([1000, 4096, 4099]) {
            let evens: Vec<u8> = (0..m).map(|_| byte()).collect();
            let odds: Vec<u8> = (0..m).map(|_| byte()).collect();
            let (a0, b0) = (byte(), byte());
            let (mut a, mut b) = (a0, b0);
            let mut want = Vec::with_capacity(2 * m);
            for i in 0..m {
                a = a.wrapping_add(evens[i]).wrapping_sub(128);
                b = b.wrapping_add(odds[i]).wrapping_sub(128);
                want.extend([a, b]);
            }
            let mut out = vec![0; 2 * m];
            let ends = running_sums_interleaved(&evens, &odds, a0, b0, &mut out);
            assert_eq!(out, want, "length {m}");
            assert_eq!(ends, (a, b), "length {m}: the last values");
        }
    }
}

#[cfg(test)]
mod lerp_tests {
    use super::*;

    #[test]
    fn the_gathers_give_the_scalar_bits() {
        // A table of a fourth root's shape, with steps of both signs; every kind of value:
        // NaN, ±0, ±∞, outside [0, 1], on the grid points and between, subnormal.
        for len in [1usize, 2, 7, 4096] {
            let pairs: Vec<[f32; 2]> = (0..len)
                .map(|i| {
                    let x = i as f32 / len as f32;
                    [x.sqrt().sqrt(), 0.3 - x * 0.5]
                })
                .collect();
            let mut state = 9u32 + len as u32;
            let mut values: Vec<f32> = (0..1003)
                .map(|i| {
                    state ^= state << 13;
                    state ^= state >> 17;
                    state ^= state << 5;
                    match i % 7 {
                        0 => (state % (len as u32 + 1)) as f32 / len as f32,
                        1 => f32::from_bits(state),
                        _ => (state >> 8) as f32 / (1 << 24) as f32 * 1.2 - 0.1,
                    }
                })
                .collect();
            values.extend([
                f32::NAN,
                0.0,
                -0.0,
                1.0,
                f32::INFINITY,
                f32::NEG_INFINITY,
                1e-40,
            ]);
            let mut want = values.clone();
            lerp_pow4_scalar(&pairs, &mut want);
            let check = |got: &[f32], how: &str| {
                for ((v, g), w) in values.iter().zip(got).zip(&want) {
                    assert!(
                        g.to_bits() == w.to_bits() || (g.is_nan() && w.is_nan()),
                        "{how}, table of {len}, {v:e}: {g:e} vs {w:e}"
                    );
                }
            };
            let mut got = values.clone();
            lerp_pow4(&pairs, &mut got);
            check(&got, "dispatched");
            // The vector path itself wherever the CPU has it, `HDRTM_NO_SIMD` or not.
            #[cfg(target_arch = "x86_64")]
            if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                let mut got = values.clone();
                // SAFETY: the CPU supports AVX2 and FMA (checked just above).
                unsafe { lerp_pow4_avx2(&pairs, &mut got) };
                check(&got, "AVX2");
            }
            // The definition at worked points: the ends of the table, and half way
            // along the first interval.
            let mut ends = [0.0, 1.0, 0.5 / len as f32];
            lerp_pow4(&pairs, &mut ends);
            let [a0, d0] = pairs[0];
            let [al, dl] = pairs[len - 1];
            let p4 = |q: f32| (q * q) * (q * q);
            assert_eq!(ends[0].to_bits(), p4(a0).to_bits(), "0");
            assert_eq!(ends[1].to_bits(), p4(al + dl).to_bits(), "1");
            assert_eq!(
                ends[2].to_bits(),
                p4(a0 + d0 * 0.5).to_bits(),
                "½ of the first"
            );
        }
    }
}
