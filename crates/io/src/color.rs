//! Colour math, once for every format: RGB↔XYZ from chromaticities (OpenEXR's
//! `RGBtoXYZ`, the same matrix as Radiance's `comprgb2xyzmat`), luminance weights
//! (`computeYw`), OpenEXR's luminance/chroma inverse (`ImfRgbaYca::YCAtoRGB`) and Bradford
//! chromatic adaptation between white points. Written by hand: a dozen lines of 3×3 algebra
//! each, where a colour-management library would bring ICC machinery the readers do not
//! need.

/// A 3×3 matrix, row-major: `out[i] = Σ m[i][j] · in[j]`.
pub type Mat3 = [[f64; 3]; 3];

/// CIE xy chromaticities of the red, green and blue primaries and the white point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primaries {
    /// Red `(x, y)`.
    pub red: [f64; 2],
    /// Green `(x, y)`.
    pub green: [f64; 2],
    /// Blue `(x, y)`.
    pub blue: [f64; 2],
    /// White `(x, y)`.
    pub white: [f64; 2],
}

/// ITU-R BT.709 / sRGB primaries with a D65 white, OpenEXR's default.
pub const REC709: Primaries = Primaries {
    red: [0.64, 0.33],
    green: [0.30, 0.60],
    blue: [0.15, 0.06],
    white: [0.3127, 0.3290],
};

impl Primaries {
    /// Whether every coordinate is within `1e-3` of Rec.709's.
    pub fn is_rec709(&self) -> bool {
        let close =
            |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3;
        close(self.red, REC709.red)
            && close(self.green, REC709.green)
            && close(self.blue, REC709.blue)
            && close(self.white, REC709.white)
    }
}

/// The matrix from linear RGB in `p` to CIE XYZ, scaled so that RGB white `(1, 1, 1)` has
/// luminance `Y = 1` (OpenEXR's `RGBtoXYZ(p, 1)`). `None` if the primaries are degenerate.
///
/// Columns are the primaries' `(x, y, 1 - x - y)` scaled by `S = P⁻¹ · W`, with
/// `W = (xw / yw, 1, (1 - xw - yw) / yw)`; this form allows `y = 0` primaries (XYZ files).
pub fn rgb_to_xyz(p: &Primaries) -> Option<Mat3> {
    let col = |c: [f64; 2]| [c[0], c[1], 1.0 - c[0] - c[1]];
    let (r, g, b) = (col(p.red), col(p.green), col(p.blue));
    let m: Mat3 = [[r[0], g[0], b[0]], [r[1], g[1], b[1]], [r[2], g[2], b[2]]];
    let [wx, wy] = p.white;
    if !(wy.is_finite() && wy.abs() > 1e-12) {
        return None;
    }
    let w = [wx / wy, 1.0, (1.0 - wx - wy) / wy];
    let s = mul_vec(&invert(&m)?, w);
    Some([
        [m[0][0] * s[0], m[0][1] * s[1], m[0][2] * s[2]],
        [m[1][0] * s[0], m[1][1] * s[1], m[1][2] * s[2]],
        [m[2][0] * s[0], m[2][1] * s[1], m[2][2] * s[2]],
    ])
}

/// How a white point other than D65 is brought onto Rec. 709's D65.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Adaptation {
    /// The Bradford transform (Lam 1985), as ICC profiles adapt: the file's white becomes
    /// D65's white.
    #[default]
    Bradford,
    /// CIECAM02's CAT02 (Moroney et al. 2002) von Kries transform.
    Cat02,
    /// None: through XYZ only, as OpenEXR's own `RGBtoXYZ`/`XYZtoRGB` pair does (the file's
    /// white keeps its tint on a D65 display).
    None,
}

impl Adaptation {
    /// The name of the method for notes and messages.
    pub fn name(self) -> &'static str {
        match self {
            Adaptation::Bradford => "Bradford",
            Adaptation::Cat02 => "CAT02",
            Adaptation::None => "no chromatic adaptation",
        }
    }
}

impl Primaries {
    /// Whether these are CIE XYZ's own axes (red (1, 0), green (0, 1), blue (0, 0)), as
    /// OpenEXR files holding XYZ declare: their white only normalises, it is no scene white.
    pub fn is_xyz(&self) -> bool {
        let close =
            |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3;
        close(self.red, [1.0, 0.0]) && close(self.green, [0.0, 1.0]) && close(self.blue, [0.0, 0.0])
    }
}

/// The matrix from linear RGB in `from` to linear Rec.709, through XYZ, with the white
/// moved from `from.white` to D65 by `adaptation` (`M709⁻¹ · A · Mfrom`). XYZ "primaries"
/// ([`Primaries::is_xyz`]) hold absolute colorimetry and are never adapted.
pub fn to_rec709(from: &Primaries, adaptation: Adaptation) -> Option<Mat3> {
    to_primaries(from, &REC709, adaptation)
}

/// ITU-R BT.2020 primaries, D65 white: the wide working space ([`WorkingSpace::Rec2020`]).
pub const REC2020: Primaries = Primaries {
    red: [0.708, 0.292],
    green: [0.170, 0.797],
    blue: [0.131, 0.046],
    white: [0.3127, 0.3290],
};

