//! Shared helpers for the corpus tests: where the corpus is, and what its manifest says.
// Each test binary uses a different subset of these helpers.
#![allow(dead_code)]

pub mod chunks;

use std::path::{Path, PathBuf};

/// The shared corpus: `$HDRTM_CORPUS`, else `../shared/hdr` beside the repository. `None`
/// when it is missing, recorded as a skip of the running test ([`skipped`]); a panic instead
/// when `CI` is set, so CI cannot pass by skipping.
pub fn corpus() -> Option<PathBuf> {
    corpus_dir()
        .map_err(|dir| skipped(&corpus_missing_reason(&dir)))
        .ok()
}

/// `rels` in the corpus, or without it the bundled `data/sample.exr` alone (no skip
/// recorded): `(name, path)` for tests that need real files, not particular ones.
pub fn corpus_files_or_sample(rels: &[&str]) -> Vec<(String, PathBuf)> {
    match corpus_dir() {
        Ok(dir) => rels.iter().map(|r| (r.to_string(), dir.join(r))).collect(),
        Err(_) => vec![(
            "data/sample.exr".to_string(),
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/sample.exr"),
        )],
    }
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
            "HDR corpus not found at {} (set HDRTM_CORPUS); CI must not skip corpus tests",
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

/// One line of `MANIFEST.tsv`.
#[derive(Debug, Clone)]
pub struct Entry {
    pub path: String,
    pub format: String,
    pub width: usize,
    pub height: usize,
    pub notes: String,
}

impl Entry {
    /// The percentage of zero pixels the manifest states (`25.2% zero px`), if any.
    pub fn zero_percent(&self) -> Option<f64> {
        let i = self.notes.find("% zero px")?;
        let start = self.notes[..i]
            .rfind(|c: char| !(c.is_ascii_digit() || c == '.'))
            .map_or(0, |j| j + 1);
        self.notes[start..i].parse().ok()
    }
}

/// The manifest's entries whose path starts with `prefix` and ends with `ext`.
pub fn manifest(dir: &Path, prefix: &str, ext: &str) -> Vec<Entry> {
    let text = std::fs::read_to_string(dir.join("MANIFEST.tsv")).expect("read MANIFEST.tsv");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().expect("manifest header").split('\t').collect();
    let col = |name: &str| {
        head.iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("manifest has no {name} column"))
    };
    let (p, f, w, h, n) = (
        col("file"),
        col("format"),
        col("width"),
        col("height"),
        col("notes"),
    );
    let entries: Vec<Entry> = lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let c: Vec<&str> = l.split('\t').collect();
            Entry {
                path: c[p].to_string(),
                format: c[f].to_string(),
                width: c[w].parse().expect("width"),
                height: c[h].parse().expect("height"),
                notes: c.get(n).unwrap_or(&"").to_string(),
            }
        })
        .filter(|e| e.path.starts_with(prefix) && e.path.ends_with(ext))
        .collect();
    assert!(
        !entries.is_empty(),
        "no {prefix}*{ext} entries in the manifest"
    );
    entries
}

/// Reads every row of `path` through the format-detecting entry point.
pub fn read_all(path: &Path) -> hdrtm_io::Result<(hdrtm_io::ImageInfo, Vec<f32>)> {
    hdrtm_io::read_image(path, &hdrtm_io::OpenOptions::default())
}

/// Percentage of pixels whose three channels are all zero.
pub fn zero_percent(data: &[f32]) -> f64 {
    let zeros = data
        .chunks_exact(3)
        .filter(|p| p.iter().all(|&v| v == 0.0))
        .count();
    100.0 * zeros as f64 / (data.len() / 3) as f64
}
