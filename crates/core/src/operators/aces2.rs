//! The ACES 2.0 Output Transform (Academy Color Encoding System, 2024), SDR 100 cd/m² with
//! Rec. 709 limiting and encoding primaries, D65 white: the view transform
//! `Output.Academy.Rec709-D65_100nit_in_Rec709-D65_sRGB-Piecewise`. Written here in `f64`
//! from the published algorithm: the Academy's CTL (`aces-core`,
//! `lib/Lib.Academy.OutputTransform.ctl` and `Lib.Academy.Tonescale.ctl`,
//! <https://github.com/ampas/aces-core>) and OpenColorIO's C++ (`ops/fixedfunction/ACES2`,
//! <https://github.com/AcademySoftwareFoundation/OpenColorIO>), the production
//! implementation, whose revision of the 2024 CTL this follows where the two differ: the
//! focus gain `(log10 g)² + 1` (the CTL's exponent is 1/0.55), the reach boundary on the
//! source's own compression line, and a cusp table through the corners of the limiting
//! cube and of the reach gamut. No Rust library implements it; the Python tests check this
//! module against OpenColorIO's built-in
//! `ACES-OUTPUT - ACES2065-1_to_CIE-XYZ-D65 - SDR-100nit-REC709_2.0` (PyPI `opencolorio`).
//!
//! The steps, for an ACES2065-1 (AP0) colour, in linear RGB where 1 is 100 cd/m²:
//!
//! 1. a clamp in AP1 to `[0, 8·r_hit]` (1024 for 100 cd/m²);
//! 2. the Hellwig–Fairchild 2022 appearance model's lightness `J`, colourfulness `M` and hue
//!    `h` (the "CAM16" primaries of the reference, full adaptation to the
//!    space's white, `L_A = 100`, `Y_b = 20`, a dim surround);
//! 3. the tone scale ([`Tonescale`], Daniele's Michaelis–Menten curve with flare) on the
//!    luminance the achromatic response stands for, and the in-gamut chroma compression of
//!    `M` (normalised by a Fourier series of the hue, expanded and compressed by the "toe"
//!    function, up to the AP1 reach boundary);
//! 4. the gamut compression: along a line towards a focus point on the neutral axis, onto a
//!    smooth model of the limiting gamut's boundary (the cusp, a lower hull gamma 1.14 and an
//!    upper hull gamma per hue), compressed from 75 % of the way to it so that the AP1 reach
//!    boundary lands on it;
//! 5. `J M h` → linear RGB in the limiting primaries (white adapted to D65), clamped to
//!    `[0, 1]`.
//!
//! The tables are built as OpenColorIO builds them: the AP1 reach `M` at the peak's `J` for
//! each degree of hue (bisection to 0.01); 360 hues spaced as evenly as they can be while
//! holding the hue of every corner of the limiting cube (at the peak) and of the reach
//! gamut (at the peak's `J`); the cusp at each (bisection along the cube's edge to 10⁻⁷);
//! the upper hull gamma at each (the smallest, to 10⁻⁵, for which the modelled boundary lies
//! outside the cube at five heights between the cusp and the peak). hdrtm's exposure puts
//! the paper's `Lwa` on 18 % grey, which the tone scale takes to 10.0 cd/m².

// `!(x > y)` is meant where it appears: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::sync::OnceLock;

/// A 3 × 3 matrix applied to a column vector.
type Mat3 = [[f64; 3]; 3];

/// Chromaticities of three primaries and a white, CIE 1931 `(x, y)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chromaticities {
    /// Red.
    pub red: [f64; 2],
    /// Green.
    pub green: [f64; 2],
    /// Blue.
    pub blue: [f64; 2],
    /// White.
    pub white: [f64; 2],
}

/// ACES primaries 0 (SMPTE ST 2065-1), the ACES white.
pub const AP0: Chromaticities = Chromaticities {
    red: [0.7347, 0.2653],
    green: [0.0, 1.0],
    blue: [0.0001, -0.077],
    white: [0.32168, 0.33767],
};

/// ACES primaries 1 (ACEScg), the ACES white: the "reach" gamut.
pub const AP1: Chromaticities = Chromaticities {
    red: [0.713, 0.293],
    green: [0.165, 0.83],
    blue: [0.128, 0.044],
    white: [0.32168, 0.33767],
};

/// Rec. 709 primaries, D65 white.
pub const REC709: Chromaticities = Chromaticities {
    red: [0.64, 0.33],
    green: [0.3, 0.6],
    blue: [0.15, 0.06],
    white: [0.3127, 0.329],
};

/// The appearance model's sharpened cone primaries (the reference's `CAM16_PRI`).
const CAM16: Chromaticities = Chromaticities {
    red: [0.8336, 0.1735],
    green: [2.3854, -1.4659],
    blue: [0.087, -0.125],
    white: [0.333, 0.333],
};

// The reference's constants (Lib.Academy.OutputTransform.ctl).
const REFERENCE_LUMINANCE: f64 = 100.0;
const L_A: f64 = 100.0;
const Y_B: f64 = 20.0;
const RA: f64 = 2.0;
const BA: f64 = 0.05;
/// The dim surround: `F`, `c`, `N_c`.
const SURROUND: [f64; 3] = [0.9, 0.59, 0.9];
const SMOOTH_CUSPS: f64 = 0.12;
const SMOOTH_M: f64 = 0.27;
const CUSP_MID_BLEND: f64 = 1.3;
const FOCUS_GAIN_BLEND: f64 = 0.3;
const FOCUS_DISTANCE: f64 = 1.35;
const FOCUS_DISTANCE_SCALING: f64 = 1.75;
const COMPRESSION_THRESHOLD: f64 = 0.75;
const TABLE_SIZE: usize = 360;

