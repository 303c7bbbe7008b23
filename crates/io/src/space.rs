//! The colour space of an 8- or 16-bit output (`--output-space`): its primaries, transfer
//! function, ICC profile (from `moxcms`, a colour-management library, rather than profiles
//! made by hand) and cICP code points (ITU-T H.273), and [`SpaceWriter`], which converts
//! linear Rec. 709 display values to that space before a PNG or JPEG writer encodes them.

use crate::color::{self, Primaries};
use crate::{Error, Result, Row, RowWriter, SampleKind};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The colour space an LDR output is encoded in and tagged with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OutputSpace {
    /// sRGB (IEC 61966-2-1): Rec. 709 primaries, D65, the sRGB transfer function. PNG gets
    /// the sRGB chunk (with gAMA and cHRM), JPEG an sRGB ICC profile.
    #[default]
    Srgb,
    /// Display P3: DCI-P3 primaries, D65 white, the sRGB transfer function.
    DisplayP3,
    /// ITU-R BT.2020 primaries, D65, the BT.709/BT.2020 transfer function (SDR).
    Rec2020,
    /// ITU-R BT.2100 PQ (SMPTE ST 2084): BT.2020 primaries, absolute luminance up to
    /// 10 000 cd/m². 16-bit PNG only; the rows are linear luminance over 10 000 cd/m².
    Rec2100Pq,
    /// ITU-R BT.2100 HLG: BT.2020 primaries, the hybrid log-gamma OETF after the inverse of
    /// the OOTF of a 1000 cd/m² display (γ = 1.2). 16-bit PNG only; the rows are
    /// display-linear luminance over 1000 cd/m².
    Rec2100Hlg,
}

/// DCI-P3 primaries with a D65 white (SMPTE EG 432-1, Display P3).
pub const DISPLAY_P3: Primaries = Primaries {
    red: [0.680, 0.320],
    green: [0.265, 0.690],
    blue: [0.150, 0.060],
    white: [0.3127, 0.3290],
};

/// ITU-R BT.2020 primaries, D65 white.
pub use crate::color::REC2020;

impl OutputSpace {
    /// Every space, in the order `--output-space` lists them.
    pub const ALL: [OutputSpace; 5] = [
        OutputSpace::Srgb,
        OutputSpace::DisplayP3,
        OutputSpace::Rec2020,
        OutputSpace::Rec2100Pq,
        OutputSpace::Rec2100Hlg,
    ];

