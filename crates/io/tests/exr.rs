//! OpenEXR reader and writer tests on the shared corpus and on files written here.

use hdrtm_io::exr::{decode_bytes, ExrWriter};
use hdrtm_io::{read_image, Error, ImageInfo, Limits, OpenOptions, Row, RowWriter};
use std::path::Path;

mod common;
use common::{corpus, corpus_files_or_sample};

/// `(path, width, height)` of every `.exr` row of `MANIFEST.tsv`.
fn manifest_exr(dir: &Path) -> Vec<(String, usize, usize)> {
    let text = std::fs::read_to_string(dir.join("MANIFEST.tsv")).unwrap();
    text.lines()
        .filter_map(|line| {
            let f: Vec<&str> = line.split('\t').collect();
            if f.len() < 4 || !f[0].ends_with(".exr") {
                return None;
            }
            Some((f[0].to_string(), f[2].parse().ok()?, f[3].parse().ok()?))
        })
        .collect()
}

fn read(path: &Path) -> (ImageInfo, Vec<f32>) {
    read_image(path, &OpenOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn note<'a>(info: &'a ImageInfo, key: &str) -> Option<&'a str> {
    info.notes
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
}

/// Mean of `|a − b| / (|b| + eps)` over finite pairs, and how many pairs were compared.
fn mean_relative_error(a: &[f32], b: &[f32], eps: f32) -> (f64, usize) {
    let mut sum = 0.0f64;
    let mut n = 0;
    for (x, y) in a.iter().zip(b) {
        if x.is_finite() && y.is_finite() {
            sum += f64::from((x - y).abs() / (y.abs() + eps));
            n += 1;
        }
    }
    (sum / n.max(1) as f64, n)
}

/// The RGB of every pixel of an RGB(A) buffer with `channels` values per pixel.
fn rgb(data: &[f32], channels: usize) -> Vec<f32> {
    data.chunks_exact(channels)
        .flat_map(|p| p[..3].to_vec())
        .collect()
}

#[test]
fn every_corpus_exr_decodes_with_the_manifest_size() {
    let Some(dir) = corpus() else { return };
    let entries = manifest_exr(&dir);
    assert!(
        entries.len() >= 25,
        "expected the corpus's EXR files, found {}",
        entries.len()
    );
    // No exceptions: subsampled luminance/chroma files decode too.
    for (rel, w, h) in entries {
        let (info, data) = read(&dir.join(&rel));
        assert_eq!((info.width, info.height), (w, h), "{rel}");
        assert!(info.streaming, "{rel}");
        assert_eq!(data.len(), w * h * info.channels, "{rel}");
        let finite = data.iter().filter(|v| v.is_finite()).count();
        assert!(finite * 2 > data.len(), "{rel}: mostly non-finite");
        assert!(data.iter().any(|v| *v != 0.0), "{rel}: all zero");
    }
}

#[test]
fn lossless_compressions_decode_bit_identically() {
    let Some(dir) = corpus() else { return };
    let c = dir.join("exr_compression");
    let (info, none) = read(&c.join("comp_none.exr"));
    assert_eq!(info.channels, 4);
    for name in ["comp_rle", "comp_zip", "comp_zips", "comp_piz"] {
        let (other_info, other) = read(&c.join(format!("{name}.exr")));
        assert_eq!(
            (other_info.width, other_info.height),
            (info.width, info.height),
            "{name}"
        );
        let same = none
            .iter()
            .zip(&other)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(
            same && none.len() == other.len(),
            "{name} differs from comp_none"
        );
    }
}

#[test]
fn lossy_compressions_are_close_to_uncompressed() {
    let Some(dir) = corpus() else { return };
    let c = dir.join("exr_compression");
    let (_, none) = read(&c.join("comp_none.exr"));
    // DWA at its default quality: mean relative error of RGB below 3 % (eps 0.01).
    for name in ["comp_dwaa_v2", "comp_dwab_v2"] {
        let (info, data) = read(&c.join(format!("{name}.exr")));
        let (err, n) = mean_relative_error(&rgb(&data, info.channels), &rgb(&none, 4), 0.01);
        eprintln!("{name}: mean relative error {err:.5} over {n} samples");
        assert!(err < 0.03, "{name}: mean relative error {err}");
    }
}

