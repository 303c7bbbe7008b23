//! Hostile input through the `hdrtm` binary: every corpus file truncated and corrupted, and
//! the output-safety guarantees (temporary file and rename, no output onto an input, errors
//! that name the path, batches that go on past a bad file, `--params` values checked).
//!
//! Each run must end with exit 0 (a valid image written) or 1 (an error naming the file),
//! never a panic (exit 101 or "panicked"), never a hang (killed after 20 s), and a failed run
//! must leave nothing behind. Set `HDRTM_HOSTILE_FULL=1` to run every variant on every file
//! (about ten times longer).

mod common;

use common::{corpus_if_present, hdrtm_os, manifest, read_png, sample, stderr, write_pfm};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

const TIME_BOUND: Duration = Duration::from_secs(20);
/// Files up to this many pixels (all of the corpus) get the expensive variants (late
/// truncations, bit flips); 637 variants take about 10 s on 2 cores.
const FULL_PIXELS: usize = 4_000_000;

/// A deterministic xorshift64* generator: the same variants on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// The offset of the first pixel byte (RGBE, PFM) or of the offset table (OpenEXR), found
/// loosely: this only picks truncation points.
fn header_end(bytes: &[u8]) -> usize {
    if bytes.starts_with(&[0x76, 0x2f, 0x31, 0x01]) {
        let multipart = bytes.get(5).is_some_and(|b| b & 0x10 != 0);
        let mut i = 8;
        let cstr = |i: &mut usize| {
            let start = *i;
            while *i < bytes.len() && bytes[*i] != 0 {
                *i += 1;
            }
            *i += 1;
            *i - start - 1
        };
        loop {
            // One header: attributes until an empty name.
            loop {
                if cstr(&mut i) == 0 {
                    break;
                }
                cstr(&mut i);
                let Some(size) = bytes.get(i..i + 4) else {
                    return bytes.len();
                };
                i += 4 + i32::from_le_bytes(size.try_into().unwrap()).max(0) as usize;
            }
            // Multi-part files end their header list with one more empty name.
            if !multipart || bytes.get(i) == Some(&0) || i >= bytes.len() {
                return (i + usize::from(multipart)).min(bytes.len());
            }
        }
    } else if bytes.starts_with(b"P") {
        let mut lines = 0;
        for (i, &b) in bytes.iter().enumerate() {
            if b == b'\n' {
                lines += 1;
                if lines == 3 {
                    return i + 1;
                }
            }
        }
        bytes.len()
    } else {
        let Some(blank) = bytes.windows(2).position(|w| w == b"\n\n") else {
            return bytes.len();
        };
        let nl = bytes[blank + 2..].iter().position(|&b| b == b'\n');
        nl.map_or(bytes.len(), |n| blank + 2 + n + 1)
    }
}

/// Variants of one file: (label, bytes).
fn variants(bytes: &[u8], full: bool, seed: u64) -> Vec<(String, Vec<u8>)> {
    let len = bytes.len();
    let he = header_end(bytes).min(len);
    let mut cuts = vec![0, 1, he.saturating_sub(1), he, he + 1, he + 9];
    if full {
        cuts.extend([len / 4, len / 2, len * 99 / 100, len - 1]);
    }
    cuts.sort_unstable();
    cuts.dedup();
    let mut out: Vec<(String, Vec<u8>)> = cuts
        .into_iter()
        .filter(|&c| c < len)
        .map(|c| (format!("cut{c}"), bytes[..c].to_vec()))
        .collect();
    let mut rng = Rng(seed | 1);
    // One flip in the header; then 1 and 16 random bytes replaced in the data.
    let flips: &[(usize, usize, usize)] = if full {
        &[(0, he, 1), (he, len, 1), (he, len, 16)]
    } else {
        &[(0, he, 1)]
    };
    for (k, &(from, to, n)) in flips.iter().enumerate() {
        if from >= to {
            continue;
        }
        let mut b = bytes.to_vec();
        for _ in 0..n {
            let i = from + rng.below(to - from);
            b[i] = rng.next() as u8;
        }
        out.push((format!("flip{k}x{n}"), b));
    }
    out
}