    /// The command-line name: `srgb`, `display-p3`, `rec2020`.
    pub fn name(self) -> &'static str {
        match self {
            OutputSpace::Srgb => "srgb",
            OutputSpace::DisplayP3 => "display-p3",
            OutputSpace::Rec2020 => "rec2020",
            OutputSpace::Rec2100Pq => "rec2100-pq",
            OutputSpace::Rec2100Hlg => "rec2100-hlg",
        }
    }

    /// For the HDR spaces (`rec2100-pq`, `rec2100-hlg`), the luminance in cd/m² that a row
    /// value of 1 stands for (10 000 for PQ, the 1000 cd/m² nominal display for HLG); `None`
    /// for the SDR spaces, whose 1 is display white.
    pub fn hdr_peak(self) -> Option<f64> {
        match self {
            OutputSpace::Rec2100Pq => Some(10_000.0),
            OutputSpace::Rec2100Hlg => Some(1000.0),
            _ => None,
        }
    }

    /// The space named `name` (as [`OutputSpace::name`] gives it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The primaries and white point.
    pub fn primaries(self) -> Primaries {
        match self {
            OutputSpace::Srgb => color::REC709,
            OutputSpace::DisplayP3 => DISPLAY_P3,
            OutputSpace::Rec2020 | OutputSpace::Rec2100Pq | OutputSpace::Rec2100Hlg => REC2020,
        }
    }

    /// cICP's four bytes (H.273): colour primaries, transfer characteristics, matrix
    /// coefficients (0: RGB) and the full-range flag.
    pub fn cicp(self) -> [u8; 4] {
        match self {
            OutputSpace::Srgb => [1, 13, 0, 1],
            OutputSpace::DisplayP3 => [12, 13, 0, 1],
            OutputSpace::Rec2020 => [9, 1, 0, 1],
            OutputSpace::Rec2100Pq => [9, 16, 0, 1],
            OutputSpace::Rec2100Hlg => [9, 18, 0, 1],
        }
    }

    /// The ICC profile (v4, encoded by `moxcms`, dated [`PROFILE_DATE`]), made once per
    /// space.
    pub fn icc_profile(self) -> &'static [u8] {
        static PROFILES: [OnceLock<Vec<u8>>; 5] = [
            OnceLock::new(),
            OnceLock::new(),
            OnceLock::new(),
            OnceLock::new(),
            OnceLock::new(),
        ];
        let i = self as usize;
        PROFILES[i].get_or_init(|| {
            let profile = match self {
                OutputSpace::Srgb => moxcms::ColorProfile::new_srgb(),
                OutputSpace::DisplayP3 => moxcms::ColorProfile::new_display_p3(),
                OutputSpace::Rec2020 => moxcms::ColorProfile::new_bt2020(),
                OutputSpace::Rec2100Pq => moxcms::ColorProfile::new_bt2020_pq(),
                OutputSpace::Rec2100Hlg => moxcms::ColorProfile::new_bt2020_hlg(),
            };
            // The built-in profiles always encode; an empty profile would only leave the
            // output untagged, and the tests read every profile back.
            let mut icc = profile.encode().unwrap_or_default();
            // moxcms's encoder writes the time of the call into the header (bytes 24..36,
            // whatever the profile's own date says); the fixed date keeps every output
            // reproducible, the same input giving the same bytes run after run. The header's
            // profile ID is left zero by moxcms, so no checksum covers the date.
            if icc.len() >= 36 {
                let d = PROFILE_DATE;
                let fields = [
                    d.year,
                    d.month,
                    d.day_of_the_month,
                    d.hours,
                    d.minutes,
                    d.seconds,
                ];
                for (i, v) in fields.iter().enumerate() {
                    icc[24 + 2 * i..26 + 2 * i].copy_from_slice(&v.to_be_bytes());
                }
            }
            icc
        })
    }

    /// The transfer function (display-referred encode) of a linear value in [0, 1]; for
    /// HLG the OETF of a scene-linear value (see [`OutputSpace::encode_pixel`]).
    pub fn encode(self, v: f64) -> f64 {
        let v = v.clamp(0.0, 1.0);
        match self {
            OutputSpace::Srgb | OutputSpace::DisplayP3 => srgb_encode(v),
            OutputSpace::Rec2100Pq => pq_encode(v),
            OutputSpace::Rec2100Hlg => hlg_oetf(v),
            OutputSpace::Rec2020 => {
                // BT.2020 table 4 (the BT.709 curve with 64-bit α and β, as moxcms's profile).
                const ALPHA: f64 = 1.099_296_826_809_44;
                const BETA: f64 = 0.018_053_968_510_807;
                if v < BETA {
                    4.5 * v
                } else {
                    ALPHA * v.powf(0.45) - (ALPHA - 1.0)
                }
            }
        }
    }

    /// The matrix from linear Rec. 709 to linear RGB in this space (both D65: no
    /// adaptation).
    pub fn matrix_from_rec709(self) -> color::Mat3 {
        self.matrix_from(color::WorkingSpace::Rec709)
    }

    /// The matrix from linear RGB in the working space `from` to linear RGB in this space
    /// (both D65: no adaptation).
    pub fn matrix_from(self, from: color::WorkingSpace) -> color::Mat3 {
        color::to_primaries(
            &from.primaries(),
            &self.primaries(),
            color::Adaptation::None,
        )
        .expect("the working and output primaries are not degenerate")
    }

    /// The luminance weights of this space's primaries (BT.709's or BT.2020's, Display P3's).
    pub fn luminance_weights(self) -> [f64; 3] {
        color::luminance_weights(&self.primaries()).unwrap_or([0.2126, 0.7152, 0.0722])
    }
}

/// BT.2020 luminance weights (BT.2100 table 5), for HLG's OOTF.
const REC2020_Y: [f64; 3] = [0.2627, 0.6780, 0.0593];
/// HLG's system gamma on its 1000 cd/m² nominal display (BT.2100 table 5).
const HLG_GAMMA: f64 = 1.2;

/// SMPTE ST 2084 (BT.2100 table 4) inverse EOTF: `y` is luminance over 10 000 cd/m².
/// By hand because moxcms keeps its transfer functions private.
pub fn pq_encode(y: f64) -> f64 {
    const M1: f64 = 2610.0 / 16384.0;
    const M2: f64 = 2523.0 / 4096.0 * 128.0;
    const C1: f64 = 3424.0 / 4096.0;
    const C2: f64 = 2413.0 / 4096.0 * 32.0;
    const C3: f64 = 2392.0 / 4096.0 * 32.0;
    let p = y.clamp(0.0, 1.0).powf(M1);
    ((C1 + C2 * p) / (1.0 + C3 * p)).powf(M2)
}

