//! [`RgbeReader`]: header, orientation and colour conversion around the scanline decoder.

use super::color::{apply_matrix, exponent_table, pixel, RADIANCE_PRIMARIES};
use super::header::{parse_header, Orientation, PixelFormat};
use super::scanline::ScanDecoder;
use super::Src;
use crate::atomic;
use crate::color::{Primaries, WorkingSpace};
use crate::read_ahead::ReadAhead;
use crate::{Error, ImageInfo, InputFormat, Limits, Result, RowReader};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Streaming reader of Radiance pictures, over a file or any other byte source.
///
/// Rows come top row first, left to right, whatever the file's orientation; files that are
/// not stored `-Y … +X …` or `-Y … -X …` are decoded whole at open ([`ImageInfo::streaming`]
/// is then `false`). `FORMAT=32-bit_rle_xyze` pixels are converted to linear RGB in the
/// header's `PRIMARIES=` (Radiance's standard primaries when absent); out-of-gamut colours
/// come out with negative components.
pub struct RgbeReader<R = File> {
    info: ImageInfo,
    src: Src<R>,
    orientation: Orientation,
    /// Planar R, G, B, E of the current file scanline (streaming only).
    planes: Vec<u8>,
    /// The whole image, standard orientation, interleaved RGBE (non-streaming only).
    image: Option<Vec<u8>>,
    exp: [f32; 256],
    /// The file's XYZ or RGB to linear Rec. 709 (`None`: already Rec. 709).
    xyz_to_rgb: Option<[[f32; 3]; 3]>,
    format: PixelFormat,
    primaries: Option<[f64; 8]>,
    next_row: usize,
    failed: bool,
}

/// The matrix from the file's pixels to linear Rec. 709 with the white adapted to D65 by
/// `adaptation` (as OpenEXR chromaticities are, [`crate::color::to_rec709`]): XYZE through
/// XYZ, the scene white being `PRIMARIES=`'s (Radiance's equal-energy white without it);
/// RGBE with `PRIMARIES=` other than Rec. 709's and Radiance's standard ones from those
/// primaries; `Some(None)` when
/// nothing is to convert; `None` for degenerate primaries.
///
/// With `wide`, pixels whose primaries reach outside Rec. 709 (XYZE always) go to linear
/// Rec. 2020 instead, and the working space returned says so.
fn to_rec709(
    format: PixelFormat,
    primaries: Option<[f64; 8]>,
    adaptation: crate::color::Adaptation,
    wide: bool,
) -> Option<(Option<[[f32; 3]; 3]>, WorkingSpace)> {
    use crate::color::{invert, mul};
    let prims = |p: [f64; 8]| Primaries {
        red: [p[0], p[1]],
        green: [p[2], p[3]],
        blue: [p[4], p[5]],
        white: [p[6], p[7]],
    };
    let target = |p: &Primaries| {
        if wide && crate::color::reaches_outside_rec709(p, adaptation) {
            WorkingSpace::Rec2020
        } else {
            WorkingSpace::Rec709
        }
    };
    let (m, working) = match (format, primaries) {
        (PixelFormat::Xyze, p) => {
            let p = prims(p.unwrap_or(RADIANCE_PRIMARIES));
            // XYZ → RGB(p) → the working space: the adaptation of p's white, whatever p's
            // primaries. XYZ holds every colour: wide whenever asked.
            let to_rgb = invert(&crate::color::rgb_to_xyz(&p)?)?;
            let working = if wide {
                WorkingSpace::Rec2020
            } else {
                WorkingSpace::Rec709
            };
            let to = crate::color::to_primaries(&p, &working.primaries(), adaptation)?;
            (mul(&to, &to_rgb), working)
        }
        // Radiance's standard primaries, stated or implied, stay as they were read before
        // (as Rec. 709, as other readers take them): every file without PRIMARIES= is in
        // them too, and a file that states them means the same.
        (PixelFormat::Rgbe, Some(p)) if !prims(p).is_rec709() && !is_standard(&p) => {
            let working = target(&prims(p));
            let to = crate::color::to_primaries(&prims(p), &working.primaries(), adaptation)?;
            (to, working)
        }
        (PixelFormat::Rgbe, _) => return Some((None, WorkingSpace::Rec709)),
    };
    Some((Some(m.map(|row| row.map(|v| v as f32))), working))
}

/// Whether `p` are Radiance's standard primaries (to the 4 decimals headers give).
fn is_standard(p: &[f64; 8]) -> bool {
    p.iter()
        .zip(&RADIANCE_PRIMARIES)
        .all(|(a, b)| (a - b).abs() < 1e-3)
}