/// Runs `hdrtm IN -o OUT` with a time bound; (exit code, stderr, seconds).
fn run_bounded(args: &[&std::ffi::OsStr], log: &Path) -> (Option<i32>, String, f64) {
    let start = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_hdrtm"))
        .args(args)
        .env_remove("CI")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .expect("run hdrtm");
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let e = std::fs::read_to_string(log).unwrap_or_default();
            std::fs::remove_file(log).unwrap();
            return (status.code(), e, start.elapsed().as_secs_f64());
        }
        if start.elapsed() > TIME_BOUND {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{args:?}: no exit within {TIME_BOUND:?} (hang?), killed");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Names in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// One variant, in its own directory: exit 0 with a valid PNG or exit 1 naming the file and
/// leaving nothing; never a panic. Returns the exit code.
fn check_case(dir: &Path, ext: &str, label: &str, bytes: &[u8]) -> i32 {
    let case = dir.join(label);
    std::fs::create_dir(&case).unwrap();
    let name = format!("hostile-{label}.{ext}");
    let input = case.join(&name);
    std::fs::write(&input, bytes).unwrap();
    let out = case.join("out.png");
    let log = dir.join(format!("{label}.stderr"));
    let (code, e, _) = run_bounded(&[input.as_os_str(), "-o".as_ref(), out.as_os_str()], &log);
    assert!(!e.contains("panicked"), "{name}: panic: {e}");
    match code {
        Some(0) => {
            let (w, h, _, _, _) = read_png(&out);
            assert!(w > 0 && h > 0, "{name}: empty PNG");
            assert_eq!(
                listing(&case),
                vec![name.clone(), "out.png".into()],
                "{name}"
            );
        }
        Some(1) => {
            assert!(e.contains(&name), "{name}: the error names the file: {e}");
            assert_eq!(
                listing(&case),
                vec![name.clone()],
                "{name}: left files: {e}"
            );
        }
        c => panic!("{name}: exit {c:?} (expected 0 or 1): {e}"),
    }
    std::fs::remove_dir_all(&case).unwrap();
    code.unwrap()
}

#[test]
fn corpus_truncated_and_corrupted_never_panics_hangs_or_leaves_files() {
    // Every corpus file, or without the corpus the bundled sample alone.
    let files: Vec<(PathBuf, String, usize, usize)> = match corpus_if_present() {
        Some(corpus) => manifest(&corpus)
            .into_iter()
            .map(|(rel, _, w, h, _)| (corpus.join(&rel), rel, w, h))
            .collect(),
        None => vec![(sample(), "sample.exr".into(), 587, 675)],
    };
    let all_full = std::env::var_os("HDRTM_HOSTILE_FULL").is_some();
    let mut cases = Vec::new();
    for (i, (path, rel, w, h)) in files.into_iter().enumerate() {
        let bytes = std::fs::read(&path).unwrap();
        let ext = Path::new(&rel)
            .extension()
            .map(|e| e.to_string_lossy().into_owned())
            .unwrap_or_default();
        let full = all_full || w * h <= FULL_PIXELS;
        let stem = Path::new(&rel)
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        for (label, b) in variants(&bytes, full, 0x9e37_79b9_7f4a_7c15 ^ i as u64) {
            cases.push((format!("{stem}-{label}"), ext.clone(), b));
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let start = Instant::now();
    let next = AtomicUsize::new(0);
    let codes = Mutex::new([0usize; 2]);
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some((label, ext, bytes)) = cases.get(i) else {
                    break;
                };
                let code = check_case(dir.path(), ext, label, bytes);
                codes.lock().unwrap()[code as usize] += 1;
            });
        }
    });
    let [ok, failed] = *codes.lock().unwrap();
    eprintln!(
        "{} hostile variants in {:.1} s: {ok} decoded, {failed} refused cleanly",
        cases.len(),
        start.elapsed().as_secs_f64()
    );
    assert_eq!(ok + failed, cases.len());
    assert!(failed > 0, "truncation at 0 bytes must fail");
}

