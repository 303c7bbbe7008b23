//! Radiance RGBE reader and writer: the real corpus, all eight orientations, round trips,
//! truncation and random input.

mod common;

use hdrtm_io::rgbe::{self, decode_bytes, encode_scanline, rgb_to_rgbe, RgbeReader};
use hdrtm_io::{create_writer, Error, Limits, OutputOptions, Row, RowReader};
use proptest::prelude::*;
use std::path::Path;

/// `(m + 0.5) · 2^(e − 136)`, written out again so that it does not share the crate's code.
fn colr(p: [u8; 4]) -> [f32; 3] {
    if p[3] == 0 {
        return [0.0; 3];
    }
    let f = (2.0f64).powi(p[3] as i32 - 136);
    [0, 1, 2].map(|c| ((p[c] as f64 + 0.5) * f) as f32)
}

/// Offset of the first pixel byte and the `-Y h +X w` size, found the obvious way.
fn simple_header(bytes: &[u8]) -> (usize, usize, usize) {
    let end = bytes
        .windows(2)
        .position(|w| w == b"\n\n")
        .expect("blank line")
        + 2;
    let nl = end + bytes[end..].iter().position(|&b| b == b'\n').unwrap();
    let res = std::str::from_utf8(&bytes[end..nl]).unwrap();
    let t: Vec<&str> = res.split_whitespace().collect();
    assert_eq!((t[0], t[2]), ("-Y", "+X"), "{res}");
    (nl + 1, t[3].parse().unwrap(), t[1].parse().unwrap())
}

/// A second decoder for files made only of new-RLE and flat scanlines, byte by byte.
// Indexes on purpose: the point is a decoder that is obviously right, not idiomatic.
#[allow(clippy::needless_range_loop)]
fn simple_new_rle(bytes: &[u8]) -> (usize, usize, Vec<f32>) {
    let (mut i, w, h) = simple_header(bytes);
    let mut out = Vec::with_capacity(w * h * 3);
    let mut line = vec![[0u8; 4]; w];
    for _ in 0..h {
        if bytes[i] == 2 && bytes[i + 1] == 2 && bytes[i + 2] < 128 {
            assert_eq!((bytes[i + 2] as usize) << 8 | bytes[i + 3] as usize, w);
            i += 4;
            for c in 0..4 {
                let mut x = 0;
                while x < w {
                    let code = bytes[i] as usize;
                    i += 1;
                    if code > 128 {
                        for _ in 0..code - 128 {
                            line[x][c] = bytes[i];
                            x += 1;
                        }
                        i += 1;
                    } else {
                        for _ in 0..code {
                            line[x][c] = bytes[i];
                            i += 1;
                            x += 1;
                        }
                    }
                }
            }
        } else {
            for px in line.iter_mut() {
                px.copy_from_slice(&bytes[i..i + 4]);
                i += 4;
            }
        }
        out.extend(line.iter().flat_map(|p| colr(*p)));
    }
    (w, h, out)
}

/// A second decoder for old-RLE files: the pixel data as one stream of 4-byte pixels where
/// `1,1,1,n` repeats the last pixel `n << shift` times.
fn simple_old_rle(bytes: &[u8]) -> (usize, usize, Vec<f32>) {
    let (mut i, w, h) = simple_header(bytes);
    let mut pixels: Vec<[u8; 4]> = Vec::with_capacity(w * h);
    let mut shift = 0;
    while pixels.len() < w * h {
        let p = [bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]];
        i += 4;
        if p[..3] == [1, 1, 1] {
            let last = *pixels.last().unwrap();
            for _ in 0..(p[3] as usize) << shift {
                pixels.push(last);
            }
            shift += 8;
        } else {
            pixels.push(p);
            shift = 0;
        }
    }
    assert_eq!(pixels.len(), w * h, "a run crossed the end of the image");
    (w, h, pixels.iter().flat_map(|p| colr(*p)).collect())
}

