//! `--output-space`, `--gain-map` and `--chromatic-adaptation` from the command line: what
//! the files carry, and the refusals. (LittleCMS and libultrahdr read these files in the
//! Python tests, crates/python/tests/test_color.py.)

mod common;
use common::*;
use std::path::{Path, PathBuf};

/// A 48 × 16 PFM over six decades along x (its brightest columns clip in SDR), its rows
/// alternately warm grey and saturated orange.
fn ramp(dir: &Path) -> PathBuf {
    let (w, h) = (48, 16);
    let mut rgb = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let l = 10f32.powf(6.0 * x as f32 / (w - 1) as f32 - 2.0);
            let tint = if y % 2 == 0 {
                [1.0, 0.9, 0.7]
            } else {
                [1.0, 0.3, 0.05]
            };
            rgb.extend(tint.map(|t| t * l));
        }
    }
    let p = dir.join("ramp.pfm");
    write_pfm(&p, w, h, &rgb);
    p
}

fn ok(args: &[&str]) {
    let o = hdrtm(args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
}

/// The chunk types of a PNG, in order.
fn png_chunks(bytes: &[u8]) -> Vec<String> {
    let mut at = 8;
    let mut out = Vec::new();
    while at + 8 <= bytes.len() {
        let len = u32::from_be_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
        out.push(String::from_utf8_lossy(&bytes[at + 4..at + 8]).into_owned());
        at += 12 + len;
    }
    out
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

#[test]
fn png_and_jpeg_outputs_carry_their_space() {
    let dir = tempfile::tempdir().unwrap();
    let src = ramp(dir.path());
    let s = |name: &str| dir.path().join(name).to_string_lossy().into_owned();
    let input = src.to_str().unwrap();
    ok(&[input, "-o", &s("s.png")]);
    ok(&[input, "-o", &s("p3.png"), "--output-space", "display-p3"]);
    ok(&[
        input,
        "-o",
        &s("2020.png"),
        "--output-space",
        "rec2020",
        "--bit-depth",
        "16",
    ]);
    ok(&[input, "-o", &s("s.jpg")]);
    ok(&[input, "-o", &s("p3.jpg"), "--output-space", "display-p3"]);

    let chunks = png_chunks(&std::fs::read(s("s.png")).unwrap());
    assert_eq!(&chunks[..4], ["IHDR", "sRGB", "gAMA", "cHRM"], "{chunks:?}");
    for (f, cicp) in [("p3.png", [12u8, 13, 0, 1]), ("2020.png", [9, 1, 0, 1])] {
        let bytes = std::fs::read(s(f)).unwrap();
        let chunks = png_chunks(&bytes);
        assert_eq!(&chunks[..3], ["IHDR", "iCCP", "cICP"], "{f}: {chunks:?}");
        let at = find(&bytes, b"cICP").unwrap();
        assert_eq!(bytes[at + 4..at + 8], cicp);
    }
    for (f, desc) in [("s.jpg", "sRGB IEC61966-2.1"), ("p3.jpg", "Display P3")] {
        let bytes = std::fs::read(s(f)).unwrap();
        assert!(find(&bytes, b"ICC_PROFILE\0\x01\x01").is_some(), "{f}");
        // The profile's description tag holds its name in UTF-16BE (mluc).
        let utf16: Vec<u8> = desc.encode_utf16().flat_map(|c| c.to_be_bytes()).collect();
        assert!(find(&bytes, &utf16).is_some(), "{f}: no '{desc}'");
    }
    // The P3 file holds other code values for the same colours (the saturated orange's
    // red is lower in P3's wider primaries).
    let (_, _, _, _, a) = read_png(&dir.path().join("s.png"));
    let (_, _, _, _, b) = read_png(&dir.path().join("p3.png"));
    assert_eq!(a.len(), b.len());
    assert!(a.iter().zip(&b).any(|(x, y)| x.abs_diff(*y) > 3));
}

#[test]
fn the_gain_map_primary_is_the_plain_jpeg() {
    let dir = tempfile::tempdir().unwrap();
    let src = ramp(dir.path());
    let input = src.to_str().unwrap();
    let plain = dir.path().join("plain.jpg");
    let gm = dir.path().join("gm.jpg");
    ok(&[input, "-o", plain.to_str().unwrap()]);
    ok(&[
        input,
        "-o",
        gm.to_str().unwrap(),
        "--gain-map",
        "--hdr-headroom",
        "2",
    ]);
    let (p, g) = (std::fs::read(&plain).unwrap(), std::fs::read(&gm).unwrap());
    // From the start of the scan to EOI the primary is byte for byte the plain JPEG.
    let scan = |b: &[u8]| {
        let s = find(b, b"\xff\xda").unwrap();
        let e = s + find(&b[s..], b"\xff\xd9").unwrap();
        b[s..e + 2].to_vec()
    };
    assert_eq!(scan(&p), scan(&g));
    // A second JPEG follows, with the hdrgm metadata of a 2-stop rendition.
    let second = find(&g[2..], b"\xff\xd8\xff").unwrap() + 2;
    let meta = String::from_utf8_lossy(&g[second..]);
    assert!(
        meta.contains("hdrgm:HDRCapacityMax=\"2.000000\""),
        "{meta:.400}"
    );
    assert!(find(&g[second..], b"urn:iso:std:iso:ts:21496:-1\0").is_some());
    assert!(find(&g[..second], b"MPF\0").is_some());
}

#[test]
fn gain_map_refusals_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let src = ramp(dir.path());
    let input = src.to_str().unwrap();
    let png = dir.path().join("x.png");
    let jpg = dir.path().join("x.jpg");
    for (args, says) in [
        (
            vec![input, "-o", png.to_str().unwrap(), "--gain-map"],
            "JPEG",
        ),
        (
            vec![
                input,
                "-o",
                jpg.to_str().unwrap(),
                "--gain-map",
                "--output-space",
                "display-p3",
            ],
            "sRGB",
        ),
        (
            vec![
                input,
                "-o",
                jpg.to_str().unwrap(),
                "--gain-map",
                "--operator",
                "reinhard2002",
            ],
            "default operator",
        ),
        (
            vec![input, "-o", jpg.to_str().unwrap(), "--hdr-headroom", "2"],
            "--gain-map",
        ),
        (
            vec![
                input,
                "-o",
                jpg.to_str().unwrap(),
                "--gain-map",
                "--hdr-headroom",
                "9",
            ],
            "0.5 to 6",
        ),
    ] {
        let o = hdrtm(&args);
        assert!(!o.status.success(), "{args:?}");
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
    }
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "only the input"
    );
}
