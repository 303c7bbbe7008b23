//! The file-to-file run on synthetic files: every way of reading gives the same bytes, an
//! estimate re-applied gives the same bytes as estimating, progress reaches its total, and
//! errors name the file.

use hdrtm_core::operators::{Operator, ParamValue};
use hdrtm_io::{OutputOptions, Row};
use hdrtm_pipeline::{Error, Job, Progress};
use std::cell::RefCell;
use std::path::{Path, PathBuf};

/// Writes a `w × h` PFM scene over about five decades of luminance.
fn scene(dir: &Path, w: usize, h: usize) -> PathBuf {
    let path = dir.join(format!("scene-{w}x{h}.pfm"));
    let mut out = hdrtm_io::create_writer(&path, w, h, 3, &OutputOptions::default()).unwrap();
    let mut row = vec![0f32; w * 3];
    for y in 0..h {
        for x in 0..w {
            let l = ((x as f32 / w as f32) * 11.0 - 5.0).exp();
            row[x * 3] = l * (1.0 + 0.1 * (y as f32).sin());
            row[x * 3 + 1] = l * 0.7;
            row[x * 3 + 2] = l * (0.3 + 0.5 * ((x + y) % 7) as f32 / 7.0);
        }
        out.write_row(Row::F32(&row)).unwrap();
    }
    out.finish().unwrap();
    path
}

fn job(input: &Path, output: &Path) -> Job {
    Job::new(input, Some(output.to_path_buf()))
}

/// Runs `input` to `output` with `--streaming` as `stream` says (`None`: auto),
/// `--supersample n` and `bits` bits a sample.
fn run_as(
    input: &Path,
    output: &Path,
    stream: Option<bool>,
    n: usize,
    bits: u8,
) -> hdrtm_pipeline::Report {
    let mut j = job(input, output);
    j.stream = stream;
    j.supersample = n;
    j.out_options.bit_depth = bits;
    hdrtm_pipeline::run(j).unwrap()
}

#[test]
fn memory_and_streaming_write_the_same_bytes_for_every_operator() {
    let dir = tempfile::tempdir().unwrap();
    let src = scene(dir.path(), 61, 43);
    for &op in Operator::ALL {
        let mut outs = Vec::new();
        for stream in [false, true] {
            let dst = dir.path().join(format!("{}-{stream}.png", op.name()));
            let mut j = job(&src, &dst);
            j.operator = op;
            j.stream = Some(stream);
            let r = hdrtm_pipeline::run(j).unwrap();
            assert_eq!(r.operator, op);
            assert_eq!(r.output.as_deref(), Some(dst.as_path()));
            outs.push(std::fs::read(&dst).unwrap());
        }
        assert_eq!(outs[0], outs[1], "{}", op.name());
    }
}

/// Writes a `w × h` RGB OpenEXR with `compression` (the exr crate, as other tools do),
/// scanlines in increasing order, of the pixels `rgb` gives (`x`, `y`), stored as half or
/// float.
fn write_exr(
    path: &Path,
    (w, h): (usize, usize),
    compression: exr::compression::Compression,
    half: bool,
    rgb: impl Sync + Fn(usize, usize) -> [f32; 3],
) {
    use exr::prelude::*;
    let encoding = Encoding {
        compression,
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    };
    let at = |p: Vec2<usize>| rgb(p.x(), p.y());
    let written = if half {
        let channels = SpecificChannels::rgb(|p| at(p).map(f16::from_f32).into());
        Image::from_encoded_channels((w, h), encoding, channels)
            .write()
            .to_file(path)
    } else {
        let channels = SpecificChannels::rgb(|p| at(p).into());
        Image::from_encoded_channels((w, h), encoding, channels)
            .write()
            .to_file(path)
    };
    written.unwrap();
}

/// A `w × h` half-float OpenEXR with `compression`, fine texture over five decades.
fn exr_scene(
    dir: &Path,
    w: usize,
    h: usize,
    compression: exr::compression::Compression,
) -> PathBuf {
    exr_scene_of(dir, (w, h), compression, true)
}

