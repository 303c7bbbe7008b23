//! `hdrtm IN -o OUT.png --operator NAME` for every reference operator, on a corpus image
//! and on a tiny synthetic PFM.

mod common;

use common::{corpus_if_present, hdrtm_os, read_png, sample, stderr, write_pfm};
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
fn every_operator_maps_a_real_image() {
    // A corpus image when there is one, else the bundled sample.
    let (input, size) = match corpus_if_present() {
        Some(c) => (c.join("radiance/imagers_image1.hdr"), (128, 85)),
        None => (sample(), (587, 675)),
    };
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
        assert_eq!((w, h), size, "{}", op.name());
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
            "barladian2005-local",
            "agx",
            "khronos-pbr-neutral",
            "aces2",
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
                    // Passes over the file: durand2002 gathers three times (range, grid,
                    // base extremes) before mapping; the others once.
                    let passes = match (mode, op) {
                        ("never", _) => 1,
                        (_, "durand2002") => 4,
                        _ => 2,
                    };
                    assert_eq!(j["passes"], passes, "{op} {mode}");
                    let said = match passes {
                        1 => "decoded into memory".to_string(),
                        2 => "streamed in two passes".to_string(),
                        n => format!("streamed in {n} passes"),
                    };
                    assert!(stderr(&o).contains(&said), "{op} {mode}: {}", stderr(&o));
                    outs.push(std::fs::read(&out).unwrap());
                }
                assert!(outs[0] == outs[1], "{op} {w}×{h} .{ext}: files differ");
            }
        }
    }
}

/// The README's table of the reference operators' parameters, as generated from
/// `param_specs` and the defaults: the README holds it verbatim.
fn op_param_table() -> String {
    use hdrtm_core::operators::{param_specs, OperatorParams};
    let defaults = OperatorParams::default();
    let mut t = String::from(
        "| operator | `--op-param` NAME | default | meaning | values |\n|---|---|---|---|---|\n",
    );
    let mut seen = Vec::new();
    for &op in Operator::ALL {
        let specs = param_specs(op);
        if specs.is_empty() || seen.contains(&specs.as_ptr()) {
            continue;
        }
        seen.push(specs.as_ptr());
        let ops: Vec<String> = Operator::ALL
            .iter()
            .filter(|o| param_specs(**o).as_ptr() == specs.as_ptr())
            .map(|o| format!("`{}`", o.name()))
            .collect();
        for s in specs {
            let d = defaults.get(op, s.name).unwrap();
            t += &format!(
                "| {} | `{}` | {d} | {} | {} |\n",
                ops.join(", "),
                s.name,
                s.meaning,
                s.range.replace('|', "\\|")
            );
        }
    }
    t
}

#[test]
fn readme_lists_every_operator_parameter_with_its_default() {
    let readme = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md"),
    )
    .unwrap();
    let table = op_param_table();
    assert!(
        readme.contains(&table),
        "README's operator parameter table differs from the code's:\n{table}"
    );
}

