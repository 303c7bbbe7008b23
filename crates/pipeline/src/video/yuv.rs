//! HDR10's planar YUV to linear BT.709 RGB in cd/m², converted here rather than by zscale.
//!
//! ffmpeg then hands over the decoder's own planes untouched (`-pix_fmt yuv420p10le` for a
//! 10-bit 4:2:0 stream: no filter runs, a quarter of the bytes of float RGB go through the
//! pipe), and the conversion runs on every core, and in pass 1 only on the rows the sparse
//! grid samples. By hand because no crate does this one conversion on raw planes, and
//! zscale (zimg), the alternative, runs on one thread in ffmpeg and is the stage that held
//! the video run back (measured in the README).
//!
//! The steps are zimg's, checked against its output in the tests: chroma upsampled
//! bilinearly at its stated siting (`left` when untagged, as zimg does), edges clamped; the
//! YCbCr matrix of the stream (BT.2020 non-constant luminance, or BT.709) over limited or full
//! range; ST 2084's EOTF; then BT.2020 to BT.709 primaries (both D65, no adaptation).
//!
//! The EOTF is a 4096-interval table of its fourth root, linear between points and squared
//! twice: within 10⁻⁶ of the formula above 0.1 cd/m² and 2·10⁻⁴ down to 10⁻³ cd/m². zimg's own
//! is within 5·10⁻⁴, and one step of a 10-bit code is 1.1 % in luminance above 90 cd/m², 3 % at
//! 0.3 cd/m². Its 16 KiB fit the first-level cache: a table four times finer and as exact
//! without the root ran 1.4× slower. It is read by AVX2 gathers where the CPU has them
//! ([`Yuv::eotf_row`]).

use super::{untagged, VideoInfo};
use hdrtm_io::color::{to_primaries, Adaptation, REC2020, REC709};

/// Intervals of the EOTF table over code values 0 to 1.
const LUT_N: usize = 1 << 12;

/// The planar formats converted here: (name, bits, horizontal and vertical chroma factors).
const FORMATS: [(&str, u32, usize, usize); 6] = [
    ("yuv420p10le", 10, 2, 2),
    ("yuv420p12le", 12, 2, 2),
    ("yuv422p10le", 10, 2, 1),
    ("yuv422p12le", 12, 2, 1),
    ("yuv444p10le", 10, 1, 1),
    ("yuv444p12le", 12, 1, 1),
];

/// One luma position's two chroma samples and the weight of the second.
#[derive(Debug, Clone, Copy)]
struct Tap {
    a: u32,
    b: u32,
    w: f32,
}

/// Bilinear taps for `n` luma positions from `nc` chroma samples, `factor` luma samples
/// apart, the first at luma position `offset`; indices clamped at the edges.
fn taps(n: usize, nc: usize, factor: usize, offset: f64) -> Vec<Tap> {
    (0..n)
        .map(|x| {
            if factor == 1 {
                return Tap {
                    a: x as u32,
                    b: x as u32,
                    w: 0.0,
                };
            }
            let u = (x as f64 - offset) / factor as f64;
            let u0 = u.floor();
            let clamp = |i: f64| i.clamp(0.0, (nc - 1) as f64) as u32;
            Tap {
                a: clamp(u0),
                b: clamp(u0 + 1.0),
                w: (u - u0) as f32,
            }
        })
        .collect()
}

/// SMPTE ST 2084's EOTF (BT.2100 table 4): cd/m² of a code value in [0, 1].
pub(super) fn pq_eotf(e: f64) -> f64 {
    const M1: f64 = 2610.0 / 16384.0;
    const M2: f64 = 2523.0 / 4096.0 * 128.0;
    const C1: f64 = 3424.0 / 4096.0;
    const C2: f64 = 2413.0 / 4096.0 * 32.0;
    const C3: f64 = 2392.0 / 4096.0 * 32.0;
    let p = e.clamp(0.0, 1.0).powf(1.0 / M2);
    10000.0 * ((p - C1).max(0.0) / (C2 - C3 * p)).powf(1.0 / M1)
}