/// `comp_b44.exr` is the same photo stored as B44 Y/RY/BY with ½×½ chroma, one pixel
/// smaller each way: compare its 586×674 pixels with the top-left of `comp_none.exr`.
#[test]
fn subsampled_luminance_chroma_b44_is_close_to_uncompressed() {
    let Some(dir) = corpus() else { return };
    let c = dir.join("exr_compression");
    let (ni, none) = read(&c.join("comp_none.exr"));
    let (bi, b44) = read(&c.join("comp_b44.exr"));
    assert!(note(&bi, "luminance/chroma").is_some(), "{:?}", bi.notes);
    assert_eq!(bi.channels, 3);
    let mut crop = Vec::new();
    for y in 0..bi.height {
        for x in 0..bi.width {
            let p = (y * ni.width + x) * 4;
            crop.extend_from_slice(&none[p..p + 3]);
        }
    }
    // Luminance: B44 keeps about 10 bits; chroma is halved in resolution.
    let lum = |d: &[f32]| -> Vec<f32> {
        d.chunks_exact(3)
            .map(|p| 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2])
            .collect()
    };
    let (lum_err, _) = mean_relative_error(&lum(&b44), &lum(&crop), 0.01);
    let (rgb_err, _) = mean_relative_error(&b44, &crop, 0.01);
    eprintln!("comp_b44: luminance error {lum_err:.5}, RGB error {rgb_err:.5}");
    assert!(lum_err < 0.03, "luminance mean relative error {lum_err}");
    assert!(rgb_err < 0.10, "RGB mean relative error {rgb_err}");
}

#[test]
fn luminance_chroma_files_have_plausible_colour() {
    let Some(dir) = corpus() else { return };
    for name in ["CrissyField", "MtTamNorth", "StarField"] {
        let (info, data) = read(&dir.join(format!("openexr-images/LuminanceChroma_{name}.exr")));
        assert!(note(&info, "luminance/chroma").is_some(), "{name}");
        assert!(data.iter().all(|v| !v.is_nan()), "{name}: NaN");
        // Not grey: the mean chroma spread is at least 1 % of the mean level.
        let (mut spread, mut level) = (0.0f64, 0.0f64);
        for p in data.chunks_exact(info.channels) {
            let (r, g, b) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            spread += (r - g).abs() + (b - g).abs();
            level += (r + g + b) / 3.0;
        }
        eprintln!("{name}: spread/level {:.4}", spread / level);
        assert!(spread > 0.01 * level && level > 0.0, "{name}: looks grey");
    }
    // Y-only (tiled) and Y-only multi-view files are grey by construction.
    let (_, garden) = read(&dir.join("openexr-images/LuminanceChroma_Garden.exr"));
    assert!(garden.chunks_exact(3).all(|p| p[0] == p[1] && p[1] == p[2]));
}

/// `Chromaticities_XYZ.exr` is `Chromaticities_Rec709.exr` stored with XYZ primaries: after
/// conversion to Rec.709 the two agree to a mean relative error under 1 % (eps 0.01; half
/// precision in both files).
#[test]
fn xyz_chromaticities_convert_to_the_rec709_photo() {
    let Some(dir) = corpus() else { return };
    let o = dir.join("openexr-images");
    let (ri, rec) = read(&o.join("Chromaticities_Rec709.exr"));
    let (xi, xyz) = read(&o.join("Chromaticities_XYZ.exr"));
    assert!(note(&ri, "chromaticities").is_none());
    assert!(note(&xi, "chromaticities").is_some());
    let (err, _) = mean_relative_error(&xyz, &rec, 0.01);
    eprintln!("XYZ vs Rec.709: mean relative error {err:.5}");
    assert!(err < 0.01, "mean relative error {err}");
    let (ci, _) = read(&o.join("ScanLines_Carrots.exr"));
    assert!(
        note(&ci, "chromaticities").is_some(),
        "ACES AP0 file not converted"
    );
}

fn high_level_rgba(path: &Path) -> (usize, usize, Vec<[f32; 4]>) {
    let image = exr::prelude::read_first_rgba_layer_from_file(
        path,
        |res, _| {
            (
                res.width(),
                res.height(),
                vec![[0.0f32; 4]; res.width() * res.height()],
            )
        },
        |(w, _, px): &mut (usize, usize, Vec<[f32; 4]>),
         pos,
         (r, g, b, a): (f32, f32, f32, f32)| {
            px[pos.y() * *w + pos.x()] = [r, g, b, a];
        },
    )
    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    image.layer_data.channel_data.pixels
}