/// The linear RGB space the decoded rows are in, and the mapping works in.
///
/// Rec. 709 unless a reader was asked for a wide working space
/// ([`crate::OpenOptions::wide_working`]) and the file's primaries reach outside Rec. 709
/// ([`reaches_outside_rec709`]): then Rec. 2020, which holds Display P3, every real surface
/// colour and all but the extremes of ACEScg, so no colour the file holds is clipped before
/// it is mapped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WorkingSpace {
    /// Linear Rec. 709, D65 (every input without wide primaries).
    #[default]
    Rec709,
    /// Linear Rec. 2020, D65.
    Rec2020,
}

impl WorkingSpace {
    /// Its primaries and white.
    pub fn primaries(self) -> Primaries {
        match self {
            WorkingSpace::Rec709 => REC709,
            WorkingSpace::Rec2020 => REC2020,
        }
    }

    /// The name for notes and reports: `rec709`, `rec2020`.
    pub fn name(self) -> &'static str {
        match self {
            WorkingSpace::Rec709 => "rec709",
            WorkingSpace::Rec2020 => "rec2020",
        }
    }

    /// The matrix from this space's linear RGB to linear Rec. 709 (both D65).
    pub fn to_rec709(self) -> Mat3 {
        const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        match self {
            WorkingSpace::Rec709 => IDENTITY,
            other => {
                to_primaries(&other.primaries(), &REC709, Adaptation::None).unwrap_or(IDENTITY)
            }
        }
    }

    /// Converts pixels of `channels` samples (RGB first; alpha untouched) from this space's
    /// linear RGB to linear Rec. 709 in place, negative components kept (as a reader
    /// converting to Rec. 709 keeps them).
    pub fn convert_to_rec709(self, data: &mut [f32], channels: usize) {
        use rayon::prelude::*;
        if self == WorkingSpace::Rec709 {
            return;
        }
        let m = self.to_rec709().map(|r| r.map(|v| v as f32));
        data.par_chunks_mut(channels * 1024).for_each(|chunk| {
            for p in chunk.chunks_exact_mut(channels) {
                let c = [p[0], p[1], p[2]];
                for (d, r) in p.iter_mut().zip(&m) {
                    *d = r[0] * c[0] + r[1] * c[1] + r[2] * c[2];
                }
            }
        });
    }

    /// Luminance weights over this space for weights `w` given over Rec. 709: the same
    /// linear function of the colour (`w · M`, `M` this space to Rec. 709), so that every
    /// colour inside Rec. 709 has the luminance it has there.
    pub fn weights_from_rec709(self, w: [f64; 3]) -> [f64; 3] {
        let m = self.to_rec709();
        [0, 1, 2].map(|j| w[0] * m[0][j] + w[1] * m[1][j] + w[2] * m[2][j])
    }
}

/// Whether linear RGB in `from` (its white adapted to D65 by `adaptation`) holds colours
/// outside the Rec. 709 triangle: whether the matrix to Rec. 709 has a negative entry (a
/// matrix of non-negative entries maps every non-negative colour to a non-negative one).
/// XYZ always does.
pub fn reaches_outside_rec709(from: &Primaries, adaptation: Adaptation) -> bool {
    to_rec709(from, adaptation).is_some_and(|m| m.iter().flatten().any(|&v| v < -1e-6))
}

/// Brings a linear display colour into the unit cube of its space: a colour with a negative
/// component (outside the space's gamut) is first moved straight toward the grey of its own
/// luminance (`Y = w · c`), no further than needed, which keeps its luminance and its
/// dominant wavelength (the line to grey is a line to the white point in the chromaticity
/// diagram); then every component is clipped at 1, display white, as the Rec. 709 path clips
/// them. A colour with no negative component is only clipped, so a colour inside the output
/// space comes out exactly as if it had been mapped in that space. Zero or negative
/// luminance gives black.
///
/// This is how hdrtm brings the wide working space's colours into a narrower output space
/// (Rec. 2020 into Display P3 or sRGB). Chosen over clipping each channel by measurement
/// (the unit test `desaturating_toward_grey_beats_the_per_channel_clip` prints and checks
/// it): on the 5312 colours of a 21³ Rec. 2020 lattice that fall outside sRGB, the
/// per-channel clip moves CIELAB lightness by 2.4 on average (at most 11) and the hue angle
/// by 4.7° (at most 22.6°); this moves lightness by 1.16 (at most 10.9) and the hue by
/// 2.7° (at most 18.0°). Written by hand: a few lines, where colour-management libraries
/// map gamuts through perceptual rendering intents of ICC profiles, which an output of the
/// operator does not carry.
pub fn into_gamut(c: [f64; 3], w: [f64; 3]) -> [f64; 3] {
    const EPS: f64 = 1e-6;
    if c.iter().all(|&v| v >= -EPS) {
        return c.map(|v| v.clamp(0.0, 1.0));
    }
    let y = w[0] * c[0] + w[1] * c[1] + w[2] * c[2];
    if y.is_nan() || y <= 0.0 {
        return [0.0; 3];
    }
    let mut t: f64 = 1.0;
    for &v in &c {
        if v < 0.0 {
            t = t.min(y / (y - v));
        }
    }
    c.map(|v| (y + t * (v - y)).clamp(0.0, 1.0))
}

