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
            "--gain-map or --output-space rec2100",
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

#[test]
fn hdr_outputs_are_16_bit_png_with_cicp_and_a_profile() {
    let dir = tempfile::tempdir().unwrap();
    let src = ramp(dir.path());
    let input = src.to_str().unwrap();
    for (space, transfer) in [("rec2100-pq", 16u8), ("rec2100-hlg", 18)] {
        let out = dir.path().join(format!("{space}.png"));
        ok(&[input, "-o", out.to_str().unwrap(), "--output-space", space]);
        let bytes = std::fs::read(&out).unwrap();
        let chunks = png_chunks(&bytes);
        let (icc, cicp, idat) = ["iCCP", "cICP", "IDAT"]
            .map(|c| chunks.iter().position(|x| x == c).unwrap_or(usize::MAX))
            .into();
        assert!(icc < idat && cicp < idat, "{space}: {chunks:?}");
        let at = find(&bytes, b"cICP").unwrap();
        assert_eq!(bytes[at + 4..at + 8], [9, transfer, 0, 1], "{space}");
        // 16 bits whatever --bit-depth says; the ramp's top (far above SDR white) is near
        // the 8 × 203 cd/m² peak of the default 3 stops: PQ 0.80 (1591 cd/m²), while HLG
        // caps the headroom at 2.3 stops, its 1000 cd/m² display's peak (HLG 1.0).
        let (w, h, ch, depth, px) = read_png(&out);
        assert_eq!((w, h, ch, depth), (48, 16, 3, 16), "{space}");
        let top = f64::from(*px.iter().max().unwrap()) / 65535.0;
        let want = if transfer == 16 { 0.80 } else { 1.0 };
        assert!((top - want).abs() < 0.01, "{space}: {top}");
    }
}