/// The exr crate's own high-level reader, an independent path: bit-exact agreement.
#[test]
fn agrees_bit_exactly_with_the_exr_crate_high_level_reader() {
    for (rel, path) in corpus_files_or_sample(&[
        "exr_compression/comp_zip.exr",
        "exr_compression/comp_piz.exr",
        "exr_compression/lineOrder_decreasing.exr",
        "misc_exr/memorial.exr",
        "misc_exr/colourhdri_IMG_2601_Blend.exr",
        "openexr-images/Tiles_GoldenGate.exr",
        "openexr-images/MultiResolution_Bonita.exr",
        "openexr-images/MultiResolution_KernerEnvLatLong.exr",
        "openexr-images/ScanLines_Cannon.exr",
        "openexr-images/TestImages_AllHalfValues.exr",
    ]) {
        let (info, data) = read(&path);
        let (w, h, px) = high_level_rgba(&path);
        assert_eq!((w, h), (info.width, info.height), "{rel}");
        for (i, (ours, theirs)) in data.chunks_exact(info.channels).zip(&px).enumerate() {
            for c in 0..info.channels {
                assert_eq!(
                    ours[c].to_bits(),
                    theirs[c].to_bits(),
                    "{rel}: pixel {i} channel {c}"
                );
            }
        }
    }
}

/// Rows announced as wanted (the sampler's pass 1) read the same as in a full read, on
/// every corpus file (every compression, tiles, luminance/chroma, multi-part); reading a row
/// announced as skipped is an error, not stale data.
#[test]
fn announced_rows_read_the_same_as_a_full_read() {
    let Some(dir) = corpus() else { return };
    let files = manifest_exr(&dir);
    assert!(
        files.len() >= 20,
        "{} EXR files in the manifest",
        files.len()
    );
    let mut refused = 0;
    for (rel, _, _) in files {
        let path = dir.join(&rel);
        let (info, full) = read(&path);
        let row = info.row_len();
        let wanted = |y: usize| y % 10 == 5;
        let mut reader = hdrtm_io::open(&path, &OpenOptions::default()).unwrap();
        reader.announce_rows(std::sync::Arc::new(wanted));
        let mut buf = vec![0f32; row];
        for y in 0..info.height {
            if wanted(y) {
                reader.read_row(&mut buf).unwrap();
                let same = buf
                    .iter()
                    .zip(&full[y * row..(y + 1) * row])
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "{rel}: row {y} differs from the full read");
            } else if y + 1 == info.height && y >= 1 && info.channels > 0 {
                // The last row is not wanted: reading it must fail (where rows are
                // converted in blocks) or give the true row (where they are not).
                match reader.read_row(&mut buf) {
                    Err(e) => {
                        assert!(e.to_string().contains("skipped"), "{rel}: {e}");
                        refused += 1;
                    }
                    Ok(()) => assert!(
                        buf.iter()
                            .zip(&full[y * row..])
                            .all(|(a, b)| a.to_bits() == b.to_bits()),
                        "{rel}: row {y} read after being announced as skipped is stale"
                    ),
                }
            } else {
                reader.skip_row().unwrap();
            }
        }
    }
    // The block decoder took the announcement (the files without subsampling).
    assert!(refused >= 10, "only {refused} files refused a skipped row");
}

/// Writes a `w × h` RGB half image with the exr crate in `compression` and `blocks`.
fn write_rgb_half(
    path: &Path,
    w: usize,
    h: usize,
    compression: exr::prelude::Compression,
    blocks: exr::prelude::Blocks,
) {
    use exr::prelude::*;
    let encoding = Encoding {
        compression,
        blocks,
        line_order: LineOrder::Increasing,
    };
    let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
        let v = (p.x() * 7 + p.y() * 13) as f32 * 0.01;
        (
            f16::from_f32(v),
            f16::from_f32(v * 0.5),
            f16::from_f32(1.0 + v),
        )
    });
    Image::from_encoded_channels((w, h), encoding, channels)
        .write()
        .to_file(path)
        .unwrap();
}