/// A PQ stream's planes to linear BT.709 RGB in cd/m².
#[derive(Debug, Clone)]
pub(super) struct Yuv {
    pub(super) pix_fmt: &'static str,
    width: usize,
    height: usize,
    chroma_width: usize,
    chroma_height: usize,
    /// `Y' = (Y − y_off)·y_mul`, `C' = (C − c_off)·c_mul`.
    y_off: f32,
    y_mul: f32,
    c_off: f32,
    c_mul: f32,
    /// `R' = Y' + r_cr·Cr'`, `G' = Y' + g_cb·Cb' + g_cr·Cr'`, `B' = Y' + b_cb·Cb'`.
    r_cr: f32,
    g_cb: f32,
    g_cr: f32,
    b_cb: f32,
    /// Linear stream primaries to BT.709.
    to709: [[f32; 3]; 3],
    eotf: Box<[f32; LUT_N + 1]>,
    /// The same table as (value, step to the next value) pairs, for [`Yuv::eotf_row`].
    eotf_steps: Box<[[f32; 2]; LUT_N]>,
    cols: Vec<Tap>,
    rows: Vec<Tap>,
    /// Chroma at every other column from the first: [`Yuv::row`]'s short cut.
    cosited_pairs: bool,
}

impl Yuv {
    /// The conversion of a PQ stream described by `info`, or `None` when its format or tags
    /// are not ones converted here (zscale converts those).
    pub(super) fn new(info: &VideoInfo) -> Option<Self> {
        let &(pix_fmt, bits, fx, fy) = FORMATS.iter().find(|f| f.0 == info.pix_fmt)?;
        // Untagged primaries, matrix and range: what HDR video is made with (as for zscale).
        let primaries = if untagged(&info.primaries) || info.primaries == "bt2020" {
            REC2020
        } else if info.primaries == "bt709" {
            REC709
        } else {
            return None;
        };
        let (kr, kb) = if untagged(&info.matrix) || info.matrix == "bt2020nc" {
            (0.2627, 0.0593)
        } else if info.matrix == "bt709" {
            (0.2126, 0.0722)
        } else {
            return None;
        };
        let full = match info.range.as_str() {
            "pc" => true,
            "tv" => false,
            r if untagged(r) => false,
            _ => return None,
        };
        // Siting of the first chroma sample in luma samples, across and down.
        let (sx, sy) = match info.chroma_location.as_str() {
            "left" => (0.0, 0.5),
            "center" => (0.5, 0.5),
            "topleft" => (0.0, 0.0),
            "top" => (0.5, 0.0),
            "bottomleft" => (0.0, 1.0),
            "bottom" => (0.5, 1.0),
            l if untagged(l) => (0.0, 0.5),
            _ => return None,
        };
        let scale = f64::from(1u32 << (bits - 8));
        let max = f64::from((1u32 << bits) - 1);
        let (y_off, y_mul, c_off, c_mul) = if full {
            (0.0, 1.0 / max, scale * 128.0, 1.0 / max)
        } else {
            (
                16.0 * scale,
                1.0 / (219.0 * scale),
                128.0 * scale,
                1.0 / (224.0 * scale),
            )
        };
        let kg = 1.0 - kr - kb;
        let m = to_primaries(&primaries, &REC709, Adaptation::None)?;
        let (w, h) = (info.width, info.height);
        let (cw, ch) = (w.div_ceil(fx), h.div_ceil(fy));
        let mut yuv = Yuv {
            pix_fmt,
            width: w,
            height: h,
            chroma_width: cw,
            chroma_height: ch,
            y_off: y_off as f32,
            y_mul: y_mul as f32,
            c_off: c_off as f32,
            c_mul: c_mul as f32,
            r_cr: (2.0 * (1.0 - kr)) as f32,
            g_cb: (-2.0 * (1.0 - kb) * kb / kg) as f32,
            g_cr: (-2.0 * (1.0 - kr) * kr / kg) as f32,
            b_cb: (2.0 * (1.0 - kb)) as f32,
            to709: m.map(|r| r.map(|v| v as f32)),
            eotf: {
                let mut t = Box::new([0f32; LUT_N + 1]);
                for (i, v) in t.iter_mut().enumerate() {
                    *v = pq_eotf(i as f64 / LUT_N as f64).powf(0.25) as f32;
                }
                t
            },
            eotf_steps: Box::new([[0f32; 2]; LUT_N]),
            cols: taps(w, cw, fx, sx),
            rows: taps(h, ch, fy, sy),
            cosited_pairs: fx == 2 && sx == 0.0,
        };
        for (i, pair) in yuv.eotf_steps.iter_mut().enumerate() {
            let (a, b) = (yuv.eotf[i], yuv.eotf[i + 1]);
            *pair = [a, b - a];
        }
        Some(yuv)
    }