#[test]
fn corpus_decodes_with_manifest_sizes_and_matches_a_simple_decoder() {
    let Some(dir) = common::corpus() else { return };
    let entries = common::manifest(&dir, "radiance", ".hdr");
    for e in &entries {
        let path = dir.join(&e.path);
        let (info, data) = common::read_all(&path).unwrap_or_else(|err| panic!("{err}"));
        assert_eq!((info.width, info.height), (e.width, e.height), "{}", e.path);
        assert_eq!(info.channels, 3);
        assert!(info.streaming, "{}", e.path);
        assert_eq!(data.len(), e.width * e.height * 3);
        // Converted files (below) may hold colours outside Rec. 709: negative components.
        let converted = info.notes.iter().any(|n| n.0 == "colour");
        assert!(
            data.iter()
                .all(|v| v.is_finite() && (converted || *v >= 0.0)),
            "{}",
            e.path
        );
        assert!(data.iter().any(|&v| v > 0.0), "{} is all black", e.path);

        // Independent decode: exact equality, since both compute (m + 0.5)·2^(e−136),
        // which every f32 holds exactly.
        let bytes = std::fs::read(&path).unwrap();
        let simple = if e.format.contains("old-rle") {
            simple_old_rle(&bytes)
        } else {
            assert!(e.format.contains("new-rle"), "{}", e.format);
            simple_new_rle(&bytes)
        };
        assert_eq!((simple.0, simple.1), (e.width, e.height));
        // A file whose PRIMARIES= are neither Rec. 709's nor Radiance's standard ones is
        // converted to Rec. 709 (Bradford): the simple decode through the same matrix, to
        // f32 rounding.
        if converted {
            let p = info.notes.iter().find(|n| n.0 == "PRIMARIES").unwrap();
            let v: Vec<f64> = p.1.split_whitespace().map(|x| x.parse().unwrap()).collect();
            let prims = hdrtm_io::color::Primaries {
                red: [v[0], v[1]],
                green: [v[2], v[3]],
                blue: [v[4], v[5]],
                white: [v[6], v[7]],
            };
            let m = hdrtm_io::color::to_rec709(&prims, Default::default()).unwrap();
            for (a, b) in data.chunks_exact(3).zip(simple.2.chunks_exact(3)) {
                for (i, row) in m.iter().enumerate() {
                    let want: f64 = (0..3).map(|k| row[k] * f64::from(b[k])).sum();
                    let tol = 1e-5 * b.iter().map(|x| f64::from(x.abs())).sum::<f64>();
                    assert!((f64::from(a[i]) - want).abs() <= tol, "{}", e.path);
                }
            }
            continue;
        }
        let first_diff = data.iter().zip(&simple.2).position(|(a, b)| a != b);
        assert_eq!(
            first_diff, None,
            "{}: differs from the simple decoder",
            e.path
        );

        // The manifest's zero-pixel percentage (one decimal) where it states one.
        if let Some(want) = e.zero_percent() {
            let got = common::zero_percent(&data);
            assert!(
                (got - want).abs() <= 0.051,
                "{}: {got}% zero, manifest {want}%",
                e.path
            );
        }

        // skip_row decodes the RLE without converting: the last row must still match.
        let mut r = RgbeReader::open(&path, &Limits::default()).unwrap();
        for _ in 0..e.height - 1 {
            r.skip_row().unwrap();
        }
        let mut row = vec![0.0; info.row_len()];
        r.read_row(&mut row).unwrap();
        assert_eq!(&row[..], &data[data.len() - row.len()..], "{}", e.path);
        assert!(r.read_row(&mut row).is_err(), "reading past the last row");
    }
}