/// The offset table of a single-part file with `chunks` chunks: it ends where the first
/// chunk begins, so the first entry `o` is found at `o − 8 · chunks`.
fn offset_table(bytes: &[u8], chunks: usize) -> Vec<usize> {
    let at = |p: usize| u64::from_le_bytes(bytes[p..p + 8].try_into().unwrap()) as usize;
    let start = (0..bytes.len() - 8 * chunks)
        .find(|&p| at(p) == p + 8 * chunks)
        .expect("an offset table");
    (0..chunks).map(|i| at(start + 8 * i)).collect()
}

/// Pass 1 does not read chunks that hold no announced row: with one chunk per line
/// (`ZIP1`) or tiles shorter than the sampler's step, a chunk whose coordinates are broken
/// is not noticed while only the announced rows are read and skipped, and those rows are
/// the full read's of the intact file; a full read of the broken file fails, naming it; a
/// broken chunk that holds an announced row fails pass 1 as well.
#[test]
fn chunks_without_announced_rows_are_not_read() {
    use exr::prelude::{Blocks, Compression};
    let (w, h) = (37, 40);
    let wanted = |y: usize| y % 10 == 5;
    let tmp = tempfile::tempdir().unwrap();
    // (compression, blocks, chunks, a chunk without announced rows, one with).
    let cases = [
        (Compression::ZIP1, Blocks::ScanLines, h, 7, 15),
        (Compression::RLE, Blocks::ScanLines, h, 30, 25),
        // 8 × 8 tiles: tile rows 16..24 and 24..32 hold rows 25 only in the second.
        (
            Compression::ZIP16,
            Blocks::Tiles(exr::math::Vec2(8, 8)),
            5 * 5,
            2 * 5 + 3,
            3 * 5 + 1,
        ),
    ];
    for (compression, blocks, chunks, unwanted, hit) in cases {
        let name = format!("{compression:?}");
        let clean = tmp.path().join(format!("{name}.exr"));
        write_rgb_half(&clean, w, h, compression, blocks);
        let (info, full) = read(&clean);
        let row = info.row_len();
        let bytes = std::fs::read(&clean).unwrap();
        let offsets = offset_table(&bytes, chunks);
        // A chunk's y coordinate (tiles: its tile x) moved to another block's.
        let broken_at = |index: usize, to: &str| {
            let mut b = bytes.clone();
            let field = offsets[index];
            b[field..field + 4].copy_from_slice(&1000i32.to_le_bytes());
            let path = tmp.path().join(format!("{name}-{to}.exr"));
            std::fs::write(&path, b).unwrap();
            path
        };
        let skipped = broken_at(unwanted, "skipped");
        let pass_1 = |path: &Path| -> hdrtm_io::Result<()> {
            let mut reader = hdrtm_io::open(path, &OpenOptions::default())?;
            reader.announce_rows(std::sync::Arc::new(wanted));
            let mut buf = vec![0f32; row];
            for y in 0..h {
                if wanted(y) {
                    reader.read_row(&mut buf)?;
                    let same = buf
                        .iter()
                        .zip(&full[y * row..(y + 1) * row])
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                    assert!(same, "{name}: row {y} differs from the full read");
                } else {
                    reader.skip_row()?;
                }
            }
            Ok(())
        };
        pass_1(&clean).unwrap();
        pass_1(&skipped).unwrap_or_else(|e| panic!("{name}: pass 1 read a skipped chunk: {e}"));
        let e = read_image(&skipped, &OpenOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("skipped.exr"), "{name}: {e}");
        let e = pass_1(&broken_at(hit, "hit")).unwrap_err().to_string();
        assert!(e.contains("hit.exr"), "{name}: {e}");
    }
}

/// Writes `pixels` (RGBA, `w × h`) with the exr crate in increasing line order.
fn write_increasing(path: &Path, w: usize, h: usize, pixels: &[[f32; 4]]) {
    use exr::prelude::*;
    let encoding = Encoding {
        compression: Compression::ZIP16,
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    };
    let channels = SpecificChannels::rgba(|p: Vec2<usize>| {
        let [r, g, b, a] = pixels[p.y() * w + p.x()];
        (
            f16::from_f32(r),
            f16::from_f32(g),
            f16::from_f32(b),
            f16::from_f32(a),
        )
    });
    Image::from_encoded_channels((w, h), encoding, channels)
        .write()
        .to_file(path)
        .unwrap();
}

