//! The reference operators: invariants for all of them, and cross-checks against the public
//! implementations (Debian pfstmo, PyPI colour-hdri) where they are installed. With `CI`
//! set, a missing tool or corpus is a failure, not a skip.

use hdrtm_core::operators::{self, Operator};
use hdrtm_core::{ImageView, Params};
use std::path::{Path, PathBuf};
use std::process::Command;

fn ops() -> impl Iterator<Item = Operator> {
    Operator::ALL.iter().copied()
}

fn run(op: Operator, px: &[f32], w: usize, h: usize) -> Vec<f32> {
    let view = ImageView::new(px, w, h, 3).unwrap();
    let out = operators::run(op, &view, 179.0, &Params::default()).unwrap();
    assert_eq!(out.linear.len(), w * h * 3, "{}", op.name());
    out.linear
}

fn assert_display(op: Operator, v: &[f32]) {
    for (i, &x) in v.iter().enumerate() {
        assert!(
            x.is_finite() && (0.0..=1.0).contains(&x),
            "{} [{i}] = {x}",
            op.name()
        );
    }
}

/// A 24×16 test image: a horizontal ramp over 6 decades with a bright disc.
fn ramp(w: usize, h: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let mut l = 10f32.powf(-3.0 + 6.0 * x as f32 / (w - 1) as f32);
            let (dx, dy) = (x as f32 - w as f32 * 0.7, y as f32 - h as f32 * 0.5);
            if dx * dx + dy * dy < 9.0 {
                l *= 50.0;
            }
            v.extend_from_slice(&[l * 1.1, l, l * 0.8]);
        }
    }
    v
}

#[test]
fn every_operator_is_finite_and_in_range() {
    let (w, h) = (24, 16);
    let px = ramp(w, h);
    for op in ops() {
        assert_display(op, &run(op, &px, w, h));
    }
}

#[test]
fn non_finite_and_negative_input_is_safe() {
    let (w, h) = (24, 16);
    let mut px = ramp(w, h);
    px[0] = f32::NAN;
    px[4] = f32::INFINITY;
    px[8] = -5.0;
    px[30] = f32::NEG_INFINITY;
    px[99..102].copy_from_slice(&[f32::NAN; 3]);
    px[200..203].copy_from_slice(&[f32::MAX; 3]);
    for op in ops() {
        let out = run(op, &px, w, h);
        assert_display(op, &out);
        // The all-NaN pixel is black (its components are treated as 0).
        assert_eq!(&out[99..102], &[0.0; 3], "{}", op.name());
    }
}

#[test]
fn one_pixel_constant_and_black_images_are_defined() {
    for op in ops() {
        assert_display(op, &run(op, &[0.5, 0.4, 0.3], 1, 1));
        assert_display(op, &run(op, &[0.0; 3], 1, 1));
        let c = vec![0.25f32; 7 * 5 * 3];
        let out = run(op, &c, 7, 5);
        assert_display(op, &out);
        // A constant image maps to a constant image.
        assert!(
            out.iter().all(|&v| (v - out[0]).abs() < 1e-4),
            "{}: {:?}",
            op.name(),
            &out[..6]
        );
        assert_display(op, &run(op, &[0.0; 4 * 3 * 3], 4, 3));
    }
}

#[test]
fn global_operators_are_monotone() {
    // A grey ramp over 10 decades, as one row: display luminance must not decrease.
    let n = 400;
    let px: Vec<f32> = (0..n)
        .flat_map(|i| {
            let l = 10f32.powf(-5.0 + 10.0 * i as f32 / (n - 1) as f32);
            [l, l, l]
        })
        .collect();
    for op in [
        Operator::Barladian2005,
        Operator::Tumblin1999,
        Operator::Reinhard2002,
        Operator::Ward1997,
        Operator::Drago2003,
        Operator::Agx,
        Operator::KhronosPbrNeutral,
        Operator::Aces2,
    ] {
        let out = run(op, &px, n, 1);
        for i in 1..n {
            assert!(
                out[i * 3 + 1] >= out[(i - 1) * 3 + 1],
                "{} not monotone at {i}: {} < {}",
                op.name(),
                out[i * 3 + 1],
                out[(i - 1) * 3 + 1]
            );
        }
    }
}