#[test]
fn memorial_starts_with_view_and_still_decodes() {
    let Some(dir) = common::corpus() else { return };
    let path = dir.join("radiance/memorial.hdr");
    assert!(std::fs::read(&path).unwrap().starts_with(b"VIEW="));
    let (info, data) = common::read_all(&path).unwrap();
    assert_eq!((info.width, info.height), (512, 768));
    assert_eq!(info.luminance_scale, None);
    assert!(info
        .notes
        .iter()
        .any(|(k, v)| k == "signature" && v == "RADIANCE"));
    // memorial_o876.hdr is the same photograph at another exposure: the log images must
    // correlate closely (and would not if one were flipped or mis-decoded).
    let (_, other) = common::read_all(&dir.join("radiance/memorial_o876.hdr")).unwrap();
    let logs = |d: &[f32]| -> Vec<f64> { d.iter().map(|&v| (v as f64 + 1e-4).ln()).collect() };
    let r = correlation(&logs(&data), &logs(&other));
    assert!(r > 0.95, "log correlation {r}");
    let flipped: Vec<f32> = data
        .chunks_exact(512 * 3)
        .rev()
        .flatten()
        .copied()
        .collect();
    let r_flipped = correlation(&logs(&flipped), &logs(&other));
    assert!(r_flipped < r - 0.1, "flipped {r_flipped} vs {r}");
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

#[test]
fn old_rle_files_decode() {
    let Some(dir) = common::corpus() else { return };
    for (name, w, h) in [
        ("radiance/imagers_old-rle.hdr", 551, 276),
        ("radiance_lbnl/aux_alberta.hdr", 150, 231),
        ("radiance_lbnl/aux_cabin.hdr", 150, 124),
        ("radiance_lbnl/aux_richgrove.hdr", 152, 225),
        ("radiance_lbnl/aux_tulips.hdr", 150, 150),
    ] {
        let (info, data) = common::read_all(&dir.join(name)).unwrap();
        assert_eq!((info.width, info.height), (w, h), "{name}");
        // Old RLE repeats pixels: many horizontal neighbours must be identical.
        let same = data
            .chunks_exact(3)
            .zip(data.chunks_exact(3).skip(1))
            .filter(|(a, b)| a == b)
            .count();
        assert!(same > w * h / 20, "{name}: only {same} repeated neighbours");
    }
}

#[test]
fn earth_exposure_product_sets_the_luminance_scale() {
    let Some(dir) = common::corpus() else { return };
    let r = RgbeReader::open(&dir.join("radiance_lbnl/aux_Earth.hdr"), &Limits::default()).unwrap();
    let k = r.info().luminance_scale.expect("EXPOSURE lines");
    let want = 179.0 / (4.926198 * 0.2);
    assert!((k / want - 1.0).abs() < 1e-12, "{k} vs {want}");
    // No EXPOSURE line: None.
    let r = RgbeReader::open(&dir.join("radiance/Desk_oBA2.hdr"), &Limits::default()).unwrap();
    assert_eq!(r.info().luminance_scale, None);
}

#[test]
fn binary_file_named_hdr_is_not_a_radiance_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("photo.hdr");
    std::fs::write(&path, b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR\0\0\0\x10").unwrap();
    match common::read_all(&path) {
        Err(Error::Format { message, .. }) => assert!(message.contains("not a Radiance file")),
        other => panic!("{other:?}"),
    }
}

/// The eight resolution strings and, for each, which image position file scanline `s`,
/// pixel `p` holds, from the definition: the first axis is the one scanlines advance
/// along, `-Y` runs top to bottom, `-X` right to left.
type Place = fn(s: usize, p: usize, w: usize, h: usize) -> (usize, usize);

fn orientations(w: usize, h: usize) -> Vec<(String, bool, Place)> {
    vec![
        (format!("-Y {h} +X {w}"), true, |s, p, _, _| (s, p)),
        (format!("-Y {h} -X {w}"), true, |s, p, w, _| (s, w - 1 - p)),
        (format!("+Y {h} +X {w}"), false, |s, p, _, h| (h - 1 - s, p)),
        (format!("+Y {h} -X {w}"), false, |s, p, w, h| {
            (h - 1 - s, w - 1 - p)
        }),
        (format!("+X {w} -Y {h}"), false, |s, p, _, _| (p, s)),
        (format!("+X {w} +Y {h}"), false, |s, p, _, h| (h - 1 - p, s)),
        (format!("-X {w} -Y {h}"), false, |s, p, w, _| (p, w - 1 - s)),
        (format!("-X {w} +Y {h}"), false, |s, p, w, h| {
            (h - 1 - p, w - 1 - s)
        }),
    ]
}

#[test]
fn all_eight_orientations_decode_to_the_same_image() {
    // 3×2 uses flat scanlines; 9×11 uses new RLE both ways (scanlines of 9 or 11).
    for (w, h) in [(3usize, 2usize), (9, 11)] {
        let image: Vec<[u8; 4]> = (0..w * h)
            .map(|i| {
                [
                    (i * 7 % 256) as u8,
                    (i * 13 % 256) as u8,
                    100,
                    120 + (i % 5) as u8,
                ]
            })
            .collect();
        let want: Vec<f32> = image.iter().flat_map(|p| colr(*p)).collect();
        for (res, streaming, at) in orientations(w, h) {
            let x_major = res.starts_with("+X") || res.starts_with("-X");
            let (scans, len) = if x_major { (w, h) } else { (h, w) };
            let mut bytes = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n{res}\n").into_bytes();
            let mut planes = Vec::new();
            for s in 0..scans {
                let line: Vec<[u8; 4]> = (0..len)
                    .map(|p| {
                        let (row, col) = at(s, p, w, h);
                        image[row * w + col]
                    })
                    .collect();
                encode_scanline(&line, &mut planes, &mut bytes);
            }
            let (info, got) = decode_bytes(&bytes, &Limits::default()).unwrap();
            assert_eq!((info.width, info.height), (w, h), "{res}");
            assert_eq!(info.streaming, streaming, "{res}");
            assert_eq!(got, want, "{res}");
            assert!(info
                .notes
                .iter()
                .any(|(k, v)| k == "orientation" && v.starts_with(&res[..2])));
        }
    }
}

#[test]
fn buffered_orientation_checks_the_allocation_limit() {
    let limits = Limits {
        max_alloc: 1000,
        ..Limits::default()
    };
    let r = decode_bytes(b"#?RADIANCE\n\n+Y 100 +X 100\n", &limits);
    assert!(
        matches!(
            r,
            Err(Error::Limit {
                what: "allocation (bytes)",
                ..
            })
        ),
        "{r:?}"
    );
}

fn write_hdr(path: &Path, w: usize, h: usize, ch: usize, data: &[f32]) -> hdrtm_io::Result<()> {
    let mut wr = create_writer(path, w, h, ch, &OutputOptions::default())?;
    for row in data.chunks_exact(w * ch) {
        wr.write_row(Row::F32(row))?;
    }
    wr.finish()
}

#[test]
fn round_trips_within_rgbe_precision() {
    let dir = tempfile::tempdir().unwrap();
    for (w, h, ch) in [
        (1, 1, 3),
        (7, 3, 3),
        (8, 2, 3),
        (8, 2, 4),
        (100, 5, 3),
        (32768, 1, 3),
    ] {
        let data: Vec<f32> = (0..w * h * ch)
            .map(|i| {
                let v = ((i * 7919) % 1000) as f32 / 997.0;
                // Long equal stretches exercise the runs, and a wide range the exponents.
                if (i / ch / 13) % 3 == 0 {
                    0.75
                } else {
                    v * 10f32.powi((i % 9) as i32 - 4)
                }
            })
            .collect();
        let path = dir.path().join(format!("rt_{w}x{h}x{ch}.hdr"));
        write_hdr(&path, w, h, ch, &data).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.starts_with(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nSOFTWARE=hdrtm"));
        let (info, back) = common::read_all(&path).unwrap();
        assert_eq!((info.width, info.height, info.channels), (w, h, 3));
        for (i, (a, b)) in data.chunks_exact(ch).zip(back.chunks_exact(3)).enumerate() {
            let max = a[0].max(a[1]).max(a[2]);
            for c in 0..3 {
                assert!(
                    (a[c] - b[c]).abs() <= max / 128.0,
                    "{w}x{h}: pixel {i}: {a:?} -> {b:?}"
                );
            }
        }
    }
}

#[test]
fn writer_zeroes_negative_and_non_finite_values() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.hdr");
    let data = [-1.0, f32::NAN, 2.0, f32::INFINITY, 0.5, f32::NEG_INFINITY];
    write_hdr(&path, 2, 1, 3, &data).unwrap();
    let (_, back) = common::read_all(&path).unwrap();
    // Zeroed components get mantissa 0, which reads back as half a step (max / 256 or so).
    assert_eq!(rgb_to_rgbe([-1.0, f32::NAN, 2.0]), [0, 0, 128, 130]);
    assert_eq!(
        rgb_to_rgbe([f32::INFINITY, 0.5, f32::NEG_INFINITY]),
        [0, 128, 0, 128]
    );
    assert!(back[0] <= 2.0 / 256.0 && back[1] <= 2.0 / 256.0);
    assert!((back[2] - 2.0).abs() < 2.0 / 128.0);
    assert!(back[3] <= 0.5 / 256.0 && back[5] <= 0.5 / 256.0);
    assert!((back[4] - 0.5).abs() < 0.5 / 128.0);
}

#[test]
fn writer_rejects_bad_rows_and_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("short.hdr");
    let mut wr = create_writer(&path, 4, 3, 3, &OutputOptions::default()).unwrap();
    assert!(matches!(
        wr.write_row(Row::F32(&[0.0; 11])),
        Err(Error::Usage { .. })
    ));
    assert!(matches!(
        wr.write_row(Row::U8(&[0; 12])),
        Err(Error::Usage { .. })
    ));
    wr.write_row(Row::F32(&[1.0; 12])).unwrap();
    assert!(matches!(wr.finish(), Err(Error::Usage { .. })));
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "a file was left"
    );

    let mut wr = rgbe::RgbeWriter::create(&path, 1, 1, 3).unwrap();
    use hdrtm_io::RowWriter;
    wr.write_row(Row::F32(&[1.0; 3])).unwrap();
    assert!(matches!(
        wr.write_row(Row::F32(&[1.0; 3])),
        Err(Error::Usage { .. })
    ));
    Box::new(wr).finish().unwrap();
    assert!(path.is_file());
}

