//! The view transforms renderers ship, after an automatic exposure: `agx`,
//! `khronos-pbr-neutral` and `aces2` (the ACES 2.0 Output Transform, [`super::aces2`]). All
//! three map linear Rec. 709 scene RGB per channel (not by luminance
//! ratio) to linear display RGB, which the caller encodes as sRGB.
//!
//! **Exposure** (this crate's choice; neither transform has one): the scene is scaled so
//! that the paper's adaptation luminance `Lwa` (section 3, eq. 2 with the dark exclusion,
//! as estimated by [`crate::Sampler`] on its sparse grid) lands on 18 % grey, the middle
//! grey both transforms are designed around: `C' = C · 0.18 · k / Lwa`, `k` the luminance
//! scale in cd/m² per unit. One gathering pass (the sampled rows), then row by row.
//!
//! **AgX** (Troy Sobotka, <https://github.com/sobotka/AgX>; Blender's default view since
//! 4.0) as three.js ships it (`AgXToneMapping`, r161 and later, `tonemapping_pars_fragment`),
//! which is Benjamin Wrensch's minimal AgX (iolite-engine.com, "Minimal AgX
//! implementation", 2023: the sixth-order polynomial fit of the default contrast sigmoid,
//! mean squared error 3.67e-6) with Filament's Rec. 2020 inset and outset matrices:
//!
//! 1. Rec. 709 → Rec. 2020 (BT.2407): [`SRGB_TO_REC2020`];
//! 2. the inset matrix [`AGX_INSET`];
//! 3. `log2(max(x, 1e-10))` normalised over `[−12.47393, 4.026069]` EV (`log2(0.18) − 10`
//!    to `log2(0.18) + 6.5`), clamped to [0, 1];
//! 4. the sigmoid `15.5x⁶ − 40.14x⁵ + 31.96x⁴ − 6.868x³ + 0.4298x² + 0.1191x − 0.00232`;
//! 5. the outset matrix [`AGX_OUTSET`], then `max(0, x)^2.2` (back to linear);
//! 6. Rec. 2020 → Rec. 709 [`REC2020_TO_SRGB`], clamped to [0, 1].
//!
//! **Khronos PBR Neutral** (Khronos 3D Formats Working Group, "Khronos PBR Neutral Tone
//! Mapper", 2024, the specification's reference GLSL `PBRNeutralToneMapping`): with
//! `x = min(r, g, b)` subtract `x − 6.25x²` (`x < 0.08`) or 0.04; if the peak `p = max(r,
//! g, b)` is at least `Ks = 0.76`, scale to `p_n = 1 − (1 − Ks)² / (p + 1 − 2Ks)` and mix
//! towards white `(p_n, p_n, p_n)` by `g = 1 − 1 / (0.15·(p − p_n) + 1)`.
// `!(x > y)` is meant where it appears: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::common::clean;
use super::stream::{par_pixels, Emit, Gather, Pass, PendingRow, SampledGather};
use crate::{CoreError, Params, Sampler};

/// Middle grey: the exposure maps `Lwa` to it.
pub const MIDDLE_GREY: f64 = 0.18;

/// A 3 × 3 matrix, rows applied to a column vector.
type Mat3 = [[f64; 3]; 3];

/// Linear Rec. 709 to linear Rec. 2020 (three.js `LINEAR_SRGB_TO_LINEAR_REC2020`, its
/// column-major GLSL transposed).
pub const SRGB_TO_REC2020: Mat3 = [
    [0.6274, 0.3293, 0.0433],
    [0.0691, 0.9195, 0.0113],
    [0.0164, 0.0880, 0.8956],
];

/// Linear Rec. 2020 to linear Rec. 709 (three.js `LINEAR_REC2020_TO_LINEAR_SRGB`).
pub const REC2020_TO_SRGB: Mat3 = [
    [1.6605, -0.5876, -0.0728],
    [-0.1246, 1.1329, -0.0083],
    [-0.0182, -0.1006, 1.1187],
];

/// AgX's inset matrix in Rec. 2020 (three.js `AgXInsetMatrix`, from Filament).
pub const AGX_INSET: Mat3 = [
    [0.856627153315983, 0.0951212405381588, 0.0482516061458583],
    [0.137318972929847, 0.761241990602591, 0.101439036467562],
    [0.11189821299995, 0.0767994186031903, 0.811302368396859],
];