/// [`exr_scene`] as half, or as float with values a half cannot hold (above 65504, below its
/// smallest normal, and between its steps: 1e-6 to 3e5 across), so that it can never be held
/// as `f16`. Rippled down the rows, so that every row differs.
fn exr_scene_of(
    dir: &Path,
    (w, h): (usize, usize),
    compression: exr::compression::Compression,
    half: bool,
) -> PathBuf {
    let path = dir.join(format!("scene-{w}x{h}-{compression:?}-{half}.exr"));
    let (span, low, green) = if half {
        (11.0, 5.0, 0.7)
    } else {
        (26.0, 13.8, 0.7001)
    };
    write_exr(&path, (w, h), compression, half, |x, y| {
        let l = ((x as f32 / w as f32) * span - low).exp()
            * (1.0 + 0.3 * (x as f32 * 0.7 + y as f32 * 1.3).sin());
        [l, l * green, l * (0.3 + 0.1 * ((x + y) % 7) as f32)]
    });
    path
}

#[test]
fn the_held_picture_maps_as_streaming_does_at_16_bits_and_supersampled() {
    // Pass 2 maps the held `f16` rows on the mapping threads and gives their memory back
    // block by block: a page released too early would map as zeros.
    use exr::compression::Compression;
    let dir = tempfile::tempdir().unwrap();
    let src = exr_scene(dir.path(), 1602, 1402, Compression::PIZ);
    for (n, bits, ext) in [(2, 8, "png"), (1, 16, "png"), (1, 8, "pfm")] {
        let mut outs = Vec::new();
        for stream in [None, Some(true)] {
            let dst = dir.path().join(format!("out-{n}-{bits}-{stream:?}.{ext}"));
            let r = run_as(&src, &dst, stream, n, bits);
            assert_eq!(r.held_half, stream.is_none(), "{n} {bits} {ext}");
            outs.push((std::fs::read(&dst).unwrap(), r.pixels));
        }
        assert!(
            outs[0] == outs[1],
            "{n} {bits} {ext}: the held image maps otherwise"
        );
    }
}

#[test]
fn a_costly_half_exr_is_decoded_once_and_maps_to_the_same_bytes_as_streaming() {
    use exr::compression::Compression;
    let dir = tempfile::tempdir().unwrap();
    // Above the 2-megapixel streaming threshold, under the f16 budget.
    let (w, h) = (1600, 1400);
    for compression in [
        Compression::PIZ,
        Compression::PXR24,
        Compression::B44,
        Compression::ZIP16,
        Compression::ZIP1,
        Compression::RLE,
    ] {
        let src = exr_scene(dir.path(), w, h, compression);
        let (once, twice) = (dir.path().join("once.png"), dir.path().join("twice.png"));
        let auto = hdrtm_pipeline::run(job(&src, &once)).unwrap();
        let mut j = job(&src, &twice);
        j.stream = Some(true);
        let streamed = hdrtm_pipeline::run(j).unwrap();
        // RLE is cheap: it streams and decodes twice.
        let costly = compression != Compression::RLE;
        assert_eq!(auto.held_half, costly, "{compression:?}");
        assert_eq!(auto.streamed, !costly, "{compression:?}");
        assert!(!streamed.held_half && streamed.streamed && streamed.passes == 2);
        assert_eq!(auto.estimate, streamed.estimate, "{compression:?}");
        assert_eq!(auto.pixels, streamed.pixels, "{compression:?}");
        let (a, b) = (
            std::fs::read(&once).unwrap(),
            std::fs::read(&twice).unwrap(),
        );
        assert!(
            a == b,
            "{compression:?}: the held image maps to other bytes"
        );
    }
}