/// What [`to_rec709`] does, for the notes.
fn conversion_note(
    format: PixelFormat,
    primaries: Option<[f64; 8]>,
    adaptation: crate::color::Adaptation,
    wide: bool,
) -> Option<String> {
    let from = match (format, primaries) {
        (PixelFormat::Xyze, Some(_)) => "XYZ, the white of the header's PRIMARIES",
        (PixelFormat::Xyze, None) => "XYZ, Radiance's equal-energy white",
        (PixelFormat::Rgbe, Some(_)) => "the header's PRIMARIES",
        (PixelFormat::Rgbe, None) => return None,
    };
    match to_rec709(format, primaries, adaptation, wide)? {
        (None, _) => None,
        (Some(_), WorkingSpace::Rec709) => Some(format!(
            "from {from} to Rec. 709 (white to D65: {})",
            adaptation.name()
        )),
        (Some(_), WorkingSpace::Rec2020) => Some(format!(
            "from {from} to the wide working space, linear Rec. 2020 (the colours reach outside Rec. 709; white to D65: {})",
            adaptation.name()
        )),
    }
}

impl<R> RgbeReader<R> {
    /// Sets how a white other than D65 (`PRIMARIES=`) is adapted (Bradford by default),
    /// as `--chromatic-adaptation` does for OpenEXR chromaticities. Call before reading.
    pub fn set_adaptation(&mut self, adaptation: crate::color::Adaptation) {
        self.set_colour(adaptation, false);
    }

    /// [`RgbeReader::set_adaptation`], and with `wide` the wide working space for primaries
    /// that reach outside Rec. 709 ([`crate::OpenOptions::wide_working`]). Call before
    /// reading.
    pub fn set_colour(&mut self, adaptation: crate::color::Adaptation, wide: bool) {
        if let Some((m, working)) = to_rec709(self.format, self.primaries, adaptation, wide) {
            self.xyz_to_rgb = m;
            self.info.working = working;
        }
        let note = conversion_note(self.format, self.primaries, adaptation, wide);
        self.info.notes.retain(|n| n.0 != "colour");
        if let Some(note) = note {
            self.info.notes.push(("colour".into(), note));
        }
    }
}

impl RgbeReader<ReadAhead<File>> {
    /// Opens `path`, parses the header and checks `limits`. The file is read ahead on a
    /// thread of its own ([`ReadAhead`]): copying it out of the page cache is then not on
    /// the reading thread.
    pub fn open(path: &Path, limits: &Limits) -> Result<Self> {
        let file = atomic::open_file(path)?;
        RgbeReader::from_reader(ReadAhead::new(file), path.to_path_buf(), limits)
    }
}

impl<R: Read + Send> RgbeReader<R> {
    /// Reads a Radiance picture from `reader`; `path` names it in `info` and in errors.
    pub fn from_reader(reader: R, path: PathBuf, limits: &Limits) -> Result<Self> {
        let mut src = Src::new(reader);
        let header = parse_header(&mut src, &path)?;
        limits.check_dimensions(&path, header.width, header.height)?;
        let too_big = || Error::format(&path, "image dimensions overflow this platform", None);
        let width = usize::try_from(header.width).map_err(|_| too_big())?;
        let height = usize::try_from(header.height).map_err(|_| too_big())?;
        let o = header.orientation;
        let scan_len = if o.y_major { width } else { height };
        let scans = if o.y_major { height } else { width };

        let mut notes = header.notes;
        notes.push((
            "format".into(),
            match header.format {
                PixelFormat::Rgbe => "32-bit_rle_rgbe".into(),
                PixelFormat::Xyze => "32-bit_rle_xyze, converted to linear RGB".to_string(),
            },
        ));
        if let Some(e) = header.exposure {
            notes.push(("EXPOSURE (product)".into(), format!("{e}")));
        }
        let adaptation = crate::color::Adaptation::default();
        let (xyz_to_rgb, _) = to_rec709(header.format, header.primaries, adaptation, false)
            .ok_or_else(|| Error::format(&path, "PRIMARIES= are degenerate", None))?;
        if let Some(note) = conversion_note(header.format, header.primaries, adaptation, false) {
            notes.push(("colour".into(), note));
        }
        notes.push((
            "orientation".into(),
            match (o.streams(), o.x_decr) {
                (true, false) => format!("{} (standard)", o.label()),
                (true, true) => format!("{} (rows mirrored while streaming)", o.label()),
                _ => format!("{} (decoded whole at open)", o.label()),
            },
        ));

        // Scratch for one scanline: dimensions are checked, so this is bounded by the limits.
        limits.check_alloc(&path, (scan_len as u64).saturating_mul(4))?;
        let mut planes = vec![0u8; scan_len.checked_mul(4).ok_or_else(too_big)?];
        let image = if o.streams() {
            None
        } else {
            let bytes = (width as u64)
                .saturating_mul(height as u64)
                .saturating_mul(4);
            limits.check_alloc(&path, bytes.saturating_add(scan_len as u64 * 4))?;
            let len = width.checked_mul(height).and_then(|n| n.checked_mul(4));
            let mut image = vec![0u8; len.ok_or_else(too_big)?];
            for s in 0..scans {
                ScanDecoder {
                    src: &mut src,
                    path: &path,
                    scan: s,
                }
                .scanline(&mut planes)?;
                for p in 0..scan_len {
                    let (row, col) = o.to_row_col(s, p, width, height);
                    let i = (row * width + col) * 4;
                    for c in 0..4 {
                        image[i + c] = planes[c * scan_len + p];
                    }
                }
            }
            planes = Vec::new();
            Some(image)
        };
        Ok(RgbeReader {
            info: ImageInfo {
                path,
                format: InputFormat::Rgbe,
                width,
                height,
                channels: 3,
                luminance_scale: header.exposure.map(|e| 179.0 / e),
                streaming: image.is_none(),
                working: WorkingSpace::Rec709,
                notes,
                decode_once: false,
                costly_decode: false,
                chunk_lines: 1,
            },
            src,
            orientation: o,
            planes,
            image,
            exp: exponent_table(),
            xyz_to_rgb,
            format: header.format,
            primaries: header.primaries,
            next_row: 0,
            failed: false,
        })
    }

