//! The gain-map JPEG (`--gain-map`): the default operator's SDR rendition as the primary and
//! a gain map to its HDR rendition.
//!
//! The HDR rendition is the same operator and estimate carried to a display whose white is
//! `H = 2^h` times SDR white: each pixel's unclipped display luminance `Y` (eq. 1 and 6
//! before the clip, [`Mapper::unclipped_pixel`]) is kept below SDR white and rolled off above
//! it in stops, `log2 f(Y) = h · (1 − e^(−log2(Y) / h))`, which is continuous with slope 1 at
//! `Y = 1`, strictly increasing, and below `H`: what the SDR rendition clips keeps its order
//! and its detail (a roll-off in stops spreads the many stops above white over the headroom,
//! where a linear one would flatten them against `H`). The default headroom is `log2` of the 99.9th percentile of `Y`,
//! bounded to 1–3 stops (3 stops: 8× SDR white, about what current HDR phone and laptop
//! displays show over a 203 cd/m² SDR white).

use crate::{Error, Result};
use hdrtm_core::{srgb, Mapper, OutputBuf, RowStats};
use hdrtm_io::gainmap::GainMapMetadata;
use rayon::prelude::*;
use std::path::Path;

/// `--gain-map`'s settings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GainMap {
    /// The HDR rendition's headroom in stops above SDR white; `None`: from the scene.
    pub headroom: Option<f64>,
}

/// What a gain-map run made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainMapReport {
    /// The headroom used, in stops.
    pub headroom: f64,
    /// The metadata written.
    pub metadata: GainMapMetadata,
}

/// Bounds of the default headroom, in stops.
pub const DEFAULT_HEADROOM: (f64, f64) = (1.0, 3.0);
/// The offsets added before the ratios (ISO 21496-1's and Adobe's usual 1/64).
const OFFSET: f64 = 1.0 / 64.0;

/// The roll-off above SDR white onto a white `h` stops brighter (h > 0).
fn roll_off(y: f64, h: f64) -> f64 {
    if y <= 1.0 {
        y
    } else {
        (h * -(-y.log2() / h).exp_m1()).exp2()
    }
}

/// The default headroom: log2 of the 99.9th percentile of the unclipped luminance, bounded.
fn scene_headroom(mut lum: Vec<f32>) -> f64 {
    if lum.is_empty() {
        return DEFAULT_HEADROOM.0;
    }
    let k = ((lum.len() - 1) as f64 * 0.999) as usize;
    let (_, v, _) = lum.select_nth_unstable_by(k, f32::total_cmp);
    f64::from(*v)
        .log2()
        .clamp(DEFAULT_HEADROOM.0, DEFAULT_HEADROOM.1)
}

/// Maps `image` (`width × height × sc`, in memory) to the SDR rendition and its gain map and
/// encodes the gain-map JPEG. The SDR pixels are the fast kernel's, as without a gain map.
#[allow(clippy::too_many_arguments)]
pub(crate) fn encode(
    path: &Path,
    mapper: &Mapper,
    weights: [f64; 3],
    image: &[f32],
    (width, height, sc): (usize, usize, usize),
    quality: u8,
    settings: GainMap,
) -> Result<(Vec<u8>, GainMapReport, RowStats)> {
    let (Ok(w16), Ok(h16)) = (u16::try_from(width), u16::try_from(height)) else {
        return Err(Error::usage(
            path,
            format!("{width}×{height} is larger than JPEG allows (65535 × 65535)"),
        ));
    };
    let mut sdr = vec![0u8; width * height * 3];
    let stats = sdr
        .par_chunks_mut(width * 3)
        .zip(image.par_chunks(width * sc))
        .map(|(d, s)| mapper.map_row(s, sc, OutputBuf::U8(d), 3))
        .try_reduce(RowStats::default, |mut a, b| {
            a += b;
            Ok(a)
        })
        .map_err(|e| Error::core(path, e))?;
    let luminance = |c: [f64; 3]| weights[0] * c[0] + weights[1] * c[1] + weights[2] * c[2];
    let unclipped: Vec<f32> = image
        .par_chunks(sc)
        .map(|p| luminance(mapper.unclipped_pixel([p[0], p[1], p[2]])) as f32)
        .collect();
    let headroom = match settings.headroom {
        Some(h) => h,
        None => scene_headroom(unclipped.clone()),
    };
    let decode: Vec<f64> = (0..=255u8)
        .map(|c| srgb::decode(f64::from(c) / 255.0))
        .collect();
    // log2 boost per pixel: HDR luminance over the decoded SDR's.
    let boost: Vec<f32> = unclipped
        .par_iter()
        .zip(sdr.par_chunks(3))
        .map(|(&y, c)| {
            let ysdr = luminance([0, 1, 2].map(|k| decode[usize::from(c[k])]));
            let yhdr = roll_off(f64::from(y), headroom);
            ((yhdr + OFFSET) / (ysdr + OFFSET)).log2() as f32
        })
        .collect();
    let (lo, hi) = boost
        .par_iter()
        .fold(
            || (f32::INFINITY, f32::NEG_INFINITY),
            |(a, b), &v| (a.min(v), b.max(v)),
        )
        .reduce(
            || (f32::INFINITY, f32::NEG_INFINITY),
            |x, y| (x.0.min(y.0), x.1.max(y.1)),
        );
    let gain_min = f64::from(lo);
    // A flat map still needs a range to divide by.
    let gain_max = f64::from(hi).max(gain_min + 1.0 / 1024.0);
    let range = (gain_max - gain_min) as f32;
    let codes: Vec<u8> = boost
        .par_iter()
        .map(|&g| ((g - lo) / range * 255.0).round().clamp(0.0, 255.0) as u8)
        .collect();
    let metadata = GainMapMetadata {
        gain_min,
        gain_max,
        gamma: 1.0,
        offset_sdr: OFFSET,
        offset_hdr: OFFSET,
        capacity_min: 0.0,
        capacity_max: headroom,
    };
    let bytes = hdrtm_io::gainmap::encode(
        path,
        &sdr,
        &codes,
        (w16, h16),
        quality,
        hdrtm_io::OutputSpace::Srgb,
        &metadata,
    )?;
    Ok((bytes, GainMapReport { headroom, metadata }, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roll_off_is_continuous_increasing_and_bounded() {
        let h = 2.0;
        assert_eq!(roll_off(0.5, h), 0.5);
        assert!((roll_off(1.0 + 1e-9, h) - 1.0).abs() < 1e-8);
        // Slope 1 at white: f(1.001) = 2^(2(1 − e^(−log2(1.001)/2))) = 1.0010001.
        assert!((roll_off(1.001, h) - 1.001).abs() < 1e-6);
        // Y = 4 (2 stops): 2^(2(1 − e^(−1))) = 2^1.26424 = 2.40201.
        assert!((roll_off(4.0, h) - 2.402_008).abs() < 1e-5);
        let mut last = 0.0;
        for i in 1..4000 {
            // Y from 0.001 to 10^6 by 0.1 % steps in log.
            let y = roll_off(10f64.powf(f64::from(i) * 0.00225 - 3.0), h);
            assert!(y > last, "{i}");
            assert!(y < 4.0);
            last = y;
        }
    }

    #[test]
    fn scene_headroom_is_bounded() {
        assert_eq!(scene_headroom(vec![0.5; 100]), 1.0);
        assert_eq!(scene_headroom(vec![100.0; 100]), 3.0);
        assert!((scene_headroom(vec![4.0; 100]) - 2.0).abs() < 1e-6);
    }
}