#[test]
fn a_costly_float_exr_holds_its_first_rows_and_maps_to_the_same_bytes_as_streaming() {
    // Pass 1 keeps the first rows (whole blocks of pass 2, within the budget) and pass 2
    // skips them in the file: a block held short, held twice or skipped wrongly, a held
    // block reused as the reader's buffer before it is mapped, or a row lost at the seam,
    // maps to other bytes than decoding every row twice. The edges (the seam, the last
    // rows) are where such errors gather, and the whole outputs are compared.
    use exr::compression::Compression;
    let dir = tempfile::tempdir().unwrap();
    // 46 MB of f32: partly held, on chunk boundaries (ZIPS: not held). 25 MB: all held.
    // Rows of 131 076 values (a block of pass 2 is one row): 63 of 70 rows held (62
    // supersampled), so that the seam lies inside a chunk of 16 (ZIP) or 32 (PIZ) lines.
    // All above 2 megapixels (they stream).
    for (w, h, compression) in [
        (1600, 2400, Compression::ZIP16),
        (1600, 2400, Compression::ZIP1),
        (1600, 2400, Compression::PIZ),
        (1500, 1400, Compression::ZIP16),
        (43_692, 70, Compression::ZIP16),
        (43_692, 70, Compression::PIZ),
    ] {
        let src = exr_scene_of(dir.path(), (w, h), compression, false);
        for (n, bits, ext) in [(1, 8, "png"), (2, 16, "png"), (1, 8, "pfm")] {
            let what = format!("{w}x{h} {compression:?} {n} {bits} {ext}");
            let mut outs = Vec::new();
            for stream in [None, Some(true)] {
                let dst = dir.path().join(format!("out-{stream:?}.{ext}"));
                let r = run_as(&src, &dst, stream, n, bits);
                assert!(r.streamed && r.passes == 2 && !r.held_half, "{what}");
                if stream.is_some() {
                    assert_eq!(r.held_rows, 0, "{what}: streaming was asked for");
                } else if compression == Compression::ZIP1 {
                    // Pass 1 decodes one one-line chunk in ten: nothing to save.
                    assert_eq!(r.held_rows, 0, "{what}: one-line chunks");
                } else if w * h * 12 <= hdrtm_pipeline::ROWS_BUDGET as usize {
                    assert_eq!(r.held_rows, h, "{what}");
                } else {
                    let budget = hdrtm_pipeline::ROWS_BUDGET as usize / (w * 12);
                    assert!(r.held_rows > budget / 2 && r.held_rows <= budget, "{what}");
                    assert_eq!(r.held_rows % n, 0, "{what}: a subpixel group split");
                    if w == 43_692 {
                        assert_eq!(r.held_rows, 64 - n, "{what}");
                    }
                }
                outs.push((std::fs::read(&dst).unwrap(), r.pixels, r.estimate));
            }
            assert!(outs[0] == outs[1], "{what}: the held rows map otherwise");
        }
    }
}

#[test]
fn a_reapplied_estimate_gives_the_same_bytes_in_one_streamed_pass() {
    let dir = tempfile::tempdir().unwrap();
    let src = scene(dir.path(), 64, 40);
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    let plain = hdrtm_pipeline::run(job(&src, &a)).unwrap();
    let est = hdrtm_pipeline::estimate_file(&src, &plain.params, &Default::default()).unwrap();
    assert_eq!(est, plain.estimate);
    let mut j = job(&src, &b);
    j.estimate = Some(est);
    j.stream = Some(true);
    let again = hdrtm_pipeline::run(j).unwrap();
    assert!(again.streamed);
    assert_eq!(again.passes, 1);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn progress_rises_to_its_total_over_both_passes() {
    let dir = tempfile::tempdir().unwrap();
    let src = scene(dir.path(), 40, 300);
    let seen = RefCell::new(Vec::<Progress>::new());
    let mut j = job(&src, &dir.path().join("p.png"));
    j.stream = Some(true);
    hdrtm_pipeline::run_with_progress(j, &|p| seen.borrow_mut().push(p)).unwrap();
    let seen = seen.into_inner();
    assert!(seen.iter().all(|p| p.total == 600 && p.done <= p.total));
    assert!(seen.windows(2).all(|w| w[0].done <= w[1].done));
    assert_eq!(seen.last().map(|p| p.done), Some(600));
}

#[test]
fn supersampling_averages_blocks_and_refuses_what_it_cannot_do() {
    let dir = tempfile::tempdir().unwrap();
    let src = scene(dir.path(), 64, 40);
    let dst = dir.path().join("s.pfm");
    let mut j = job(&src, &dst);
    j.supersample = 4;
    hdrtm_pipeline::run(j).unwrap();
    let (info, _) = hdrtm_io::read_image(&dst, &Default::default()).unwrap();
    assert_eq!((info.width, info.height), (16, 10));

    let out = dir.path().join("never.png");
    let mut j = job(&src, &out);
    j.supersample = 3;
    let e = hdrtm_pipeline::run(j).unwrap_err();
    assert!(matches!(e, Error::Usage { .. }), "{e:?}");
    assert!(e.to_string().starts_with(&src.display().to_string()), "{e}");
    assert!(e
        .to_string()
        .contains("64×40 is not divisible by --supersample 3"));

    for stream in [false, true] {
        let mut j = job(&src, &out);
        j.supersample = 3;
        j.operator = Operator::Drago2003;
        j.stream = Some(stream);
        let e = hdrtm_pipeline::run(j).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "{}: 64×40 is not divisible by --supersample 3 (the input must hold whole 3×3 blocks of subpixels)",
                src.display()
            )
        );
    }
    assert!(!out.exists());
}

/// The `w × h × 3` float samples of `path`.
fn floats(path: &Path) -> (usize, usize, Vec<f32>) {
    let (info, data) = hdrtm_io::read_image(path, &Default::default()).unwrap();
    assert_eq!(info.channels, 3);
    (info.width, info.height, data)
}