fn gradient(width: usize, height: usize) -> Vec<f32> {
    (0..width * height * 3)
        .map(|i| 0.01 + i as f32 * 0.37)
        .collect()
}

#[test]
fn success_leaves_no_temporary_file_and_failure_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.pfm");
    write_pfm(&good, 8, 8, &gradient(8, 8));
    for ext in ["png", "jpg", "exr", "pfm", "hdr"] {
        let out = dir.path().join(format!("out.{ext}"));
        let o = hdrtm_os([good.as_os_str(), "-o".as_ref(), out.as_os_str()]);
        assert!(o.status.success(), "{ext}: {}", stderr(&o));
        assert!(out.is_file());
    }
    let names = listing(dir.path());
    assert!(
        !names.iter().any(|n| n.contains("hdrtm-tmp")),
        "temporary files left: {names:?}"
    );
    // A file whose pixel data ends early fails in pass 2, after the output was opened.
    let bad = dir.path().join("bad.pfm");
    let mut bytes = b"PF\n64 64\n-1.0\n".to_vec();
    bytes.resize(bytes.len() + 64 * 64 * 12 - 100, 0x3f);
    std::fs::write(&bad, bytes).unwrap();
    let before = listing(dir.path());
    for ext in ["png", "jpg", "exr", "pfm", "hdr"] {
        let out = dir.path().join(format!("bad-out.{ext}"));
        let o = hdrtm_os([bad.as_os_str(), "-o".as_ref(), out.as_os_str()]);
        assert_eq!(o.status.code(), Some(1), "{ext}: {}", stderr(&o));
        assert!(stderr(&o).contains("bad.pfm"), "{}", stderr(&o));
    }
    assert_eq!(listing(dir.path()), before, "a failed run leaves nothing");
}

#[test]
fn refuses_to_write_onto_an_input_by_any_spelling() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.pfm");
    write_pfm(&a, 4, 4, &gradient(4, 4));
    let original = std::fs::read(&a).unwrap();
    let dotted = dir.path().join(".").join("a.pfm");
    let pattern = format!("{}/{{stem}}.pfm", dir.path().display());
    for out in [
        a.clone().into_os_string(),
        dotted.into_os_string(),
        pattern.into(),
    ] {
        let o = hdrtm_os([a.as_os_str(), "-o".as_ref(), out.as_os_str()]);
        assert_eq!(o.status.code(), Some(2), "{out:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("overwrite an input"), "{}", stderr(&o));
    }
    assert_eq!(
        std::fs::read(&a).unwrap(),
        original,
        "the input is untouched"
    );
}