#[test]
fn truncated_real_files_are_errors() {
    let Some(dir) = common::corpus() else { return };
    for name in [
        "radiance/imagers_image1.hdr",
        "radiance/imagers_old-rle.hdr",
        "radiance_lbnl/aux_cabin.hdr",
        "radiance/memorial.hdr",
    ] {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        let (start, _, _) = simple_header(&bytes);
        let n = bytes.len();
        for cut in [
            0,
            1,
            10,
            start - 1,
            start,
            start + 3,
            start + 5,
            n / 3,
            n / 2,
            n - 4,
            n - 1,
        ] {
            let r = decode_bytes(&bytes[..cut], &Limits::default());
            assert!(r.is_err(), "{name} cut at {cut} of {n} decoded");
        }
    }
}

#[test]
fn a_header_claiming_a_gigapixel_square_hits_the_limit() {
    let t = std::time::Instant::now();
    let r = decode_bytes(
        b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1000000000 +X 1000000000\n\x02\x02",
        &Limits::default(),
    );
    assert!(matches!(r, Err(Error::Limit { .. })), "{r:?}");
    // "Immediately": no allocation or decoding happened (generous bound for slow machines).
    assert!(t.elapsed().as_secs() < 1);
}

/// A file of `h` rows of `w` pixels from `pixels` (runs and noise), each row new-style RLE
/// (as the writer encodes it, when `w` allows), flat, or old-style RLE (a repeat pixel for
/// every run of 3 or more), as `kinds` says row by row.
fn mixed_file(w: usize, h: usize, pixels: &[[u8; 4]], kinds: &[u8]) -> Vec<u8> {
    let mut v = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n").into_bytes();
    let mut planes = Vec::new();
    for (y, row) in pixels.chunks_exact(w).take(h).enumerate() {
        match kinds[y % kinds.len()] % 3 {
            0 => encode_scanline(row, &mut planes, &mut v),
            1 => v.extend(row.iter().flatten()),
            _ => {
                let mut x = 0;
                while x < w {
                    let run = row[x..]
                        .iter()
                        .take_while(|p| **p == row[x])
                        .count()
                        .min(255);
                    v.extend(row[x]);
                    if run >= 3 && x > 0 && row[x][..3] != [1, 1, 1] {
                        v.extend([1, 1, 1, (run - 1) as u8]);
                        x += run;
                    } else {
                        x += 1;
                    }
                }
            }
        }
    }
    v
}