/// The HLG OETF (BT.2100 table 5) of a scene-linear value in [0, 1].
pub fn hlg_oetf(e: f64) -> f64 {
    const A: f64 = 0.178_832_77;
    const B: f64 = 1.0 - 4.0 * A;
    // c = 0.5 − a·ln(4a).
    const C: f64 = 0.559_910_729_529_562_3;
    let e = e.clamp(0.0, 1.0);
    if e <= 1.0 / 12.0 {
        (3.0 * e).sqrt()
    } else {
        A * (12.0 * e - B).ln() + C
    }
}

impl OutputSpace {
    /// Encodes one pixel of linear RGB in this space's primaries (in [0, 1]). For HLG the
    /// values are display light over 1000 cd/m²: the inverse OOTF (BT.2100 table 5,
    /// `E = F_D · Y_D^((1 − γ)/γ)`) brings them to scene light before the OETF, so that a
    /// 1000 cd/m² HLG display shows them at the luminance given.
    pub fn encode_pixel(self, c: [f64; 3]) -> [f64; 3] {
        let c = c.map(|v| v.clamp(0.0, 1.0));
        if self != OutputSpace::Rec2100Hlg {
            return c.map(|v| self.encode(v));
        }
        let y = REC2020_Y[0] * c[0] + REC2020_Y[1] * c[1] + REC2020_Y[2] * c[2];
        if y <= 0.0 {
            return [0.0; 3];
        }
        let gain = y.powf((1.0 - HLG_GAMMA) / HLG_GAMMA);
        c.map(|v| hlg_oetf(v * gain))
    }
}

/// The creation date written into every embedded ICC profile: fixed, so that outputs are
/// reproducible.
pub const PROFILE_DATE: moxcms::ColorDateTime = moxcms::ColorDateTime {
    year: 2026,
    month: 1,
    day_of_the_month: 1,
    hours: 0,
    minutes: 0,
    seconds: 0,
};

