use crate::curve::{reinhard, Curve};
use crate::estimate::sanitize;
use crate::srgb::{self, LUT_SIZE};
use crate::{estimate, fastmath, CoreError, Estimate, ImageView, Params};
use rayon::prelude::*;

/// The sample type of a mapped row, and of the rows an output format takes
/// (`hdrtm_io::RowWriter::sample_kind`): one enum for both crates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleKind {
    /// 8-bit sRGB.
    U8,
    /// 16-bit sRGB.
    U16,
    /// Linear display values in [0, 1].
    F32,
}

/// A destination row (or image) of one of the [`SampleKind`] types.
#[derive(Debug)]
pub enum OutputBuf<'a> {
    /// 8-bit sRGB samples.
    U8(&'a mut [u8]),
    /// 16-bit sRGB samples.
    U16(&'a mut [u16]),
    /// Linear display values.
    F32(&'a mut [f32]),
}

impl OutputBuf<'_> {
    /// Samples held.
    pub fn len(&self) -> usize {
        match self {
            OutputBuf::U8(v) => v.len(),
            OutputBuf::U16(v) => v.len(),
            OutputBuf::F32(v) => v.len(),
        }
    }

    /// Whether no samples are held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The samples in `range`, borrowed as a destination of their own (a row of several).
    ///
    /// # Panics
    ///
    /// If `range` is out of bounds.
    pub fn slice_mut(&mut self, range: std::ops::Range<usize>) -> OutputBuf<'_> {
        match self {
            OutputBuf::U8(v) => OutputBuf::U8(&mut v[range]),
            OutputBuf::U16(v) => OutputBuf::U16(&mut v[range]),
            OutputBuf::F32(v) => OutputBuf::F32(&mut v[range]),
        }
    }
}

/// Counts of pixels the mapping had to repair, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RowStats {
    /// Pixels with a NaN or infinite component (mapped as if it were 0).
    pub nonfinite: u64,
    /// Pixels with a negative component (mapped as if it were 0).
    pub negative: u64,
}

impl std::ops::AddAssign for RowStats {
    fn add_assign(&mut self, o: RowStats) {
        self.nonfinite += o.nonfinite;
        self.negative += o.negative;
    }
}

/// Pixels per chunk of the fast kernel: large enough for the vector loops, small enough to
/// stay in registers and L1.
const CHUNK: usize = 64;
/// A ceiling on `Ldf` that keeps `Ldf · (C / Lw)` finite in `f32` (any value above 1 clips).
pub(crate) const LDF_CEILING: f32 = 1e20;

/// Maps pixels with the estimated curve: eq. 1 (`T`), eq. 6 (`R` with the fine-tuned `W`),
/// colour by ratio with saturation `s`, clipping, and the sRGB encode.
///
/// [`Mapper::map_row`] is the fast path (`f32`, vectorised `log2`/`exp2`, an sRGB table);
/// [`Mapper::map_row_reference`] is the specification in `f64`. They agree to within one
/// 8-bit level (tested).
#[derive(Debug, Clone)]
pub struct Mapper {
    curve: Curve,
    white: f64,
    scale: f64,
    weights: [f64; 3],
    saturation: f64,
    // f32 constants of the fast path: T(Lw') = 2^(log2_a + p·log2(Lw')).
    pub(crate) log2_a: f32,
    pub(crate) exponent: f32,
    pub(crate) inv_white2: f32,
    pub(crate) weights32: [f32; 3],
    pub(crate) saturation32: f32,
    /// Where float outputs clip: display white (1) unless [`Mapper::unclipped`].
    pub(crate) ceiling: f32,
    pub(crate) lut: &'static srgb::Lut8,
}

/// Linear display values of one chunk, per channel, already in [0, 1].
type Planes = [[f32; CHUNK]; 3];

pub(crate) trait Sample: Copy + Send + Sync {
    /// Whether the samples are linear floats, which may keep display values above 1
    /// ([`Mapper::unclipped`]); 8 and 16 bits always clip at display white.
    const FLOAT: bool = false;
    /// Encodes `n` pixels of `planes` into `dst` (`DC` samples a pixel), leaving alpha alone.
    fn encode_chunk<const DC: usize>(m: &Mapper, planes: &Planes, n: usize, dst: &mut [Self]);
    fn alpha(a: f32) -> Self;
    fn reference(v: f64) -> Self;
    /// The samples as the destination of their type (for the hand-written kernels).
    fn buf(dst: &mut [Self]) -> OutputBuf<'_>;
}

impl Sample for u8 {
    #[inline(always)]
    fn encode_chunk<const DC: usize>(m: &Mapper, planes: &Planes, n: usize, dst: &mut [Self]) {
        // Table indices in a vector loop, then only loads and stores in the scalar one.
        let mut idx = [[0u32; CHUNK]; 3];
        for (ip, pp) in idx.iter_mut().zip(planes) {
            for i in 0..CHUNK {
                ip[i] = srgb::lut_index(pp[i]);
            }
        }
        let lut = m.lut;
        for (i, d) in dst.chunks_exact_mut(DC).take(n).enumerate() {
            for k in 0..3 {
                d[k] = lut[idx[k][i] as usize & (LUT_SIZE - 1)];
            }
        }
    }
    fn alpha(a: f32) -> Self {
        (sanitize(a).min(1.0) * 255.0 + 0.5) as u8
    }
    fn reference(v: f64) -> Self {
        srgb::encode_u8(v)
    }
    fn buf(dst: &mut [Self]) -> OutputBuf<'_> {
        OutputBuf::U8(dst)
    }
}