/// AgX's outset matrix (three.js `AgXOutsetMatrix`, the inverse of Filament's
/// `AgXOutsetMatrixInv`).
pub const AGX_OUTSET: Mat3 = [
    [
        1.1271005818144368,
        -0.11060664309660323,
        -0.016493938717834573,
    ],
    [
        -0.1413297634984383,
        1.157823702216272,
        -0.016493938717834257,
    ],
    [
        -0.14132976349843826,
        -0.11060664309660294,
        1.2519364065950405,
    ],
];

/// The lower end of AgX's log encoding, EV: `log2(2⁻¹⁰ · 0.18)`.
pub const AGX_MIN_EV: f64 = -12.47393;
/// The upper end, EV: `log2(2^6.5 · 0.18)`.
pub const AGX_MAX_EV: f64 = 4.026069;

fn mul(m: &Mat3, v: [f64; 3]) -> [f64; 3] {
    m.map(|r| r[0] * v[0] + r[1] * v[1] + r[2] * v[2])
}

/// Wrensch's polynomial fit of AgX's default contrast sigmoid, on `x` in [0, 1].
pub fn agx_contrast(x: f64) -> f64 {
    let x2 = x * x;
    let x4 = x2 * x2;
    15.5 * x4 * x2 - 40.14 * x4 * x + 31.96 * x4 - 6.868 * x2 * x + 0.4298 * x2 + 0.1191 * x
        - 0.00232
}

/// AgX of exposed linear Rec. 709 `rgb` (steps 1–6 of the module's description): linear
/// Rec. 709 display RGB in [0, 1]. Components that are not finite and positive count as 0.
pub fn agx(rgb: [f64; 3]) -> [f64; 3] {
    let c = mul(&AGX_INSET, mul(&SRGB_TO_REC2020, rgb.map(finite_positive)));
    let c = c.map(|v| {
        let e = (v.max(1e-10).log2() - AGX_MIN_EV) / (AGX_MAX_EV - AGX_MIN_EV);
        agx_contrast(e.clamp(0.0, 1.0))
    });
    let c = mul(&AGX_OUTSET, c).map(|v| v.max(0.0).powf(2.2));
    mul(&REC2020_TO_SRGB, c).map(|v| v.clamp(0.0, 1.0))
}

/// Khronos PBR Neutral of exposed linear Rec. 709 `rgb`: linear display RGB in [0, 1].
/// Components that are not finite and positive count as 0.
pub fn pbr_neutral(rgb: [f64; 3]) -> [f64; 3] {
    const START: f64 = 0.8 - 0.04;
    const DESATURATION: f64 = 0.15;
    let c = rgb.map(finite_positive);
    let x = c[0].min(c[1]).min(c[2]);
    let offset = if x < 0.08 { x - 6.25 * x * x } else { 0.04 };
    let c = c.map(|v| v - offset);
    let peak = c[0].max(c[1]).max(c[2]);
    if peak < START {
        return c.map(|v| v.clamp(0.0, 1.0));
    }
    let d = 1.0 - START;
    let new_peak = 1.0 - d * d / (peak + d - START);
    let g = 1.0 - 1.0 / (DESATURATION * (peak - new_peak) + 1.0);
    c.map(|v| {
        let v = v * (new_peak / peak);
        (v * (1.0 - g) + new_peak * g).clamp(0.0, 1.0)
    })
}

fn finite_positive(v: f64) -> f64 {
    if v.is_finite() && v > 0.0 {
        v
    } else {
        0.0
    }
}

/// Which view transform.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewTransform {
    /// [`agx`].
    Agx,
    /// [`pbr_neutral`].
    KhronosPbrNeutral,
    /// [`super::aces2::aces2`].
    Aces2,
}

impl ViewTransform {
    /// The transform of exposed linear RGB.
    pub fn apply(self, rgb: [f64; 3]) -> [f64; 3] {
        match self {
            ViewTransform::Agx => agx(rgb),
            ViewTransform::KhronosPbrNeutral => pbr_neutral(rgb),
            ViewTransform::Aces2 => super::aces2::aces2(rgb),
        }
    }
}

/// The exposure `0.18 · k / Lwa` that maps the paper's `Lwa` (cd/m²) to 18 % grey.
pub fn exposure(adaptation: f64, luminance_scale: f64) -> f64 {
    let e = MIDDLE_GREY * luminance_scale / adaptation;
    if e.is_finite() && e > 0.0 {
        e
    } else {
        1.0
    }
}