    /// Width and height of a frame.
    pub(super) fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Bytes of one frame: 16-bit little-endian samples, Y then Cb then Cr.
    pub(super) fn frame_bytes(&self) -> usize {
        2 * (self.width * self.height + 2 * self.chroma_width * self.chroma_height)
    }

    /// The EOTF by the table, linear between its points. The index is found by adding
    /// 1.5·2²³ (where f32's step is 1, so the sum is rounded to an integer held in the low
    /// bits) to `t − ½`: `floor(t)`, or when `t` is whole (ties to even) `t` if even and `t − 1`
    /// with a weight of 1 if odd, which interpolate the same on this continuous table; a
    /// saturating float-to-integer cast costs twice as much.
    /// The specification of [`Yuv::eotf_row`], which gives its bits.
    #[cfg_attr(not(test), allow(dead_code))]
    #[inline]
    fn eotf(&self, e: f32) -> f32 {
        const MAGIC: f32 = 12_582_912.0;
        let t = e.clamp(0.0, 1.0) * LUT_N as f32;
        let i = ((t - 0.5 + MAGIC).to_bits() - MAGIC.to_bits()) as usize;
        let i = i.min(LUT_N - 1);
        let (a, b) = (self.eotf[i], self.eotf[i + 1]);
        let q = a + (b - a) * (t - i as f32);
        let q2 = q * q;
        q2 * q2
    }

    /// [`Yuv::eotf`] of every value in `c`: [`hdrtm_core::lerp_pow4`] over the table's
    /// (value, step) pairs, the lookups done by AVX2 gathers where the CPU has them (the
    /// compiler leaves a table lookup scalar; they were half of the conversion's time). The
    /// same arithmetic in the same order as [`Yuv::eotf`], so the same bits (tested).
    #[inline(always)]
    fn eotf_row(&self, c: &mut [f32]) {
        hdrtm_core::lerp_pow4(&self.eotf_steps[..], c);
    }