/// The sRGB encode (IEC 61966-2-1), the same formula as hdrtm-core's.
fn srgb_encode(v: f64) -> f64 {
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// Converts linear display values in a working space's primaries to encoded values of an
/// output space, as [`SpaceWriter`] does for files: the matrix, the gamut mapping, the
/// transfer function. For pictures in memory (`hdrtm view`'s previews).
#[derive(Debug, Clone, Copy)]
pub struct SpaceConverter {
    space: OutputSpace,
    matrix: [[f32; 3]; 3],
    gamut: color::GamutMapper,
}

impl SpaceConverter {
    /// From linear RGB in `from` to `space`, colours outside it brought in by `gamut`.
    pub fn new(space: OutputSpace, from: color::WorkingSpace, gamut: color::GamutMapping) -> Self {
        let m = space.matrix_from(from);
        SpaceConverter {
            space,
            matrix: m.map(|r| r.map(|v| v as f32)),
            gamut: color::GamutMapper::new(gamut, &m, space.luminance_weights()),
        }
    }

    /// One pixel's linear RGB (non-finite components as 0) to encoded values in [0, 1].
    pub fn pixel(&self, p: &[f32]) -> [f64; 3] {
        let c = [p[0], p[1], p[2]].map(|v| if v.is_finite() { v } else { 0.0 });
        let m = &self.matrix;
        let c = [0, 1, 2].map(|i| f64::from(m[i][0] * c[0] + m[i][1] * c[1] + m[i][2] * c[2]));
        self.space.encode_pixel(self.gamut.apply(c))
    }

    /// A row of `channels`-sample pixels to 8-bit RGB (alpha dropped).
    pub fn row_u8(&self, src: &[f32], channels: usize, dst: &mut [u8]) {
        for (d, p) in dst.chunks_exact_mut(3).zip(src.chunks_exact(channels)) {
            let e = self.pixel(p);
            for (d, v) in d.iter_mut().zip(e) {
                *d = (v * 255.0).round() as u8;
            }
        }
    }
}

/// Linear display values (RGB) in `from`'s primaries as 8-bit `space`, in parallel: sRGB from
/// Rec. 709 by hdrtm-core's exact encode, anything else through [`SpaceConverter`] (the
/// files' conversion, toward grey for what falls outside). For pictures in memory.
pub fn encode_u8(linear: &[f32], from: color::WorkingSpace, space: OutputSpace) -> Vec<u8> {
    use rayon::prelude::*;
    const CHUNK: usize = 3 * 1024;
    let mut out = vec![0u8; linear.len()];
    let pairs = out.par_chunks_mut(CHUNK).zip(linear.par_chunks(CHUNK));
    if from == color::WorkingSpace::Rec709 && space == OutputSpace::Srgb {
        pairs.for_each(|(o, l)| hdrtm_core::srgb::encode_row_u8(l, o));
    } else {
        let c = SpaceConverter::new(space, from, color::GamutMapping::TowardGrey);
        pairs.for_each(|(o, l)| c.row_u8(l, 3, o));
    }
    out
}

/// A writer in front of a PNG or JPEG writer for a space other than sRGB, or for rows in the
/// wide working space: it takes rows of linear display values in the working space's
/// primaries (so the mapping hands over `f32`; in [0, 1], or above 1 where the wide working
/// space's mapping left them unclipped), converts them to the space's primaries, brings
/// what falls outside into it ([`color::into_gamut`]: a negative component toward the grey
/// of the same luminance, then the clip at white; nothing falls outside from Rec. 709 into
/// a wider space) and encodes
/// them with its transfer function to the inner writer's 8 or 16 bits. Alpha is quantised
/// linearly, as the sRGB path does.
pub struct SpaceWriter {
    path: PathBuf,
    inner: Box<dyn RowWriter>,
    converter: SpaceConverter,
    channels: usize,
    u8s: Vec<u8>,
    u16s: Vec<u16>,
}

impl SpaceWriter {
    /// Wraps `inner` (an 8- or 16-bit writer of `channels` samples a pixel) for rows in the
    /// working space `from`.
    pub fn new(
        path: &Path,
        inner: Box<dyn RowWriter>,
        space: OutputSpace,
        channels: usize,
        from: color::WorkingSpace,
    ) -> Self {
        SpaceWriter {
            path: path.to_path_buf(),
            inner,
            converter: SpaceConverter::new(space, from, color::GamutMapping::TowardGrey),
            channels,
            u8s: Vec::new(),
            u16s: Vec::new(),
        }
    }

    /// Brings colours outside the output space in by `mapping` (default: toward grey).
    pub fn with_gamut(mut self, mapping: color::GamutMapping) -> Self {
        let c = &self.converter;
        let m = c.matrix.map(|r| r.map(f64::from));
        self.converter.gamut = color::GamutMapper::new(mapping, &m, c.space.luminance_weights());
        self
    }

    /// Converts one pixel's linear working-space RGB to encoded values in [0, 1].
    fn pixel(&self, p: &[f32]) -> [f64; 3] {
        self.converter.pixel(p)
    }
}

impl RowWriter for SpaceWriter {
    fn sample_kind(&self) -> SampleKind {
        SampleKind::F32
    }

    fn write_row(&mut self, row: Row<'_>) -> Result<()> {
        let Row::F32(src) = row else {
            return Err(Error::usage(
                &self.path,
                "a wide-gamut output takes linear f32 rows",
            ));
        };
        let ch = self.channels;
        let alpha = |a: f32| {
            if a.is_finite() {
                f64::from(a).clamp(0.0, 1.0)
            } else {
                0.0
            }
        };
        match self.inner.sample_kind() {
            SampleKind::U16 => {
                let mut out = std::mem::take(&mut self.u16s);
                out.clear();
                for p in src.chunks_exact(ch) {
                    let e = self.pixel(p);
                    out.extend(e.map(|v| (v * 65535.0).round() as u16));
                    if ch == 4 {
                        out.push((alpha(p[3]) * 65535.0).round() as u16);
                    }
                }
                let r = self.inner.write_row(Row::U16(&out));
                self.u16s = out;
                r
            }
            _ => {
                let mut out = std::mem::take(&mut self.u8s);
                out.clear();
                for p in src.chunks_exact(ch) {
                    let e = self.pixel(p);
                    out.extend(e.map(|v| (v * 255.0).round() as u8));
                    if ch == 4 {
                        out.push((alpha(p[3]) * 255.0).round() as u8);
                    }
                }
                let r = self.inner.write_row(Row::U8(&out));
                self.u8s = out;
                r
            }
        }
    }

    fn finish(self: Box<Self>) -> Result<()> {
        self.inner.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rec709_white_and_primaries_land_where_published() {
        // White stays white in every D65 space.
        for s in OutputSpace::ALL {
            let m = s.matrix_from_rec709();
            for row in m {
                assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{s:?} {m:?}");
            }
        }
        // sRGB red in Display P3 is (0.8225, 0.0332, 0.0171) (the published matrix's first
        // column, e.g. Apple's and Lindbloom's to 4 decimals).
        let m = OutputSpace::DisplayP3.matrix_from_rec709();
        let col = [m[0][0], m[1][0], m[2][0]];
        for (a, b) in col.iter().zip([0.8225, 0.0332, 0.0171]) {
            assert!((a - b).abs() < 5e-4, "{col:?}");
        }
        // sRGB red in BT.2020: (0.6274, 0.0691, 0.0164) (ITU-R BT.2087 table 2).
        let m = OutputSpace::Rec2020.matrix_from_rec709();
        let col = [m[0][0], m[1][0], m[2][0]];
        for (a, b) in col.iter().zip([0.6274, 0.0691, 0.0164]) {
            assert!((a - b).abs() < 5e-4, "{col:?}");
        }
    }

    #[test]
    fn transfer_functions_at_worked_points() {
        // sRGB: 0.5 → 1.055 · 0.5^(1/2.4) − 0.055 = 0.7354.
        assert!((OutputSpace::DisplayP3.encode(0.5) - 0.735_357).abs() < 1e-5);
        // BT.709: 0.5 → 1.0993 · 0.5^0.45 − 0.0993 = 0.70544; 0.01 → 0.045 (linear part).
        assert!((OutputSpace::Rec2020.encode(0.5) - 0.705_436).abs() < 1e-5);
        assert!((OutputSpace::Rec2020.encode(0.01) - 0.045).abs() < 1e-12);
        assert_eq!(OutputSpace::Rec2020.encode(1.0), 1.0);
    }

    #[test]
    fn pq_and_hlg_at_worked_points() {
        // PQ: 0 → c1^m2 = 0.8359375^78.84375 = 7.3e-7; 1 (10 000 cd/m²) → 1; 100 cd/m²
        // (0.01) → 0.50808 and 203 cd/m² → 0.58069 (BT.2408 table 1: 58 %).
        assert!(pq_encode(0.0) < 1e-6);
        assert!((pq_encode(1.0) - 1.0).abs() < 1e-12);
        assert!((pq_encode(0.01) - 0.508_078).abs() < 1e-5);
        assert!((pq_encode(0.0203) - 0.580_689).abs() < 1e-4);
        // HLG: 1/12 → √(1/4) = 0.5 on both branches; 1 → a·ln(12 − b) + c = 1.0000.
        assert!((hlg_oetf(1.0 / 12.0) - 0.5).abs() < 1e-7);
        assert!((hlg_oetf(1.0) - 1.0).abs() < 1e-7);
        // BT.2408: 203 cd/m² white on a 1000 cd/m² display is HLG 75 %: the inverse OOTF
        // gives E = 0.203^(1/1.2) = 0.26470, and the OETF 0.7498.
        let w = OutputSpace::Rec2100Hlg.encode_pixel([0.203; 3]);
        assert!(w.iter().all(|v| (v - 0.75).abs() < 1e-3), "{w:?}");
    }

    #[test]
    fn every_profile_parses_back_and_names_round_trip() {
        for s in OutputSpace::ALL {
            let icc = s.icc_profile();
            assert!(icc.len() > 128 && &icc[36..40] == b"acsp", "{s:?}");
            assert!(moxcms::ColorProfile::new_from_slice(icc).is_ok());
            assert_eq!(OutputSpace::from_name(s.name()), Some(s));
        }
        assert_eq!(OutputSpace::from_name("adobe-rgb"), None);
    }

    #[test]
    fn profiles_carry_the_fixed_date_not_the_time_of_the_run() {
        // ICC header bytes 24..36: year, month, day, hours, minutes, seconds (u16 big-endian).
        for s in OutputSpace::ALL {
            let d: Vec<u16> = s.icc_profile()[24..36]
                .chunks_exact(2)
                .map(|b| u16::from_be_bytes([b[0], b[1]]))
                .collect();
            assert_eq!(d, vec![2026, 1, 1, 0, 0, 0], "{s:?}");
        }
    }
}