#[test]
fn unwritable_output_names_the_path_even_as_root() {
    // Permission bits do not stop root; a directory that is a regular file does (ENOTDIR).
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("g.pfm");
    write_pfm(&inp, 4, 4, &gradient(4, 4));
    let file = dir.path().join("file.txt");
    std::fs::write(&file, b"not a directory").unwrap();
    let before = listing(dir.path());
    for out in [file.join("x.png"), file.join("x.exr"), file.join("x.hdr")] {
        let o = hdrtm_os([inp.as_os_str(), "-o".as_ref(), out.as_os_str()]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{e}");
        assert!(
            e.contains(&*out.to_string_lossy()),
            "names {}: {e}",
            out.display()
        );
        assert!(!e.contains("panicked"), "{e}");
    }
    assert_eq!(listing(dir.path()), before);
    assert_eq!(std::fs::read(&file).unwrap(), b"not a directory");
}

#[test]
fn batch_goes_on_past_bad_files_and_reports_them_at_the_end() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let first_bad = d.join("a-bad.hdr");
    std::fs::write(
        &first_bad,
        b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 4 +X 4\n\x02",
    )
    .unwrap();
    let good = d.join("b-good.pfm");
    write_pfm(&good, 4, 4, &gradient(4, 4));
    let last_bad = d.join("c-bad.exr");
    std::fs::write(&last_bad, b"\x76\x2f\x31\x01\x02\x00\x00\x00").unwrap();
    let out = d.join("out");
    std::fs::create_dir(&out).unwrap();
    let o = hdrtm_os([
        first_bad.as_os_str(),
        good.as_os_str(),
        last_bad.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(!e.contains("panicked"), "{e}");
    assert!(e.contains("2 of 3 inputs failed"), "{e}");
    // The summary comes after the per-file messages and names both bad files.
    let summary = e.rfind("2 of 3 inputs failed").unwrap();
    let tail = &e[summary..];
    assert!(
        tail.contains("a-bad.hdr") && tail.contains("c-bad.exr"),
        "{tail}"
    );
    assert_eq!(listing(&out), vec!["b-good.png".to_string()]);
}

#[test]
fn params_file_out_of_range_is_refused_with_the_value_named() {
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("g.pfm");
    write_pfm(&inp, 4, 4, &gradient(4, 4));
    let out = dir.path().join("g.png");
    let cases: [(&str, &str); 4] = [
        (r#"{"white_display": 7}"#, "white_display = 7"),
        (r#"{"params": {"saturation": 17}}"#, "saturation = 17"),
        (r#"{"max_contrast": 0.5}"#, "max_contrast = 0.5"),
        (r#"{"sample_fraction": -1}"#, "sample_fraction = -1"),
    ];
    for (json, expect) in cases {
        let pf = dir.path().join("p.json");
        std::fs::write(&pf, json).unwrap();
        let o = hdrtm_os([
            inp.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "--params".as_ref(),
            pf.as_os_str(),
        ]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{json}: {e}");
        assert!(e.contains(expect), "{json}: expected '{expect}' in: {e}");
        assert!(!out.exists());
    }
    // Malformed files are usage errors too, never panics.
    for json in [
        "",
        "[",
        "{\"white_display\": \"x\"}",
        "[1, 2]",
        "{\"nope\": 1}",
        "1e999",
    ] {
        let pf = dir.path().join("p.json");
        std::fs::write(&pf, json).unwrap();
        let o = hdrtm_os([
            inp.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "--params".as_ref(),
            pf.as_os_str(),
        ]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{json:?}: {e}");
        assert!(!e.contains("panicked"), "{e}");
    }
}

/// Replays `crates/io/tests/regressions/cli_patterns/*` (fuzz inputs: first line the `-o`
/// pattern, the others input paths) through `outputs::resolve`, `frames::printf_field` and
/// `frames::outputs`: each must return, never panic. Ignored until `frames::outputs` stops
/// panicking on a printf width above 65 535 (`%2222222222d`: "Formatting argument out of
/// range" at frames.rs `format!("{prefix}{n:0width$}{suffix}")`; reported).
#[test]
fn cli_pattern_regressions_do_not_panic() {
    use hdrtm_cli::{frames, outputs};
    use std::path::PathBuf;
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../io/tests/regressions/cli_patterns");
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let text = String::from_utf8_lossy(&std::fs::read(&path).unwrap()).into_owned();
        let mut lines = text.split('\n');
        let pattern = lines.next().unwrap_or("").to_string();
        let inputs: Vec<PathBuf> = lines.map(PathBuf::from).collect();
        let r = std::panic::catch_unwind(|| {
            let _ = frames::printf_field(&pattern);
            let _ = outputs::resolve(&inputs, &pattern);
            let numbered: Vec<(PathBuf, Option<u64>)> =
                inputs.iter().map(|p| (p.clone(), Some(1))).collect();
            let _ = frames::outputs(&numbered, &pattern);
        });
        assert!(r.is_ok(), "{}: panicked", path.display());
    }
}