impl Sample for u16 {
    #[inline(always)]
    fn encode_chunk<const DC: usize>(_: &Mapper, planes: &Planes, n: usize, dst: &mut [Self]) {
        let mut enc = [[0u16; CHUNK]; 3];
        for (ep, pp) in enc.iter_mut().zip(planes) {
            for i in 0..CHUNK {
                ep[i] = srgb::encode_u16_fast(pp[i]);
            }
        }
        for (i, d) in dst.chunks_exact_mut(DC).take(n).enumerate() {
            for k in 0..3 {
                d[k] = enc[k][i];
            }
        }
    }
    fn alpha(a: f32) -> Self {
        (sanitize(a).min(1.0) * 65535.0 + 0.5) as u16
    }
    fn reference(v: f64) -> Self {
        srgb::encode_u16(v)
    }
    fn buf(dst: &mut [Self]) -> OutputBuf<'_> {
        OutputBuf::U16(dst)
    }
}

impl Sample for f32 {
    const FLOAT: bool = true;
    #[inline(always)]
    fn encode_chunk<const DC: usize>(_: &Mapper, planes: &Planes, n: usize, dst: &mut [Self]) {
        for (i, d) in dst.chunks_exact_mut(DC).take(n).enumerate() {
            for k in 0..3 {
                d[k] = planes[k][i];
            }
        }
    }
    fn alpha(a: f32) -> Self {
        sanitize(a).min(1.0)
    }
    fn reference(v: f64) -> Self {
        v.clamp(0.0, 1.0) as f32
    }
    fn buf(dst: &mut [Self]) -> OutputBuf<'_> {
        OutputBuf::F32(dst)
    }
}

fn check_row(
    width: usize,
    src_len: usize,
    sc: usize,
    dst_len: usize,
    dc: usize,
) -> Result<(), CoreError> {
    if sc != 3 && sc != 4 {
        return Err(CoreError::InvalidBuffer(format!(
            "{sc} source channels, expected 3 or 4"
        )));
    }
    if dc != 3 && dc != 4 {
        return Err(CoreError::InvalidBuffer(format!(
            "{dc} destination channels, expected 3 or 4"
        )));
    }
    if src_len != width * sc || dst_len != width * dc {
        return Err(CoreError::InvalidBuffer(format!(
            "row lengths {src_len} and {dst_len} do not hold the same {width} pixels at {sc} and {dc} channels"
        )));
    }
    Ok(())
}

/// Whether a pixel has a NaN or infinite value, and whether it has a negative one (what
/// [`RowStats`] counts).
#[inline(always)]
fn unusual_pixel(r: f32, g: f32, b: f32) -> (bool, bool) {
    // Exponent all ones: NaN or ±∞. Below zero (not −0, not NaN): negative.
    let exp = |v: f32| v.to_bits() & 0x7f80_0000 == 0x7f80_0000;
    let neg = |v: f32| v < 0.0;
    (exp(r) | exp(g) | exp(b), neg(r) | neg(g) | neg(b))
}

/// The counts of [`RowStats`] over pixels of `SC` values (for the AVX-512 kernel's blocks
/// with unusual values).
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
#[rustversion::attr(before(1.89), allow(dead_code))]
pub(crate) fn count_unusual<const SC: usize>(src: &[f32]) -> RowStats {
    let mut stats = RowStats::default();
    for p in src.chunks_exact(SC) {
        let (nf, neg) = unusual_pixel(p[0], p[1], p[2]);
        stats.nonfinite += u64::from(nf);
        stats.negative += u64::from(neg);
    }
    stats
}

impl Mapper {
    /// A mapper for `estimate` under `params` (which supplies `Lda`, `Cmax`, `Ldmax`, the
    /// luminance weights and the saturation).
    pub fn new(estimate: &Estimate, params: &Params) -> Result<Self, CoreError> {
        params.validate()?;
        let bad = |name, value| CoreError::InvalidParam {
            name,
            value,
            expected: "a finite value > 0",
        };
        if !(estimate.adaptation.is_finite() && estimate.adaptation > 0.0) {
            return Err(bad("adaptation", estimate.adaptation));
        }
        if !(estimate.luminance_scale.is_finite() && estimate.luminance_scale > 0.0) {
            return Err(bad("luminance_scale", estimate.luminance_scale));
        }
        if estimate.reinhard_white.is_nan() || estimate.reinhard_white <= 0.0 {
            return Err(bad("reinhard_white", estimate.reinhard_white));
        }
        let curve = estimate.curve(params);
        let white = estimate.reinhard_white;
        let scale = estimate.luminance_scale;
        // T(k·Lw') = c.scale·(k/Lwa)^p·Lw'^p.
        let log2_a = curve.scale.log2() + curve.exponent * (scale / curve.adaptation).log2();
        let inv_white2 = if white.is_infinite() {
            0.0
        } else {
            1.0 / (white * white)
        };
        Ok(Mapper {
            curve,
            white,
            scale,
            weights: params.luminance_weights,
            saturation: params.saturation,
            log2_a: log2_a as f32,
            exponent: curve.exponent as f32,
            inv_white2: inv_white2.min(f64::from(f32::MAX)) as f32,
            weights32: params.luminance_weights.map(|w| w as f32),
            saturation32: params.saturation as f32,
            ceiling: 1.0,
            lut: srgb::lut_u8(),
        })
    }