#[test]
fn decreasing_line_order_yields_the_top_row_first() {
    let Some(dir) = corpus() else { return };
    let path = dir.join("exr_compression/lineOrder_decreasing.exr");
    let (info, data) = read(&path);
    assert!(note(&info, "line order").unwrap().starts_with("decreasing"));
    let (w, h, px) = high_level_rgba(&path);
    let tmp = tempfile::tempdir().unwrap();
    let copy = tmp.path().join("increasing.exr");
    write_increasing(&copy, w, h, &px);
    let (ci, again) = read(&copy);
    assert!(note(&ci, "line order").unwrap().starts_with("increasing"));
    assert_eq!(data.len(), again.len());
    assert!(data
        .iter()
        .zip(&again)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    // And the first row is the top one, not the bottom one (they differ in this image).
    assert_ne!(data[..w * 4], data[(h - 1) * w * 4..]);
}

#[test]
fn multi_view_selection_and_unknown_selection() {
    let Some(dir) = corpus() else { return };
    let path = dir.join("openexr-images/MultiView_Fog.exr");
    let (info, left) = read(&path);
    assert_eq!(note(&info, "layer"), Some("(default)"));
    let opts = |s: &str| OpenOptions {
        exr_part: Some(s.to_string()),
        ..OpenOptions::default()
    };
    let (ri, right) = read_image(&path, &opts("right")).unwrap();
    assert_eq!(note(&ri, "layer"), Some("right"));
    assert_eq!(right.len(), left.len());
    assert_ne!(right, left, "the two views are different photographs");
    let (_, by_index) = read_image(&path, &opts("0")).unwrap();
    assert_eq!(by_index, left);
    match read_image(&path, &opts("middle")) {
        Err(Error::Usage { message, .. }) => assert!(message.contains("right"), "{message}"),
        other => panic!("expected a usage error, got {other:?}"),
    }
}

#[test]
fn limits_are_checked_before_decoding() {
    let Some(dir) = corpus() else { return };
    let opts = OpenOptions {
        limits: Limits {
            max_width: 100,
            ..Limits::default()
        },
        ..OpenOptions::default()
    };
    let r = read_image(&dir.join("exr_compression/comp_zip.exr"), &opts);
    assert!(
        matches!(r, Err(Error::Limit { what: "width", .. })),
        "{r:?}"
    );
    let opts = OpenOptions {
        limits: Limits {
            max_alloc: 1000,
            ..Limits::default()
        },
        ..OpenOptions::default()
    };
    let r = read_image(&dir.join("exr_compression/comp_zip.exr"), &opts);
    assert!(matches!(r, Err(Error::Limit { .. })), "{r:?}");
}

#[test]
fn truncated_files_are_errors_not_panics() {
    for (rel, path) in corpus_files_or_sample(&[
        "exr_compression/comp_zip.exr",
        "exr_compression/comp_piz.exr",
        "exr_compression/comp_b44.exr",
        "exr_compression/comp_dwaa_v2.exr",
        "exr_compression/comp_rle.exr",
        "openexr-images/Tiles_GoldenGate.exr",
        "openexr-images/MultiView_Fog.exr",
        "openexr-images/LuminanceChroma_MtTamNorth.exr",
        "openexr-images/TestImages_WideFloatRange.exr",
    ]) {
        let bytes = std::fs::read(&path).unwrap();
        let n = bytes.len();
        for cut in [0, 3, 8, 60, 300, n / 3, n / 2, n - 1000, n - 7, n - 1] {
            let r = decode_bytes(&bytes[..cut], &OpenOptions::default());
            assert!(
                matches!(r, Err(Error::Format { .. })),
                "{rel} cut at {cut}: {:?}",
                r.map(|r| r.0)
            );
        }
        assert!(
            decode_bytes(&bytes, &OpenOptions::default()).is_ok(),
            "{rel}"
        );
    }
}

fn write_exr(
    path: &Path,
    w: usize,
    h: usize,
    channels: usize,
    data: &[f32],
) -> hdrtm_io::Result<()> {
    let mut writer: Box<dyn RowWriter> = Box::new(ExrWriter::create(path, w, h, channels)?);
    for row in data.chunks_exact(w * channels) {
        writer.write_row(Row::F32(row))?;
    }
    writer.finish()
}

#[test]
fn writer_round_trips_f32_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    for (channels, w, h) in [(3, 37, 41), (4, 5, 16), (3, 1, 1), (4, 300, 17)] {
        let data: Vec<f32> = (0..w * h * channels)
            .map(|i| match i % 7 {
                0 => f32::MAX,
                1 => -0.0,
                2 => 1.0e-40, // denormal
                3 => f32::INFINITY,
                _ => (i as f32).sin() * 1.0e3,
            })
            .collect();
        let path = tmp.path().join(format!("rt{channels}_{w}x{h}.exr"));
        write_exr(&path, w, h, channels, &data).unwrap();
        let (info, back) = read(&path);
        assert_eq!((info.width, info.height, info.channels), (w, h, channels));
        assert!(
            data.iter()
                .zip(&back)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{channels} {w}×{h}"
        );
        // The exr crate reads it too.
        let (hw, hh, _) = high_level_rgba(&path);
        assert_eq!((hw, hh), (w, h));
    }
}