fn mul(m: &Mat3, v: [f64; 3]) -> [f64; 3] {
    m.map(|r| r[0] * v[0] + r[1] * v[1] + r[2] * v[2])
}

fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

fn invert(m: &Mat3) -> Mat3 {
    let c = |r: usize, s: usize| {
        let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
        let (s1, s2) = ((s + 1) % 3, (s + 2) % 3);
        m[r1][s1] * m[r2][s2] - m[r1][s2] * m[r2][s1]
    };
    let det = m[0][0] * c(0, 0) + m[0][1] * c(0, 1) + m[0][2] * c(0, 2);
    // The inverse is the transposed cofactor matrix over the determinant.
    let mut inv = [[0.0; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = c(j, i) / det;
        }
    }
    inv
}

/// `(x, y)` → `(X, Y, Z)` with `Y = 1`.
fn xyz_of(c: [f64; 2]) -> [f64; 3] {
    [c[0] / c[1], 1.0, (1.0 - c[0] - c[1]) / c[1]]
}

/// The matrix from linear RGB in `c` to XYZ, white `(1, 1, 1)` ↦ the white with `Y = 1`.
pub fn rgb_to_xyz(c: &Chromaticities) -> Mat3 {
    let [r, g, b] = [c.red, c.green, c.blue].map(xyz_of);
    let p = [[r[0], g[0], b[0]], [r[1], g[1], b[1]], [r[2], g[2], b[2]]];
    let s = mul(&invert(&p), xyz_of(c.white));
    p.map(|row| [row[0] * s[0], row[1] * s[1], row[2] * s[2]])
}

/// The Bradford adaptation matrix from white `from` to white `to` (XYZ to XYZ).
pub fn bradford(from: [f64; 2], to: [f64; 2]) -> Mat3 {
    const B: Mat3 = [
        [0.8951, 0.2664, -0.1614],
        [-0.7502, 1.7135, 0.0367],
        [0.0389, -0.0685, 1.0296],
    ];
    let (s, d) = (mul(&B, xyz_of(from)), mul(&B, xyz_of(to)));
    let scale = [
        [d[0] / s[0], 0.0, 0.0],
        [0.0, d[1] / s[1], 0.0],
        [0.0, 0.0, d[2] / s[2]],
    ];
    mat_mul(&invert(&B), &mat_mul(&scale, &B))
}

/// Linear Rec. 709 (D65) to ACES2065-1 (AP0, ACES white), through XYZ with a Bradford
/// adaptation of the white, as OpenColorIO's ACES configurations convert.
pub fn rec709_to_ap0() -> Mat3 {
    mat_mul(
        &invert(&rgb_to_xyz(&AP0)),
        &mat_mul(&bradford(REC709.white, AP0.white), &rgb_to_xyz(&REC709)),
    )
}

fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + t * (b - a)
}

fn wrap_360(h: f64) -> f64 {
    let y = h % 360.0;
    if y < 0.0 {
        y + 360.0
    } else {
        y
    }
}

/// The appearance model (Hellwig–Fairchild 2022 as ACES 2.0 configures it) in one RGB
/// space: linear RGB (1 = 100 cd/m²) ↔ `[J, M, h]`, fully adapted to the space's white.
#[derive(Debug, Clone)]
struct JmhSpace {
    /// RGB → the adapted cone signals, scaled by `F_L / 100`.
    to_cone: Mat3,
    from_cone: Mat3,
    /// Compressed cone responses → `[A / A_w, a, b]`, `a` and `b` scaled to `M`'s units.
    to_aab: Mat3,
    from_aab: Mat3,
}

/// The viewing conditions' constants: `F_L` (the luminance-level adaptation factor for
/// `L_A`), the lightness exponent `c·z` and its inverse, and the white's compressed response.
#[derive(Debug, Clone, Copy)]
struct Viewing {
    f_l: f64,
    cz: f64,
    inv_cz: f64,
    white: f64,
}

fn viewing() -> &'static Viewing {
    static V: OnceLock<Viewing> = OnceLock::new();
    V.get_or_init(|| {
        let k = 1.0 / (5.0 * L_A + 1.0);
        let k4 = k.powi(4);
        let f_l = 0.2 * k4 * (5.0 * L_A) + 0.1 * (1.0 - k4).powi(2) * (5.0 * L_A).cbrt();
        let cz = SURROUND[1] * (1.48 + (Y_B / REFERENCE_LUMINANCE).sqrt());
        Viewing {
            f_l,
            cz,
            inv_cz: 1.0 / cz,
            white: compress(f_l),
        }
    })
}

fn cz() -> f64 {
    viewing().cz
}

/// The post-adaptation response compression, normalised to `(−1, 1)`: `v^0.42 / (27.13 +
/// v^0.42)` with `v`'s sign.
fn compress(v: f64) -> f64 {
    let f = v.abs().powf(0.42);
    (f / (27.13 + f)).copysign(v)
}

/// Its inverse, the response held below 0.99 (the asymptote is 1).
fn uncompress(v: f64) -> f64 {
    let r = v.abs().min(0.99);
    (27.13 * r / (1.0 - r)).powf(1.0 / 0.42).copysign(v)
}