    /// This mapper with float (`f32`) outputs left unclipped above display white, for a
    /// caller that converts the display values to another space's primaries and clips
    /// there (the wide working space: a colour inside the output space then clips exactly
    /// as if it had been mapped in that space). 8- and 16-bit outputs, the reference path
    /// and supersampled rows' final samples still clip at 1; the values stay finite.
    pub fn unclipped(mut self) -> Self {
        self.ceiling = f32::MAX;
        self
    }

    /// The luminance scale `k` (cd/m² per unit of the input's luminance, eq. 5).
    pub fn luminance_scale(&self) -> f64 {
        self.scale
    }

    /// The curve of eq. 1–4.
    pub fn curve(&self) -> &Curve {
        &self.curve
    }

    /// `Ldf = R(T(L); W)` for a world luminance `L` in cd/m² (eq. 1 and 6), before clipping.
    pub fn display_luminance(&self, world: f64) -> f64 {
        reinhard(self.curve.apply(world), self.white)
    }

    /// The specification of one pixel, in `f64`: linear display RGB, clipped to [0, 1].
    pub fn reference_pixel(&self, rgb: [f32; 3]) -> [f64; 3] {
        self.unclipped_pixel(rgb).map(|v| v.clamp(0.0, 1.0))
    }

    /// [`Mapper::reference_pixel`] before clipping: the display values the operator gives
    /// a pixel, above 1 where the SDR rendition clips (the HDR rendition of a gain map
    /// starts from these).
    pub fn unclipped_pixel(&self, rgb: [f32; 3]) -> [f64; 3] {
        let c = rgb.map(|c| f64::from(sanitize(c)));
        let [wr, wg, wb] = self.weights;
        let lw = wr * c[0] + wg * c[1] + wb * c[2];
        if lw <= 0.0 {
            return [0.0; 3];
        }
        // Capped so that a zero colour ratio gives 0, never ∞ · 0.
        let ldf = self.display_luminance(self.scale * lw).min(f64::MAX);
        c.map(|ci| ldf * (ci / lw).powf(self.saturation))
    }

    /// Maps one row with the fast kernel. `src` holds `width × src_channels` linear values
    /// (RGB or RGBA); `dst` receives `width × dst_channels` samples. With 4 channels on both
    /// sides alpha is copied (clamped to [0, 1], not gamma-encoded); with 4 only in `dst`
    /// alpha is opaque.
    pub fn map_row(
        &self,
        src: &[f32],
        src_channels: usize,
        dst: OutputBuf<'_>,
        dst_channels: usize,
    ) -> Result<RowStats, CoreError> {
        match dst {
            OutputBuf::U8(d) => self.map_row_fast(src, src_channels, d, dst_channels),
            OutputBuf::U16(d) => self.map_row_fast(src, src_channels, d, dst_channels),
            OutputBuf::F32(d) => self.map_row_fast(src, src_channels, d, dst_channels),
        }
    }

    /// [`Mapper::map_row`] from a row of `f16` values (a half picture held between two
    /// passes): the samples and counts of the row converted to `f32` (exactly) and mapped.
    /// The AVX-512 kernel widens the values as it loads them; elsewhere the row is converted
    /// into `scratch` first.
    pub fn map_row_half(
        &self,
        src: &[half::f16],
        src_channels: usize,
        dst: OutputBuf<'_>,
        dst_channels: usize,
        scratch: &mut Vec<f32>,
    ) -> Result<RowStats, CoreError> {
        use half::slice::HalfFloatSliceExt;
        let (sc, dc) = (src_channels, dst_channels);
        let width = src.len() / sc.max(1);
        check_row(width, src.len(), sc, dst.len(), dc)?;
        let dst = match dst {
            OutputBuf::U8(d) => {
                use crate::avx512::map_u8;
                let stats = match (sc, dc) {
                    (3, 3) => map_u8::<_, 3, 3>(self, src, d),
                    (3, 4) => map_u8::<_, 3, 4>(self, src, d),
                    (4, 3) => map_u8::<_, 4, 3>(self, src, d),
                    _ => map_u8::<_, 4, 4>(self, src, d),
                };
                if let Some(stats) = stats {
                    return Ok(stats);
                }
                OutputBuf::U8(d)
            }
            other => other,
        };
        scratch.resize(src.len(), 0.0);
        src.convert_to_f32_slice(scratch);
        self.map_row(scratch, sc, dst, dc)
    }

    /// Maps one row by [`Mapper::reference_pixel`] and the exact sRGB encode: slow, for
    /// tests and for checking the fast path.
    pub fn map_row_reference(
        &self,
        src: &[f32],
        src_channels: usize,
        dst: OutputBuf<'_>,
        dst_channels: usize,
    ) -> Result<RowStats, CoreError> {
        match dst {
            OutputBuf::U8(d) => self.map_row_ref(src, src_channels, d, dst_channels),
            OutputBuf::U16(d) => self.map_row_ref(src, src_channels, d, dst_channels),
            OutputBuf::F32(d) => self.map_row_ref(src, src_channels, d, dst_channels),
        }
    }

    fn map_row_ref<T: Sample>(
        &self,
        src: &[f32],
        sc: usize,
        dst: &mut [T],
        dc: usize,
    ) -> Result<RowStats, CoreError> {
        let width = src.len() / sc.max(1);
        check_row(width, src.len(), sc, dst.len(), dc)?;
        let mut stats = RowStats::default();
        for (s, d) in src.chunks_exact(sc).zip(dst.chunks_exact_mut(dc)) {
            stats.nonfinite += u64::from(s[..3].iter().any(|c| !c.is_finite()));
            stats.negative += u64::from(s[..3].iter().any(|&c| c < 0.0));
            let out = self.reference_pixel([s[0], s[1], s[2]]);
            for k in 0..3 {
                d[k] = T::reference(out[k]);
            }
            if dc == 4 {
                d[3] = T::alpha(if sc == 4 { s[3] } else { 1.0 });
            }
        }
        Ok(stats)
    }