/// `hdrtm IN -o OUT --json ARGS…` on `input`: (JSON, output bytes).
fn run_json(input: &std::path::Path, out: &std::path::Path, args: &[&str]) -> serde_json::Value {
    let mut a: Vec<&std::ffi::OsStr> = vec![input.as_os_str(), "-o".as_ref(), out.as_os_str()];
    a.extend(args.iter().map(|s| std::ffi::OsStr::new(*s)));
    a.push("--json".as_ref());
    let o = hdrtm_os(a);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn op_params_change_the_result_and_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (64, 48);
    let px: Vec<f32> = (0..w * h)
        .flat_map(|i| {
            let l = 10f32.powf(4.0 * (i % w) as f32 / w as f32 - 2.0);
            [l, l, l]
        })
        .collect();
    let input = dir.path().join("r.pfm");
    write_pfm(&input, w, h, &px);
    let mean = |p: &std::path::Path| {
        let v = read_png(p).4;
        v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64
    };
    // reinhard2002: a higher key is a brighter image (eq. 2); reported as set and used.
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    let ja = run_json(
        &input,
        &a,
        &["--operator", "reinhard2002", "--op-param", "key=0.09"],
    );
    let jb = run_json(
        &input,
        &b,
        &["--operator", "reinhard2002", "--op-param", "key=0.36"],
    );
    assert_eq!(jb["operator"], "reinhard2002");
    assert_eq!(jb["operator_settings"]["key"], 0.36);
    assert_eq!(jb["operator_params"]["key"], 0.36);
    assert_eq!(
        ja["operator_settings"]["percentiles"],
        serde_json::json!([1.0, 99.0])
    );
    assert!(mean(&b) > mean(&a) + 10.0, "{} {}", mean(&a), mean(&b));
    // The default is reported as `auto`.
    let jd = run_json(&input, &a, &["--operator", "reinhard2002"]);
    assert_eq!(jd["operator_settings"]["key"], "auto");
    // Every operator with parameters: one changed moves the output, streamed or not alike.
    for (op, param) in [
        ("reinhard2002-local", "phi=4"),
        ("ward1997", "display_min=10"),
        ("drago2003", "bias=0.7"),
        ("durand2002", "contrast=50"),
        ("fattal2002", "beta=0.7"),
    ] {
        let (name, value) = param.split_once('=').unwrap();
        let d = dir.path().join(format!("{op}-d.pfm"));
        run_json(&input, &d, &["--operator", op]);
        let mut files = Vec::new();
        for mode in ["always", "never"] {
            let o = dir.path().join(format!("{op}-{mode}.pfm"));
            let j = run_json(
                &input,
                &o,
                &["--operator", op, "--op-param", param, "--streaming", mode],
            );
            assert_eq!(
                j["operator_settings"][name],
                value.parse::<f64>().unwrap(),
                "{op}"
            );
            files.push(std::fs::read(&o).unwrap());
        }
        assert!(
            files[0] == files[1],
            "{op} {param}: streamed and in memory differ"
        );
        assert!(
            files[0] != std::fs::read(&d).unwrap(),
            "{op} {param}: no change"
        );
    }
}

#[test]
fn bad_op_params_are_usage_errors_naming_the_valid_ones() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("t.pfm");
    write_pfm(&input, 2, 1, &[1.0, 1.0, 1.0, 10.0, 10.0, 10.0]);
    let out = dir.path().join("t.png");
    for (args, says) in [
        (
            vec!["--operator", "durand2002", "--op-param", "key=0.3"],
            "durand2002 has no parameter \"key\"; valid: contrast, sigma_spatial, sigma_range",
        ),
        (
            vec!["--operator", "reinhard2002", "--op-param", "key=-1"],
            "key = -1: expected auto or a number in (0, 1]",
        ),
        (
            vec!["--operator", "ward1997", "--op-param", "bins=nan"],
            "bins = NaN: expected an integer in 1..=10000",
        ),
        (
            vec!["--operator", "drago2003", "--op-param", "bias"],
            "expected NAME=VALUE (valid for drago2003: bias, display_max, delta)",
        ),
        (
            vec!["--operator", "fattal2002", "--op-param", "beta=x"],
            "\"x\" is not a number",
        ),
        (
            vec!["--op-param", "key=0.3"],
            "barladian2005 has no operator parameters",
        ),
        (
            vec!["--operator", "ward1997", "--op-param", "display_min=200"],
            "display_min (200) must be below display_max (100)",
        ),
    ] {
        let mut a: Vec<&std::ffi::OsStr> = vec![input.as_os_str(), "-o".as_ref(), out.as_os_str()];
        a.extend(args.iter().map(|s| std::ffi::OsStr::new(*s)));
        let o = hdrtm_os(a);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
        assert!(!out.exists(), "{args:?} wrote an output");
    }
}