    fn start_row(&self, dst_len: Option<usize>) -> Result<()> {
        let path = &self.info.path;
        if let Some(n) = dst_len {
            if n != self.info.row_len() {
                return Err(Error::usage(
                    path,
                    format!(
                        "row buffer holds {n} values, a row has {}",
                        self.info.row_len()
                    ),
                ));
            }
        }
        if self.failed {
            return Err(Error::usage(path, "the reader failed on an earlier row"));
        }
        if self.next_row >= self.info.height {
            return Err(Error::usage(
                path,
                format!("all {} rows have been read", self.info.height),
            ));
        }
        Ok(())
    }

    /// The next scanline into `planes`, or passed over (`skip`: see [`ScanDecoder::skip`]).
    fn decode_scanline(&mut self, skip: bool) -> Result<()> {
        let mut decoder = ScanDecoder {
            src: &mut self.src,
            path: &self.info.path,
            scan: self.next_row,
        };
        let res = if skip {
            decoder.skip(&mut self.planes)
        } else {
            decoder.scanline(&mut self.planes)
        };
        self.failed = res.is_err();
        res
    }
}

impl<R: Read + Send> RowReader for RgbeReader<R> {
    fn info(&self) -> &ImageInfo {
        &self.info
    }

    fn read_row(&mut self, dst: &mut [f32]) -> Result<()> {
        self.start_row(Some(dst.len()))?;
        let w = self.info.width;
        let exp = &self.exp;
        if let Some(image) = &self.image {
            let src = &image[self.next_row * w * 4..][..w * 4];
            for (d, s) in dst.chunks_exact_mut(3).zip(src.chunks_exact(4)) {
                d.copy_from_slice(&pixel(exp, s[0], s[1], s[2], s[3]));
            }
        } else {
            self.decode_scanline(false)?;
            let exp = &self.exp;
            let (r, rest) = self.planes.split_at(w);
            let (g, rest) = rest.split_at(w);
            let (b, e) = rest.split_at(w);
            let src = r.iter().zip(g).zip(b.iter().zip(e));
            // `-X` files store each row right to left.
            if self.orientation.x_decr {
                for (d, ((r, g), (b, e))) in dst.chunks_exact_mut(3).zip(src.rev()) {
                    d.copy_from_slice(&pixel(exp, *r, *g, *b, *e));
                }
            } else {
                for (d, ((r, g), (b, e))) in dst.chunks_exact_mut(3).zip(src) {
                    d.copy_from_slice(&pixel(exp, *r, *g, *b, *e));
                }
            }
        }
        if let Some(m) = &self.xyz_to_rgb {
            apply_matrix(m, dst);
        }
        self.next_row += 1;
        Ok(())
    }

    fn skip_row(&mut self) -> Result<()> {
        self.start_row(None)?;
        if self.image.is_none() {
            self.decode_scanline(true)?;
        }
        self.next_row += 1;
        Ok(())
    }
}

/// Decodes a whole Radiance picture held in memory (the path reads `<memory>`), through the
/// same code as [`RgbeReader`]: the entry point for fuzzing.
pub fn decode_bytes(bytes: &[u8], limits: &Limits) -> Result<(ImageInfo, Vec<f32>)> {
    let mut reader = RgbeReader::from_reader(bytes, PathBuf::from("<memory>"), limits)?;
    let info = reader.info().clone();
    let len = info.row_len() * info.height;
    limits.check_alloc(&info.path, (len as u64).saturating_mul(4))?;
    let mut data = vec![0.0f32; len];
    for row in data.chunks_exact_mut(info.row_len()) {
        reader.read_row(row)?;
    }
    Ok((info, data))
}