    /// Row `y` of the frame in `raw` into `out` (`width × 3`, interleaved RGB); `scratch`
    /// holds the row's planes between calls. In steps that each run straight along the row
    /// (the compiler vectorises all but the table lookups).
    #[inline(always)]
    pub(super) fn row(&self, raw: &[u8], y: usize, out: &mut [f32], scratch: &mut Vec<f32>) {
        let (w, cw) = (self.width, self.chroma_width);
        let luma = &raw[2 * w * y..2 * w * (y + 1)];
        let chroma = 2 * cw * self.chroma_height;
        let (cb_plane, cr_plane) = raw[2 * w * self.height..].split_at(chroma);
        scratch.resize(5 * w + 2 * cw, 0.0);
        let (r, rest) = scratch.split_at_mut(w);
        let (g, rest) = rest.split_at_mut(w);
        let (b, rest) = rest.split_at_mut(w);
        let (u, rest) = rest.split_at_mut(w);
        let (v, rest) = rest.split_at_mut(w);
        let (cu, cv) = rest.split_at_mut(cw);
        // Chroma down the column, then across the row.
        let t = self.rows[y];
        for (plane, line) in [(cb_plane, &mut *cu), (cr_plane, &mut *cv)] {
            let above = &plane[2 * cw * t.a as usize..2 * cw * (t.a as usize + 1)];
            let below = &plane[2 * cw * t.b as usize..2 * cw * (t.b as usize + 1)];
            for ((c, p), q) in line.iter_mut().zip(samples(above)).zip(samples(below)) {
                *c = (p + (q - p) * t.w - self.c_off) * self.c_mul;
            }
        }
        if self.cosited_pairs {
            // The common case (4:2:0 or 4:2:2 sited left): even columns take the chroma
            // sample, odd ones the mean of it and the next.
            // The pairs with a next sample in one loop over slices of equal length, which
            // the compiler vectorises (with the last pair in it, it did not).
            let whole = (w / 2).min(cw - 1);
            for (c, out) in [(&*cu, &mut *u), (&*cv, &mut *v)] {
                let (head, tail) = out.split_at_mut(2 * whole);
                for ((pair, &p), &q) in head.chunks_exact_mut(2).zip(&c[..whole]).zip(&c[1..=whole])
                {
                    pair[0] = p;
                    pair[1] = 0.5 * (p + q);
                }
                // The rest (the last pair, and an odd width's last column) repeats the last.
                tail.fill(c[cw - 1]);
            }
        } else {
            for ((c, u), v) in self.cols.iter().zip(u.iter_mut()).zip(v.iter_mut()) {
                let (a, b) = (c.a as usize, c.b as usize);
                *u = cu[a] + (cu[b] - cu[a]) * c.w;
                *v = cv[a] + (cv[b] - cv[a]) * c.w;
            }
        }
        // Y'CbCr to R'G'B'.
        for (((((r, g), b), l), &u), &v) in r
            .iter_mut()
            .zip(g.iter_mut())
            .zip(b.iter_mut())
            .zip(samples(luma))
            .zip(u.iter())
            .zip(v.iter())
        {
            let yp = (l - self.y_off) * self.y_mul;
            *r = yp + self.r_cr * v;
            *g = yp + self.g_cb * u + self.g_cr * v;
            *b = yp + self.b_cb * u;
        }
        for c in [&mut *r, &mut *g, &mut *b] {
            self.eotf_row(c);
        }
        let m = &self.to709;
        for (((px, &r), &g), &b) in out
            .chunks_exact_mut(3)
            .zip(r.iter())
            .zip(g.iter())
            .zip(b.iter())
        {
            px[0] = m[0][0] * r + m[0][1] * g + m[0][2] * b;
            px[1] = m[1][0] * r + m[1][1] * g + m[1][2] * b;
            px[2] = m[2][0] * r + m[2][1] * g + m[2][2] * b;
        }
    }
}