#[test]
fn hdr_output_refusals_leave_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let src = ramp(dir.path());
    let input = src.to_str().unwrap();
    let s = |name: &str| dir.path().join(name).to_string_lossy().into_owned();
    for (args, says) in [
        (
            vec![input.to_owned(), "-o".into(), s("x.jpg")],
            "writes 16-bit PNG",
        ),
        (
            vec![input.to_owned(), "-o".into(), s("x.exr")],
            "writes 16-bit PNG",
        ),
        (
            vec![
                input.to_owned(),
                "-o".into(),
                s("x.png"),
                "--operator".into(),
                "reinhard2002".into(),
            ],
            "default operator",
        ),
        (
            vec![
                input.to_owned(),
                "-o".into(),
                s("x.png"),
                "--supersample".into(),
                "2".into(),
            ],
            "--supersample",
        ),
    ] {
        let mut a: Vec<&str> = args.iter().map(String::as_str).collect();
        a.extend(["--output-space", "rec2100-pq"]);
        let o = hdrtm(&a);
        assert!(!o.status.success(), "{a:?}");
        assert!(stderr(&o).contains(says), "{a:?}: {}", stderr(&o));
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn float_outputs_say_their_space_or_refuse_another() {
    let dir = tempfile::tempdir().unwrap();
    let src = ramp(dir.path());
    let input = src.to_str().unwrap();
    let exr = dir.path().join("p3.exr");
    ok(&[
        input,
        "-o",
        exr.to_str().unwrap(),
        "--output-space",
        "display-p3",
    ]);
    let bytes = std::fs::read(&exr).unwrap();
    // The chromaticities attribute: its name, its type and 8 floats, the first Display P3's
    // red x.
    let at = find(&bytes, b"chromaticities\0chromaticities\0").unwrap() + 30;
    let red_x = f32::from_le_bytes(bytes[at + 4..at + 8].try_into().unwrap());
    assert!((red_x - 0.680).abs() < 1e-6, "{red_x}");
    for ext in ["pfm", "hdr"] {
        let out = dir.path().join(format!("x.{ext}"));
        let o = hdrtm(&[
            input,
            "-o",
            out.to_str().unwrap(),
            "--output-space",
            "rec2020",
        ]);
        assert!(!o.status.success());
        assert!(
            stderr(&o).contains("cannot record another space"),
            "{}",
            stderr(&o)
        );
        assert!(!out.exists());
    }
}

#[test]
fn chromatic_adaptation_applies_to_rgbe_primaries() {
    let dir = tempfile::tempdir().unwrap();
    // A D50-white RGBE file (Rec. 709 primaries, D50 white): grey patches a stop apart,
    // flat scanlines (narrower than 8 pixels).
    let src = dir.path().join("d50.hdr");
    let mut v = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nPRIMARIES= 0.64 0.33 0.30 0.60 0.15 0.06 0.3457 0.3585\n\n-Y 1 +X 6\n".to_vec();
    for e in [129, 128, 127, 126, 125, 124] {
        v.extend([128, 128, 128, e]);
    }
    std::fs::write(&src, v).unwrap();
    let input = src.to_str().unwrap();
    let (bradford, none) = (dir.path().join("b.png"), dir.path().join("n.png"));
    // A white far above the patches (1 = 179 cd/m²), so that none clips.
    ok(&[input, "-o", bradford.to_str().unwrap(), "--white", "2000"]);
    ok(&[
        input,
        "-o",
        none.to_str().unwrap(),
        "--white",
        "2000",
        "--chromatic-adaptation",
        "none",
    ]);
    let (.., b) = read_png(&bradford);
    let (.., n) = read_png(&none);
    let mut warm = 0;
    for (pb, pn) in b.chunks_exact(3).zip(n.chunks_exact(3)) {
        // Bradford: neutral grey (within one level); none: warm (red over blue) where the
        // patch is not clipped to white.
        assert!(
            pb.iter().max().unwrap() - pb.iter().min().unwrap() <= 1,
            "{pb:?}"
        );
        if pn[0] < 255 {
            assert!(pn[0] > pn[2] + 5, "{pn:?}");
            warm += 1;
        }
    }
    assert!(warm >= 4, "{n:?}");
}

/// Writes linear Rec. 709 `rgb` (w × h) as an OpenEXR file in Display P3 (its values
/// converted by the writer's matrix, negative ones kept: P3 colours outside Rec. 709 are
/// given as the Rec. 709 values that reach them), tagged with P3's chromaticities.
fn write_p3_exr(path: &Path, w: usize, h: usize, rgb: &[f32]) {
    use hdrtm_io::RowWriter;
    let mut wr: Box<dyn RowWriter> = Box::new(
        hdrtm_io::exr::ExrWriter::create_in(path, w, h, 3, hdrtm_io::OutputSpace::DisplayP3)
            .unwrap(),
    );
    for row in rgb.chunks_exact(w * 3) {
        wr.write_row(hdrtm_io::Row::F32(row)).unwrap();
    }
    wr.finish().unwrap();
}

/// Linear Rec. 709 of P3 (1, 0, 0), (0, 1, 0) and (0, 0, 1) (P3 → XYZ → Rec. 709, D65).
const P3_PRIMARIES_IN_709: [[f32; 3]; 3] = [
    [1.224_94, -0.042_057, -0.019_638],
    [-0.224_940, 1.042_057, -0.078_636],
    [0.0, 0.0, 1.098_274],
];

/// `p3.exr` in `dir`, `w × h` (w = 24): the left half a greyscale ramp over four decades,
/// the right half P3's red, green and blue at a moderate level, in vertical bands of 4.
fn p3_bands(dir: &Path, w: usize, h: usize) -> PathBuf {
    let mut rgb = Vec::with_capacity(w * h * 3);
    for _y in 0..h {
        for x in 0..w {
            if x < 12 {
                let l = 10f32.powf(4.0 * x as f32 / 11.0 - 2.0);
                rgb.extend([l; 3]);
            } else {
                rgb.extend(P3_PRIMARIES_IN_709[(x - 12) / 4].map(|c| 0.3 * c));
            }
        }
    }
    let src = dir.join("p3.exr");
    write_p3_exr(&src, w, h, &rgb);
    src
}

#[test]
fn a_wide_gamut_input_keeps_its_colours_through_the_mapping() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (24, 8);
    let src = p3_bands(dir.path(), w, h);
    let input = src.to_str().unwrap();
    let out = |name: &str, extra: &[&str]| {
        let p = dir.path().join(name);
        let mut args = vec![input, "-o", p.to_str().unwrap()];
        args.extend(extra);
        ok(&args);
        read_png(&p).4
    };
    let wide_p3 = out("wide-p3.png", &["--output-space", "display-p3"]);
    let clip_p3 = out(
        "clip-p3.png",
        &["--output-space", "display-p3", "--working-space", "rec709"],
    );
    // P3's pure red stays pure red in a P3 output when mapped in the wide working space;
    // clipped to Rec. 709 first, it comes out as sRGB red, which has green and blue in P3.
    let at = |px: &[u16], x: usize, y: usize| -> [u16; 3] {
        let i = (y * w + x) * 3;
        [px[i], px[i + 1], px[i + 2]]
    };
    for y in 0..h {
        for x in 12..16 {
            let (a, b) = (at(&wide_p3, x, y), at(&clip_p3, x, y));
            assert!(a[0] > 100 && a[1] <= 2 && a[2] <= 2, "wide {a:?}");
            assert!(b[1] >= 20 && b[2] >= 15, "clipped first {b:?}");
        }
        // P3 green: no red or blue in P3 either way round.
        for x in 16..20 {
            let a = at(&wide_p3, x, y);
            assert!(a[1] > 100 && a[0] <= 2 && a[2] <= 2, "wide green {a:?}");
        }
    }
    // The greys are the same in both, within a level (the luminance weights carry over).
    for y in 0..h {
        for x in 0..12 {
            let (a, b) = (at(&wide_p3, x, y), at(&clip_p3, x, y));
            for c in 0..3 {
                assert!(a[c].abs_diff(b[c]) <= 1, "grey at {x}: {a:?} vs {b:?}");
                assert!(a[c].abs_diff(a[0]) <= 1, "not neutral at {x}: {a:?}");
            }
        }
    }
    // The default sRGB output brings P3 red into sRGB toward grey of its luminance: red
    // dominates, and the 8-bit values are valid in every channel.
    let wide_srgb = out("wide.png", &[]);
    for y in 0..h {
        let a = at(&wide_srgb, 13, y);
        assert!(a[0] > a[1] + 60 && a[0] > a[2] + 60, "{a:?}");
    }
    // An estimate-only run estimates as the mapping run does (in the wide working space).
    let json = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec![input, "--json"];
        args.extend(extra);
        let o = hdrtm(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let png = dir.path().join("j.png");
    let (alone, mapped) = (json(&[]), json(&["-o", png.to_str().unwrap()]));
    assert_eq!(alone["estimate"], mapped["estimate"]);
    let clipped_first = json(&["--working-space", "rec709"]);
    assert_ne!(
        alone["estimate"]["adaptation"],
        clipped_first["estimate"]["adaptation"]
    );
    // -v says which working space was used.
    let o = hdrtm(&[
        input,
        "-o",
        dir.path().join("v.png").to_str().unwrap(),
        "-v",
    ]);
    let said = format!("{}{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    assert!(said.contains("Rec.2020, the wide working space"), "{said}");
}

#[test]
fn gamut_mappings_agree_inside_and_compress_keeps_saturated_steps() {
    // Each row a ramp from grey to one of P3's primaries (64 steps of saturation, the same
    // P3 level), in a P3 file: the steps near the end leave sRGB. Into sRGB, 'toward-grey'
    // (default), 'compress' and 'clip' must agree on the greys and the pale colours, and
    // 'compress' must keep more of the saturated steps apart.
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (64, 6);
    let mut rgb = Vec::with_capacity(w * h * 3);
    let mut outside = vec![false; w * h];
    for y in 0..h {
        let p = P3_PRIMARIES_IN_709[y % 3];
        for x in 0..w {
            let t = x as f32 / (w - 1) as f32;
            // (1 − t)·grey + t·primary, in P3: the grey (1, 1, 1) is (1, 1, 1) in Rec. 709.
            let c: [f32; 3] = [0, 1, 2].map(|k| 0.25 * ((1.0 - t) + t * p[k]));
            outside[y * w + x] = c.iter().any(|&v| v < 0.0);
            rgb.extend(c);
        }
    }
    let src = dir.path().join("ramps.exr");
    write_p3_exr(&src, w, h, &rgb);
    let run = |mapping: Option<&str>| {
        let p = dir
            .path()
            .join(format!("{}.png", mapping.unwrap_or("default")));
        let mut args = vec![src.to_str().unwrap(), "-o", p.to_str().unwrap()];
        if let Some(m) = mapping {
            args.extend(["--gamut-mapping", m]);
        }
        // The same fixed curve for every run (the estimate does not depend on the mapping
        // either, but a fixed one keeps the comparison to the gamut step alone).
        args.extend(["--adaptation", "20", "--white", "200"]);
        ok(&args);
        read_png(&p).4
    };
    let (default, grey, compress, clip) = (
        run(None),
        run(Some("toward-grey")),
        run(Some("compress")),
        run(Some("clip")),
    );
    assert_eq!(default, grey, "toward-grey is the default");
    let px = |img: &[u16], i: usize| [img[3 * i], img[3 * i + 1], img[3 * i + 2]];
    let n_out = outside.iter().filter(|&&o| o).count();
    assert!(n_out > 20, "{n_out} pixels outside sRGB");
    for (i, &out) in outside.iter().enumerate() {
        let x = i % w;
        // The grey end and the pale colours (a quarter of the way to the primary, far inside
        // sRGB and under the compression's threshold): the same in all three.
        if x < 16 {
            assert_eq!(px(&grey, i), px(&compress, i), "pixel {i}");
            assert_eq!(px(&grey, i), px(&clip, i), "pixel {i}");
        }
        // Inside sRGB, toward-grey and the clip leave a colour alone.
        if !out {
            assert_eq!(px(&grey, i), px(&clip, i), "pixel {i}");
        }
    }
    let distinct = |img: &[u16]| {
        (0..w * h)
            .filter(|&i| outside[i])
            .map(|i| px(img, i))
            .collect::<std::collections::HashSet<_>>()
            .len()
    };
    let (dg, dc, dk) = (distinct(&grey), distinct(&compress), distinct(&clip));
    eprintln!("distinct saturated colours: compress {dc}, toward grey {dg}, clip {dk} of {n_out}");
    assert!(
        dc > dg && dc > dk,
        "distinct saturated colours: compress {dc}, toward grey {dg}, clip {dk}"
    );
    // And compress is strictly monotone along each ramp in its primary's channel
    // ordering: no two neighbouring steps outside sRGB share a colour.
    for y in 0..h {
        for x in 1..w {
            let i = y * w + x;
            if outside[i] && outside[i - 1] {
                assert_ne!(px(&compress, i), px(&compress, i - 1), "row {y}, step {x}");
            }
        }
    }
    // A bad name is a usage error naming the choices.
    let o = hdrtm(&[
        src.to_str().unwrap(),
        "-o",
        "x.png",
        "--gamut-mapping",
        "nope",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("toward-grey"), "{}", stderr(&o));
}

#[test]
fn a_display_p3_compare_sheet_shows_a_wide_inputs_colours_as_the_p3_file_has_them() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (24, 8);
    let src = p3_bands(dir.path(), w, h);
    let input = src.to_str().unwrap();
    let sheet = |space: &str| {
        let p = dir.path().join(format!("sheet-{space}.png"));
        let o = hdrtm(&[
            "compare",
            input,
            "-o",
            p.to_str().unwrap(),
            "--operators",
            "barladian2005,reinhard2002",
            "--output-space",
            space,
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let (sw, _, _, _, px) = read_png(&p);
        (j, bytes, sw, px)
    };
    let file = |name: &str, extra: &[&str]| {
        let p = dir.path().join(name);
        let mut args = vec![input, "-o", p.to_str().unwrap()];
        args.extend(extra);
        ok(&args);
        read_png(&p).4
    };
    // The panel's pixel for image pixel (x, y): the centre of its zoomed block.
    let panel = |j: &serde_json::Value, px: &[u16], sw: usize, k: usize, x: usize, y: usize| {
        let r = &j["panels"][k]["image"];
        let g = |n: &str| r[n].as_u64().unwrap() as usize;
        let z = g("width") / w;
        let (sx, sy) = (g("x") + x * z + z / 2, g("y") + y * z + z / 2);
        let i = (sy * sw + sx) * 3;
        [px[i], px[i + 1], px[i + 2]]
    };
    let at = |img: &[u16], x: usize, y: usize| {
        let i = (y * w + x) * 3;
        [img[i], img[i + 1], img[i + 2]]
    };
    for (space, want) in [
        (
            "display-p3",
            file("p3.png", &["--output-space", "display-p3"]),
        ),
        ("srgb", file("s.png", &[])),
    ] {
        let (j, bytes, sw, px) = sheet(space);
        assert_eq!(j["space"], space);
        assert_eq!(j["working_space"], "rec2020");
        let has = |n: &[u8]| bytes.windows(n.len()).any(|b| b == n);
        assert_eq!(
            has(b"iCCP") && has(b"cICP"),
            space != "srgb",
            "{space}: tags"
        );
        // The default operator's panel is the main command's output in that space.
        for y in 0..h {
            for x in 0..w {
                let (a, b) = (panel(&j, &px, sw, 0, x, y), at(&want, x, y));
                for c in 0..3 {
                    assert!(
                        a[c].abs_diff(b[c]) <= 1,
                        "{space} ({x}, {y}): {a:?} vs {b:?}"
                    );
                }
            }
        }
        // P3's pure red: pure in the P3 sheet; in the sRGB one brought toward grey onto
        // sRGB's boundary (green at 0, some blue: sRGB's red seen from P3 has both).
        let red = panel(&j, &px, sw, 0, 13, 3);
        if space == "display-p3" {
            assert!(red[0] > 100 && red[1] <= 2 && red[2] <= 2, "{red:?}");
        } else {
            assert!(red[0] > red[2] + 60 && red[1] <= 2 && red[2] > 2, "{red:?}");
        }
    }
    // The HDR spaces are for files, not sheets.
    let o = hdrtm(&[
        "compare",
        input,
        "-o",
        "x.png",
        "--output-space",
        "rec2100-pq",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn an_input_inside_rec709_maps_the_same_in_either_working_space() {
    // Rec. 709 colours (saturated orange, teal and grey over three decades, the brightest
    // clipping at white) stored in a Display P3 file: the wide working space gives the same
    // pixels, within a level, as mapping in Rec. 709 — in sRGB everywhere, clipped pixels
    // included (the wide mapping clips at white after the conversion to the output space);
    // in Display P3 where Rec. 709 does not clip (clipped in Rec. 709 first, a highlight
    // stays inside sRGB; the wide mapping clips it in P3 instead).
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (30, 6);
    let mut rgb = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let l = 10f32.powf(3.0 * x as f32 / (w - 1) as f32 - 1.5);
            let tint = [[1.0, 0.5, 0.1], [0.1, 0.8, 0.7], [0.6, 0.6, 0.6]][y % 3];
            rgb.extend(tint.map(|t| t * l));
        }
    }
    let src = dir.path().join("in709.exr");
    write_p3_exr(&src, w, h, &rgb);
    let input = src.to_str().unwrap();
    let mut srgb_709 = Vec::new();
    for space in ["srgb", "display-p3"] {
        let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
        ok(&[input, "-o", a.to_str().unwrap(), "--output-space", space]);
        ok(&[
            input,
            "-o",
            b.to_str().unwrap(),
            "--output-space",
            space,
            "--working-space",
            "rec709",
        ]);
        let (pa, pb) = (read_png(&a).4, read_png(&b).4);
        if space == "srgb" {
            srgb_709 = pb.clone();
        }
        let mut clipped = 0;
        for ((x, y), s) in pa
            .chunks_exact(3)
            .zip(pb.chunks_exact(3))
            .zip(srgb_709.chunks_exact(3))
        {
            let clips = s.contains(&255);
            clipped += usize::from(clips);
            if clips && space != "srgb" {
                continue;
            }
            for c in 0..3 {
                assert!(x[c].abs_diff(y[c]) <= 1, "{space}: {x:?} vs {y:?}");
            }
        }
        assert!(
            clipped >= 6,
            "{space}: the test needs clipped pixels ({clipped})"
        );
    }
}

#[test]
fn the_same_photograph_in_xyz_and_in_rec709_maps_alike() {
    // OpenEXR's Chromaticities_XYZ.exr is Chromaticities_Rec709.exr stored with XYZ
    // primaries: read into the wide working space (XYZ reaches outside Rec. 709), it must
    // give the Rec. 709 file's picture, highlights included (half-float rounding of the two
    // encodings: within 2 levels).
    let Some(corpus) = corpus() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let o = corpus.join("openexr-images");
    let (a, b) = (dir.path().join("709.png"), dir.path().join("xyz.png"));
    let run = |src: &str, out: &Path| {
        let o = hdrtm(&[
            o.join(src).to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "-v",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        format!("{}{}", String::from_utf8_lossy(&o.stdout), stderr(&o))
    };
    run("Chromaticities_Rec709.exr", &a);
    let said = run("Chromaticities_XYZ.exr", &b);
    assert!(said.contains("wide working space"), "{said}");
    let (pa, pb) = (read_png(&a).4, read_png(&b).4);
    assert_eq!(pa.len(), pb.len());
    let worst = pa
        .iter()
        .zip(&pb)
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap();
    assert!(worst <= 2, "worst {worst} levels");
}