#[test]
fn row_mappers_match_the_whole_image_path() {
    use operators::{Colour, Drago2003, Drago2003Params, RowMapper};
    let (w, h) = (24, 16);
    let px = ramp(w, h);
    let view = ImageView::new(&px, w, h, 3).unwrap();
    let colour = Colour {
        luminance_scale: 179.0,
        weights: Params::default().luminance_weights,
        saturation: 1.0,
    };
    let op = Drago2003::new(&view, colour, &Drago2003Params::default());
    let whole = run(Operator::Drago2003, &px, w, h);
    let mut row = vec![0f32; w * 3];
    for y in (0..h).rev() {
        op.map_row(view.row(y), 3, &mut row);
        assert_eq!(&row[..], &whole[y * w * 3..(y + 1) * w * 3]);
    }
}

/// The operators that stream through [`operators::streaming`].
const STREAMING: [Operator; 9] = [
    Operator::Tumblin1999,
    Operator::Reinhard2002,
    Operator::Reinhard2002Local,
    Operator::Ward1997,
    Operator::Drago2003,
    Operator::Durand2002,
    Operator::Agx,
    Operator::KhronosPbrNeutral,
    Operator::Aces2,
];

/// Sizes around the local operator's 67-row window: shorter, equal, taller; odd widths.
const SIZES: [(usize, usize); 7] = [
    (1, 1),
    (5, 3),
    (3, 80),
    (37, 20),
    (67, 67),
    (29, 68),
    (101, 75),
];

/// Drives the passes of `op` as a file reader would: every pass re-reads the rows from the
/// top (a copy of each row, so nothing can see the buffer), the mapping pass pops after each
/// push. Returns the output and the largest lag (rows pushed but not yet emitted).
fn stream(op: Operator, px: &[f32], w: usize, h: usize) -> (Vec<f32>, usize) {
    stream_with(op, px, w, h, &Default::default())
}

/// [`stream`] with `op_params`.
fn stream_with(
    op: Operator,
    px: &[f32],
    w: usize,
    h: usize,
    op_params: &operators::OperatorParams,
) -> (Vec<f32>, usize) {
    let mut g = operators::streaming(op, w, h, 3, 179.0, &Params::default(), op_params)
        .unwrap()
        .unwrap_or_else(|| panic!("{} streams", op.name()));
    let row = |y: usize| px[y * w * 3..(y + 1) * w * 3].to_vec();
    let mut e = loop {
        for y in 0..h {
            g.push_row(&row(y));
        }
        match g.finish() {
            operators::Pass::Gather(n) => g = n,
            operators::Pass::Emit(e) => break e,
        }
    };
    let mut out = Vec::new();
    let mut lag = 0;
    let mut o = vec![0f32; w * 3];
    for y in 0..h {
        e.push_row(&row(y));
        while e.pop_row(&mut o) {
            out.extend_from_slice(&o);
        }
        lag = lag.max(y + 1 - out.len() / (w * 3));
    }
    assert!(!e.pop_row(&mut o), "{}: a row after the last", op.name());
    assert_eq!(out.len(), w * h * 3, "{}", op.name());
    (out, lag)
}

/// Bit patterns, so that a NaN or −0 difference would show.
fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn streamed_passes_give_the_in_memory_bits() {
    for (w, h) in SIZES {
        let px = if w == 1 { vec![0.5; 3 * h] } else { ramp(w, h) };
        for op in STREAMING {
            let (streamed, lag) = stream(op, &px, w, h);
            assert_eq!(
                bits(&streamed),
                bits(&run(op, &px, w, h)),
                "{} {w}×{h}",
                op.name()
            );
            // Only the local operator waits for rows below: the radius of its 67-row window.
            let max_lag = if op == Operator::Reinhard2002Local {
                33
            } else {
                0
            };
            assert!(lag <= max_lag, "{} {w}×{h}: lag {lag}", op.name());
            if op == Operator::Reinhard2002Local && h > 40 {
                assert_eq!(lag, 33, "{w}×{h}");
            }
        }
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let (w, h) = (2100, 9);
    let px = ramp(w, h);
    let on = |threads: usize, op: Operator| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| bits(&run(op, &px, w, h)))
    };
    for op in ops() {
        assert_eq!(on(1, op), on(2, op), "{}", op.name());
        assert_eq!(on(1, op), on(3, op), "{}", op.name());
    }
}

