//! Replays every file in `tests/regressions/<target>/` through the matching `decode_bytes`:
//! inputs found by the fuzz targets of `fuzz/` (named `crash-*`, `oom-*`, `timeout-*` as
//! libFuzzer saved them) and hand-made hostile files (`hand_*`). Each must decode or fail with
//! a clean error, without a panic, within 10 s.
//!
//! The limits are the fuzz targets' (`fuzz/fuzz_targets/common.rs`), so that a replayed input
//! does what it did under the fuzzer.

use hdrtm_io::{Limits, OpenOptions};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

const TIME_BOUND: Duration = Duration::from_secs(10);

fn fuzz_limits() -> Limits {
    Limits {
        max_width: 1 << 14,
        max_height: 1 << 14,
        max_pixels: 1 << 20,
        max_alloc: 64 << 20,
    }
}

fn files(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/regressions")
        .join(target);
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    v.sort();
    assert!(!v.is_empty(), "no regression files in {}", dir.display());
    v
}

/// A decoder under test: the decoded size, or the error message.
type Decode = fn(&[u8]) -> Result<(usize, usize), String>;

/// Runs `decode` on every file of `target` in a thread: a panic or a run past
/// [`TIME_BOUND`] fails the test, naming the file; `Ok` and `Err` both pass.
fn replay(target: &str, decode: Decode) {
    for path in files(target) {
        let bytes = std::fs::read(&path).unwrap();
        let (tx, rx) = mpsc::channel();
        let name = path.display().to_string();
        std::thread::Builder::new()
            .name(name.clone())
            .spawn(move || {
                let r = std::panic::catch_unwind(|| decode(&bytes));
                let _ = tx.send(r);
            })
            .unwrap();
        match rx.recv_timeout(TIME_BOUND) {
            Ok(Ok(Ok((w, h)))) => eprintln!("{name}: decoded {w}×{h}"),
            Ok(Ok(Err(e))) => {
                assert!(!e.is_empty(), "{name}: empty error message");
                eprintln!("{name}: error: {e}");
            }
            Ok(Err(_)) => panic!("{name}: the decoder panicked"),
            Err(_) => panic!("{name}: no result within {TIME_BOUND:?} (hang?)"),
        }
    }
}

#[test]
fn rgbe_regressions() {
    replay("rgbe", |b| {
        hdrtm_io::rgbe::decode_bytes(b, &fuzz_limits())
            .map(|(i, _)| (i.width, i.height))
            .map_err(|e| e.to_string())
    });
}

#[test]
fn pfm_regressions() {
    replay("pfm", |b| {
        hdrtm_io::pfm::decode_bytes(b, &fuzz_limits())
            .map(|(i, _)| (i.width, i.height))
            .map_err(|e| e.to_string())
    });
}

#[test]
fn exr_regressions() {
    replay("exr", |b| {
        let options = OpenOptions {
            limits: fuzz_limits(),
            exr_part: None,
            ..OpenOptions::default()
        };
        hdrtm_io::exr::decode_bytes(b, &options)
            .map(|(i, _)| (i.width, i.height))
            .map_err(|e| e.to_string())
    });
}

/// The hand-made files with absurd sizes must also fail under the default limits, and
/// quickly (the `huge` ones stop at the limit check, before any allocation).
#[test]
fn huge_claims_fail_under_default_limits() {
    let d = Limits::default();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/regressions");
    for f in ["rgbe/hand_huge_1e9x1e9.hdr", "rgbe/hand_overflow_size.hdr"] {
        let b = std::fs::read(dir.join(f)).unwrap();
        let e = hdrtm_io::rgbe::decode_bytes(&b, &d).unwrap_err();
        eprintln!("{f}: {e}");
    }
    for f in ["pfm/hand_huge_1e9x1e9.pfm", "pfm/hand_overflow_size.pfm"] {
        let b = std::fs::read(dir.join(f)).unwrap();
        let e = hdrtm_io::pfm::decode_bytes(&b, &d).unwrap_err();
        eprintln!("{f}: {e}");
    }
    for f in [
        "exr/hand_huge_data_window.exr",
        "exr/hand_absurd_chunk_count.exr",
    ] {
        let b = std::fs::read(dir.join(f)).unwrap();
        let e = hdrtm_io::exr::decode_bytes(&b, &OpenOptions::default()).unwrap_err();
        eprintln!("{f}: {e}");
    }
}