    fn map_row_fast<T: Sample>(
        &self,
        src: &[f32],
        sc: usize,
        dst: &mut [T],
        dc: usize,
    ) -> Result<RowStats, CoreError> {
        let width = src.len() / sc.max(1);
        check_row(width, src.len(), sc, dst.len(), dc)?;
        Ok(match (sc, dc) {
            (3, 3) => self.map_chunks_dispatch::<T, 3, 3>(src, dst),
            (3, 4) => self.map_chunks_dispatch::<T, 3, 4>(src, dst),
            (4, 3) => self.map_chunks_dispatch::<T, 4, 3>(src, dst),
            _ => self.map_chunks_dispatch::<T, 4, 4>(src, dst),
        })
    }

    fn map_chunks_dispatch<T: Sample, const SC: usize, const DC: usize>(
        &self,
        src: &[f32],
        dst: &mut [T],
    ) -> RowStats {
        if let OutputBuf::U8(d) = T::buf(dst) {
            if let Some(stats) = crate::avx512::map_u8::<f32, SC, DC>(self, src, d) {
                return stats;
            }
        }
        match crate::simd::map_chunks_avx2::<T, SC, DC>(self, src, dst) {
            Some(stats) => stats,
            None => self.map_chunks::<T, SC, DC>(src, dst),
        }
    }

    /// The kernel over a row, chunk by chunk; inlined into each instruction-set version.
    #[inline(always)]
    pub(crate) fn map_chunks<T: Sample, const SC: usize, const DC: usize>(
        &self,
        src: &[f32],
        dst: &mut [T],
    ) -> RowStats {
        let mut stats = RowStats::default();
        for (s, d) in src.chunks(CHUNK * SC).zip(dst.chunks_mut(CHUNK * DC)) {
            stats += self.map_chunk::<T, SC, DC>(s, d);
        }
        stats
    }

    /// The fast kernel over at most [`CHUNK`] pixels, in separate loops the compiler can
    /// vectorise: load and sanitise, curve and compression, colour ratio, encode.
    #[inline(always)]
    fn map_chunk<T: Sample, const SC: usize, const DC: usize>(
        &self,
        src: &[f32],
        dst: &mut [T],
    ) -> RowStats {
        let n = src.len() / SC;
        let mut rgb: Planes = [[0f32; CHUNK]; 3];
        let mut lum = [0f32; CHUNK];
        let mut ldf = [0f32; CHUNK];
        let (mut nonfinite, mut negative) = (0u32, 0u32);
        let [wr, wg, wb] = self.weights32;
        for (i, p) in src.chunks_exact(SC).enumerate() {
            let (r, g, b) = (p[0], p[1], p[2]);
            let (nf, neg) = unusual_pixel(r, g, b);
            nonfinite += u32::from(nf);
            negative += u32::from(neg);
            let (r, g, b) = (sanitize(r), sanitize(g), sanitize(b));
            rgb[0][i] = r;
            rgb[1][i] = g;
            rgb[2][i] = b;
            lum[i] = wr * r + wg * g + wb * b;
        }
        let (log2_a, p, inv_w2) = (self.log2_a, self.exponent, self.inv_white2);
        for i in 0..CHUNK {
            let l = lum[i];
            // Zero and subnormal luminances are black (their display value is far below
            // one level for any Lwa ≥ the log offset).
            let valid = l >= f32::MIN_POSITIVE;
            let x = fastmath::exp2(log2_a + p * fastmath::log2(if valid { l } else { 1.0 }));
            let r = x / (1.0 + x) * (1.0 + x * inv_w2);
            ldf[i] = r.min(LDF_CEILING);
            lum[i] = if valid { 1.0 / l } else { 0.0 };
        }
        // The colour ratio C / Lw' stays finite (at most 1 / min weight), and so does
        // Ldf · ratio^s with Ldf capped; 1 / Lw' times Ldf might not.
        // A constant 1 for 8 and 16 bits (the same code as without the ceiling).
        let hi = if T::FLOAT { self.ceiling } else { 1.0 };
        if self.saturation32 == 1.0 {
            for ch in rgb.iter_mut() {
                for i in 0..CHUNK {
                    ch[i] = (ldf[i] * (ch[i] * lum[i])).clamp(0.0, hi);
                }
            }
        } else {
            let s = self.saturation32;
            let zero_pow = if s == 0.0 { 1.0 } else { 0.0 };
            for ch in rgb.iter_mut() {
                for i in 0..CHUNK {
                    let ratio = ch[i] * lum[i];
                    let pw = fastmath::exp2(s * fastmath::log2(ratio.max(f32::MIN_POSITIVE)));
                    let pw = if ratio > 0.0 {
                        pw
                    } else {
                        zero_pow * f32::from(u8::from(lum[i] > 0.0))
                    };
                    ch[i] = (ldf[i] * pw).clamp(0.0, hi);
                }
            }
        }
        T::encode_chunk::<DC>(self, &rgb, n, dst);
        if DC == 4 {
            for (i, d) in dst.chunks_exact_mut(DC).take(n).enumerate() {
                d[3] = T::alpha(if SC == 4 { src[i * SC + 3] } else { 1.0 });
            }
        }
        RowStats {
            nonfinite: u64::from(nonfinite),
            negative: u64::from(negative),
        }
    }