#[test]
fn operator_params_reach_every_operator_streamed_or_not() {
    use operators::{OperatorParams, ParamValue};
    let (w, h) = (41, 30);
    let px = ramp(w, h);
    let view = ImageView::new(&px, w, h, 3).unwrap();
    let p = Params::default();
    for (op, name, value) in [
        (Operator::Reinhard2002, "key", ParamValue::Number(0.36)),
        (
            Operator::Reinhard2002Local,
            "scales",
            ParamValue::Number(4.0),
        ),
        (Operator::Ward1997, "display_min", ParamValue::Number(10.0)),
        (Operator::Drago2003, "bias", ParamValue::Number(0.7)),
        (Operator::Durand2002, "sigma_range", ParamValue::Number(1.0)),
        (Operator::Fattal2002, "saturation", ParamValue::Number(0.3)),
    ] {
        let mut q = OperatorParams::default();
        q.set(op, name, value).unwrap();
        let set = operators::run_with(op, &view, 179.0, &p, &q)
            .unwrap()
            .linear;
        assert_ne!(
            bits(&set),
            bits(&run(op, &px, w, h)),
            "{} {name}",
            op.name()
        );
        if op != Operator::Fattal2002 {
            assert_eq!(
                bits(&stream_with(op, &px, w, h, &q).0),
                bits(&set),
                "{}",
                op.name()
            );
        }
        // Out of range on the struct: refused by both paths.
        let mut bad = q;
        bad.durand2002.contrast = f64::NAN;
        bad.reinhard2002.phi = -1.0;
        bad.ward1997.bins = 0;
        bad.drago2003.bias = 2.0;
        bad.fattal2002.beta = 0.0;
        assert!(
            operators::run_with(op, &view, 179.0, &p, &bad).is_err(),
            "{}",
            op.name()
        );
        assert!(
            operators::streaming(op, w, h, 3, 179.0, &p, &bad).is_err(),
            "{}",
            op.name()
        );
    }
}

/// The local operator as it was computed on whole planes (each blur over whole rows, then
/// whole columns), from the key and log-average it reports: the windowed column blurs must
/// give the same bits.
#[test]
fn local_reinhard_window_matches_whole_plane_blurs() {
    fn kernel(sigma: f64) -> Vec<f32> {
        let r = (3.0 * sigma).ceil() as i64;
        let mut k: Vec<f32> = (-r..=r)
            .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
            .collect();
        let s: f32 = k.iter().sum();
        k.iter_mut().for_each(|v| *v /= s);
        k
    }
    fn blur(v: &[f32], w: usize, h: usize, k: &[f32]) -> Vec<f32> {
        let r = (k.len() / 2) as isize;
        let pass = |get: &dyn Fn(isize) -> f32, n: usize| {
            let mut s = 0f32;
            for (j, &kv) in k.iter().enumerate() {
                s += kv * get((n as isize - r + j as isize).clamp(0, 1 << 40));
            }
            s
        };
        let mut a = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                a[y * w + x] = pass(&|i| v[y * w + (i as usize).min(w - 1)], x);
            }
        }
        let mut b = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                b[y * w + x] = pass(&|i| a[(i as usize).min(h - 1) * w + x], y);
            }
        }
        b
    }
    for (w, h) in [(37, 20), (29, 90)] {
        let px = ramp(w, h);
        let view = ImageView::new(&px, w, h, 3).unwrap();
        let out = operators::run(
            Operator::Reinhard2002Local,
            &view,
            179.0,
            &Params::default(),
        )
        .unwrap();
        let get = |n: &str| out.params.iter().find(|p| p.0 == n).unwrap().1;
        let (key, log_avg) = (get("key"), get("log_average"));
        let weights = Params::default().luminance_weights;
        let colour = operators::Colour {
            luminance_scale: 179.0,
            weights,
            saturation: 1.0,
        };
        let f = (key / log_avg) as f32;
        let lum: Vec<f32> = px
            .chunks_exact(3)
            .map(|p| colour.world(p) as f32 * f)
            .collect();
        let sigma = |s: f64| s / (2.0 * 2f64.sqrt()) / 2f64.sqrt();
        let mut s = 1.0f64;
        let mut v1 = blur(&lum, w, h, &kernel(sigma(1.0)));
        let mut chosen = vec![0f32; w * h];
        let mut done = vec![false; w * h];
        for i in 0..8 {
            let v2 = blur(&lum, w, h, &kernel(sigma(s * 1.6)));
            let c = (2f64.powf(8.0) * key / (s * s)) as f32;
            for j in 0..w * h {
                if done[j] {
                    continue;
                }
                let v = (v1[j] - v2[j]) / (c + v1[j]);
                let ok = v.abs() < 0.05;
                if ok || i == 0 {
                    chosen[j] = v1[j];
                }
                done[j] = !ok;
            }
            v1 = v2;
            s *= 1.6;
        }
        let mut want = vec![0f32; w * h * 3];
        for j in 0..w * h {
            let ld = f64::from(lum[j]) / (1.0 + f64::from(chosen[j].max(0.0)));
            colour.write(
                &px[j * 3..j * 3 + 3],
                ld.min(1.0),
                &mut want[j * 3..j * 3 + 3],
            );
        }
        assert_eq!(bits(&out.linear), bits(&want), "{w}×{h}");
    }
}

