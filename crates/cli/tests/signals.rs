//! Signals in the middle of a write: SIGINT, SIGTERM and SIGHUP remove the temporaries and
//! exit 130, 143 and 129 (single files, batches, sequences); after a SIGKILL, the next run
//! writing the same output removes what the dead run left, and never a live run's files.
#![cfg(unix)]

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A 2400 × 2000 PFM whose PNG takes a while to compress at `--png-compression high`.
fn big_input(dir: &Path, name: &str) -> PathBuf {
    let (w, h) = (2400, 2000);
    let mut rgb = Vec::with_capacity(w * h * 3);
    let mut state = 0x2545_f491_u32;
    for i in 0..w * h {
        // Noise on a ramp: incompressible enough to keep the encoder busy.
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        let v = (i % w) as f32 / w as f32 * 50.0 + (state % 1000) as f32 / 100.0;
        rgb.extend_from_slice(&[v, v * 0.8, v * 1.1]);
    }
    let p = dir.join(name);
    write_pfm(&p, w, h, &rgb);
    p
}

fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".hdrtm-tmp"))
        .collect()
}

fn spawn(args: &[&std::ffi::OsStr]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_hdrtm"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start hdrtm")
}

/// Waits until a temporary output appears in `dir` (the write has begun).
fn wait_for_temporary(child: &mut Child, dir: &Path) {
    let start = Instant::now();
    while temporaries(dir).is_empty() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "hdrtm ended before writing"
        );
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no temporary appeared"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn kill(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{sig}"), &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{sig}");
}

#[test]
fn signals_mid_write_remove_temporaries_and_exit_128_plus_n() {
    let dir = tempfile::tempdir().unwrap();
    let input = big_input(dir.path(), "big.pfm");
    let out_dir = dir.path().join("out");
    std::fs::create_dir(&out_dir).unwrap();
    for (sig, code) in [("INT", 130), ("TERM", 143), ("HUP", 129)] {
        let out = out_dir.join("big.png");
        let mut child = spawn(&[
            input.as_os_str(),
            "-o".as_ref(),
            out.as_os_str(),
            "--png-compression".as_ref(),
            "high".as_ref(),
        ]);
        wait_for_temporary(&mut child, &out_dir);
        kill(&child, sig);
        let status = child.wait_with_output().unwrap();
        assert_eq!(status.status.code(), Some(code), "SIG{sig}");
        assert!(
            temporaries(&out_dir).is_empty(),
            "SIG{sig}: temporaries left"
        );
        assert!(!out.exists(), "SIG{sig}: a partial output");
    }
}

#[test]
fn batches_and_sequences_clean_up_too() {
    let dir = tempfile::tempdir().unwrap();
    let a = big_input(dir.path(), "a.pfm");
    let b = dir.path().join("b.pfm");
    std::fs::copy(&a, &b).unwrap();
    let out_dir = dir.path().join("out");
    std::fs::create_dir(&out_dir).unwrap();
    let pattern = out_dir.join("{stem}.png");
    for sub in [None, Some("sequence")] {
        let mut args: Vec<&std::ffi::OsStr> = sub.iter().map(|s| s.as_ref()).collect();
        args.extend([
            a.as_os_str(),
            b.as_os_str(),
            "-o".as_ref(),
            pattern.as_os_str(),
            "--png-compression".as_ref(),
            "high".as_ref(),
        ]);
        let mut child = spawn(&args);
        wait_for_temporary(&mut child, &out_dir);
        kill(&child, "TERM");
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(143), "{sub:?}");
        assert!(
            temporaries(&out_dir).is_empty(),
            "{sub:?}: temporaries left"
        );
        for f in std::fs::read_dir(&out_dir).unwrap() {
            // A finished earlier output may stay; it must then be complete.
            let bytes = std::fs::read(f.unwrap().path()).unwrap();
            assert_eq!(&bytes[bytes.len() - 8..bytes.len() - 4], b"IEND");
        }
    }
}

#[test]
fn a_killed_runs_temporaries_are_removed_by_the_next_run_only_if_their_owner_is_gone() {
    let dir = tempfile::tempdir().unwrap();
    let input = big_input(dir.path(), "big.pfm");
    let out_dir = dir.path().join("out");
    std::fs::create_dir(&out_dir).unwrap();
    let out = out_dir.join("big.png");
    let mut child = spawn(&[input.as_os_str(), "-o".as_ref(), out.as_os_str()]);
    wait_for_temporary(&mut child, &out_dir);
    kill(&child, "KILL");
    let _ = child.wait();
    let left = temporaries(&out_dir);
    assert_eq!(left.len(), 1, "SIGKILL cannot be caught: {left:?}");
    // A concurrent run's temporary (this test process is alive) must survive.
    let live = out_dir.join(format!(".big.png.{}.aaaaaa.hdrtm-tmp", std::process::id()));
    std::fs::write(&live, b"in progress").unwrap();
    let small = dir.path().join("small.pfm");
    write_pfm(&small, 2, 2, &[1.0; 12]);
    let o = hdrtm_os([small.as_os_str(), "-o".as_ref(), out.as_os_str()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let now = temporaries(&out_dir);
    assert_eq!(
        now,
        vec![live.file_name().unwrap().to_string_lossy().into_owned()]
    );
}
