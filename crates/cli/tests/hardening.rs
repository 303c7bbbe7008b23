//! The faults and abuse of issue #13 that need no root: permissions under a umask, side
//! inputs that lie (`--params`), closed and full standard streams, absurd thread counts and
//! parameter magnitudes, the longest valid output names, pipes in and out, and one cause per
//! error message.

mod common;
use common::*;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hdrtm"));
    c.env_remove("CI");
    c
}

/// A small PFM with a gradient.
fn small(dir: &Path) -> PathBuf {
    let (w, h) = (8, 6);
    let rgb: Vec<f32> = (0..w * h * 3).map(|i| 0.01 + i as f32 * 0.1).collect();
    let p = dir.join("small.pfm");
    write_pfm(&p, w, h, &rgb);
    p
}

#[cfg(unix)]
#[test]
fn outputs_get_0666_minus_the_umask_and_replacements_keep_their_mode() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let input = small(dir.path());
    let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    for (umask, want) in [("022", 0o644), ("077", 0o600), ("002", 0o664)] {
        for ext in ["png", "jpg", "exr", "pfm", "hdr"] {
            let out = dir.path().join(format!("u{umask}.{ext}"));
            let script = format!("umask {umask}; exec \"$0\" \"$1\" -o \"$2\"",);
            let o = Command::new("sh")
                .args(["-c", &script, env!("CARGO_BIN_EXE_hdrtm")])
                .arg(&input)
                .arg(&out)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", stderr(&o));
            assert_eq!(mode(&out), want, "umask {umask}, .{ext}");
        }
    }
    // A replaced output keeps its mode (0644 stays 0644 even under umask 077).
    let out = dir.path().join("keep.png");
    std::fs::write(&out, b"old").unwrap();
    std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o644)).unwrap();
    let o = Command::new("sh")
        .args([
            "-c",
            "umask 077; exec \"$0\" \"$1\" -o \"$2\"",
            env!("CARGO_BIN_EXE_hdrtm"),
        ])
        .arg(&input)
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(mode(&out), 0o644);
}

#[test]
fn params_files_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let input = small(dir.path());
    let big = dir.path().join("big.json");
    let mut f = std::fs::File::create(&big).unwrap();
    f.write_all(b"{\"lda\": 20").unwrap();
    f.write_all(&vec![b' '; 2 << 20]).unwrap();
    f.write_all(b"}").unwrap();
    drop(f);
    for params in [big.as_path(), Path::new("/dev/zero")] {
        if !params.exists() {
            continue;
        }
        let o = bin()
            .arg(&input)
            .arg("--print-params")
            .arg("--params")
            .arg(params)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.contains("too large") && e.contains(&params.display().to_string()),
            "{e}"
        );
    }
}

#[test]
fn full_standard_streams_are_errors_and_closed_pipes_end_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let input = small(dir.path());
    let out = dir.path().join("o.png");
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else {
        return skipped("no /dev/full");
    };
    // --json on a full stdout: exit 1 and a message.
    let o = bin()
        .arg(&input)
        .args(["-o"])
        .arg(&out)
        .arg("--json")
        .stdout(full.try_clone().unwrap())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("No space left"), "{}", stderr(&o));
    // --print-params on a full stderr: exit 1, no panic.
    let o = bin()
        .arg(&input)
        .arg("--print-params")
        .stderr(full.try_clone().unwrap())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    // An error message on a full stderr: still exit 1, not a panic.
    let o = bin()
        .args(["/nonexistent/x.hdr", "-o"])
        .arg(&out)
        .stderr(full.try_clone().unwrap())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    // --list-formats and score/compare outputs on a full stdout.
    let o = bin().arg("--list-formats").stdout(full).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    // A closed pipe: quiet, 141 (128 + SIGPIPE), like any tool a SIGPIPE ended. The read end
    // is closed before the child starts (closing it after the spawn raced the child's write of
    // a small JSON into the pipe's buffer, which then succeeded).
    for args in [vec!["--json"], vec!["-o", "-", "--format", "png"]] {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let child = bin()
            .arg(&input)
            .args(&args)
            .stdout(writer)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(141), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o), "", "{args:?}: quiet");
    }
}