// ------------------------------------------------------------------ cross-checks

fn corpus() -> Option<PathBuf> {
    let dir = std::env::var_os("HDRTM_CORPUS")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/hdr"));
    if dir.join("MANIFEST.tsv").is_file() {
        Some(dir)
    } else if std::env::var_os("CI").is_some() {
        panic!("HDR corpus not found at {}", dir.display());
    } else {
        skipped(&match std::env::var_os("HDRTM_CORPUS") {
            Some(_) => format!("HDR corpus not found at {}", dir.display()),
            None => "HDR corpus not found at ../shared/hdr".to_string(),
        });
        None
    }
}

/// Records that the running test skipped, and why: one line `crate::test<TAB>reason` appended
/// to the file named by `$HDRTM_SKIP_LOG` (scripts/test.sh counts them at the end), and a note
/// on stderr.
fn skipped(reason: &str) {
    eprintln!("note: skipping: {reason}");
    let Some(log) = std::env::var_os("HDRTM_SKIP_LOG") else {
        return;
    };
    let test = std::thread::current()
        .name()
        .unwrap_or("unknown")
        .to_string();
    let line = format!("{}::{test}\t{reason}\n", env!("CARGO_CRATE_NAME"));
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log);
    // One write per line: appends from parallel tests do not interleave.
    if let Ok(mut f) = file {
        let _ = std::io::Write::write_all(&mut f, line.as_bytes());
    }
}

fn have(tool: &str) -> bool {
    let ok = Command::new("sh")
        .args(["-c", &format!("command -v {tool}")])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok && std::env::var_os("CI").is_some() {
        panic!("{tool} is missing; CI installs it (apt-get install -y pfstools pfstmo, pip colour-hdri)");
    }
    ok
}