impl JmhSpace {
    fn new(c: &Chromaticities) -> JmhSpace {
        let m16 = invert(&rgb_to_xyz(&CAM16));
        let rgb_to_cam16 =
            mat_mul(&m16, &rgb_to_xyz(c)).map(|r| r.map(|v| v * REFERENCE_LUMINANCE));
        // D = 1: each cone scaled so that the white's is F_L (its Y_w = 100 times F_L / 100).
        let white = mul(&rgb_to_cam16, [1.0; 3]);
        let f_l = viewing().f_l;
        let to_cone: Mat3 = [0, 1, 2].map(|i| rgb_to_cam16[i].map(|v| v * f_l / white[i]));
        let base: Mat3 = [
            [RA, 1.0, BA],
            [1.0, -12.0 / 11.0, 1.0 / 11.0],
            [1.0 / 9.0, 1.0 / 9.0, -2.0 / 9.0],
        ];
        // The responses' scale of 400, the white's achromatic response A_w for the first
        // row, 43·N_c for the opponent rows.
        let a_w = 400.0 * (RA + 1.0 + BA) * viewing().white;
        let to_aab = [
            base[0].map(|v| 400.0 * v / a_w),
            base[1].map(|v| 400.0 * v * 43.0 * SURROUND[2]),
            base[2].map(|v| 400.0 * v * 43.0 * SURROUND[2]),
        ];
        JmhSpace {
            from_cone: invert(&to_cone),
            to_cone,
            from_aab: invert(&to_aab),
            to_aab,
        }
    }

    /// RGB → `[A, a, b]`, `A` relative to the white's.
    fn aab(&self, rgb: [f64; 3]) -> [f64; 3] {
        mul(&self.to_aab, mul(&self.to_cone, rgb).map(compress))
    }

    fn jmh(&self, rgb: [f64; 3]) -> [f64; 3] {
        jmh_of_aab(self.aab(rgb))
    }

    fn rgb(&self, jmh: [f64; 3]) -> [f64; 3] {
        let (sin, cos) = jmh[2].to_radians().sin_cos();
        self.rgb_of(jmh, cos, sin)
    }

    fn rgb_of(&self, jmh: [f64; 3], cos: f64, sin: f64) -> [f64; 3] {
        let a = (jmh[0] / 100.0).powf(viewing().inv_cz);
        let aab = [a, jmh[1] * cos, jmh[1] * sin];
        mul(&self.from_cone, mul(&self.from_aab, aab).map(uncompress))
    }
}

fn jmh_of_aab(aab: [f64; 3]) -> [f64; 3] {
    if !(aab[0] > 0.0) {
        return [0.0; 3];
    }
    [
        100.0 * aab[0].powf(cz()),
        aab[1].hypot(aab[2]),
        wrap_360(aab[2].atan2(aab[1]).to_degrees()),
    ]
}

/// The lightness `J` of an achromatic luminance `y` (cd/m²), and back.
fn y_to_j(y: f64) -> f64 {
    let v = viewing();
    let r = compress(y.abs() * v.f_l / REFERENCE_LUMINANCE);
    (100.0 * (r / v.white).powf(v.cz)).copysign(y)
}

/// The luminance of an achromatic response `a` (relative to the white's), cd/m².
fn a_to_y(a: f64) -> f64 {
    let v = viewing();
    uncompress(v.white * a) / (v.f_l / REFERENCE_LUMINANCE)
}

/// The ACES 2.0 tone scale for a display peak `n` cd/m² (`Lib.Academy.Tonescale.ctl`).
#[derive(Debug, Clone, Copy)]
pub struct Tonescale {
    /// The peak, cd/m².
    pub n: f64,
    n_r: f64,
    g: f64,
    t_1: f64,
    /// The display value of 18 % grey over `n_r`.
    c_t: f64,
    s_2: f64,
    m_2: f64,
    /// Scene values above this are clamped in AP1 before the transform: `8·r_hit`.
    forward_limit: f64,
}

impl Tonescale {
    /// The constants for a peak of `n` cd/m².
    pub fn new(n: f64) -> Tonescale {
        let n_r = 100.0;
        let g = 1.15;
        let c = 0.18;
        let c_d = 10.013;
        let w_g = 0.14;
        let t_1 = 0.04;
        let (r_hit_min, r_hit_max) = (128.0, 896.0);
        let r_hit =
            r_hit_min + (r_hit_max - r_hit_min) * ((n / n_r).ln() / (10000.0f64 / 100.0).ln());
        let m_0 = n / n_r;
        let m_1 = 0.5 * (m_0 + (m_0 * (m_0 + 4.0 * t_1)).sqrt());
        let u = ((r_hit / m_1) / ((r_hit / m_1) + 1.0)).powf(g);
        let m = m_1 / u;
        let w_i = (n / 100.0).log2();
        let c_t = c_d / n_r * (1.0 + w_i * w_g);
        let g_ip = 0.5 * (c_t + (c_t * (c_t + 4.0 * t_1)).sqrt());
        let g_ipp2 = -(m_1 * (g_ip / m).powf(1.0 / g)) / ((g_ip / m).powf(1.0 / g) - 1.0);
        let w_2 = c / g_ipp2;
        let s_2 = w_2 * m_1;
        let u_2 = ((r_hit / m_1) / ((r_hit / m_1) + w_2)).powf(g);
        let m_2 = m_1 / u_2;
        Tonescale {
            n,
            n_r,
            g,
            t_1,
            c_t,
            s_2,
            m_2,
            forward_limit: 8.0 * r_hit,
        }
    }

    /// Scene-referred `x` (1 = the reference white) → display luminance in cd/m².
    pub fn apply(&self, x: f64) -> f64 {
        let f = self.m_2 * (x.max(0.0) / (x + self.s_2)).powf(self.g);
        (f * f / (f + self.t_1)).max(0.0) * self.n_r
    }
}

/// The "toe" that remaps `x` in `[0, limit]`, its size and shape set by `k1`, `k2`.
fn toe(x: f64, limit: f64, k1: f64, k2: f64) -> f64 {
    if x > limit {
        return x;
    }
    let k2 = k2.max(0.001);
    let k1 = (k1 * k1 + k2 * k2).sqrt();
    let k3 = (limit + k1) / (limit + k2);
    let minus_b = k3 * x - k1;
    let minus_c = k2 * k3 * x;
    0.5 * (minus_b + (minus_b * minus_b + 4.0 * minus_c).sqrt())
}