    /// Maps one output row of a supersampled image (paper sections 1 and 4): `src` holds `n`
    /// consecutive rows of `width × n` subpixels (`src_channels` values each); every subpixel
    /// is tone mapped, each `n × n` block is averaged in linear display values, and the
    /// average is encoded into `dst` (`width × dst_channels` samples). Alpha is averaged too.
    ///
    /// The averages are taken in `f64`, so a block of identical subpixels gives exactly the
    /// value of one of them.
    pub fn map_row_supersampled(
        &self,
        src: &[f32],
        src_channels: usize,
        n: usize,
        dst: OutputBuf<'_>,
        dst_channels: usize,
    ) -> Result<RowStats, CoreError> {
        match dst {
            OutputBuf::U8(d) => self.map_row_ss(src, src_channels, n, d, dst_channels),
            OutputBuf::U16(d) => self.map_row_ss(src, src_channels, n, d, dst_channels),
            OutputBuf::F32(d) => self.map_row_ss(src, src_channels, n, d, dst_channels),
        }
    }

    fn map_row_ss<T: Sample>(
        &self,
        src: &[f32],
        sc: usize,
        n: usize,
        dst: &mut [T],
        dc: usize,
    ) -> Result<RowStats, CoreError> {
        if n == 0 {
            return Err(CoreError::InvalidBuffer("supersampling factor 0".into()));
        }
        if dc != 3 && dc != 4 {
            return Err(CoreError::InvalidBuffer(format!(
                "{dc} destination channels, expected 3 or 4"
            )));
        }
        let width = dst.len() / dc;
        let sub_row = width * n * sc;
        if dst.len() != width * dc || src.len() != sub_row * n {
            return Err(CoreError::InvalidBuffer(format!(
                "{} source values for {width} output pixels at {n}×{n} subpixels and {sc} channels (expected {})",
                src.len(),
                sub_row * n
            )));
        }
        let mut mapped = vec![0f32; width * n * dc];
        let mut mean = crate::BlockMean::new(width, n, dc);
        let mut stats = RowStats::default();
        for sub in src.chunks_exact(sub_row) {
            stats += self.map_row_fast(sub, sc, &mut mapped, dc)?;
            if self.ceiling != 1.0 && !T::FLOAT {
                // 8 and 16 bits average subpixels clipped at display white, as ever.
                mapped.iter_mut().for_each(|v| *v = v.min(1.0));
            }
            mean.push_row(&mapped);
        }
        let mut planes: Planes = [[0f32; CHUNK]; 3];
        for (j, d) in dst.chunks_mut(CHUNK * dc).enumerate() {
            let base = j * CHUNK * dc;
            let m = d.len() / dc;
            for (k, plane) in planes.iter_mut().enumerate() {
                for (i, v) in plane.iter_mut().take(m).enumerate() {
                    *v = mean.mean(base + i * dc + k);
                }
            }
            match dc {
                3 => T::encode_chunk::<3>(self, &planes, m, d),
                _ => T::encode_chunk::<4>(self, &planes, m, d),
            }
            if dc == 4 {
                for i in 0..m {
                    d[i * 4 + 3] = T::alpha(mean.mean(base + i * 4 + 3));
                }
            }
        }
        Ok(stats)
    }

    /// Maps a whole image held in memory, rows in parallel (identical results for any
    /// thread count). `dst` holds `height × width × dst_channels` samples.
    pub fn map_image(
        &self,
        image: &ImageView<'_>,
        dst: OutputBuf<'_>,
        dst_channels: usize,
    ) -> Result<RowStats, CoreError> {
        match dst {
            OutputBuf::U8(d) => self.map_image_t(image, d, dst_channels),
            OutputBuf::U16(d) => self.map_image_t(image, d, dst_channels),
            OutputBuf::F32(d) => self.map_image_t(image, d, dst_channels),
        }
    }

    fn map_image_t<T: Sample>(
        &self,
        image: &ImageView<'_>,
        dst: &mut [T],
        dc: usize,
    ) -> Result<RowStats, CoreError> {
        let row_out = image.width() * dc;
        if dst.len() != row_out * image.height() {
            return Err(CoreError::InvalidBuffer(format!(
                "destination holds {} samples, expected {}×{}×{dc}",
                dst.len(),
                image.width(),
                image.height()
            )));
        }
        let sc = image.channels();
        dst.par_chunks_mut(row_out)
            .enumerate()
            .map(|(y, d)| self.map_row_fast(image.row(y), sc, d, dc))
            .try_reduce(RowStats::default, |mut a, b| {
                a += b;
                Ok(a)
            })
    }
}

/// A tone-mapped image held in memory.
#[derive(Debug, Clone, PartialEq)]
pub enum Mapped {
    /// 8-bit sRGB.
    U8(Vec<u8>),
    /// 16-bit sRGB.
    U16(Vec<u16>),
    /// Linear display values.
    F32(Vec<f32>),
}

impl Mapped {
    /// `len` zero samples of `kind` (a buffer to map or encode into).
    pub fn zeroed(kind: SampleKind, len: usize) -> Self {
        match kind {
            SampleKind::U8 => Mapped::U8(vec![0; len]),
            SampleKind::U16 => Mapped::U16(vec![0; len]),
            SampleKind::F32 => Mapped::F32(vec![0.0; len]),
        }
    }