/// How a colour outside the output space is brought into it (`--gamut-mapping`), when the
/// wide working space's colours go to a narrower output space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GamutMapping {
    /// [`into_gamut`]: toward the grey of the same luminance, then the clip at white. Every
    /// colour inside the output space is kept exactly; the colours outside on one line to
    /// grey land on the same boundary colour.
    #[default]
    TowardGrey,
    /// [`GamutCompression`]: the distance from the achromatic axis compressed smoothly near
    /// the boundary, as the ACES Reference Gamut Compression does. Saturated gradients that
    /// leave the output space keep their steps; saturated colours inside it move a little.
    Compress,
    /// Each component clipped to [0, 1].
    Clip,
}

impl GamutMapping {
    /// Every mapping, in the order `--gamut-mapping` lists them.
    pub const ALL: [GamutMapping; 3] = [
        GamutMapping::TowardGrey,
        GamutMapping::Compress,
        GamutMapping::Clip,
    ];

    /// The command-line name: `toward-grey`, `compress`, `clip`.
    pub fn name(self) -> &'static str {
        match self {
            GamutMapping::TowardGrey => "toward-grey",
            GamutMapping::Compress => "compress",
            GamutMapping::Clip => "clip",
        }
    }

    /// The mapping named `name` (as [`GamutMapping::name`] gives it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }
}

/// The parametric compression of ACES 1.3's Reference Gamut Compression (the ACES Gamut
/// Mapping Virtual Working Group's `GamutCompress`, github.com/ampas/aces-vwg-gamut-mapping-2020):
/// for each component `c` of a colour
/// whose largest component is `a`, the distance `d = (a − c) / a` from the achromatic axis
/// (0 on it, 1 on the gamut boundary, above 1 outside) is kept below the threshold `t` and
/// compressed above it by `t + (d − t) / (1 + ((d − t)/s)^p)^(1/p)`, where `s` is chosen so
/// that the limit `l` maps to 1: the farthest colour lands on the boundary, and the curve
/// is smooth and strictly increasing, so distinct colours stay distinct. ACES's power
/// `p = 1.2` and a threshold `t = 0.8` (its three are 0.80–0.88); the limits are not ACES's
/// (set for camera gamuts into ACEScg) but computed for the two spaces at hand: per
/// component, the largest distance a colour of the working space's unit cube reaches in the
/// output space, so nothing of the source gamut is left outside. Written by hand: a formula
/// of a few lines, where the libraries that carry it (OpenColorIO) are C++ colour pipelines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GamutCompression {
    threshold: f64,
    power: f64,
    /// Per component: `s`, or `None` where nothing reaches outside.
    scale: [Option<f64>; 3],
    limit: [f64; 3],
}

impl GamutCompression {
    /// ACES's power.
    pub const POWER: f64 = 1.2;
    /// The threshold below which a distance is kept.
    pub const THRESHOLD: f64 = 0.8;

    /// The compression from the unit cube of a working space into an output space, `m` the
    /// matrix between their linear RGB.
    pub fn new(m: &Mat3) -> Self {
        const N: usize = 48;
        let mut limit = [0.0f64; 3];
        // The distances are largest on the cube's surface: every face on an N×N grid.
        for face in 0..6 {
            let (axis, value) = (face / 2, (face % 2) as f64);
            for i in 0..=N {
                for j in 0..=N {
                    let (u, v) = (i as f64 / N as f64, j as f64 / N as f64);
                    let mut c = [0.0; 3];
                    c[axis] = value;
                    c[(axis + 1) % 3] = u;
                    c[(axis + 2) % 3] = v;
                    let o = mul_vec(m, c);
                    let a = o[0].max(o[1]).max(o[2]);
                    if a > 1e-9 {
                        for k in 0..3 {
                            limit[k] = limit[k].max((a - o[k]) / a);
                        }
                    }
                }
            }
        }
        let t = Self::THRESHOLD;
        let p = Self::POWER;
        let scale = limit.map(|l| {
            (l > 1.0 + 1e-6).then(|| (l - t) / (((1.0 - t) / (l - t)).powf(-p) - 1.0).powf(1.0 / p))
        });
        GamutCompression {
            threshold: t,
            power: p,
            scale,
            limit,
        }
    }

    /// The per-component limits found (distances at or below 1: that component never falls
    /// outside).
    pub fn limits(&self) -> [f64; 3] {
        self.limit
    }

    /// One compressed distance.
    fn distance(&self, d: f64, s: f64) -> f64 {
        let t = self.threshold;
        if d <= t {
            return d;
        }
        let x = (d - t) / s;
        t + (d - t) / (1.0 + x.powf(self.power)).powf(1.0 / self.power)
    }

    /// Compresses one linear colour of the output space toward its achromatic axis, then
    /// clips at 0 (beyond the limits) and at display white.
    pub fn apply(&self, c: [f64; 3]) -> [f64; 3] {
        let a = c[0].max(c[1]).max(c[2]);
        if a.is_nan() || a <= 0.0 {
            return [0.0; 3];
        }
        let mut out = c;
        for k in 0..3 {
            if let Some(s) = self.scale[k] {
                let d = (a - c[k]) / a;
                if d > self.threshold {
                    out[k] = a - self.distance(d, s) * a;
                }
            }
        }
        out.map(|v| v.clamp(0.0, 1.0))
    }
}