#[test]
fn absurd_thread_counts_are_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    let input = small(dir.path());
    for n in ["0", "1025", "100000", "x"] {
        let o = bin()
            .arg(&input)
            .arg("--print-params")
            .args(["--threads", n])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "--threads {n}");
        assert!(stderr(&o).contains("--threads"), "{}", stderr(&o));
    }
    let o = bin()
        .arg(&input)
        .arg("--print-params")
        .args(["--threads", "1024"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn magnitudes_that_overflow_derived_quantities_are_usage_errors_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let input = small(dir.path());
    for (flag, v) in [
        ("--luminance-scale", "1e308"),
        ("--luminance-scale", "1e-300"),
        ("--luminance-weights", "1,1e300,1"),
        ("--lda", "1e300"),
        ("--ldmax", "1e-200"),
        ("--adaptation", "1e300"),
        ("--white", "1e300"),
        ("--log-offset", "1e300"),
        ("--cmax", "1e300"),
    ] {
        let o = bin()
            .arg(&input)
            .arg("--print-params")
            .args([flag, v])
            .output()
            .unwrap();
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{flag} {v}: {e}");
        assert!(e.contains(flag) && e.contains("e"), "{flag} {v}: {e}");
        assert!(e.len() < 200, "a short message: {e}");
    }
}

#[test]
fn the_longest_valid_names_work() {
    let dir = tempfile::tempdir().unwrap();
    let input = small(dir.path());
    for len in [240usize, 250, 255] {
        for ext in ["png", "exr"] {
            let name = format!("{}.{ext}", "n".repeat(len - ext.len() - 1));
            assert_eq!(name.len(), len);
            let out = dir.path().join(&name);
            let o = bin().arg(&input).arg("-o").arg(&out).output().unwrap();
            assert!(o.status.success(), "{len} bytes: {}", stderr(&o));
            assert!(out.is_file());
        }
    }
}

#[test]
fn pipes_in_and_out_give_the_same_bytes_as_files() {
    let dir = tempfile::tempdir().unwrap();
    let sample = sample();
    let bytes = std::fs::read(&sample).unwrap();
    for (ext, fmt) in [
        ("png", "png"),
        ("jpg", "jpg"),
        ("exr", "exr"),
        ("pfm", "pfm"),
        ("hdr", "hdr"),
    ] {
        let file_out = dir.path().join(format!("ref.{ext}"));
        let o = bin()
            .arg(&sample)
            .arg("-o")
            .arg(&file_out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let want = std::fs::read(&file_out).unwrap();

        // stdin → file.
        let piped = dir.path().join(format!("in.{ext}"));
        let mut child = bin()
            .args(["-", "-o"])
            .arg(&piped)
            .arg("-v")
            .stdin(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut stdin = child.stdin.take().unwrap();
        let feed = bytes.clone();
        let writer = std::thread::spawn(move || stdin.write_all(&feed));
        let o = child.wait_with_output().unwrap();
        let _ = writer.join();
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(
            stderr(&o).contains("standard input"),
            "-v says so: {}",
            stderr(&o)
        );
        assert!(
            std::fs::read(&piped).unwrap() == want,
            "{ext}: stdin → file"
        );

        // file → stdout, and stdin → stdout.
        let o = bin()
            .arg(&sample)
            .args(["-o", "-", "--format", fmt])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(o.stdout == want, "{ext}: file → stdout");
        let mut child = bin()
            .args(["-", "-o", "-", "--format", fmt])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut stdin = child.stdin.take().unwrap();
        let feed = bytes.clone();
        let writer = std::thread::spawn(move || stdin.write_all(&feed));
        let mut got = Vec::new();
        child.stdout.take().unwrap().read_to_end(&mut got).unwrap();
        assert!(child.wait().unwrap().success());
        let _ = writer.join();
        assert!(got == want, "{ext}: stdin → stdout");
    }
    // A FIFO (opened twice before, and so broken) is read once too.
    #[cfg(target_os = "linux")]
    {
        let fifo = dir.path().join("fifo");
        if Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .is_ok_and(|s| s.success())
        {
            let f2 = fifo.clone();
            let feed = bytes.clone();
            let writer = std::thread::spawn(move || std::fs::write(f2, feed));
            let out = dir.path().join("fifo.png");
            let o = bin().arg(&fifo).arg("-o").arg(&out).output().unwrap();
            writer.join().unwrap().unwrap();
            assert!(o.status.success(), "{}", stderr(&o));
            let want = std::fs::read(dir.path().join("ref.png")).unwrap();
            assert!(std::fs::read(&out).unwrap() == want, "FIFO");
        }
    }
    // Usage errors: -o - without --format; --json with -o -.
    let o = bin().arg(&sample).args(["-o", "-"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--format"));
    let o = bin()
        .arg(&sample)
        .args(["-o", "-", "--format", "png", "--json"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    // Bad data on stdin: a clear error naming standard input.
    let mut child = bin()
        .args(["-", "-o"])
        .arg(dir.path().join("bad.png"))
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"v/1\x01garbage")
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("<standard input>"), "{}", stderr(&o));
}

#[test]
fn io_errors_say_their_cause_once_and_name_the_users_path() {
    let dir = tempfile::tempdir().unwrap();
    let input = small(dir.path());
    let missing_dir = dir.path().join("no/such/dir/x.png");
    for args in [
        vec![input.clone(), "-o".into(), missing_dir.clone()],
        vec![
            dir.path().join("missing.hdr"),
            "-o".into(),
            dir.path().join("m.png"),
        ],
    ] {
        let o = bin().args(&args).output().unwrap();
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{e}");
        assert_eq!(e.matches("os error").count(), 1, "one cause: {e}");
        assert!(
            !e.contains("hdrtm-tmp"),
            "the user's path, not the temporary's: {e}"
        );
    }
    let e = stderr(
        &bin()
            .arg(&input)
            .arg("-o")
            .arg(&missing_dir)
            .output()
            .unwrap(),
    );
    assert!(e.contains(&missing_dir.display().to_string()), "{e}");
}

#[test]
fn inputs_read_into_memory_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("z.png");
    // /dev/zero (a character device, read once) is refused by its first bytes, at once.
    if Path::new("/dev/zero").exists() {
        let t = std::time::Instant::now();
        let o = bin().arg("/dev/zero").arg("-o").arg(&out).output().unwrap();
        assert_eq!(o.status.code(), Some(1));
        assert!(
            stderr(&o).contains("/dev/zero: unrecognised file"),
            "{}",
            stderr(&o)
        );
        assert!(t.elapsed() < std::time::Duration::from_secs(20));
    }
    // A stream with a valid signature is read up to the allocation limit, then refused.
    let mut child = bin()
        .args(["-", "-o"])
        .arg(&out)
        .args(["--limits", "alloc=1M"])
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || {
        let _ = stdin.write_all(b"#?RADIANCE\n");
        let _ = stdin.write_all(&vec![0u8; 4 << 20]);
    });
    let o = child.wait_with_output().unwrap();
    let _ = writer.join();
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains("<standard input>") && e.contains("exceeds the limit"),
        "{e}"
    );
    assert!(!out.exists());
}