    /// The sample type.
    pub fn kind(&self) -> SampleKind {
        match self {
            Mapped::U8(_) => SampleKind::U8,
            Mapped::U16(_) => SampleKind::U16,
            Mapped::F32(_) => SampleKind::F32,
        }
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        match self {
            Mapped::U8(v) => v.len(),
            Mapped::U16(v) => v.len(),
            Mapped::F32(v) => v.len(),
        }
    }

    /// Whether no samples are held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The samples in `range` as a destination to map or encode into.
    pub fn buf_mut(&mut self, range: std::ops::Range<usize>) -> OutputBuf<'_> {
        match self {
            Mapped::U8(v) => OutputBuf::U8(&mut v[range]),
            Mapped::U16(v) => OutputBuf::U16(&mut v[range]),
            Mapped::F32(v) => OutputBuf::F32(&mut v[range]),
        }
    }

    /// The first `len` samples in pieces of `chunk` (the last one shorter where `chunk` does
    /// not divide `len`), each a destination to map or encode into on rayon's threads: one
    /// parallel loop over rows for every sample type.
    ///
    /// # Panics
    ///
    /// If `len` is more than [`Mapped::len`] or `chunk` is 0.
    pub fn par_chunks_mut(
        &mut self,
        len: usize,
        chunk: usize,
    ) -> impl IndexedParallelIterator<Item = OutputBuf<'_>> {
        use rayon::iter::Either::{Left, Right};
        match self {
            Mapped::U8(v) => Left(v[..len].par_chunks_mut(chunk).map(OutputBuf::U8)),
            Mapped::U16(v) => Right(Left(v[..len].par_chunks_mut(chunk).map(OutputBuf::U16))),
            Mapped::F32(v) => Right(Right(v[..len].par_chunks_mut(chunk).map(OutputBuf::F32))),
        }
    }
}