/// A [`GamutMapping`] set up for one pair of spaces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GamutMapper {
    TowardGrey([f64; 3]),
    Compress(GamutCompression),
    Clip,
}

impl GamutMapper {
    /// `mapping` for colours converted by `m` from a working space to an output space whose
    /// luminance weights are `w`.
    pub fn new(mapping: GamutMapping, m: &Mat3, w: [f64; 3]) -> Self {
        match mapping {
            GamutMapping::TowardGrey => GamutMapper::TowardGrey(w),
            GamutMapping::Compress => GamutMapper::Compress(GamutCompression::new(m)),
            GamutMapping::Clip => GamutMapper::Clip,
        }
    }

    /// One colour of the output space (linear, possibly outside it) into its unit cube.
    pub fn apply(&self, c: [f64; 3]) -> [f64; 3] {
        match self {
            GamutMapper::TowardGrey(w) => into_gamut(c, *w),
            GamutMapper::Compress(g) => g.apply(c),
            GamutMapper::Clip => c.map(|v| if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) }),
        }
    }
}

/// The matrix from linear RGB in `from` to linear RGB in `to`, through XYZ, with `from`'s
/// white adapted to `to`'s by `adaptation`; XYZ "primaries" are never adapted.
pub fn to_primaries(from: &Primaries, to: &Primaries, adaptation: Adaptation) -> Option<Mat3> {
    let to_xyz = rgb_to_xyz(from)?;
    let from_xyz = invert(&rgb_to_xyz(to)?)?;
    let adaptation = if from.is_xyz() {
        Adaptation::None
    } else {
        adaptation
    };
    let adapt = match adaptation {
        Adaptation::None => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        Adaptation::Bradford => von_kries(&BRADFORD, from.white, to.white)?,
        Adaptation::Cat02 => von_kries(&CAT02, from.white, to.white)?,
    };
    let m = mul(&from_xyz, &mul(&adapt, &to_xyz));
    m.iter().flatten().all(|v| v.is_finite()).then_some(m)
}

/// OpenEXR's `computeYw`: the luminance weights of R, G and B in `p`, summing to 1
/// (Rec.709: 0.2126, 0.7152, 0.0722).
pub fn luminance_weights(p: &Primaries) -> Option<[f64; 3]> {
    let m = rgb_to_xyz(p)?;
    let sum = m[1][0] + m[1][1] + m[1][2];
    let yw = [m[1][0] / sum, m[1][1] / sum, m[1][2] / sum];
    (yw.iter().all(|v| v.is_finite()) && yw[1].abs() > 1e-12).then_some(yw)
}

/// Luminance/chroma `(Y, RY, BY)` to RGB, OpenEXR's `YCAtoRGB`: `r = (RY + 1) Y`,
/// `b = (BY + 1) Y`, `g = (Y − r Yw.x − b Yw.z) / Yw.y`; zero chroma gives grey `Y`.
#[inline]
pub fn yca_to_rgb(y: f32, ry: f32, by: f32, yw: [f32; 3]) -> [f32; 3] {
    if ry == 0.0 && by == 0.0 {
        return [y, y, y];
    }
    let r = (ry + 1.0) * y;
    let b = (by + 1.0) * y;
    let g = (y - r * yw[0] - b * yw[2]) / yw[1];
    [r, g, b]
}

/// The Bradford cone-response matrix (Lam 1985, as used by ICC v4 and Lindbloom).
const BRADFORD: Mat3 = [
    [0.8951, 0.2664, -0.1614],
    [-0.7502, 1.7135, 0.0367],
    [0.0389, -0.0685, 1.0296],
];

/// The CAT02 cone-response matrix (CIECAM02, CIE 159:2004).
const CAT02: Mat3 = [
    [0.7328, 0.4296, -0.1624],
    [-0.7036, 1.6975, 0.0061],
    [0.0030, 0.0136, 0.9834],
];

/// The XYZ → XYZ matrix that adapts colours seen under the white `from` (CIE xy) to the
/// white `to`, by the Bradford transform: `M⁻¹ · diag(ρ_to / ρ_from) · M`. `None` for a
/// degenerate white.
pub fn bradford(from: [f64; 2], to: [f64; 2]) -> Option<Mat3> {
    von_kries(&BRADFORD, from, to)
}

/// [`bradford`] with any cone-response matrix `cone`.
fn von_kries(cone: &Mat3, from: [f64; 2], to: [f64; 2]) -> Option<Mat3> {
    let xyz = |w: [f64; 2]| {
        (w[1].is_finite() && w[1].abs() > 1e-12)
            .then(|| [w[0] / w[1], 1.0, (1.0 - w[0] - w[1]) / w[1]])
    };
    let (src, dst) = (mul_vec(cone, xyz(from)?), mul_vec(cone, xyz(to)?));
    if src.iter().any(|v| v.abs() < 1e-12) {
        return None;
    }
    let scale = [0, 1, 2].map(|i| {
        let mut row = [0.0; 3];
        row[i] = dst[i] / src[i];
        row
    });
    Some(mul(&invert(cone)?, &mul(&scale, cone)))
}

