//! `hdrtm IN -o OUT.png --operator NAME` for every reference operator, on a corpus image
//! and on a tiny synthetic PFM.

mod common;

use common::{corpus, hdrtm_os, read_png, stderr, write_pfm};
use hdrtm_core::operators::Operator;

#[test]
fn every_operator_maps_a_tiny_pfm() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("tiny.pfm");
    // 3×2: a ramp over 4 decades, a NaN and a negative pixel.
    let rgb = [
        0.01,
        0.01,
        0.01,
        0.1,
        0.2,
        0.3,
        1.0,
        1.0,
        1.0, //
        10.0,
        8.0,
        6.0,
        f32::NAN,
        1.0,
        1.0,
        -1.0,
        100.0,
        100.0,
    ];
    write_pfm(&input, 3, 2, &rgb);
    for op in Operator::ALL {
        let out = dir.path().join(format!("{}.png", op.name()));
        let o = hdrtm_os([
            input.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "--operator".as_ref(),
            op.name().as_ref(),
        ]);
        assert!(o.status.success(), "{}: {}", op.name(), stderr(&o));
        let (w, h, _, _, _) = read_png(&out);
        assert_eq!((w, h), (3, 2), "{}", op.name());
    }
}

#[test]
fn every_operator_maps_a_corpus_image() {
    let Some(corpus) = corpus() else { return };
    let input = corpus.join("radiance/imagers_image1.hdr");
    let dir = tempfile::tempdir().unwrap();
    for op in Operator::ALL {
        let out = dir.path().join(format!("{}.png", op.name()));
        let o = hdrtm_os([
            input.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "--operator".as_ref(),
            op.name().as_ref(),
        ]);
        assert!(o.status.success(), "{}: {}", op.name(), stderr(&o));
        let (w, h, _, _, px) = read_png(&out);
        assert_eq!((w, h), (128, 85), "{}", op.name());
        // Not all one value: the operator did something with the image.
        assert!(px.iter().any(|&v| v != px[0]), "{}", op.name());
    }
}

#[test]
fn streaming_operators_write_the_in_memory_bytes() {
    // Every operator that streams runs the same passes over the file's rows as over the
    // image in memory: the files are the same bytes, 8-bit PNG and float PFM alike. Sizes:
    // one taller than reinhard2002-local's 67-row window, one shorter; odd widths.
    let dir = tempfile::tempdir().unwrap();
    for (w, h) in [(121, 83), (45, 20)] {
        let px: Vec<f32> = (0..w * h)
            .flat_map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                let l = 10f32.powf(5.0 * x / w as f32 - 2.0) * (1.0 + 0.3 * (y / 7.0).sin());
                let l = if i % 97 == 5 { 0.0 } else { l };
                [l * 1.2, l, l * 0.7]
            })
            .collect();
        let input = dir.path().join(format!("g{w}.pfm"));
        write_pfm(&input, w, h, &px);
        for op in [
            "tumblin1999",
            "reinhard2002",
            "drago2003",
            "ward1997",
            "durand2002",
            "reinhard2002-local",
        ] {
            for ext in ["png", "pfm"] {
                let mut outs = Vec::new();
                for mode in ["always", "never"] {
                    let out = dir.path().join(format!("{op}-{w}-{mode}.{ext}"));
                    let o = hdrtm_os([
                        input.as_os_str(),
                        "-o".as_ref(),
                        out.as_os_str(),
                        "--operator".as_ref(),
                        op.as_ref(),
                        "--streaming".as_ref(),
                        mode.as_ref(),
                        "--json".as_ref(),
                        "-v".as_ref(),
                    ]);
                    assert!(o.status.success(), "{op} {mode}: {}", stderr(&o));
                    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
                    assert_eq!(j["streamed"], mode == "always", "{op} {mode}");
                    let said = if mode == "always" {
                        "streamed"
                    } else {
                        "decoded into memory"
                    };
                    assert!(stderr(&o).contains(said), "{op} {mode}: {}", stderr(&o));
                    outs.push(std::fs::read(&out).unwrap());
                }
                assert!(outs[0] == outs[1], "{op} {w}×{h} .{ext}: files differ");
            }
        }
    }
}