/// Where the compression line through `(J, M)` meets the neutral axis: its `J`.
fn solve_j_intersect(j: f64, m: f64, focus_j: f64, max_j: f64, slope_gain: f64) -> f64 {
    let m = m / slope_gain;
    let a = m / focus_j;
    if j < focus_j {
        let b = 1.0 - m;
        let c = -j;
        -2.0 * c / (b + (b * b - 4.0 * a * c).sqrt())
    } else {
        let b = -(1.0 + m + max_j * a);
        let c = max_j * m + j;
        -2.0 * c / (b - (b * b - 4.0 * a * c).sqrt())
    }
}

/// The line's slope `dJ/dM` from its axis intersection.
fn line_slope(intersect_j: f64, focus_j: f64, max_j: f64, slope_gain: f64) -> f64 {
    let d = if intersect_j < focus_j {
        intersect_j
    } else {
        max_j - intersect_j
    };
    d * (intersect_j - focus_j) / (focus_j * slope_gain)
}

/// The `M` where the line `J = slope·M + j_axis` meets the boundary `J = j_max·(M /
/// m_max)^γ`, approximated by shifting the axis intersection through the power about
/// `j_ref` and meeting the straight line to `(m_max, j_max)` instead.
fn line_boundary_m(
    j_axis: f64,
    slope: f64,
    inv_gamma: f64,
    j_max: f64,
    m_max: f64,
    j_ref: f64,
) -> f64 {
    let shifted = j_ref * (j_axis / j_ref).powf(inv_gamma);
    shifted * m_max / (j_max - slope * m_max)
}

/// The cusp and the hue's gamut constants.
#[derive(Debug, Clone, Copy)]
struct HueParams {
    cusp_j: f64,
    cusp_m: f64,
    gamma_top_inv: f64,
    focus_j: f64,
    /// Above this `J` the focus gain grows (lerp from the cusp to the peak's `J`, 0.3).
    threshold: f64,
}

/// The output transform for one display: its constants and tables.
#[derive(Debug, Clone)]
pub struct Aces2 {
    input: JmhSpace,
    limit: JmhSpace,
    tonescale: Tonescale,
    ap0_to_ap1: Mat3,
    ap1_to_ap0: Mat3,
    limit_j_max: f64,
    mid_j: f64,
    model_gamma_inv: f64,
    sat: f64,
    sat_thr: f64,
    compr: f64,
    chroma_compress_scale: f64,
    focus_dist: f64,
    lower_hull_gamma_inv: f64,
    /// The AP1 reach boundary's `M` at `J = limit_j_max`, per degree of hue, the first
    /// entry repeated at 360°.
    reach_m: Vec<f64>,
    /// The hues the cusp table samples (near-uniform, through every corner of the
    /// limiting cube and of the reach gamut at the peak), with the last and the first
    /// wrapped at either end.
    hues: Vec<f64>,
    /// `[J, M·(1 + 0.27·0.12), 1/γ_top]` of the limiting gamut's cusp at each hue.
    cusps: Vec<[f64; 3]>,
}

static SDR_REC709: OnceLock<Aces2> = OnceLock::new();

