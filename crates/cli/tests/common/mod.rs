//! Shared helpers of the CLI tests: the corpus, the binary, small synthetic files.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The shared HDR corpus: `$HDRTM_CORPUS`, else `../shared/hdr` beside the repository.
/// Missing: a panic under CI (tests that need it must fail, not skip), else `None`, recorded
/// as a skip of the running test ([`skipped`]).
pub fn corpus() -> Option<PathBuf> {
    corpus_dir()
        .map_err(|dir| skipped(&corpus_missing_reason(&dir)))
        .ok()
}

/// [`corpus`] for a test that runs on the bundled sample without it: no skip is recorded.
pub fn corpus_if_present() -> Option<PathBuf> {
    corpus_dir().ok()
}

/// The corpus directory, or `Err(where it was looked for)`; a panic under CI.
fn corpus_dir() -> Result<PathBuf, PathBuf> {
    let dir = std::env::var_os("HDRTM_CORPUS")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/hdr"));
    if dir.join("MANIFEST.tsv").is_file() {
        return Ok(dir);
    }
    if std::env::var_os("CI").is_some() {
        panic!(
            "HDR corpus not found at {} (set HDRTM_CORPUS); required when CI is set",
            dir.display()
        );
    }
    Err(dir)
}

/// Records that the running test skipped, and why: one line `crate::test<TAB>reason` appended
/// to the file named by `$HDRTM_SKIP_LOG` (scripts/test.sh counts them at the end), and a note
/// on stderr.
pub fn skipped(reason: &str) {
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

/// Where the corpus is looked for, as the skip reason names it: `$HDRTM_CORPUS` when set,
/// else `../shared/hdr` (relative to the repository).
fn corpus_missing_reason(dir: &Path) -> String {
    match std::env::var_os("HDRTM_CORPUS") {
        Some(_) => format!("HDR corpus not found at {}", dir.display()),
        None => "HDR corpus not found at ../shared/hdr".to_string(),
    }
}

/// The bundled sample, `data/sample.exr` (587×675 OpenEXR): the input of tests that need a
/// real HDR file but not the corpus.
pub fn sample() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/sample.exr")
}

/// Rows of MANIFEST.tsv: (relative path, format description, width, height, notes).
pub fn manifest(corpus: &Path) -> Vec<(String, String, usize, usize, String)> {
    let text = std::fs::read_to_string(corpus.join("MANIFEST.tsv")).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .filter_map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            let (w, h) = (f.get(2)?.parse().ok()?, f.get(3)?.parse().ok()?);
            Some((
                f[0].to_string(),
                f[1].to_string(),
                w,
                h,
                f.last().unwrap_or(&"").to_string(),
            ))
        })
        .collect()
}

/// Runs `hdrtm` with `args`.
pub fn hdrtm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hdrtm"))
        .args(args)
        .env_remove("CI")
        .output()
        .expect("run hdrtm")
}

/// Runs `hdrtm` with path arguments.
pub fn hdrtm_os<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    Command::new(env!("CARGO_BIN_EXE_hdrtm"))
        .args(args)
        .output()
        .expect("run hdrtm")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Writes a little-endian PFM of `width × height` RGB pixels (rows given top first).
pub fn write_pfm(path: &Path, width: usize, height: usize, rgb: &[f32]) {
    assert_eq!(rgb.len(), width * height * 3);
    let mut bytes = format!("PF\n{width} {height}\n-1.0\n").into_bytes();
    for y in (0..height).rev() {
        for v in &rgb[y * width * 3..(y + 1) * width * 3] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(path, bytes).unwrap();
}

/// Decodes a PNG: (width, height, channels, bit depth, samples widened to u16).
pub fn read_png(path: &Path) -> (usize, usize, usize, u8, Vec<u16>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    let ch = info.color_type.samples();
    let depth = info.bit_depth as u8;
    let samples = if depth == 16 {
        buf[..info.buffer_size()]
            .chunks_exact(2)
            .map(|b| u16::from_be_bytes([b[0], b[1]]))
            .collect()
    } else {
        buf[..info.buffer_size()]
            .iter()
            .map(|&b| u16::from(b))
            .collect()
    };
    (
        info.width as usize,
        info.height as usize,
        ch,
        depth,
        samples,
    )
}

/// Whether ffmpeg and ffprobe run. Missing: a panic under CI (the video tests must run
/// there), else `false`, recorded as a skip of the running test ([`skipped`]).
pub fn ffmpeg_present() -> bool {
    let runs = |p: &str| {
        Command::new(p)
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if runs("ffmpeg") && runs("ffprobe") {
        return true;
    }
    if std::env::var_os("CI").is_some() {
        panic!("ffmpeg/ffprobe not found; required when CI is set (apt-get install ffmpeg)");
    }
    skipped("ffmpeg not found");
    false
}