/// A PFM file: (width, height, RGB rows top first).
fn read_pfm(path: &Path) -> (usize, usize, Vec<f32>) {
    let b = std::fs::read(path).unwrap();
    let mut fields = Vec::new();
    let mut pos = 0;
    while fields.len() < 4 {
        while b[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let s = pos;
        while !b[pos].is_ascii_whitespace() {
            pos += 1;
        }
        fields.push(String::from_utf8_lossy(&b[s..pos]).into_owned());
    }
    pos += 1;
    assert_eq!(fields[0], "PF");
    let (w, h): (usize, usize) = (fields[1].parse().unwrap(), fields[2].parse().unwrap());
    let le = fields[3].parse::<f64>().unwrap() < 0.0;
    let vals: Vec<f32> = b[pos..pos + w * h * 12]
        .chunks_exact(4)
        .map(|c| {
            let a = [c[0], c[1], c[2], c[3]];
            if le {
                f32::from_le_bytes(a)
            } else {
                f32::from_be_bytes(a)
            }
        })
        .collect();
    let mut out = vec![0f32; w * h * 3];
    for y in 0..h {
        out[y * w * 3..(y + 1) * w * 3]
            .copy_from_slice(&vals[(h - 1 - y) * w * 3..(h - y) * w * 3]);
    }
    (w, h, out)
}

/// Pearson correlation of log10 display luminance (floored at 1e-3) over all pixels.
fn log_correlation(a: &[f32], b: &[f32]) -> f64 {
    let lum = |v: &[f32]| -> Vec<f64> {
        v.chunks_exact(3)
            .map(|p| {
                let l = 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64;
                l.max(1e-3).log10()
            })
            .collect()
    };
    let (x, y) = (lum(a), lum(b));
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(&y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    sxy / (sxx * syy).sqrt()
}

fn work_dir() -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("operators-xcheck");
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `pfsin IN | pfstmo_NAME ARGS | pfsout OUT.pfm`, read back.
fn pfstmo(input: &Path, name: &str, args: &str, out: &Path) -> (usize, usize, Vec<f32>) {
    let cmd = format!(
        "pfsin '{}' | pfstmo_{name} {args} | pfsout '{}'",
        input.display(),
        out.display()
    );
    let o = Command::new("sh").args(["-c", &cmd]).output().unwrap();
    assert!(
        o.status.success(),
        "{cmd}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    read_pfm(out)
}

/// Ours against pfstmo on the corpus' Memorial Church (converted to PFM by pfstools so both
/// read the same floats). The thresholds are stated per operator; the differences in
/// defaults are explained in each module's documentation and the issue report.
#[test]
fn cross_check_against_pfstmo() {
    let Some(corpus) = corpus() else { return };
    if !(have("pfsin") && have("pfsout") && have("pfstmo_drago03")) {
        skipped("pfstools/pfstmo not installed");
        return;
    }
    let dir = work_dir();
    let input = dir.join("memorial.pfm");
    let cmd = format!(
        "pfsin '{}' | pfsout '{}'",
        corpus.join("radiance/memorial.hdr").display(),
        input.display()
    );
    assert!(Command::new("sh")
        .args(["-c", &cmd])
        .status()
        .unwrap()
        .success());
    let (w, h, px) = read_pfm(&input);
    let cases: [(Operator, &str, &str, f64); 5] = [
        (Operator::Reinhard2002, "reinhard02", "", 0.95),
        (Operator::Reinhard2002Local, "reinhard02", "--scales", 0.95),
        (Operator::Drago2003, "drago03", "", 0.95),
        // pfstmo_durand02 set to the paper: its logs are natural, so a base contrast of 5:1
        // is `-c ln 5` and σr = 0.4 log10 units is `-r 0.4·ln 10·√2` (its range kernel is
        // exp(−d²/σr²)); `-g` drops its Mantiuk 2009 colour correction. Its FFT blur's σ is
        // σs/π across and σs·H/(W·π) down: the default 40 gives 12.7 × 19.1 px on 768 × 512,
        // about the paper's 2 % (15.36 px).
        (
            Operator::Durand2002,
            "durand02",
            "-g -c 1.609438 -r 1.302585",
            0.95,
        ),
        // pfstmo_fattal02 set to the paper: every level attenuated (its default skips the 3
        // finest), α = 0.1 × the mean gradient, β = 0.85, no gamma, no noise floor, s = 0.6.
        (
            Operator::Fattal2002,
            "fattal02",
            "--detail-level 0 --alpha 0.1 --beta 0.85 --gamma 1 --noise 0 --saturation 0.6",
            0.95,
        ),
    ];
    let mut report = String::new();
    for (op, tool, args, min) in cases {
        let (tw, th, theirs) = pfstmo(&input, tool, args, &dir.join(format!("{tool}{args}.pfm")));
        assert_eq!((tw, th), (w, h));
        let ours = run(op, &px, w, h);
        let r = log_correlation(&ours, &theirs);
        report += &format!(
            "{} vs pfstmo_{tool} {args}: r = {r:.4} (min {min})\n",
            op.name()
        );
        assert!(r > min, "{report}");
    }
    eprintln!("{report}");
}

/// Ours against colour-hdri's `tonemapping_operator_Tumblin1999` (which uses the natural
/// log in eq. 4: its `m` differs by a constant factor, a uniform scale that the log
/// correlation ignores except where either side clips).
#[test]
fn cross_check_tumblin_against_colour_hdri() {
    let Some(corpus) = corpus() else { return };
    // The test suite's virtual environment (scripts/test.sh sets HDRTM_PYTHON to it).
    let py = std::env::var_os("HDRTM_PYTHON")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python"));
    let ok = py.is_file()
        && Command::new(&py)
            .args(["-c", "import colour_hdri"])
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false);
    if !ok {
        if std::env::var_os("CI").is_some() {
            panic!(
                "colour-hdri missing in {} (scripts/test.sh installs it)",
                py.display()
            );
        }
        skipped("colour-hdri not installed in the test Python");
        return;
    }
    if !have("pfsin") {
        skipped("pfstools/pfstmo not installed");
        return;
    }
    let dir = work_dir();
    let input = dir.join("memorial-t.pfm");
    let cmd = format!(
        "pfsin '{}' | pfsout '{}'",
        corpus.join("radiance/memorial.hdr").display(),
        input.display()
    );
    assert!(Command::new("sh")
        .args(["-c", &cmd])
        .status()
        .unwrap()
        .success());
    let (w, h, px) = read_pfm(&input);
    let raw = dir.join("memorial.f32");
    let out = dir.join("tumblin.f32");
    let bytes: Vec<u8> = px.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(&raw, bytes).unwrap();
    let script = format!(
        "import numpy as np, colour_hdri\n\
         a = np.fromfile('{}', dtype='<f4').reshape({h}, {w}, 3).astype(np.float64)\n\
         a = np.clip(np.nan_to_num(a), 0, None) * 179.0\n\
         r = colour_hdri.tonemapping_operator_Tumblin1999(a, L_da=20, C_max=100, L_max=100)\n\
         np.clip(np.nan_to_num(r), 0, 1).astype('<f4').tofile('{}')\n",
        raw.display(),
        out.display()
    );
    let o = Command::new(&py).args(["-c", &script]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let theirs: Vec<f32> = std::fs::read(&out)
        .unwrap()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let view = ImageView::new(&px, w, h, 3).unwrap();
    let ours = operators::run(Operator::Tumblin1999, &view, 179.0, &Params::default())
        .unwrap()
        .linear;
    let r = log_correlation(&ours, &theirs);
    eprintln!("tumblin1999 vs colour-hdri Tumblin1999: r = {r:.4} (min 0.95)");
    assert!(r > 0.95, "r = {r}");
}

/// barladian2005-local on a 10⁴:1 step edge (1 and 10⁴ file units, k = 179): no halo. Each
/// side keeps its far-field display luminance up to the edge within a bound: the dark side
/// may not darken by more than 10 % (log10 0.046) nor the bright side brighten by more than
/// 10 % next to the edge (measured: 0.0000 either side, in log10).
#[test]
fn barladian2005_local_has_no_halo_at_a_step_edge() {
    let (w, h) = (240usize, 60usize);
    let px: Vec<f32> = (0..w * h)
        .flat_map(|i| {
            let v = if i % w < w / 2 { 1.0f32 } else { 1e4 };
            [v, v, v]
        })
        .collect();
    let out = run(Operator::Barladian2005Local, &px, w, h);
    assert_display(Operator::Barladian2005Local, &out);
    let y = h / 2;
    let g = |x: usize| f64::from(out[(y * w + x) * 3 + 1]);
    let (dark_far, bright_far) = (g(0), g(w - 1));
    assert!(
        dark_far > 0.0 && bright_far > dark_far,
        "{dark_far} {bright_far}"
    );
    let mut worst: (f64, f64) = (0.0, 0.0);
    for x in 0..w / 2 {
        worst.0 = worst.0.max((dark_far / g(x)).log10());
    }
    for x in w / 2..w {
        worst.1 = worst.1.max((g(x) / bright_far).log10());
    }
    assert!(
        worst.0 < 0.046 && worst.1 < 0.046,
        "overshoot (log10): dark side {:.4}, bright side {:.4}",
        worst.0,
        worst.1
    );
    // The mapping is the paper's on a flat region: far from the edge each side has the
    // global operator's value (the base equals the luminance there, the detail is 0) to
    // within the f32 planes' rounding.
    let global = run(Operator::Barladian2005, &px, w, h);
    for x in [0, w - 1] {
        let a = f64::from(global[(y * w + x) * 3 + 1]);
        assert!((g(x) - a).abs() < 1e-4, "x {x}: local {} global {a}", g(x));
    }
}