#[test]
fn writer_rejects_bad_rows_and_leaves_no_file_when_incomplete() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("partial.exr");
    let mut writer: Box<dyn RowWriter> = Box::new(ExrWriter::create(&path, 4, 3, 3).unwrap());
    assert!(matches!(
        writer.write_row(Row::F32(&[0.0; 11])),
        Err(Error::Usage { .. })
    ));
    assert!(matches!(
        writer.write_row(Row::U8(&[0; 12])),
        Err(Error::Usage { .. })
    ));
    writer.write_row(Row::F32(&[1.0; 12])).unwrap();
    assert!(writer.finish().is_err());
    assert!(!path.exists());
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    // Dropped without finishing: nothing either.
    let writer = ExrWriter::create(&path, 4, 3, 3).unwrap();
    drop(writer);
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
    assert!(matches!(
        ExrWriter::create(&path, 0, 3, 3),
        Err(Error::Usage { .. })
    ));
    assert!(matches!(
        ExrWriter::create(&path, 2, 3, 5),
        Err(Error::Usage { .. })
    ));
}

#[test]
fn white_luminance_and_windows_are_reported() {
    use exr::prelude::*;
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("attrs.exr");
    let attributes = LayerAttributes {
        white_luminance: Some(120.0),
        layer_position: Vec2(4, -2),
        ..LayerAttributes::default()
    };
    let layer = Layer::new(
        (6, 5),
        attributes,
        Encoding::UNCOMPRESSED,
        SpecificChannels::rgb(|p: Vec2<usize>| (p.x() as f32, p.y() as f32, 1.0f32)),
    );
    let mut image = Image::from_layer(layer);
    image.attributes.display_window = IntegerBounds::new((0, 0), (16, 8));
    image.write().to_file(&path).unwrap();
    let (info, data) = self::read(&path);
    assert_eq!((info.width, info.height, info.channels), (6, 5, 3));
    assert_eq!(info.luminance_scale, Some(120.0));
    assert_eq!(note(&info, "data window"), Some("(4, -2) – (9, 2)"));
    assert_eq!(note(&info, "display window"), Some("(0, 0) – (15, 7)"));
    // Pixel (x = 2, y = 3) of the data window.
    assert_eq!(&data[(3 * 6 + 2) * 3..][..3], &[2.0, 3.0, 1.0]);
}

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
            let _ = decode_bytes(&bytes, &OpenOptions::default());
            let mut with_magic = vec![0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0];
            with_magic.extend_from_slice(&bytes);
            let _ = decode_bytes(&with_magic, &OpenOptions::default());
        }

        #[test]
        fn corrupted_real_files_never_panic(seed in any::<u64>(), flips in 1usize..24) {
            let files = corpus_files_or_sample(&["exr_compression/comp_zip.exr",
                "exr_compression/comp_b44.exr", "exr_compression/comp_piz.exr",
                "openexr-images/MultiView_Fog.exr", "exr_compression/comp_dwaa_v2.exr",
                "openexr-images/Tiles_GoldenGate.exr"]);
            let mut bytes = std::fs::read(&files[(seed % files.len() as u64) as usize].1).unwrap();
            let mut state = seed | 1;
            for _ in 0..flips {
                state ^= state << 13; state ^= state >> 7; state ^= state << 17;
                let i = (state as usize) % bytes.len().min(if state & 1 == 0 { 4096 } else { usize::MAX });
                bytes[i] = (state >> 32) as u8;
            }
            let _ = decode_bytes(&bytes, &OpenOptions::default());
        }
    }
}