/// Estimates and maps an image held in memory in one call: returns the estimate, the
/// repaired-pixel counts and `height × width × dst_channels` samples.
pub fn tonemap(
    image: &ImageView<'_>,
    params: &Params,
    file_scale: Option<f64>,
    output: SampleKind,
    dst_channels: usize,
) -> Result<(Estimate, RowStats, Mapped), CoreError> {
    let est = estimate(image, params, file_scale)?;
    let mapper = Mapper::new(&est, params)?;
    let n = image.width() * image.height() * dst_channels;
    let (stats, out) = match output {
        SampleKind::U8 => {
            let mut v = vec![0u8; n];
            (
                mapper.map_image(image, OutputBuf::U8(&mut v), dst_channels)?,
                Mapped::U8(v),
            )
        }
        SampleKind::U16 => {
            let mut v = vec![0u16; n];
            (
                mapper.map_image(image, OutputBuf::U16(&mut v), dst_channels)?,
                Mapped::U16(v),
            )
        }
        SampleKind::F32 => {
            let mut v = vec![0f32; n];
            (
                mapper.map_image(image, OutputBuf::F32(&mut v), dst_channels)?,
                Mapped::F32(v),
            )
        }
    };
    Ok((est, stats, out))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `par_chunks_mut` hands out the first `len` samples in order, `chunk` at a time (the
    /// last one short), each of the buffer's type, and `slice_mut` the samples it names.
    #[test]
    fn parallel_chunks_cover_the_prefix_in_order() {
        for kind in [SampleKind::U8, SampleKind::U16, SampleKind::F32] {
            let mut m = Mapped::zeroed(kind, 23);
            let lens: Vec<(usize, usize, SampleKind)> = m
                .par_chunks_mut(17, 5)
                .enumerate()
                .map(|(k, mut d)| {
                    let n = d.len();
                    // Sample j of chunk k set to 1 + 5k + j, through a one-sample slice.
                    for j in 0..n {
                        let v = 1 + 5 * k + j;
                        match d.slice_mut(j..j + 1) {
                            OutputBuf::U8(s) => s[0] = v as u8,
                            OutputBuf::U16(s) => s[0] = v as u16,
                            OutputBuf::F32(s) => s[0] = v as f32,
                        }
                    }
                    let kind = match d {
                        OutputBuf::U8(_) => SampleKind::U8,
                        OutputBuf::U16(_) => SampleKind::U16,
                        OutputBuf::F32(_) => SampleKind::F32,
                    };
                    (k, n, kind)
                })
                .collect();
            assert_eq!(
                lens,
                vec![(0, 5, kind), (1, 5, kind), (2, 5, kind), (3, 2, kind)]
            );
            let values: Vec<f64> = match &m {
                Mapped::U8(v) => v.iter().map(|&x| f64::from(x)).collect(),
                Mapped::U16(v) => v.iter().map(|&x| f64::from(x)).collect(),
                Mapped::F32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            };
            let expected: Vec<f64> = (0..23)
                .map(|i| if i < 17 { i as f64 + 1.0 } else { 0.0 })
                .collect();
            assert_eq!(values, expected, "{kind:?}");
        }
    }

    #[test]
    fn unclipped_keeps_float_values_above_white_and_nothing_else_changes() {
        // Luminances over six decades: the top ones map above display white.
        let row: Vec<f32> = (0..300)
            .map(|i| 10f32.powf(i as f32 / 50.0 - 2.0) * [1.0, 0.6, 0.2][i % 3])
            .collect();
        let p = Params::default();
        let e = estimate(&ImageView::new(&row, 100, 1, 3).unwrap(), &p, None).unwrap();
        let m = Mapper::new(&e, &p).unwrap();
        let u = Mapper::new(&e, &p).unwrap().unclipped();
        let (mut a, mut b) = (vec![0f32; 300], vec![0f32; 300]);
        m.map_row(&row, 3, OutputBuf::F32(&mut a), 3).unwrap();
        u.map_row(&row, 3, OutputBuf::F32(&mut b), 3).unwrap();
        assert!(b.iter().any(|&v| v > 1.2), "{b:?}");
        for (x, y) in a.iter().zip(&b) {
            assert!(y.is_finite() && *x == y.min(1.0), "{x} {y}");
        }
        // 8 and 16 bits, plain and supersampled, are the same bytes.
        let (mut a8, mut b8) = (vec![0u8; 300], vec![0u8; 300]);
        m.map_row(&row, 3, OutputBuf::U8(&mut a8), 3).unwrap();
        u.map_row(&row, 3, OutputBuf::U8(&mut b8), 3).unwrap();
        assert_eq!(a8, b8);
        let (mut a16, mut b16) = (vec![0u16; 25 * 3], vec![0u16; 25 * 3]);
        m.map_row_supersampled(&row, 3, 2, OutputBuf::U16(&mut a16), 3)
            .unwrap();
        u.map_row_supersampled(&row, 3, 2, OutputBuf::U16(&mut b16), 3)
            .unwrap();
        assert_eq!(a16, b16);
    }

    /// A row of `width × 4` values over twelve decades, negatives, NaN, ±∞, ±0, subnormals
    /// of both signs, exact ones and values near `f32::MAX` (the luminance overflows), at
    /// random places.
    fn hostile_row(width: usize) -> Vec<f32> {
        let mut s = 7u32;
        let mut row = vec![0f32; 4 * width];
        for v in row.iter_mut() {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            *v = 10f32.powf((s >> 8) as f32 / 16_777_216.0 * 12.0 - 6.0)
                * if s.is_multiple_of(97) { -1.0 } else { 1.0 };
            *v = match s % 211 {
                0 => f32::NAN,
                1 => f32::INFINITY,
                2 => f32::NEG_INFINITY,
                3 => 0.0,
                4 => 1e-40,
                5 => f32::MAX / 2.0,
                // Classes of their own for the AVX-512 kernel's sanitising.
                6 => 1.0,
                7 => -0.0,
                8 => -1e-40,
                _ => *v,
            };
        }
        row[5] = f32::NAN;
        row[77] = f32::INFINITY;
        row
    }

    #[test]
    fn half_rows_map_as_their_f32_values() {
        use half::f16;
        // The hostile row as halves (past 65504 ±∞, under 2⁻²⁵ zero), with the smallest
        // subnormal, the largest half and a signalling NaN by hand.
        let mut half: Vec<f16> = hostile_row(1000)
            .iter()
            .map(|&v| f16::from_f32(v))
            .collect();
        half[9] = f16::from_bits(0x0001);
        half[10] = f16::MAX;
        half[11] = f16::from_bits(0x7c01);
        let wide: Vec<f32> = half.iter().map(|v| v.to_f32()).collect();
        let mut scratch = Vec::new();
        for sat in [1.0, 0.7] {
            let p = Params {
                saturation: sat,
                ..Params::default()
            };
            let e = estimate(&ImageView::new(&wide, 1000, 1, 4).unwrap(), &p, None).unwrap();
            let m = Mapper::new(&e, &p).unwrap();
            for w in [1usize, 15, 16, 17, 63, 64, 65, 127, 128, 200, 1000] {
                for (sc, dc) in [(3, 3), (3, 4), (4, 3), (4, 4)] {
                    let pixels = |v: &[f32]| -> Vec<f32> {
                        v.chunks_exact(4)
                            .take(w)
                            .flat_map(|p| p[..sc].to_vec())
                            .collect()
                    };
                    let src = pixels(&wide);
                    let src_half: Vec<f16> = src.iter().map(|&v| f16::from_f32(v)).collect();
                    for kind in [SampleKind::U8, SampleKind::U16, SampleKind::F32] {
                        let (mut a, mut b) =
                            (Mapped::zeroed(kind, w * dc), Mapped::zeroed(kind, w * dc));
                        let sa = m.map_row(&src, sc, a.buf_mut(0..w * dc), dc).unwrap();
                        let sb = m
                            .map_row_half(&src_half, sc, b.buf_mut(0..w * dc), dc, &mut scratch)
                            .unwrap();
                        assert_eq!(sa, sb, "{kind:?} {sc}→{dc}, width {w}, saturation {sat}");
                        assert!(a == b, "{kind:?} {sc}→{dc}, width {w}, saturation {sat}");
                    }
                }
            }
        }
        let p = Params::default();
        let e = estimate(&ImageView::new(&wide, 1000, 1, 4).unwrap(), &p, None).unwrap();
        let m = Mapper::new(&e, &p).unwrap();
        let widened = crate::avx512::map_u8::<f16, 4, 4>(&m, &half, &mut [0; 4000]).is_some();
        if !widened {
            eprintln!("no AVX-512 on this CPU: the halves were converted, not widened as loaded");
        }
    }

    #[test]
    fn simd_and_baseline_kernels_are_bit_identical() {
        let row = hostile_row(1000);
        let mut avx512_ran = false;
        for sat in [1.0, 0.7] {
            let p = Params {
                saturation: sat,
                ..Params::default()
            };
            let e = estimate(&ImageView::new(&row, 1000, 1, 4).unwrap(), &p, None).unwrap();
            let m = Mapper::new(&e, &p).unwrap();
            // Widths around the hand-written kernels' vectors of 8 and 16 and blocks of 64
            // pixels.
            for w in [
                1usize, 7, 8, 15, 16, 17, 63, 64, 65, 80, 127, 128, 200, 1000,
            ] {
                let src4 = &row[..w * 4];
                let src3: Vec<f32> = src4
                    .chunks_exact(4)
                    .flat_map(|p| [p[0], p[1], p[2]])
                    .collect();
                macro_rules! same {
                    ($t:ty, $zero:expr, $sc:literal, $dc:literal, $src:expr) => {{
                        let (mut a, mut b) = (vec![$zero; w * $dc], vec![$zero; w * $dc]);
                        let sa = m.map_chunks::<$t, $sc, $dc>($src, &mut a);
                        let Some(sb) =
                            crate::simd::map_chunks_avx2::<$t, $sc, $dc>(&m, $src, &mut b)
                        else {
                            eprintln!("no AVX2 on this CPU: only the baseline kernel is tested");
                            return;
                        };
                        assert_eq!(
                            sa,
                            sb,
                            "stats, {} {}→{}, width {w}",
                            stringify!($t),
                            $sc,
                            $dc
                        );
                        assert!(
                            a.iter().zip(&b).all(|(x, y)| x == y || (x != x && y != y)),
                            "{} {}→{}, width {w}, saturation {sat}",
                            stringify!($t),
                            $sc,
                            $dc
                        );
                        a
                    }};
                }
                let a33 = same!(u8, 0u8, 3, 3, &src3);
                let a34 = same!(u8, 0u8, 3, 4, &src3);
                let a43 = same!(u8, 0u8, 4, 3, src4);
                let a44 = same!(u8, 0u8, 4, 4, src4);
                // The four layouts map the same colours, and alpha is what T::alpha makes.
                for i in 0..w {
                    assert_eq!(a33[i * 3..i * 3 + 3], a43[i * 3..i * 3 + 3]);
                    assert_eq!(a33[i * 3..i * 3 + 3], a34[i * 4..i * 4 + 3]);
                    assert_eq!(a33[i * 3..i * 3 + 3], a44[i * 4..i * 4 + 3]);
                    assert_eq!(a34[i * 4 + 3], 255);
                    assert_eq!(a44[i * 4 + 3], u8::alpha(src4[i * 4 + 3]));
                }
                // The AVX-512 kernel (8-bit, saturation 1) against the portable one.
                macro_rules! same512 {
                    ($sc:literal, $dc:literal, $src:expr, $want:expr) => {{
                        let mut b = vec![0u8; w * $dc];
                        if let Some(sb) = crate::avx512::map_u8::<f32, $sc, $dc>(&m, $src, &mut b) {
                            let mut a = vec![0u8; w * $dc];
                            let sa = m.map_chunks::<u8, $sc, $dc>($src, &mut a);
                            assert_eq!(sa, sb, "AVX-512 stats, {}→{}, width {w}", $sc, $dc);
                            assert!(a == b, "AVX-512 {}→{}, width {w}", $sc, $dc);
                            assert!(a == $want);
                            avx512_ran = true;
                        }
                    }};
                }
                same512!(3, 3, &src3, a33);
                same512!(3, 4, &src3, a34);
                same512!(4, 3, src4, a43);
                same512!(4, 4, src4, a44);
                let f = same!(f32, 0f32, 4, 3, src4);
                assert!(f.iter().all(|v| (0.0..=1.0).contains(v)));
                same!(f32, 0f32, 3, 3, &src3);
                same!(f32, 0f32, 3, 4, &src3);
                let f44 = same!(f32, 0f32, 4, 4, src4);
                same!(u16, 0u16, 3, 3, &src3);
                same!(u16, 0u16, 3, 4, &src3);
                same!(u16, 0u16, 4, 3, src4);
                let a16 = same!(u16, 0u16, 4, 4, src4);
                for i in 0..w {
                    assert_eq!(f44[i * 4 + 3], f32::alpha(src4[i * 4 + 3]));
                    assert_eq!(a16[i * 4 + 3], u16::alpha(src4[i * 4 + 3]));
                }
            }
        }
        if !avx512_ran {
            eprintln!("no AVX-512 on this CPU (or Rust before 1.89): only AVX2 is tested");
        }
        // Float outputs above display white (the wide working space): luminances over six
        // decades, the top ones mapped above white.
        let row4: Vec<f32> = (0..4000)
            .map(|i| 10f32.powf((i / 4) as f32 / 166.0 - 2.0) * [1.0, 0.6, 0.2, 0.5][i % 4])
            .collect();
        let p = Params::default();
        let e = estimate(&ImageView::new(&row4, 1000, 1, 4).unwrap(), &p, None).unwrap();
        let m = Mapper::new(&e, &p).unwrap().unclipped();
        let row3: Vec<f32> = row4
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        for sc in [3, 4] {
            let (mut a, mut b) = (vec![0f32; 4000], vec![0f32; 4000]);
            let avx2 = if sc == 3 {
                m.map_chunks::<f32, 3, 4>(&row3, &mut a);
                crate::simd::map_chunks_avx2::<f32, 3, 4>(&m, &row3, &mut b).is_some()
            } else {
                m.map_chunks::<f32, 4, 4>(&row4, &mut a);
                crate::simd::map_chunks_avx2::<f32, 4, 4>(&m, &row4, &mut b).is_some()
            };
            assert!(a.iter().any(|&v| v > 1.2), "nothing above white");
            if avx2 {
                assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
            }
        }
    }
}