#[test]
fn every_operator_supersamples_by_averaging_its_full_resolution_map() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (60, 42);
    let src = scene(dir.path(), w, h);
    for &op in Operator::ALL {
        let full = dir.path().join(format!("{}-1.pfm", op.name()));
        let mut j = job(&src, &full);
        j.operator = op;
        hdrtm_pipeline::run(j).unwrap();
        let (_, _, one) = floats(&full);
        for n in [2, 3] {
            let mut outs = Vec::new();
            for stream in [false, true] {
                let dst = dir.path().join(format!("{}-{n}-{stream}.png", op.name()));
                let mut j = job(&src, &dst);
                j.operator = op;
                j.supersample = n;
                j.stream = Some(stream);
                hdrtm_pipeline::run(j).unwrap();
                outs.push(std::fs::read(&dst).unwrap());
            }
            assert_eq!(outs[0], outs[1], "{} n={n}", op.name());

            let dst = dir.path().join(format!("{}-{n}.pfm", op.name()));
            let mut j = job(&src, &dst);
            j.operator = op;
            j.supersample = n;
            hdrtm_pipeline::run(j).unwrap();
            let (ow, oh, ss) = floats(&dst);
            assert_eq!((ow, oh), (w / n, h / n), "{}", op.name());
            for (i, &got) in ss.iter().enumerate() {
                let (x, y, k) = (i / 3 % ow, i / 3 / ow, i % 3);
                let mut sum = 0f64;
                for dy in 0..n {
                    for dx in 0..n {
                        sum += f64::from(one[((y * n + dy) * w + x * n + dx) * 3 + k]);
                    }
                }
                let want = sum / (n * n) as f64;
                assert!(
                    (f64::from(got) - want).abs() < 1e-6,
                    "{} n={n} ({x}, {y}, {k}): {got} vs {want}",
                    op.name()
                );
            }
        }
    }
}

#[test]
fn operator_params_reach_the_operator() {
    let dir = tempfile::tempdir().unwrap();
    let src = scene(dir.path(), 32, 24);
    let mut outs = Vec::new();
    for key in [0.09, 0.36] {
        let dst = dir.path().join(format!("{key}.png"));
        let mut j = job(&src, &dst);
        j.operator = Operator::Reinhard2002;
        j.op_params
            .set(Operator::Reinhard2002, "key", ParamValue::Number(key))
            .unwrap();
        let r = hdrtm_pipeline::run(j).unwrap();
        assert_eq!(
            r.op_settings.get(Operator::Reinhard2002, "key"),
            Some(ParamValue::Number(key))
        );
        outs.push(std::fs::read(&dst).unwrap());
    }
    assert_ne!(outs[0], outs[1]);
}

#[test]
fn errors_name_the_file_and_keep_the_os_error() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.hdr");
    let e = hdrtm_pipeline::run(job(&missing, &dir.path().join("o.png"))).unwrap_err();
    assert_eq!(
        e.io_error().map(std::io::Error::kind),
        Some(std::io::ErrorKind::NotFound)
    );
    assert!(
        e.to_string().contains(&missing.display().to_string()),
        "{e}"
    );

    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"params\": 3}").unwrap();
    let e = hdrtm_pipeline::read_params_file(&bad).unwrap_err();
    assert!(matches!(e, Error::ParamsFile { .. }));
    assert!(
        e.to_string()
            .starts_with(&format!("{}: in \"params\"", bad.display())),
        "{e}"
    );
}

#[test]
fn a_params_file_of_a_report_fixes_its_estimate() {
    let dir = tempfile::tempdir().unwrap();
    let src = scene(dir.path(), 32, 24);
    let r = hdrtm_pipeline::run(Job::new(&src, None)).unwrap();
    assert!(r.output.is_none() && r.pixels.is_none());
    let file = dir.path().join("p.json");
    let text = serde_json::json!({"params": r.params, "estimate": r.estimate}).to_string();
    std::fs::write(&file, text).unwrap();
    let p = hdrtm_pipeline::read_params_file(&file).unwrap();
    assert_eq!(p, r.estimate.fixed_params(&r.params));
    assert_eq!(p.adaptation, Some(r.estimate.adaptation));
}