/// The passes of `transform` over a `width × height` image of `channels`-valued pixels:
/// the paper's estimation on its sampled rows, then row by row. `params` supplies the
/// estimation's settings and `luminance_scale` is `k`.
pub(crate) fn gather(
    transform: ViewTransform,
    width: usize,
    height: usize,
    channels: usize,
    luminance_scale: f64,
    params: &Params,
) -> Result<Box<dyn Gather>, CoreError> {
    let p = Params {
        luminance_scale: Some(luminance_scale),
        ..params.clone()
    };
    let sampler = Sampler::new(width, height, &p, None)?;
    // Pass 1: the sampler sees the rows it wants.
    Ok(Box::new(SampledGather::new(sampler, channels, move |e| {
        let exposure = exposure(e.adaptation, e.luminance_scale);
        Pass::Emit(Box::new(ViewEmit {
            transform,
            exposure,
            channels,
            params: vec![
                ("adaptation", e.adaptation),
                ("exposure", exposure),
                ("luminance_scale", e.luminance_scale),
            ],
            row: PendingRow::default(),
        }))
    })))
}

/// Pass 2: each row on its own.
struct ViewEmit {
    transform: ViewTransform,
    exposure: f64,
    channels: usize,
    params: Vec<(&'static str, f64)>,
    row: PendingRow,
}

impl Emit for ViewEmit {
    fn params(&self) -> Vec<(&'static str, f64)> {
        self.params.clone()
    }

    fn push_row(&mut self, row: &[f32]) {
        self.row.push(row);
    }

    fn pop_row(&mut self, out: &mut [f32]) -> bool {
        let Some(row) = self.row.take() else {
            return false;
        };
        let (t, e) = (self.transform, self.exposure);
        par_pixels(row, self.channels, out, |_, px, o| {
            let rgb = [0, 1, 2].map(|c| f64::from(clean(px[c])) * e);
            for (o, v) in o.iter_mut().zip(t.apply(rgb)) {
                *o = v as f32;
            }
        });
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pbr_neutral_hand_values() {
        // Grey 0.18: x = 0.18 >= 0.08, offset 0.04 → 0.14 < 0.76: 0.14.
        assert!((pbr_neutral([0.18; 3])[0] - 0.14).abs() < 1e-12);
        // 0.05: offset 0.05 − 6.25·0.0025 = 0.034375 → 0.015625.
        assert!((pbr_neutral([0.05; 3])[0] - 0.015625).abs() < 1e-12);
        // Grey 2: 1.96 after the offset; d = 0.24, p_n = 1 − 0.0576/(1.96 + 0.24 − 0.76)
        // = 1 − 0.04 = 0.96; grey stays grey at 0.96.
        let g = pbr_neutral([2.0; 3]);
        assert!(g.iter().all(|v| (v - 0.96).abs() < 1e-12), "{g:?}");
        // Black is black, white clips to below 1 (never above).
        assert_eq!(pbr_neutral([0.0; 3]), [0.0; 3]);
        assert!(pbr_neutral([1e9; 3])[0] <= 1.0);
    }

    #[test]
    fn agx_contrast_ends_and_grey() {
        // The fit at 0: −0.00232; at 1: 15.5 − 40.14 + 31.96 − 6.868 + 0.4298 + 0.1191
        // − 0.00232 = 0.99858.
        assert!((agx_contrast(0.0) + 0.00232).abs() < 1e-12);
        assert!((agx_contrast(1.0) - 0.99858).abs() < 1e-9);
        // Black in, black out (the negative sigmoid end is clipped by max(0, x)).
        assert_eq!(agx([0.0; 3]), [0.0; 3]);
        let w = agx([1e6; 3]);
        assert!(w.iter().all(|&v| v > 0.95 && v <= 1.0), "{w:?}");
    }

    #[test]
    fn both_monotone_on_grey() {
        for t in [
            ViewTransform::Agx,
            ViewTransform::KhronosPbrNeutral,
            ViewTransform::Aces2,
        ] {
            let mut last = -1.0;
            for i in 0..=400 {
                let x = 10f64.powf(-5.0 + i as f64 * 0.025);
                let y = t.apply([x; 3])[1];
                assert!(y >= last - 1e-12, "{t:?} at {x}: {y} < {last}");
                last = y;
            }
        }
    }
}