impl Aces2 {
    /// The SDR transform: a 100 cd/m² peak, Rec. 709 limiting primaries and D65 white.
    pub fn sdr_rec709() -> &'static Aces2 {
        SDR_REC709.get_or_init(|| Aces2::new(100.0, &REC709))
    }

    /// The transform for a display of `peak` cd/m² limited to `limiting` (its white also
    /// the encoding white).
    pub fn new(peak: f64, limiting: &Chromaticities) -> Aces2 {
        let tonescale = Tonescale::new(peak);
        let log_peak = (tonescale.n / tonescale.n_r).log10();
        let ap0_to_ap1 = mat_mul(&invert(&rgb_to_xyz(&AP1)), &rgb_to_xyz(&AP0));
        let mut t = Aces2 {
            input: JmhSpace::new(&AP0),
            limit: JmhSpace::new(limiting),
            ap1_to_ap0: invert(&ap0_to_ap1),
            ap0_to_ap1,
            limit_j_max: y_to_j(peak),
            mid_j: y_to_j(tonescale.c_t * 100.0),
            model_gamma_inv: 1.0 / cz(),
            sat: (1.3 - 1.3 * 0.69 * log_peak).max(0.2),
            sat_thr: 0.5 / tonescale.n,
            compr: 2.4 + 2.4 * 3.3 * log_peak,
            chroma_compress_scale: (0.03379 * tonescale.n).powf(0.30596) - 0.45135,
            focus_dist: FOCUS_DISTANCE + FOCUS_DISTANCE * FOCUS_DISTANCE_SCALING * log_peak,
            lower_hull_gamma_inv: 1.0 / (1.14 + 0.07 * log_peak),
            tonescale,
            reach_m: Vec::new(),
            hues: Vec::new(),
            cusps: Vec::new(),
        };
        let reach = JmhSpace::new(&AP1);
        t.reach_m = t.make_reach_table(&reach);
        t.make_cusp_table(&reach);
        t.make_upper_gamma();
        t
    }

    /// ACES2065-1 → linear display RGB in the limiting primaries, in `[0, peak / 100]`.
    pub fn apply(&self, aces: [f64; 3]) -> [f64; 3] {
        let lim = self.tonescale.forward_limit;
        let ap1 =
            mul(&self.ap0_to_ap1, aces).map(|v| if v.is_nan() { 0.0 } else { v.clamp(0.0, lim) });
        let aab = self.input.aab(mul(&self.ap1_to_ap0, ap1));
        let jmh = jmh_of_aab(aab);
        let (sin, cos) = jmh[2].to_radians().sin_cos();
        let reach_m = self.reach_m_at(jmh[2]);
        // The tone scale on the luminance that A stands for, then M's chroma compression.
        let j_ts = y_to_j(
            self.tonescale
                .apply(a_to_y(aab[0].max(0.0)) / REFERENCE_LUMINANCE),
        );
        let m = self.chroma_compression(jmh, j_ts, cos, sin, reach_m);
        let jmh = self.compress_gamut([j_ts, m, jmh[2]], reach_m);
        let peak = self.tonescale.n / REFERENCE_LUMINANCE;
        self.limit
            .rgb_of(jmh, cos, sin)
            .map(|v| if v.is_nan() { 0.0 } else { v.clamp(0.0, peak) })
    }

    /// The hue-dependent normalisation of `M` (a Fourier series of the hue).
    fn chroma_compression_norm(&self, cos: f64, sin: f64) -> f64 {
        let cos2 = 2.0 * cos * cos - 1.0;
        let sin2 = 2.0 * cos * sin;
        let cos3 = 4.0 * cos * cos * cos - 3.0 * cos;
        let sin3 = 3.0 * sin - 4.0 * sin * sin * sin;
        let m = 11.34072 * cos + 16.46899 * cos2 + 7.8838 * cos3 + 14.66441 * sin - 6.37224 * sin2
            + 9.19364 * sin3
            + 77.12896;
        m * self.chroma_compress_scale
    }

    /// In-gamut chroma compression of the scene's `[J, M, h]` at the tone-mapped `j_ts`.
    fn chroma_compression(
        &self,
        jmh: [f64; 3],
        j_ts: f64,
        cos: f64,
        sin: f64,
        reach_m: f64,
    ) -> f64 {
        let [j, m, _] = jmh;
        if m == 0.0 {
            return m;
        }
        let nj = j_ts / self.limit_j_max;
        let snj = (1.0 - nj).max(0.0);
        let m_norm = self.chroma_compression_norm(cos, sin);
        let limit = nj.powf(self.model_gamma_inv) * reach_m / m_norm;
        // M follows J's change through the model's gamma (chromaticity kept), normalised;
        // expanded (the toe run backwards), then compressed.
        let m = m * (j_ts / j).powf(self.model_gamma_inv) / m_norm;
        let m = limit
            - toe(
                limit - m,
                limit - 0.001,
                snj * self.sat,
                (nj * nj + self.sat_thr).sqrt(),
            );
        toe(m, limit, nj * self.compr, snj) * m_norm
    }

    fn reach_m_at(&self, h: f64) -> f64 {
        let lo = (h as usize).min(TABLE_SIZE - 1);
        lerp(self.reach_m[lo], self.reach_m[lo + 1], h - lo as f64)
    }

    /// The hue's cusp and constants (linear between the table's neighbours).
    fn hue_params(&self, h: f64) -> HueParams {
        // The first table hue above h (the wrapped ends bound the search).
        let hi = self
            .hues
            .partition_point(|&x| x < h)
            .clamp(1, self.hues.len() - 1);
        let (h0, h1) = (self.hues[hi - 1], self.hues[hi]);
        let t = (h - h0) / (h1 - h0);
        let (a, b) = (self.cusps[hi - 1], self.cusps[hi]);
        let c = [0, 1, 2].map(|i| lerp(a[i], b[i], t));
        HueParams {
            cusp_j: c[0],
            cusp_m: c[1],
            gamma_top_inv: c[2],
            focus_j: lerp(
                c[0],
                self.mid_j,
                (CUSP_MID_BLEND - c[0] / self.limit_j_max).min(1.0),
            ),
            threshold: lerp(c[0], self.limit_j_max, FOCUS_GAIN_BLEND),
        }
    }

    /// The slope gain of the compression line at `J`: the focus distance, steeper above
    /// the threshold as `J` nears the peak's.
    fn focus_gain(&self, j: f64, threshold: f64) -> f64 {
        let gain = self.limit_j_max * self.focus_dist;
        if j > threshold {
            let adjust =
                ((self.limit_j_max - threshold) / (self.limit_j_max - j).max(0.0001)).log10();
            gain * (adjust * adjust + 1.0)
        } else {
            gain
        }
    }

    /// The approximate gamut boundary's `M` on the line through `J_intersect` with `slope`:
    /// the smooth minimum of the lower hull (a power through the cusp) and the upper hull.
    fn boundary_m(
        &self,
        p: &HueParams,
        gamma_top_inv: f64,
        j_source: f64,
        slope: f64,
        j_cusp: f64,
    ) -> f64 {
        let max_j = self.limit_j_max;
        let lower = line_boundary_m(
            j_source,
            slope,
            self.lower_hull_gamma_inv,
            p.cusp_j,
            p.cusp_m,
            j_cusp,
        );
        // The upper hull is the same shape flipped about the peak's J.
        let upper = line_boundary_m(
            max_j - j_source,
            -slope,
            gamma_top_inv,
            max_j - p.cusp_j,
            p.cusp_m,
            max_j - j_cusp,
        );
        let s = SMOOTH_CUSPS * p.cusp_m;
        let h = (s - (lower - upper).abs()).max(0.0) / s;
        lower.min(upper) - h * h * h * s / 6.0
    }

    fn compress_gamut(&self, jmh: [f64; 3], reach_m: f64) -> [f64; 3] {
        let [j, m, h] = jmh;
        if !(j > 0.0) {
            return [0.0, 0.0, h];
        }
        if !(m > 0.0) || j > self.limit_j_max {
            return [j, 0.0, h];
        }
        let p = self.hue_params(h);
        let max_j = self.limit_j_max;
        let slope_gain = self.focus_gain(j, p.threshold);
        let j_source = solve_j_intersect(j, m, p.focus_j, max_j, slope_gain);
        let slope = line_slope(j_source, p.focus_j, max_j, slope_gain);
        let j_cusp = solve_j_intersect(p.cusp_j, p.cusp_m, p.focus_j, max_j, slope_gain);
        let boundary = self.boundary_m(&p, p.gamma_top_inv, j_source, slope, j_cusp);
        if !(boundary > 0.0) {
            return [j, 0.0, h];
        }
        let reach = line_boundary_m(j_source, slope, self.model_gamma_inv, max_j, reach_m, max_j);
        let m = remap_m(m, boundary, reach);
        [j_source + m * slope, m, h]
    }

    fn make_reach_table(&self, reach: &JmhSpace) -> Vec<f64> {
        let mut t: Vec<f64> = (0..TABLE_SIZE)
            .map(|i| {
                let hue = i as f64;
                let outside = |m: f64| {
                    reach
                        .rgb([self.limit_j_max, m, hue])
                        .iter()
                        .any(|&v| v < 0.0)
                };
                search(50.0, 1300.0, 1e-2, outside)
            })
            .collect();
        t.push(t[0]);
        t
    }

    /// The hue table and the cusps at its hues.
    fn make_cusp_table(&mut self, reach: &JmhSpace) {
        let peak = self.tonescale.n / REFERENCE_LUMINANCE;
        // The limiting cube's corners at the peak, and the reach gamut's corners at the
        // peak's J (found by bisection on the achromatic response).
        let limit_rgb = cycle(CORNERS.map(|c| c.map(|v| v * peak)), |c| {
            self.limit.jmh(*c)[2]
        });
        let limit_jmh: Vec<[f64; 3]> = limit_rgb.iter().map(|c| self.limit.jmh(*c)).collect();
        let limit_a = (self.limit_j_max / 100.0).powf(1.0 / cz());
        let reach_corners = CORNERS.map(|c| {
            let (mut lo, mut hi) = (0.0, self.tonescale.forward_limit);
            while hi - lo > 1e-3 {
                let mid = (lo + hi) / 2.0;
                let a = reach.aab(c.map(|v| v * mid))[0];
                if a < limit_a {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            c.map(|v| v * hi)
        });
        let reach_hues: Vec<f64> = cycle(reach_corners, |c| reach.jmh(*c)[2])
            .iter()
            .map(|c| reach.jmh(*c)[2])
            .collect();
        let mut corner_hues: Vec<f64> = limit_jmh.iter().map(|c| c[2]).chain(reach_hues).collect();
        corner_hues.sort_by(f64::total_cmp);
        corner_hues.dedup();
        self.hues = hue_table(&corner_hues);
        // The cusp at each hue: on the cube's edge between the corners around it, found
        // by bisection along the edge.
        let mut cusps = Vec::with_capacity(self.hues.len());
        let n = limit_rgb.len();
        let mut previous = (usize::MAX, 0.0);
        for &hue in &self.hues[1..=TABLE_SIZE] {
            // Corner k's hue, wrapped below the first and above the last.
            let corner_hue = |k: usize| match k {
                0 => limit_jmh[n - 1][2] - 360.0,
                k if k > n => limit_jmh[0][2] + 360.0,
                k => limit_jmh[k - 1][2],
            };
            let corner_rgb = |k: usize| limit_rgb[(k + n - 1) % n];
            let upper = (1..=n + 1).find(|&k| corner_hue(k) > hue).unwrap_or(n + 1);
            let lower = upper - 1;
            let jm = if corner_hue(lower) == hue {
                let c = self.limit.jmh(corner_rgb(lower));
                [c[0], c[1]]
            } else {
                let (a, b) = (corner_rgb(lower), corner_rgb(upper));
                let (mut lo, mut hi) = (if previous.0 == upper { previous.1 } else { 0.0 }, 1.0);
                let at = |t: f64| self.limit.jmh([0, 1, 2].map(|i| lerp(a[i], b[i], t)));
                while hi - lo > 1e-7 {
                    let mid = (lo + hi) / 2.0;
                    let h = at(mid)[2];
                    if h < corner_hue(lower) {
                        hi = mid;
                    } else if h >= corner_hue(upper) || h <= hue {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let mid = (lo + hi) / 2.0;
                previous = (upper, mid);
                let c = at(mid);
                [c[0], c[1]]
            };
            cusps.push([jm[0], jm[1] * (1.0 + SMOOTH_M * SMOOTH_CUSPS), 0.0]);
        }
        let (first, second, last) = (cusps[0], cusps[1], cusps[TABLE_SIZE - 1]);
        cusps.insert(0, last);
        cusps.push(first);
        cusps.push(second);
        self.cusps = cusps;
    }

    /// The upper hull gamma at each hue of the cusp table: the smallest (to 10⁻⁵) for which
    /// the approximate boundary lies outside the limiting cube at five heights between
    /// the cusp and the peak.
    fn make_upper_gamma(&mut self) {
        let peak = self.tonescale.n / REFERENCE_LUMINANCE;
        let max_j = self.limit_j_max;
        for i in 1..=TABLE_SIZE {
            let hue = self.hues[i];
            let [cusp_j, cusp_m, _] = self.cusps[i];
            let p = HueParams {
                cusp_j,
                cusp_m,
                gamma_top_inv: 0.0,
                focus_j: lerp(
                    cusp_j,
                    self.mid_j,
                    (CUSP_MID_BLEND - cusp_j / max_j).min(1.0),
                ),
                threshold: lerp(cusp_j, max_j, FOCUS_GAIN_BLEND),
            };
            let tests = [0.01, 0.1, 0.5, 0.8, 0.99].map(|t| {
                let j = lerp(cusp_j, max_j, t);
                let gain = self.focus_gain(j, p.threshold);
                let j_source = solve_j_intersect(j, cusp_m, p.focus_j, max_j, gain);
                let slope = line_slope(j_source, p.focus_j, max_j, gain);
                (
                    j_source,
                    slope,
                    solve_j_intersect(cusp_j, cusp_m, p.focus_j, max_j, gain),
                )
            });
            let fits = |gamma: f64| {
                tests.iter().all(|&(j_source, slope, j_cusp)| {
                    let m = self.boundary_m(&p, 1.0 / gamma, j_source, slope, j_cusp);
                    let rgb = self.limit.rgb([j_source + slope * m, m, hue]);
                    rgb.iter().any(|&v| v > peak)
                })
            };
            self.cusps[i][2] = 1.0 / search(0.4, 5.0, 1e-5, fits);
        }
        let n = TABLE_SIZE;
        self.cusps[0][2] = self.cusps[n][2];
        self.cusps[n + 1][2] = self.cusps[1][2];
        self.cusps[n + 2][2] = self.cusps[2][2];
    }
}

/// The smallest `x > 0` for which `above(x)` holds, as the reference finds it: up from 0 in
/// steps of `step` (stopping at `max`), then by bisection to `tolerance`; the upper end.
fn search(step: f64, max: f64, tolerance: f64, above: impl Fn(f64) -> bool) -> f64 {
    let (mut low, mut high) = (0.0, step);
    while !above(high) && high < max {
        low = high;
        high += step;
    }
    while high - low > tolerance {
        let mid = (high + low) / 2.0;
        if above(mid) {
            high = mid;
        } else {
            low = mid;
        }
    }
    high
}

/// The unit cube's corners around the hue circle: red, yellow, green, cyan, blue, magenta.
const CORNERS: [[f64; 3]; 6] = [
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 1.0, 1.0],
    [0.0, 0.0, 1.0],
    [1.0, 0.0, 1.0],
];

/// `corners` rotated so that the one of the smallest `hue` comes first.
fn cycle(corners: [[f64; 3]; 6], hue: impl Fn(&[f64; 3]) -> f64) -> Vec<[f64; 3]> {
    let first = (0..6)
        .min_by(|&a, &b| hue(&corners[a]).total_cmp(&hue(&corners[b])))
        .unwrap_or(0);
    (0..6).map(|i| corners[(first + i) % 6]).collect()
}

/// A table of `TABLE_SIZE` hues from 0 to 360, uniform between the sorted `corners`, each
/// of which it holds exactly, with one entry wrapped below and two above.
fn hue_table(corners: &[f64]) -> Vec<f64> {
    // The index each corner hue lands on: its nearest degree, kept increasing (a clash
    // moves the previous one down where there is room, else this one up).
    let mut index = vec![0usize; corners.len()];
    let mut last = usize::MAX;
    let mut min = if corners[0] == 0.0 { 0 } else { 1 };
    for (i, &h) in corners.iter().enumerate() {
        let mut nominal = (h.round() as usize).max(min).min(TABLE_SIZE - 1);
        if nominal == last {
            if i > 1 && index[i - 2] != index[i - 1] - 1 {
                index[i - 1] -= 1;
            } else {
                nominal += 1;
            }
        }
        index[i] = nominal.min(TABLE_SIZE - 1);
        last = nominal;
        min = nominal;
    }
    let mut t = vec![0.0; TABLE_SIZE + 3];
    let mut fill = |at: usize, count: usize, lo: f64, hi: f64| {
        let d = (hi - lo) / count as f64;
        for k in 0..count {
            t[at + k] = lo + k as f64 * d;
        }
    };
    let mut total = index[0];
    fill(1, index[0], 0.0, corners[0]);
    for i in 1..corners.len() {
        let count = index[i] - index[i - 1];
        fill(total + 1, count, corners[i - 1], corners[i]);
        total += count;
    }
    fill(
        total + 1,
        TABLE_SIZE - total,
        corners[corners.len() - 1],
        360.0,
    );
    t[0] = t[TABLE_SIZE] - 360.0;
    t[TABLE_SIZE + 1] = t[1] + 360.0;
    t[TABLE_SIZE + 2] = t[2] + 360.0;
    t
}

/// `M` compressed from `max(0.75, boundary / reach)` of the way to the gamut boundary so
/// that the reach boundary lands on it (a Reinhard curve past the threshold).
fn remap_m(m: f64, boundary: f64, reach: f64) -> f64 {
    let proportion = (boundary / reach).max(COMPRESSION_THRESHOLD);
    let threshold = proportion * boundary;
    if m <= threshold || proportion >= 1.0 {
        return m;
    }
    let (m_off, gamut_off, reach_off) = (m - threshold, boundary - threshold, reach - threshold);
    let scale = reach_off / (reach_off / gamut_off - 1.0);
    let nd = m_off / scale;
    threshold + scale * nd / (1.0 + nd)
}

/// ACES 2.0 (SDR, Rec. 709) of exposed linear Rec. 709 scene RGB: linear Rec. 709 display
/// RGB in `[0, 1]`. Components that are not finite count as 0.
pub fn aces2(rgb: [f64; 3]) -> [f64; 3] {
    static M: OnceLock<Mat3> = OnceLock::new();
    let m = M.get_or_init(rec709_to_ap0);
    let rgb = rgb.map(|v| if v.is_finite() { v } else { 0.0 });
    Aces2::sdr_rec709().apply(mul(m, rgb))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tonescale_puts_grey_on_ten_nits_and_white_on_the_peak() {
        let t = Tonescale::new(100.0);
        // c_d = 10.013 cd/m² is 18 % grey before the rescaling `w_2` that keeps r_hit on
        // the roof: after it 18 % grey is 9.99993 cd/m² (worked in Python from the same
        // constants), 10 cd/m² to 1e-5.
        assert!(
            (t.apply(0.18) - 9.999_932_5).abs() < 1e-6,
            "{}",
            t.apply(0.18)
        );
        // r_hit = 128 lands on the 100 cd/m² peak: m_1 solves m_1² / (m_1 + t_1) = 1.
        assert!((t.apply(128.0) - 100.0).abs() < 1e-9, "{}", t.apply(128.0));
        assert_eq!(t.apply(0.0), 0.0);
        assert_eq!(t.apply(-1.0), 0.0);
        assert_eq!(t.forward_limit, 1024.0);
    }

    #[test]
    fn lightness_round_trips_and_the_white_is_100() {
        assert!((y_to_j(100.0) - 100.0).abs() < 1e-9);
        for y in [0.01, 1.0, 18.0, 100.0, 1000.0] {
            let a = (y_to_j(y) / 100.0).powf(1.0 / cz());
            assert!((a_to_y(a) - y).abs() < 1e-9 * y.max(1.0), "{y}");
        }
    }

    #[test]
    fn the_appearance_model_round_trips_and_greys_have_no_colourfulness() {
        let s = JmhSpace::new(&AP0);
        let grey = s.jmh([0.18; 3]);
        assert!(grey[1] < 1e-9, "{grey:?}");
        // The white is J = 100.
        assert!((s.jmh([1.0; 3])[0] - 100.0).abs() < 1e-9);
        for rgb in [[0.3, 0.05, 0.01], [0.005, 0.6, 0.02], [0.01, 0.02, 0.8]] {
            let back = s.rgb(s.jmh(rgb));
            for c in 0..3 {
                assert!((back[c] - rgb[c]).abs() < 1e-9, "{rgb:?}: {back:?}");
            }
        }
    }

    #[test]
    fn the_hue_table_holds_every_corner_and_rises() {
        let t = Aces2::sdr_rec709();
        assert_eq!(t.hues.len(), TABLE_SIZE + 3);
        assert_eq!(t.cusps.len(), TABLE_SIZE + 3);
        assert!(t.hues.windows(2).all(|w| w[0] < w[1]), "{:?}", t.hues);
        // Spacing stays near a degree.
        assert!(t
            .hues
            .windows(2)
            .all(|w| w[1] - w[0] < 2.0 && w[1] - w[0] > 0.3));
        // Each limiting corner's hue is in the table and its cusp is the corner's J, M.
        for c in CORNERS {
            let jmh = t.limit.jmh(c);
            let i = t
                .hues
                .iter()
                .position(|&h| h == jmh[2])
                .expect("corner hue");
            assert!((t.cusps[i][0] - jmh[0]).abs() < 1e-9);
            assert!((t.cusps[i][1] - jmh[1] * (1.0 + SMOOTH_M * SMOOTH_CUSPS)).abs() < 1e-9);
        }
        assert!(t.cusps.iter().all(|c| c[2] > 0.2 && c[2] < 10.0), "gamma");
        assert!(t.reach_m.iter().all(|&m| m > 0.0 && m < 1300.0));
    }

    #[test]
    fn greys_stay_grey() {
        // The Rec. 709 white adapts to the ACES white in the input matrix: a grey of any
        // level stays neutral, and 0.18 comes out at the tone scale's 10 cd/m² (0.1
        // display-linear; a grey's J passes through the model and back unchanged).
        for v in [0.001, 0.01, 0.18, 1.0, 10.0] {
            let o = aces2([v; 3]);
            assert!(
                (o[0] - o[1]).abs() < 1e-9 && (o[1] - o[2]).abs() < 1e-9,
                "{v}: {o:?}"
            );
        }
        let g = aces2([0.18; 3])[1];
        assert!((g - 0.099_999_3).abs() < 1e-6, "{g}");
    }

    #[test]
    fn rec709_to_ap0_keeps_the_white() {
        let m = rec709_to_ap0();
        // White (1, 1, 1) in Rec. 709 is the ACES white (1, 1, 1) after Bradford.
        let w = mul(&m, [1.0; 3]);
        assert!(w.iter().all(|v| (v - 1.0).abs() < 1e-9), "{w:?}");
        // The matrix of OpenColorIO's ACES configurations (Linear Rec.709 (sRGB) to
        // ACES2065-1, Bradford), first row.
        let r = m[0];
        assert!((r[0] - 0.439_632_98).abs() < 1e-6, "{r:?}");
        assert!((r[1] - 0.382_988_7).abs() < 1e-6, "{r:?}");
        assert!((r[2] - 0.177_378_32).abs() < 1e-6, "{r:?}");
    }

    #[test]
    fn output_is_bounded_and_monotone_on_grey() {
        let mut last = -1.0;
        for i in 0..=400 {
            let x = 10f64.powf(-5.0 + i as f64 * 0.025);
            let y = aces2([x; 3])[1];
            assert!((0.0..=1.0).contains(&y));
            assert!(y >= last - 1e-12, "{x}: {y} < {last}");
            last = y;
        }
        for rgb in [
            [1e6, 0.0, 0.0],
            [0.0, 1e6, 0.0],
            [0.0, 0.0, 1e6],
            [f64::NAN, 1.0, -5.0],
        ] {
            let o = aces2(rgb);
            assert!(o.iter().all(|v| (0.0..=1.0).contains(v)), "{rgb:?}: {o:?}");
        }
    }
}