/// `a · b`.
pub fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// `m · v`.
pub fn mul_vec(m: &Mat3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
}

/// The inverse of `m` by cofactors; `None` if (nearly) singular.
pub fn invert(m: &Mat3) -> Option<Mat3> {
    let c =
        |r0: usize, r1: usize, c0: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let cof = [
        [c(1, 2, 1, 2), -c(1, 2, 0, 2), c(1, 2, 0, 1)],
        [-c(0, 2, 1, 2), c(0, 2, 0, 2), -c(0, 2, 0, 1)],
        [c(0, 1, 1, 2), -c(0, 1, 0, 2), c(0, 1, 0, 1)],
    ];
    let det = m[0][0] * cof[0][0] + m[0][1] * cof[0][1] + m[0][2] * cof[0][2];
    if !(det.is_finite() && det.abs() > 1e-12) {
        return None;
    }
    // The inverse is the transposed cofactor matrix over the determinant.
    Some([0, 1, 2].map(|i| [0, 1, 2].map(|j| cof[j][i] / det)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bradford_d65_to_d50_matches_the_published_matrix() {
        // Lindbloom's Bradford D65 → D50 matrix, from the whites' XYZ (0.95047, 1, 1.08883)
        // and (0.96422, 1, 0.82521); xy from those.
        let xy = |x: f64, z: f64| [x / (x + 1.0 + z), 1.0 / (x + 1.0 + z)];
        let m = bradford(xy(0.95047, 1.08883), xy(0.96422, 0.82521)).unwrap();
        let want = [
            [1.0478112, 0.0228866, -0.0501270],
            [0.0295424, 0.9904844, -0.0170491],
            [-0.0092345, 0.0150436, 0.7521316],
        ];
        for (r, w) in m.iter().zip(&want) {
            for (a, b) in r.iter().zip(w) {
                assert!((a - b).abs() < 2e-6, "{m:?}");
            }
        }
        // The same white is the identity; a degenerate one is refused.
        let id = bradford(REC709.white, REC709.white).unwrap();
        for (i, r) in id.iter().enumerate() {
            for (j, v) in r.iter().enumerate() {
                assert!((v - f64::from(u8::from(i == j))).abs() < 1e-12);
            }
        }
        assert!(bradford([0.3, 0.0], REC709.white).is_none());
    }

    #[test]
    fn the_radiance_form_gives_the_same_matrix() {
        // Radiance's comprgb2xyzmat scales each primary by 1/y first: the same matrix.
        let p = Primaries {
            red: [0.640, 0.330],
            green: [0.290, 0.600],
            blue: [0.150, 0.060],
            white: [1.0 / 3.0, 1.0 / 3.0],
        };
        let m = rgb_to_xyz(&p).unwrap();
        // Equal-energy white: RGB (1, 1, 1) is XYZ (1, 1, 1).
        for row in m {
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{m:?}");
        }
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn rec709_luminance_weights_carry_over_to_the_rec2020_ones() {
        // w · M(2020 → 709) with Rec. 709's weights is BT.2020's (BT.2100 table 5).
        let w = WorkingSpace::Rec2020.weights_from_rec709([0.2126, 0.7152, 0.0722]);
        for (a, b) in w.iter().zip([0.2627, 0.6780, 0.0593]) {
            assert!(close(*a, b, 2e-4), "{w:?}");
        }
        // The paper's weights stay positive and sum to 1.
        let p = WorkingSpace::Rec2020.weights_from_rec709([0.252, 0.664, 0.084]);
        assert!(p.iter().all(|&v| v > 0.05), "{p:?}");
        assert!(close(p.iter().sum(), 1.0, 1e-9), "{p:?}");
        assert_eq!(
            WorkingSpace::Rec709.weights_from_rec709([0.252, 0.664, 0.084]),
            [0.252, 0.664, 0.084]
        );
    }

    #[test]
    fn which_primaries_reach_outside_rec709() {
        let p3 = Primaries {
            red: [0.680, 0.320],
            green: [0.265, 0.690],
            blue: [0.150, 0.060],
            white: REC709.white,
        };
        let xyz = Primaries {
            red: [1.0, 0.0],
            green: [0.0, 1.0],
            blue: [0.0, 0.0],
            white: [1.0 / 3.0, 1.0 / 3.0],
        };
        for (p, wide) in [(REC709, false), (p3, true), (REC2020, true), (xyz, true)] {
            assert_eq!(
                reaches_outside_rec709(&p, Adaptation::Bradford),
                wide,
                "{p:?}"
            );
        }
        // Narrower primaries than Rec. 709's (halfway to its white) stay inside.
        let mid = |a: [f64; 2]| {
            [
                (a[0] + REC709.white[0]) / 2.0,
                (a[1] + REC709.white[1]) / 2.0,
            ]
        };
        let narrow = Primaries {
            red: mid(REC709.red),
            green: mid(REC709.green),
            blue: mid(REC709.blue),
            white: REC709.white,
        };
        assert!(!reaches_outside_rec709(&narrow, Adaptation::None));
    }

    #[test]
    fn into_gamut_keeps_luminance_and_what_is_inside() {
        let w = [0.2126, 0.7152, 0.0722];
        let y = |c: [f64; 3]| w[0] * c[0] + w[1] * c[1] + w[2] * c[2];
        assert_eq!(into_gamut([0.2, 0.5, 0.9], w), [0.2, 0.5, 0.9]);
        assert_eq!(into_gamut([-0.5, -0.1, -0.2], w), [0.0; 3]);
        // Inside the gamut above white: clipped per channel, as the Rec. 709 path clips.
        assert_eq!(into_gamut([1.5, 1.2, 0.9], w), [1.0, 1.0, 0.9]);
        // A negative component: toward grey until it is 0, then the clip.
        let c = [0.9, 0.5, -0.1];
        let g = into_gamut(c, w);
        assert!(g[2].abs() < 1e-12 && close(y(g), y(c), 1e-12), "{g:?}");
        let m = WorkingSpace::Rec2020.to_rec709();
        let mut moved = 0;
        for r in 0..=10 {
            for g in 0..=10 {
                for b in 0..=10 {
                    let c = mul_vec(&m, [r, g, b].map(|v| f64::from(v) / 10.0));
                    let out = into_gamut(c, w);
                    assert!(out.iter().all(|v| (0.0..=1.0).contains(v)), "{c:?} {out:?}");
                    // Luminance is kept where nothing was clipped at white.
                    if out.iter().all(|&v| v < 1.0) && y(c) > 0.0 {
                        assert!(close(y(out), y(c), 1e-9), "{c:?} {out:?}");
                    }
                    moved += usize::from(out != c);
                }
            }
        }
        assert!(moved > 500, "{moved}");
    }

    /// CIELAB (D65 white) of linear Rec. 709 RGB.
    fn lab(c: [f64; 3]) -> [f64; 3] {
        let m = rgb_to_xyz(&REC709).unwrap();
        let xyz = mul_vec(&m, c);
        let wp = mul_vec(&m, [1.0; 3]);
        let f = |t: f64| {
            if t > (6.0f64 / 29.0).powi(3) {
                t.cbrt()
            } else {
                t / (3.0 * (6.0f64 / 29.0).powi(2)) + 4.0 / 29.0
            }
        };
        let [fx, fy, fz] = [0, 1, 2].map(|i| f(xyz[i] / wp[i]));
        [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
    }

    #[test]
    fn desaturating_toward_grey_beats_the_per_channel_clip() {
        // Every Rec. 2020 colour of a 21³ lattice (the mapping's outputs in the wide working
        // space) that falls outside sRGB: how far each method moves its CIELAB lightness and
        // hue angle (the chroma must shrink either way). The smooth compression is measured
        // beside them (its case is gradients, below).
        let w = [0.2126, 0.7152, 0.0722];
        let m = WorkingSpace::Rec2020.to_rec709();
        let compress = GamutMapper::new(GamutMapping::Compress, &m, w);
        let hue = |l: [f64; 3]| l[2].atan2(l[1]).to_degrees();
        let dh = |a: f64, b: f64| ((a - b + 540.0) % 360.0 - 180.0).abs();
        let (mut n, mut sum) = (0usize, [[0.0f64; 2]; 3]);
        let mut worst = [[0.0f64; 2]; 3];
        for r in 0..=20 {
            for g in 0..=20 {
                for b in 0..=20 {
                    let c = mul_vec(&m, [r, g, b].map(|v| f64::from(v) / 20.0));
                    if c.iter().all(|v| (0.0..=1.0).contains(v)) || lab(c)[0] < 5.0 {
                        continue;
                    }
                    let want = lab(c);
                    n += 1;
                    let clip = c.map(|v| v.clamp(0.0, 1.0));
                    for (k, got) in [into_gamut(c, w), clip, compress.apply(c)]
                        .into_iter()
                        .enumerate()
                    {
                        let got = lab(got);
                        let e = [(got[0] - want[0]).abs(), dh(hue(got), hue(want))];
                        for i in 0..2 {
                            sum[k][i] += e[i];
                            worst[k][i] = worst[k][i].max(e[i]);
                        }
                    }
                }
            }
        }
        let mean = sum.map(|s| s.map(|v| v / n as f64));
        for (k, name) in ["toward grey", "per-channel clip", "compress"]
            .iter()
            .enumerate()
        {
            eprintln!(
                "{n} colours outside sRGB, {name}: |dL*| mean {:.2} max {:.2}, |dh| mean {:.2} max {:.2} deg",
                mean[k][0], worst[k][0], mean[k][1], worst[k][1]
            );
        }
        assert!(n > 3000, "{n}");
        // Lightness: kept up to the clip at white (measured: 0.48 of the clip's mean).
        assert!(mean[0][0] < 0.6 * mean[1][0], "{mean:?}");
        // Hue: closer on average.
        assert!(mean[0][1] < mean[1][1], "{mean:?}");
    }

    /// The six ramps from grey to Rec. 2020's primaries and secondaries (`steps + 1` colours
    /// each, the largest component 0.9), in sRGB's linear RGB.
    fn saturation_ramps(steps: usize) -> Vec<Vec<[f64; 3]>> {
        let m = WorkingSpace::Rec2020.to_rec709();
        let hues = [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 1.0, 1.0],
            [1.0, 0.0, 1.0],
            [1.0, 1.0, 0.0],
        ];
        hues.iter()
            .map(|h| {
                (0..=steps)
                    .map(|i| {
                        let t = i as f64 / steps as f64;
                        let c = h.map(|v| 0.9 * ((1.0 - t) + t * v));
                        mul_vec(&m, c)
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn compression_keeps_the_steps_of_saturated_gradients() {
        // Along each ramp from grey to a Rec. 2020 primary or secondary, 8-bit sRGB: how
        // many of the steps that leave sRGB stay distinct colours. The clip and "toward grey"
        // pile them onto the boundary (what a saturated sunset or neon loses: its gradient
        // becomes a flat band); the compression keeps them apart, its curve strictly
        // increasing up to the limit.
        let w = [0.2126, 0.7152, 0.0722];
        let m = WorkingSpace::Rec2020.to_rec709();
        let methods = GamutMapping::ALL.map(|g| GamutMapper::new(g, &m, w));
        let encode = |c: [f64; 3]| {
            c.map(|v| {
                let e = if v <= 0.003_130_8 {
                    12.92 * v
                } else {
                    1.055 * v.powf(1.0 / 2.4) - 0.055
                };
                (e * 255.0).round() as u8
            })
        };
        let mut distinct = [0usize; 3];
        let mut outside = 0;
        for ramp in saturation_ramps(256) {
            let out: Vec<&[f64; 3]> = ramp.iter().filter(|c| c.iter().any(|&v| v < 0.0)).collect();
            outside += out.len();
            for (k, g) in methods.iter().enumerate() {
                let set: std::collections::HashSet<[u8; 3]> =
                    out.iter().map(|c| encode(g.apply(**c))).collect();
                distinct[k] += set.len();
            }
        }
        eprintln!(
            "{outside} ramp steps outside sRGB, distinct 8-bit colours: toward grey {}, compress {}, clip {}",
            distinct[0], distinct[1], distinct[2]
        );
        assert!(outside > 300, "{outside}");
        assert!(
            distinct[1] > 2 * distinct[0].max(distinct[2]),
            "{distinct:?}"
        );
    }

    #[test]
    fn compression_leaves_the_core_alone_and_fills_the_boundary() {
        let m = WorkingSpace::Rec2020.to_rec709();
        let g = GamutCompression::new(&m);
        // Rec. 2020 reaches below 0 in every sRGB component: all three limits above 1.
        let l = g.limits();
        assert!(l.iter().all(|&v| v > 1.0 && v < 2.0), "{l:?}");
        // A colour whose distances all stay below the threshold is kept exactly.
        for c in [
            [0.5f64, 0.45, 0.4],
            [0.9, 0.2, 0.3],
            [0.0; 3],
            [0.3, 0.3, 0.3],
        ] {
            let a = c[0].max(c[1]).max(c[2]);
            if c.iter()
                .all(|&v| a == 0.0 || (a - v) / a <= GamutCompression::THRESHOLD)
            {
                assert_eq!(g.apply(c), c.map(|v: f64| v.clamp(0.0, 1.0)), "{c:?}");
            }
        }
        // Every colour of the Rec. 2020 cube's surface (the grid the limits come from, and
        // the ramps) lands inside sRGB without the clip at 0 doing anything, and for each
        // component the farthest colour reaches the boundary (that component at 0).
        let n = 48;
        let mut surface = saturation_ramps(64).concat();
        for face in 0..6 {
            for i in 0..=n {
                for j in 0..=n {
                    let mut c = [0.0; 3];
                    c[face / 2] = (face % 2) as f64;
                    c[(face / 2 + 1) % 3] = f64::from(i) / f64::from(n);
                    c[(face / 2 + 2) % 3] = f64::from(j) / f64::from(n);
                    surface.push(mul_vec(&m, c));
                }
            }
        }
        let mut lowest = [f64::INFINITY; 3];
        for c in surface {
            let a = c[0].max(c[1]).max(c[2]);
            if a <= 0.0 {
                continue;
            }
            for k in 0..3 {
                let d = (a - c[k]) / a;
                let s = g.scale[k].unwrap();
                let out = if d > GamutCompression::THRESHOLD {
                    a - g.distance(d, s) * a
                } else {
                    c[k]
                };
                assert!(out >= -1e-9, "{c:?}: component {k} at {out}");
                lowest[k] = lowest[k].min(out);
            }
        }
        assert!(lowest.iter().all(|v| v.abs() < 1e-9), "{lowest:?}");
        // The curve is strictly increasing above the threshold and 1 at the limit.
        let s = g.scale[0].unwrap();
        let mut prev = 0.0;
        for i in 0..=1000 {
            let d = l[0] * f64::from(i) / 1000.0;
            let v = g.distance(d, s);
            assert!(v > prev || i == 0, "{d}: {v} after {prev}");
            prev = v;
        }
        assert!((g.distance(l[0], s) - 1.0).abs() < 1e-12);
        // ACES 1.3's cyan settings (limit 1.147, threshold 0.815, power 1.2): scale 0.327302,
        // d = 1 → 0.946643, d = 0.9 → 0.888104, the limit → 1 (worked separately in Python
        // from the VWG's DCTL formula).
        let aces = GamutCompression {
            threshold: 0.815,
            power: 1.2,
            scale: [None; 3],
            limit: [1.147; 3],
        };
        let sa = (1.147 - 0.815) / ((0.185f64 / 0.332).powf(-1.2) - 1.0).powf(1.0 / 1.2);
        assert!((sa - 0.327_301_877).abs() < 1e-8, "{sa}");
        for (d, want) in [(1.0, 0.946_643_344), (0.9, 0.888_104_121), (1.147, 1.0)] {
            assert!((aces.distance(d, sa) - want).abs() < 1e-8, "{d}");
        }
    }

    #[test]
    fn rec709_weights_are_the_bt709_luma_coefficients() {
        // BT.709 Y row: 0.2126, 0.7152, 0.0722 (to 4 decimals).
        let yw = luminance_weights(&REC709).unwrap();
        assert!(
            close(yw[0], 0.2126, 1e-4) && close(yw[1], 0.7152, 1e-4) && close(yw[2], 0.0722, 1e-4)
        );
    }

    #[test]
    fn rec709_to_xyz_matches_the_srgb_matrix() {
        // sRGB → XYZ (D65), IEC 61966-2-1 first row: 0.4124, 0.3576, 0.1805.
        let m = rgb_to_xyz(&REC709).unwrap();
        assert!(
            close(m[0][0], 0.4124, 1e-3)
                && close(m[0][1], 0.3576, 1e-3)
                && close(m[0][2], 0.1805, 1e-3)
        );
        // White (1, 1, 1) has Y = 1.
        assert!(close(m[1][0] + m[1][1] + m[1][2], 1.0, 1e-12));
    }

    #[test]
    fn xyz_primaries_give_the_identity_and_rec709_is_unchanged() {
        // XYZ "primaries" (1,0), (0,1), (0,0) with white E (1/3, 1/3): RGB is XYZ.
        let xyz = Primaries {
            red: [1.0, 0.0],
            green: [0.0, 1.0],
            blue: [0.0, 0.0],
            white: [1.0 / 3.0, 1.0 / 3.0],
        };
        let m = rgb_to_xyz(&xyz).unwrap();
        for (i, row) in m.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!(close(*v, if i == j { 1.0 } else { 0.0 }, 1e-12));
            }
        }
        let id = to_rec709(&REC709, Adaptation::Bradford).unwrap();
        for (i, row) in id.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!(close(*v, if i == j { 1.0 } else { 0.0 }, 1e-9));
            }
        }
        assert!(!xyz.is_rec709() && REC709.is_rec709());
    }

    #[test]
    fn yca_inverts_the_forward_transform() {
        // Forward (ImfRgbaYca::RGBtoYCA): Y = Yw·rgb, RY = (r − Y)/Y, BY = (b − Y)/Y.
        let yw = [0.2126f32, 0.7152, 0.0722];
        let (r, g, b) = (0.8f32, 0.3, 0.1);
        let y = yw[0] * r + yw[1] * g + yw[2] * b; // 0.3939
        let out = yca_to_rgb(y, (r - y) / y, (b - y) / y, yw);
        assert!(
            (out[0] - r).abs() < 1e-5 && (out[1] - g).abs() < 1e-5 && (out[2] - b).abs() < 1e-5
        );
        assert_eq!(yca_to_rgb(2.0, 0.0, 0.0, yw), [2.0, 2.0, 2.0]);
    }

    #[test]
    fn a_d50_white_becomes_d65_white_with_bradford_and_cat02() {
        // Rec. 709 primaries with a D50 white (0.3457, 0.3585): RGB (1, 1, 1) is D50.
        let d50 = Primaries {
            white: [0.3457, 0.3585],
            ..REC709
        };
        for a in [Adaptation::Bradford, Adaptation::Cat02] {
            let m = to_rec709(&d50, a).unwrap();
            let white = mul_vec(&m, [1.0, 1.0, 1.0]);
            for v in white {
                assert!((v - 1.0).abs() < 1e-3, "{a:?}: {white:?}");
            }
        }
        // Without adaptation D50 white is warm on a D65 display: more red than blue
        // (Rec. 709 of D50's XYZ (0.9642, 1, 0.8252) is about (1.12, 0.98, 0.74)).
        let m = to_rec709(&d50, Adaptation::None).unwrap();
        let w = mul_vec(&m, [1.0, 1.0, 1.0]);
        assert!(w[0] > 1.08 && w[2] < 0.78, "{w:?}");
        // XYZ files are never adapted.
        let xyz = Primaries {
            red: [1.0, 0.0],
            green: [0.0, 1.0],
            blue: [0.0, 0.0],
            white: [1.0 / 3.0, 1.0 / 3.0],
        };
        assert_eq!(
            to_rec709(&xyz, Adaptation::Bradford),
            to_rec709(&xyz, Adaptation::None)
        );
    }

    #[test]
    fn singular_matrices_are_refused() {
        assert!(invert(&[[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]).is_none());
        let flat = Primaries {
            red: [0.3, 0.3],
            green: [0.3, 0.3],
            blue: [0.3, 0.3],
            white: [0.3, 0.3],
        };
        assert!(rgb_to_xyz(&flat).is_none());
    }
}