/// 16-bit little-endian samples as floats.
#[inline(always)]
fn samples(bytes: &[u8]) -> impl Iterator<Item = f32> + '_ {
    bytes
        .chunks_exact(2)
        .map(|b| f32::from(u16::from_le_bytes([b[0], b[1]])))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eotf_at_worked_points_and_its_table() {
        // ST 2084: code 1 is 10 000 cd/m², 0.5 is 92.2457 cd/m², 0 is black.
        assert!((pq_eotf(1.0) - 10000.0).abs() < 1e-9);
        assert!(
            (pq_eotf(0.5) / 92.245_708 - 1.0).abs() < 1e-6,
            "{}",
            pq_eotf(0.5)
        );
        assert_eq!(pq_eotf(0.0), 0.0);
        let info = VideoInfo::for_test(8, 2, "yuv420p10le");
        let yuv = Yuv::new(&info).unwrap();
        // The table between its points, against the formula in f64 (bounds from the table's
        // worst error, measured on 4·10⁶ points: 9.4·10⁻⁷ above 0.1 cd/m², 1.6·10⁻⁴ down to
        // 10⁻³ cd/m², where ST 2084 bends hardest; a neighbouring point's value, one interval
        // off, is 2·10⁻³ away at the top).
        let mut worst = [0f64; 3];
        for k in 0..=100_000 {
            let e = k as f64 / 100_000.0;
            let want = pq_eotf(e);
            let got = f64::from(yuv.eotf(e as f32));
            let (band, err) = if want > 0.1 {
                (0, (got / want - 1.0).abs())
            } else if want > 1e-3 {
                (1, (got / want - 1.0).abs())
            } else {
                (2, (got - want).abs())
            };
            worst[band] = worst[band].max(err);
        }
        assert!(
            worst[0] < 2e-6 && worst[1] < 2.5e-4 && worst[2] < 2e-6,
            "{worst:?}"
        );
    }

    #[test]
    fn chroma_taps_follow_the_siting() {
        // Left: co-sited across (even columns take the sample, odd ones halve), centred
        // down (rows take ¾ of the nearer sample); edges clamped.
        let across = taps(6, 3, 2, 0.0);
        let got: Vec<_> = across.iter().map(|t| (t.a, t.b, t.w)).collect();
        assert_eq!(
            got,
            [
                (0, 1, 0.0),
                (0, 1, 0.5),
                (1, 2, 0.0),
                (1, 2, 0.5),
                (2, 2, 0.0),
                (2, 2, 0.5)
            ]
        );
        let down = taps(4, 2, 2, 0.5);
        let got: Vec<_> = down.iter().map(|t| (t.a, t.b, t.w)).collect();
        assert_eq!(
            got,
            [(0, 0, 0.75), (0, 1, 0.25), (0, 1, 0.75), (1, 1, 0.25)]
        );
    }

    #[test]
    fn grey_and_primaries_by_hand() {
        // Limited-range 10-bit grey: Y = 64 + 876·E, Cb = Cr = 512; R = G = B = EOTF(E).
        let info = VideoInfo::for_test(2, 2, "yuv420p10le");
        let yuv = Yuv::new(&info).unwrap();
        let e = 0.5f64;
        let code = (64.0 + 876.0 * e) as u16; // 502: E = 438/876 exactly
        let mut raw = Vec::new();
        for v in [code; 4].into_iter().chain([512u16; 2]) {
            raw.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(raw.len(), yuv.frame_bytes());
        let mut row = vec![0f32; 6];
        yuv.row(&raw, 1, &mut row, &mut Vec::new());
        let want = pq_eotf(e) as f32;
        for &v in &row {
            assert!((v / want - 1.0).abs() < 1e-5, "{v} vs {want}");
        }
        // Pure BT.2020 red (R' = 0.5, G' = B' = 0): Y' = 0.2627·0.5, Cr' = (R' − Y')/1.4746,
        // Cb' = −Y'/1.8814; in BT.709 it is (1.6605, −0.1246, −0.0182) times EOTF(0.5).
        let yp: f64 = 0.2627 * 0.5;
        let y = 64.0 + 876.0 * yp;
        let cr = 512.0 + 896.0 * (0.5 - yp) / 1.4746;
        let cb = 512.0 - 896.0 * yp / 1.8814;
        let mut raw = Vec::new();
        for v in [y; 4].into_iter().chain([cb, cr]) {
            raw.extend_from_slice(&(v.round() as u16).to_le_bytes());
        }
        yuv.row(&raw, 0, &mut row, &mut Vec::new());
        let l = pq_eotf(0.5) as f32;
        let want = [1.6605 * l, -0.1246 * l, -0.0182 * l];
        for (g, w) in row[..3].iter().zip(want) {
            // The codes are rounded to integers: R' within half a step, 0.1 % of the EOTF.
            assert!((g - w).abs() < 0.02 * l, "{:?} vs {want:?}", &row[..3]);
        }
    }

    #[test]
    fn the_row_eotf_gives_the_scalar_eotfs_bits() {
        let info = VideoInfo::for_test(8, 2, "yuv420p10le");
        let yuv = Yuv::new(&info).unwrap();
        // Every code step of 12 bits and between them, the ends, out of range, NaN; every
        // length up to 17 (each tail the 8-wide vector path can leave), lengths about the
        // scalar fallback's runs of 64, and the whole.
        let mut values: Vec<f32> = (0..=8192).map(|k| k as f32 / 8192.0).collect();
        values.extend([
            -1.0,
            -0.0,
            1.0,
            1.5,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            1e-30,
        ]);
        for len in (0..=17).chain([63, 64, 65, 129, values.len()]) {
            let mut row = values[..len].to_vec();
            yuv.eotf_row(&mut row);
            for (got, &e) in row.iter().zip(&values[..len]) {
                let want = yuv.eotf(e);
                assert_eq!(got.to_bits(), want.to_bits(), "{e}: {got} vs {want}");
            }
        }
    }

    /// The 1920 × 1080 4:2:0 10-bit conversion, a frame of noise in limited range for it, and
    /// the same conversion as the decoder's wire (which runs it through `with_simd`).
    fn noise_fixture() -> (Yuv, Vec<u8>, super::super::Wire) {
        let info = VideoInfo::for_test(1920, 1080, "yuv420p10le");
        let yuv = Yuv::new(&info).unwrap();
        let mut state = 1u32;
        let raw = (0..yuv.frame_bytes() / 2)
            .flat_map(|_| {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (64 + (state >> 16) % 877).to_le_bytes()[..2].to_vec()
            })
            .collect();
        (yuv, raw, super::super::Wire::Yuv(Yuv::new(&info).unwrap()))
    }

    #[test]
    fn the_cosited_short_cut_follows_the_general_taps() {
        // Odd and even widths, the last column and the last pair included: the short cut's
        // mean of two chroma samples against the taps' interpolation at weight ½ (the same
        // value up to a rounding), on noise, where a wrong sample is far off.
        for w in [1, 2, 3, 4, 5, 8, 9, 33] {
            let info = VideoInfo::for_test(w, 3, "yuv420p10le");
            let short = Yuv::new(&info).unwrap();
            assert!(short.cosited_pairs);
            let mut general = short.clone();
            general.cosited_pairs = false;
            let mut state = w as u32;
            let raw: Vec<u8> = (0..short.frame_bytes() / 2)
                .flat_map(|_| {
                    state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    ((64 + (state >> 16) % 877) as u16).to_le_bytes()
                })
                .collect();
            let (mut a, mut b) = (vec![0f32; w * 3], vec![0f32; w * 3]);
            let (mut sa, mut sb) = (Vec::new(), Vec::new());
            for y in 0..3 {
                short.row(&raw, y, &mut a, &mut sa);
                general.row(&raw, y, &mut b, &mut sb);
                for (k, (p, q)) in a.iter().zip(&b).enumerate() {
                    assert!(
                        (p - q).abs() <= 1e-5 * q.abs().max(1e-3),
                        "width {w}, row {y}, value {k}: {p} vs {q}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_vector_build_gives_the_baseline_bits() {
        let (yuv, raw, wire) = noise_fixture();
        let (mut a, mut b) = (vec![0f32; 1920 * 3], vec![0f32; 1920 * 3]);
        let (mut sa, mut sb) = (Vec::new(), Vec::new());
        for y in [0, 1, 2, 539, 1078, 1079] {
            // Baseline build here; through `with_simd` (AVX2 where the CPU has it) there.
            yuv.row(&raw, y, &mut a, &mut sa);
            wire.row(&raw, y, &mut b, &mut sb);
            assert!(
                a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
                "row {y}"
            );
            assert!(a.iter().all(|v| v.is_finite()));
        }
    }

    /// Not a test: the conversion's time per pixel on a 1920 × 1080 frame of noise, in the
    /// baseline build and through `with_simd`, for the README (`cargo test --release -p
    /// hdrtm-pipeline yuv_row_speed -- --ignored --nocapture`).
    #[test]
    #[ignore]
    fn yuv_row_speed() {
        let (yuv, raw, wire) = noise_fixture();
        let mut row = vec![0f32; 1920 * 3];
        let mut scratch = Vec::new();
        let (mut base, mut simd) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..20 {
            let t = std::time::Instant::now();
            for y in 0..1080 {
                yuv.row(&raw, y, &mut row, &mut scratch);
            }
            base = base.min(t.elapsed().as_secs_f64());
            let t = std::time::Instant::now();
            for y in 0..1080 {
                wire.row(&raw, y, &mut row, &mut scratch);
            }
            simd = simd.min(t.elapsed().as_secs_f64());
        }
        for (name, best) in [("baseline", base), ("with_simd", simd)] {
            println!(
                "yuv row, {name}: {:.2} ms a frame, {:.2} ns a pixel",
                best * 1e3,
                best * 1e9 / (1920.0 * 1080.0)
            );
        }
    }
}