/// Writes a grey chart (one patch per column, values 0.05 to 0.8) whose primaries are
/// Rec. 709's and whose white is D50, so that RGB (v, v, v) is D50 white light.
fn write_d50_chart(path: &Path) {
    use exr::prelude::*;
    let levels = [0.05f32, 0.1, 0.2, 0.4, 0.8];
    let mut image = Image::from_channels(
        (levels.len(), 2),
        SpecificChannels::rgb(|p: Vec2<usize>| {
            let v = levels[p.x()];
            (v, v, v)
        }),
    );
    image.attributes.chromaticities = Some(exr::meta::attribute::Chromaticities {
        red: Vec2(0.64, 0.33),
        green: Vec2(0.30, 0.60),
        blue: Vec2(0.15, 0.06),
        white: Vec2(0.3457, 0.3585),
    });
    image.write().to_file(path).unwrap();
}

/// The D50 chart is neutral grey after Bradford (and CAT02) adaptation to D65, to 1e-3
/// relative (float rounding of the matrices); without adaptation it is warm (red over blue
/// by more than 40 %: D50 white is about (1.12, 0.98, 0.74) in Rec. 709).
#[test]
fn a_d50_chart_maps_to_neutral_grey_with_bradford() {
    use hdrtm_io::color::Adaptation;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d50.exr");
    write_d50_chart(&path);
    for a in [Adaptation::Bradford, Adaptation::Cat02, Adaptation::None] {
        let opts = OpenOptions {
            adaptation: a,
            ..Default::default()
        };
        let (info, px) = read_image(&path, &opts).unwrap();
        let note = note(&info, "chromaticities").unwrap();
        assert!(note.contains(a.name()), "{note}");
        for p in px.chunks_exact(info.channels) {
            let (r, g, b) = (p[0], p[1], p[2]);
            if a == Adaptation::None {
                assert!(r > 1.4 * b, "{a:?}: {p:?}");
            } else {
                assert!(
                    (r - g).abs() <= 1e-3 * g && (b - g).abs() <= 1e-3 * g,
                    "{a:?}: {p:?}"
                );
            }
        }
    }
}

#[test]
fn the_writer_tags_its_chromaticities_and_converts_to_them() {
    let tmp = tempfile::tempdir().unwrap();
    let (w, h) = (6, 2);
    // Linear Rec. 709 values in [0, 1]: primaries, white, greys and mixtures.
    let data: Vec<f32> = (0..w * h * 3)
        .map(|i| ((i * 7919) % 101) as f32 / 100.0)
        .collect();
    for space in [
        hdrtm_io::OutputSpace::Srgb,
        hdrtm_io::OutputSpace::DisplayP3,
        hdrtm_io::OutputSpace::Rec2020,
    ] {
        let path = tmp.path().join(format!("{}.exr", space.name()));
        let mut writer: Box<dyn RowWriter> =
            Box::new(ExrWriter::create_in(&path, w, h, 3, space).unwrap());
        for row in data.chunks_exact(w * 3) {
            writer.write_row(Row::F32(row)).unwrap();
        }
        writer.finish().unwrap();
        // The exr crate reads the attribute: the space's primaries and D65.
        let meta = exr::meta::MetaData::read_from_file(&path, false).unwrap();
        let c = meta.headers[0].shared_attributes.chromaticities.unwrap();
        let p = space.primaries();
        for (got, want) in [
            (c.red, p.red),
            (c.green, p.green),
            (c.blue, p.blue),
            (c.white, p.white),
        ] {
            assert!((f64::from(got.0) - want[0]).abs() < 1e-6, "{space:?}");
            assert!((f64::from(got.1) - want[1]).abs() < 1e-6, "{space:?}");
        }
        // hdrtm's reader converts them back to Rec. 709 (both D65, nothing to adapt): the
        // values written, to f32 rounding of two 3 × 3 products.
        let (_, back) = read(&path);
        for (a, b) in data.iter().zip(&back) {
            assert!((a - b).abs() < 2e-6, "{space:?}: {a} {b}");
        }
        let raw: Vec<f32> = high_level_rgba(&path)
            .2
            .iter()
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        let changed = raw.iter().zip(&data).any(|(a, b)| (a - b).abs() > 1e-3);
        assert_eq!(changed, space != hdrtm_io::OutputSpace::Srgb, "{space:?}");
    }
}