/// The decoded samples of an 8-bit or 16-bit PNG written by a run (decoded by the png crate,
/// not by hdrtm).
fn png_samples(path: &Path) -> (usize, usize, Vec<u16>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let bytes = &buf[..info.buffer_size()];
    let samples = match info.bit_depth {
        png::BitDepth::Eight => bytes.iter().map(|&b| u16::from(b)).collect(),
        png::BitDepth::Sixteen => bytes
            .chunks_exact(2)
            .map(|b| u16::from_be_bytes([b[0], b[1]]))
            .collect(),
        d => panic!("unexpected depth {d:?}"),
    };
    (info.width as usize, info.height as usize, samples)
}

#[test]
fn an_image_in_memory_maps_as_the_file_run_for_every_operator_and_sample_type() {
    use hdrtm_core::{ImageView, Mapped, Params, SampleKind};
    use hdrtm_pipeline::{map_image, Mapping};
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (48, 30);
    let src = scene(dir.path(), w, h);
    let (_, _, data) = floats(&src);
    // The same pixels in a strided buffer (two spare values after every row).
    let stride = w * 3 + 2;
    let mut strided = vec![f32::NAN; h * stride];
    for y in 0..h {
        strided[y * stride..y * stride + w * 3].copy_from_slice(&data[y * w * 3..(y + 1) * w * 3]);
    }
    let params = Params::default();
    let op_params = Default::default();
    for &op in Operator::ALL {
        for n in [1, 2] {
            for (kind, ext, depth) in [
                (SampleKind::U8, "png", 8),
                (SampleKind::U16, "png", 16),
                (SampleKind::F32, "pfm", 0),
            ] {
                let dst = dir.path().join(format!("{}-{n}-{depth}.{ext}", op.name()));
                let mut j = job(&src, &dst);
                j.operator = op;
                j.supersample = n;
                j.out_options.bit_depth = if depth == 16 { 16 } else { 8 };
                let report = hdrtm_pipeline::run(j).unwrap();
                let mut m = Mapping::new(op, &params, &op_params);
                m.supersample = n;
                m.kind = kind;
                let packed = ImageView::new(&data, w, h, 3).unwrap();
                let views = [
                    packed,
                    ImageView::with_stride(&strided, w, h, 3, stride).unwrap(),
                ];
                for view in views {
                    let got = map_image(&view, &m).unwrap();
                    let what = format!("{} n={n} {kind:?}", op.name());
                    assert_eq!(
                        (got.width, got.height, got.channels),
                        (w / n, h / n, 3),
                        "{what}"
                    );
                    assert_eq!(got.estimate, report.estimate, "{what}");
                    match (&got.data, kind) {
                        (Mapped::F32(v), SampleKind::F32) => {
                            let (_, _, file) = floats(&dst);
                            assert_eq!(v, &file, "{what}");
                        }
                        (Mapped::U8(v), SampleKind::U8) => {
                            let (_, _, file) = png_samples(&dst);
                            let v: Vec<u16> = v.iter().map(|&b| u16::from(b)).collect();
                            assert_eq!(v, file, "{what}");
                        }
                        (Mapped::U16(v), SampleKind::U16) => {
                            let (_, _, file) = png_samples(&dst);
                            assert_eq!(v, &file, "{what}");
                        }
                        _ => panic!("{what}: wrong sample type"),
                    }
                }
            }
        }
    }
}

#[test]
fn writing_an_image_in_memory_checks_its_sample_type_and_length() {
    let dir = tempfile::tempdir().unwrap();
    let opts = OutputOptions::default();
    let png = dir.path().join("a.png");
    let pixels = vec![7u8; 4 * 3 * 3];
    hdrtm_pipeline::write_image(&png, Row::U8(&pixels), 4, 3, 3, &opts).unwrap();
    assert_eq!(png_samples(&png), (4, 3, vec![7; 36]));
    let floats = vec![0.5f32; 36];
    let e = hdrtm_pipeline::write_image(&png, Row::F32(&floats), 4, 3, 3, &opts).unwrap_err();
    assert!(
        e.to_string().contains("a.png") && e.to_string().contains("uint8"),
        "{e}"
    );
    let e = hdrtm_pipeline::write_image(&png, Row::U8(&pixels[1..]), 4, 3, 3, &opts).unwrap_err();
    assert!(e.to_string().contains("35 samples"), "{e}");
    // The refused writes left the first file as it was.
    assert_eq!(png_samples(&png), (4, 3, vec![7; 36]));
    let pfm = dir.path().join("a.pfm");
    hdrtm_pipeline::write_image(&pfm, Row::F32(&floats), 4, 3, 3, &opts).unwrap();
    assert_eq!(floats, self::floats(&pfm).2);
}