/// Every row read, or skipped as `skips` says: the result of each call.
fn read_skipping(bytes: &[u8], skips: &[bool]) -> Vec<Result<Vec<f32>, String>> {
    let Ok(mut r) = RgbeReader::from_reader(bytes, "mixed".into(), &Limits::default()) else {
        return Vec::new();
    };
    let mut row = vec![0f32; r.info().row_len()];
    (0..r.info().height)
        .map(|y| {
            let res = if skips[y % skips.len()] {
                r.skip_row().map(|()| Vec::new())
            } else {
                r.read_row(&mut row).map(|()| row.clone())
            };
            res.map_err(|e| e.to_string())
        })
        .collect()
}

/// Each error of a new-style RLE scanline, in the first of three rows: skipping that row
/// fails as reading it does, with the same message and offset.
#[test]
fn a_skipped_bad_rle_row_fails_as_a_read_one() {
    let w = 10;
    let good: Vec<u8> = [10u8, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9].repeat(4);
    for (what, plane) in [
        ("RLE literal of length 0", vec![0u8, 5]),
        ("RLE run overflows the scanline", vec![128 + 11, 5]),
        (
            "RLE literal overflows the scanline",
            vec![5, 1, 2, 3, 4, 5, 6, 1, 2, 3, 4, 5, 6],
        ),
        ("truncated", vec![10, 1, 2]),
    ] {
        let mut v = format!("#?RADIANCE\n\n-Y 3 +X {w}\n").into_bytes();
        v.extend([2, 2, 0, w as u8]);
        v.extend(&good[..22]);
        v.extend(&plane);
        if what != "truncated" {
            v.extend(&good);
            v.extend([2, 2, 0, w as u8]);
            v.extend(&good);
        }
        let read = read_skipping(&v, &[false]);
        let skipped = read_skipping(&v, &[true]);
        let message = read[0].as_ref().expect_err(what);
        assert!(message.contains(what), "{message}");
        assert_eq!(skipped[0].as_ref().expect_err(what), message);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Skipping a row (which walks new-style RLE without expanding it) leaves the reader
    /// where reading it does, and fails where reading it fails, with the same error: on
    /// whole files of every scanline kind and on every truncation of them.
    #[test]
    fn skipped_rows_leave_the_reader_where_read_rows_do(
        w in prop_oneof![1usize..8, 8usize..300],
        h in 1usize..6,
        seed in proptest::collection::vec(prop_oneof![Just(7u8), Just(1u8), any::<u8>()], 64),
        kinds in proptest::collection::vec(any::<u8>(), 1..4),
        skips in proptest::collection::vec(any::<bool>(), 1..5),
        cut in any::<proptest::sample::Index>(),
        flip in (any::<proptest::sample::Index>(), prop_oneof![Just(0u8), Just(128u8), any::<u8>()]),
    ) {
        // Runs of one pixel and noise, so that rows hold runs and literals of every length
        // (no red of 1 or 2: a pixel 1,1,1,n is a repeat in a flat row, and 2,2,… at a flat
        // row's start an RLE header).
        let mut k = 0usize;
        let pixels: Vec<[u8; 4]> = (0..w * h)
            .map(|i| {
                if (i / 37) % 2 == 0 {
                    [seed[(i / 37) % 64].max(3), 9, 9, 130]
                } else {
                    k += 1;
                    let r = seed[k % 64].max(3);
                    [r, seed[(k * 7) % 64], seed[(k * 13) % 64], 128 + seed[k % 3] % 8]
                }
            })
            .collect();
        let bytes = mixed_file(w, h, &pixels, &kinds);
        let all = vec![false];
        let read = read_skipping(&bytes, &all);
        prop_assert!(read.iter().all(|r| r.is_ok()), "{read:?}");
        let skipped = read_skipping(&bytes, &skips);
        for (y, (a, b)) in read.iter().zip(&skipped).enumerate() {
            if !skips[y % skips.len()] {
                prop_assert_eq!(a, b, "row {}", y);
            }
        }
        // A truncated file: the first failing call and its error are the same.
        let short = &bytes[..cut.index(bytes.len())];
        let first_err = |v: Vec<Result<Vec<f32>, String>>| {
            v.into_iter().enumerate().find_map(|(y, r)| r.err().map(|e| (y, e)))
        };
        prop_assert_eq!(
            first_err(read_skipping(short, &all)),
            first_err(read_skipping(short, &skips))
        );
        // A corrupt byte (a literal of length 0, a run past the row's end, …): the same.
        let mut bad = bytes.clone();
        let at = flip.0.index(bad.len());
        bad[at] = flip.1;
        prop_assert_eq!(
            first_err(read_skipping(&bad, &all)),
            first_err(read_skipping(&bad, &skips))
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = decode_bytes(&bytes, &Limits::default());
    }

    #[test]
    fn random_pixel_data_after_a_valid_header_never_panics(
        res in prop_oneof![Just("-Y 3 +X 9"), Just("-Y 2 +X 3"), Just("+X 9 +Y 4"), Just("-Y 2 -X 40")],
        data in proptest::collection::vec(
            prop_oneof![Just(1u8), Just(2u8), Just(128u8), Just(130u8), any::<u8>()], 0..600),
    ) {
        let mut bytes = format!("#?RADIANCE\n\n{res}\n").into_bytes();
        bytes.extend(data);
        let _ = decode_bytes(&bytes, &Limits::default());
    }
}