#[cfg(test)]
mod tests {
    use super::super::test_files::decode;
    use super::*;
    use crate::rgbe::rgbe_to_rgb;

    #[test]
    fn huge_dimensions_hit_the_limit() {
        let r = decode(b"#?RADIANCE\n\n-Y 1000000000 +X 1000000000\n");
        assert!(matches!(r, Err(Error::Limit { .. })), "{r:?}");
        let r = decode(b"#?RADIANCE\n\n+X 99999999999999999999 -Y 1\n");
        assert!(matches!(r, Err(Error::Format { .. })), "{r:?}");
    }

    #[test]
    fn exposure_and_notes() {
        let mut v =
            b"oconv x\nEXPOSURE=2\nEXPOSURE= 0.5e1\nCOLORCORR=1 1 1\n\n-Y 1 +X 1\n".to_vec();
        v.extend([128, 128, 128, 129]);
        let (info, _) = decode(&v).unwrap();
        assert_eq!(info.luminance_scale, Some(179.0 / 10.0));
        assert!(info.notes.iter().any(|(k, _)| k == "COLORCORR"));
    }

    #[test]
    fn xyze_is_converted_to_rec709_with_its_white_adapted() {
        // XYZ (1, 1, 1), Radiance's equal-energy white, encoded as XYZE (exact in RGBE).
        let mut v = b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 1\n".to_vec();
        v.extend([128, 128, 128, 129]);
        // Bradford (default): the scene white becomes Rec. 709's white, (1, 1, 1) (times
        // RGBE's half-step decode, 1.0039).
        let (info, data) = decode(&v).unwrap();
        let one = rgbe_to_rgb([128, 128, 128, 129])[0];
        assert!(data.iter().all(|c| (c - one).abs() < 1e-5), "{data:?}");
        assert!(info.notes.iter().any(|(k, _)| k == "colour"));
        // Without adaptation: XYZ (1, 1, 1) in Rec. 709 is the row sums of the published
        // XYZ → sRGB matrix (IEC 61966-2-1): (1.2048, 0.9484, 0.9087), a pink cast.
        let mut r =
            RgbeReader::from_reader(&v[..], PathBuf::from("e"), &Limits::default()).unwrap();
        r.set_adaptation(crate::color::Adaptation::None);
        let mut row = [0f32; 3];
        r.read_row(&mut row).unwrap();
        for (a, b) in row.iter().zip([1.2048, 0.9484, 0.9087]) {
            assert!((a / one - b).abs() < 5e-4, "{row:?}");
        }
    }

    #[test]
    fn rgbe_primaries_are_converted_and_a_d50_white_adapted() {
        // RGB (1, 1, 1) and (1, 0, 0) with D50-white Rec. 709 primaries.
        let mut v = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nPRIMARIES= 0.64 0.33 0.30 0.60 0.15 0.06 0.3457 0.3585\n\n-Y 1 +X 2\n".to_vec();
        v.extend([128, 128, 128, 129, 128, 0, 0, 129]);
        let (_, data) = decode(&v).unwrap();
        // Bradford: the D50 white patch is neutral in Rec. 709.
        let one = rgbe_to_rgb([128, 128, 128, 129])[0];
        assert!(data[..3].iter().all(|c| (c - one).abs() < 1e-5), "{data:?}");
        // Without adaptation it keeps its warm tint (D50 is yellower than D65).
        let mut r =
            RgbeReader::from_reader(&v[..], PathBuf::from("d50"), &Limits::default()).unwrap();
        r.set_adaptation(crate::color::Adaptation::None);
        let mut row = [0f32; 6];
        r.read_row(&mut row).unwrap();
        assert!(row[0] > row[1] && row[1] > row[2] + 0.05, "{row:?}");
        // Rec. 709 primaries with a D65 white, and Radiance's standard primaries (those of
        // every file without PRIMARIES=), are left exactly as they are.
        for p in [
            "0.64 0.33 0.30 0.60 0.15 0.06 0.3127 0.3290",
            "0.640 0.330 0.290 0.600 0.150 0.060 0.3333 0.3333",
        ] {
            let mut v = format!("#?RADIANCE\nPRIMARIES= {p}\n\n-Y 1 +X 1\n").into_bytes();
            v.extend([128, 64, 32, 129]);
            let (_, data) = decode(&v).unwrap();
            assert_eq!(data, rgbe_to_rgb([128, 64, 32, 129]).to_vec(), "{p}");
        }
    }
}
