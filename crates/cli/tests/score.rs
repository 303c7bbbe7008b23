//! `hdrtm score`: the LDR's header is checked against the HDR's size and the decode limits
//! before any pixel is decoded; PNG and JPEG (zune-jpeg) decode to the same luminance.

mod common;
use common::*;
use std::path::Path;
use std::process::Command;

/// A 200×200 HDR scene over three decades (TMQI needs at least 161×161).
fn scene(dir: &Path) -> std::path::PathBuf {
    let (w, h) = (200, 200);
    let mut rgb = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let l = 10f32.powf(3.0 * x as f32 / w as f32 - 1.0);
            let t = 1.0 + 0.3 * ((y as f32 / 7.0).sin() * (x as f32 / 5.0).cos());
            rgb.extend_from_slice(&[l * t, l, l * (2.0 - t)]);
        }
    }
    let p = dir.join("scene.pfm");
    write_pfm(&p, w, h, &rgb);
    p
}

/// A grey 8-bit PNG of `w × h` zeros, written row by row (a few hundred KB for 20000²).
fn zero_png(path: &Path, w: u32, h: u32) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut enc = png::Encoder::new(f, w, h);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Fastest);
    let mut wr = enc.write_header().unwrap();
    let mut s = wr.stream_writer().unwrap();
    let row = vec![0u8; w as usize];
    for _ in 0..h {
        std::io::Write::write_all(&mut s, &row).unwrap();
    }
    s.finish().unwrap();
}

/// Runs `hdrtm score` with its address space limited to `mib` MiB (Linux `ulimit -v`):
/// a decoder that allocates for the claimed size aborts instead of answering.
fn score_limited(hdr: &Path, ldr: &Path, mib: u64) -> std::process::Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v {}; exec \"$0\" score \"$1\" \"$2\"",
            mib * 1024
        ))
        .arg(env!("CARGO_BIN_EXE_hdrtm"))
        .arg(hdr)
        .arg(ldr)
        .output()
        .unwrap()
}

#[test]
fn huge_ldr_headers_are_refused_before_decoding() {
    let dir = tempfile::tempdir().unwrap();
    let hdr = scene(dir.path());

    // 20000 × 20000 zeros: 400 MB of pixels, 2.6 GB as luminance.
    let png = dir.path().join("zeros.png");
    zero_png(&png, 20000, 20000);
    assert!(std::fs::metadata(&png).unwrap().len() < 4 << 20);
    let o = score_limited(&hdr, &png, 512);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("20000"), "{}", stderr(&o));

    // A JPEG whose frame header claims 65535 × 65535.
    let jpg = dir.path().join("small.jpg");
    let o = hdrtm_os([hdr.as_os_str(), "-o".as_ref(), jpg.as_os_str()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut bytes = std::fs::read(&jpg).unwrap();
    let sof = bytes
        .windows(2)
        .position(|m| m == [0xff, 0xc0])
        .expect("baseline SOF0");
    bytes[sof + 5..sof + 9].copy_from_slice(&[0xff, 0xff, 0xff, 0xff]);
    let huge = dir.path().join("huge.jpg");
    std::fs::write(&huge, &bytes).unwrap();
    let o = score_limited(&hdr, &huge, 512);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("65535"), "{}", stderr(&o));

    // An endless stream of zeros is refused by its first bytes.
    if Path::new("/dev/zero").exists() {
        let o = score_limited(&hdr, Path::new("/dev/zero"), 512);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        assert!(stderr(&o).contains("not a PNG or JPEG"), "{}", stderr(&o));
    }
}

#[test]
fn png_and_jpeg_of_the_same_mapping_score_alike() {
    let dir = tempfile::tempdir().unwrap();
    let hdr = scene(dir.path());
    let mut q = Vec::new();
    for name in ["m.png", "m.jpg"] {
        let out = dir.path().join(name);
        let o = hdrtm_os([
            hdr.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "--quality".as_ref(),
            "100".as_ref(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let o = hdrtm_os([
            "score".as_ref(),
            hdr.as_os_str(),
            out.as_os_str(),
            "--json".as_ref(),
        ]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        q.push((j["q"].as_f64().unwrap(), j["ldr_mean"].as_f64().unwrap()));
    }
    let ((qp, mp), (qj, mj)) = (q[0], q[1]);
    assert!(qp > 0.3 && qp <= 1.0, "{q:?}");
    assert!((qp - qj).abs() < 0.01, "PNG {qp} vs JPEG {qj}");
    assert!(
        (mp - mj).abs() < 0.5,
        "mean code value: PNG {mp} vs JPEG {mj}"
    );

    // A header that matches and pixels cut off: an error, not a panic or a partial score.
    let png = std::fs::read(dir.path().join("m.png")).unwrap();
    let cut = dir.path().join("cut.png");
    std::fs::write(&cut, &png[..png.len() / 2]).unwrap();
    let o = hdrtm_os(["score".as_ref(), hdr.as_os_str(), cut.as_os_str()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));

    // `--limits` applies (here the HDR, of the same size, is refused first).
    let ldr = dir.path().join("m.jpg");
    let o = hdrtm_os([
        "score".as_ref(),
        hdr.as_os_str(),
        ldr.as_os_str(),
        "--limits".as_ref(),
        "pixels=10k".as_ref(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("pixel count"), "{}", stderr(&o));
}

/// The fuzz target's limits (`fuzz/fuzz_targets/common.rs`).
fn fuzz_limits() -> hdrtm_io::Limits {
    hdrtm_io::Limits {
        max_width: 1 << 14,
        max_height: 1 << 14,
        max_pixels: 1 << 20,
        max_alloc: 64 << 20,
    }
}

/// Every file of `tests/regressions/ldr/` (hand-made, and what `fuzz/run.sh ldr` finds)
/// through the LDR reader: decoded or refused with a message, never a panic, within 10 s.
#[test]
fn ldr_regressions_never_panic() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/regressions/ldr");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(files.len() >= 6, "{files:?}");
    let mut refused = 0;
    for path in files {
        let bytes = std::fs::read(&path).unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let r = std::panic::catch_unwind(|| {
                hdrtm_cli::ldr::decode_bytes(&bytes, &fuzz_limits())
                    .map(|(w, h, l)| (w, h, l.len()))
                    .map_err(|e| format!("{e:#}"))
            });
            let _ = tx.send(r);
        });
        let name = path.display();
        match rx.recv_timeout(std::time::Duration::from_secs(10)) {
            Ok(Ok(Ok((w, h, n)))) => assert_eq!(w * h, n, "{name}"),
            Ok(Ok(Err(e))) => {
                assert!(!e.is_empty(), "{name}");
                refused += 1;
            }
            Ok(Err(_)) => panic!("{name}: the reader panicked"),
            Err(_) => panic!("{name}: no result within 10 s"),
        }
    }
    // The hand-made ones are all broken or too large.
    assert!(refused >= 6, "{refused} refused");
}
